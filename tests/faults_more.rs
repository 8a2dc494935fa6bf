//! Faults, continued (tests/faults.rs has kill -9 of mass_b and SIGSTOP of coupling):
//! - kill -9 of every kind of process (a state owner, a feedthrough node, the
//!   coordinator, the recorder): the run stops, every other process exits non-zero,
//!   and the recording holds every step completed before the fault, each one byte
//!   for byte the step of the undisturbed run;
//! - SIGSTOP then SIGCONT of each kind within the hang timeout (someone in a
//!   debugger): the recording is byte-identical to the undisturbed run;
//! - processes started in reverse order, or one node started late (within the
//!   coordinator's join timeout): the same recording;
//! - two runs with different run ids on one zenoh network at once: neither sees the
//!   other's messages (each equals its own undisturbed run, and they differ).
//!
//! The reference everywhere is the in-process run (`asesim run --in-process`): the
//! design's claim is bit-identity with it, so the tolerance is zero.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{read_mcap, scratch};
use dist::{
    assert_prefix, assert_same_payloads, command, free_port, hub_opts, oscillator_variant,
    peer_opts, reference, step_named, Group, RECORD_BATCH_STEPS,
};
use nix::sys::signal::{kill, Signal};
use std::path::Path;
use std::time::{Duration, Instant};

const NODES: [&str; 3] = ["mass_a", "mass_b", "coupling"];

/// One run on loopback: scenario, run id, recording, the coordinator's endpoint.
struct Spec<'a> {
    scen: &'a Path,
    run_id: &'a str,
    out: &'a Path,
    hub: &'a str,
}

/// Starts a whole run in the given order (participants "clock", "recorder" and node
/// names), `gap` apart.
fn start(g: &mut Group, r: &Spec<'_>, order: &[&str], clock_args: &[&str], gap: Duration) {
    let Spec {
        scen,
        run_id,
        out,
        hub,
    } = *r;
    for (i, who) in order.iter().enumerate() {
        if i > 0 {
            std::thread::sleep(gap);
        }
        let opts = if *who == "clock" {
            hub_opts(hub)
        } else {
            peer_opts(hub)
        };
        let mut c = command(scen, run_id, who, out, &opts);
        if *who == "clock" {
            c.args(clock_args);
        }
        g.spawn(who, c);
    }
}

fn all() -> Vec<&'static str> {
    let mut v = vec!["clock", "recorder"];
    v.extend(NODES);
    v
}

/// kill -9 of `victim` 2 s into a paced run (300 s simulated at 50x: 6 s of wall time,
/// so the fault lands mid-run whatever the machine's speed).
fn kill_mid_run(victim: &str) {
    let d = scratch(&format!("kill9-{victim}"));
    let scen = oscillator_variant(&d, "osc300.toml", 300.0, &[]);
    let run_id = format!("kill-{}", victim.replace('_', "-"));
    let full = reference(&scen, &run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    start(
        &mut g,
        &Spec {
            scen: &scen,
            run_id: &run_id,
            out: &out,
            hub: &hub,
        },
        &all(),
        &["--realtime", "50"],
        Duration::ZERO,
    );
    std::thread::sleep(Duration::from_millis(2000));
    let names: Vec<String> = g.procs.iter().map(|(n, _)| n.clone()).collect();
    for n in names {
        assert!(
            g.running(&n),
            "{n} ended before the fault\n{}",
            g.all_stderr()
        );
    }
    let t = Instant::now();
    kill(g.pid(victim), Signal::SIGKILL).unwrap();
    let st = g.wait_all(Duration::from_secs(20));
    let took = t.elapsed();
    for (n, s) in &st {
        assert!(!s.success(), "{n} exited 0 after {victim} was killed");
    }
    let clock_err = g.stderr("clock");
    if victim == "recorder" {
        // Nothing is left to finalize the file; the coordinator names the recorder.
        assert!(
            clock_err.contains("_recorder") && clock_err.contains("died"),
            "coordinator said: {clock_err}"
        );
        return;
    }
    let rec = read_mcap(&out);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted", "{end:?}");
    let complete: u64 = end["complete_steps"].parse().unwrap();
    // Mid-run: some steps done (how many in 2 s depends on the machine's load).
    assert!(complete > 10, "only {complete} steps recorded");
    if victim == "clock" {
        assert!(
            end["reason"].contains("coordinator went away"),
            "reason: {}",
            end["reason"]
        );
        // Its token drops with its links; its heartbeat watch would end them too.
        assert!(
            took < Duration::from_secs(2),
            "the nodes took {took:?} to give up"
        );
    } else {
        assert!(
            clock_err.contains(victim) && clock_err.contains("died"),
            "coordinator said: {clock_err}"
        );
        // Detected through liveliness: 2 s is the bound, for every process.
        assert!(
            took < Duration::from_secs(2),
            "the run took {took:?} to end"
        );
        // The coordinator names the step the run stopped at (the earliest final
        // position of the nodes that stopped on its abort): every step before it was
        // completed by every node and is in the file (but the killed node's unsent
        // record batch, at most RECORD_BATCH_STEPS steps), and no step after the next.
        let (step, _) = step_named(&clock_err)
            .unwrap_or_else(|| panic!("no step in the coordinator's error: {clock_err}"));
        assert!(
            step.saturating_sub(RECORD_BATCH_STEPS) <= complete && complete <= step + 1,
            "the run stopped at step {step} but {complete} steps are recorded"
        );
    }
    // None lost, none altered: each recorded step is the undisturbed run's step.
    assert_prefix(&rec, &full, complete as usize);
}

#[test]
fn kill_9_of_a_state_owner_keeps_every_completed_step() {
    kill_mid_run("mass_a");
}

#[test]
fn kill_9_of_a_feedthrough_node_keeps_every_completed_step() {
    kill_mid_run("coupling");
}

#[test]
fn kill_9_of_the_coordinator_keeps_every_completed_step() {
    kill_mid_run("clock");
}

#[test]
fn kill_9_of_the_recorder_is_named() {
    kill_mid_run("recorder");
}

#[test]
fn stop_and_continue_within_the_hang_timeout_changes_nothing() {
    // 60 s simulated at 10x: 6 s of wall time. Each kind of process in turn is stopped
    // for 0.6 s, well inside the 1.5 s hang timeout (heartbeats every 0.1 s).
    let d = scratch("stop-cont");
    let scen = oscillator_variant(&d, "osc60.toml", 60.0, &[]);
    let run_id = "stop-cont";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    start(
        &mut g,
        &Spec {
            scen: &scen,
            run_id,
            out: &out,
            hub: &hub,
        },
        &all(),
        &["--realtime", "10", "--hang-timeout-s", "1.5"],
        Duration::ZERO,
    );
    std::thread::sleep(Duration::from_millis(1200));
    for victim in ["coupling", "mass_a", "recorder", "clock"] {
        assert!(
            g.running("clock"),
            "the run ended before {victim} was stopped"
        );
        kill(g.pid(victim), Signal::SIGSTOP).unwrap();
        std::thread::sleep(Duration::from_millis(600));
        kill(g.pid(victim), Signal::SIGCONT).unwrap();
        std::thread::sleep(Duration::from_millis(500));
    }
    g.expect_success(Duration::from_secs(60));
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}

#[test]
fn reverse_start_order_gives_the_same_result() {
    let d = scratch("order");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "order";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    // Nodes first (their first connection attempts to the coordinator's port fail and
    // are retried by zenoh), the coordinator last.
    let mut order = all();
    order.reverse();
    start(
        &mut g,
        &Spec {
            scen: &scen,
            run_id,
            out: &out,
            hub: &hub,
        },
        &order,
        &[],
        Duration::from_millis(300),
    );
    g.expect_success(Duration::from_secs(90));
    assert_same_payloads(&read_mcap(&out), &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap()
    );
}

#[test]
fn a_node_started_late_within_the_join_timeout_gives_the_same_result() {
    let d = scratch("late");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "late";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    start(
        &mut g,
        &Spec {
            scen: &scen,
            run_id,
            out: &out,
            hub: &hub,
        },
        &["clock", "recorder", "mass_b", "coupling"],
        &["--join-timeout-s", "20"],
        Duration::ZERO,
    );
    // mass_a comes 4 s later: everyone else waits (the coupling and the recorder are
    // missing its hello), nobody starts.
    std::thread::sleep(Duration::from_secs(4));
    for n in ["clock", "recorder", "mass_b", "coupling"] {
        assert!(
            g.running(n),
            "{n} gave up before the late node came\n{}",
            g.all_stderr()
        );
    }
    g.spawn(
        "mass_a",
        command(&scen, run_id, "mass_a", &out, &peer_opts(&hub)),
    );
    g.expect_success(Duration::from_secs(90));
    assert_same_payloads(&read_mcap(&out), &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap()
    );
}

#[test]
fn two_runs_on_one_network_do_not_see_each_other() {
    let d = scratch("two-runs");
    // Same node names, different initial condition: a message crossing over would
    // change the other run's numbers.
    let scen_a = oscillator_variant(&d, "a.toml", 20.0, &[]);
    let scen_b = oscillator_variant(&d, "b.toml", 20.0, &[("x0_m = 1.0", "x0_m = 0.7")]);
    let ref_a = reference(&scen_a, "net-a", &d.join("ref_a.mcap"));
    let ref_b = reference(&scen_b, "net-b", &d.join("ref_b.mcap"));
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let (out_a, out_b) = (d.join("a.mcap"), d.join("b.mcap"));
    let mut g = Group::new(&d);
    // One zenoh network: run A's coordinator is the hub, and every other process of
    // both runs (run B's coordinator too) connects to it.
    for who in all() {
        let opts = if who == "clock" {
            hub_opts(&hub)
        } else {
            peer_opts(&hub)
        };
        g.spawn(
            &format!("a-{who}"),
            command(&scen_a, "net-a", who, &out_a, &opts),
        );
        g.spawn(
            &format!("b-{who}"),
            command(&scen_b, "net-b", who, &out_b, &peer_opts(&hub)),
        );
    }
    g.expect_success(Duration::from_secs(120));
    let (a, b) = (read_mcap(&out_a), read_mcap(&out_b));
    assert_same_payloads(&a, &ref_a);
    assert_same_payloads(&b, &ref_b);
    assert_ne!(
        a.messages["/mass_a/state"][1].data, b.messages["/mass_a/state"][1].data,
        "the two runs should differ"
    );
}
