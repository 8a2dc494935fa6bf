//! Progress-based hang detection (docs/distributed.md, "What happens when something
//! goes wrong"): the coordinator aborts a run that made no progress for the hang
//! timeout and names the node and what it waited for, and leaves a slow node alone.
//! - a node whose computation never returns (the oscillator's `test_mass` module with
//!   `hang_at_step`, a test aid): named, with the step it hangs at and "holds every
//!   input";
//! - one message dropped on purpose (`ASESIM_TEST_DROP_OUTPUT` on the sender): the
//!   waiting node, the missing input and its sender are named;
//! - a node that sleeps 1.0 s at every step (less than the 1.5 s timeout): the run
//!   completes, byte-identical to the in-process run.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{read_mcap, scratch};
use dist::{
    command, free_port, hub_opts, oscillator_variant, peer_opts, reference, Group,
    RECORD_BATCH_STEPS,
};
use std::path::Path;
use std::time::{Duration, Instant};

const ALL: [&str; 5] = ["clock", "recorder", "mass_a", "mass_b", "coupling"];

/// mass_a as a `test_mass` with the given extra parameter line.
fn test_mass(d: &Path, file: &str, t_end_s: f64, param: &str) -> std::path::PathBuf {
    oscillator_variant(
        d,
        file,
        t_end_s,
        &[
            (
                "module = \"mass\"\ninputs = { force = \"coupling/force_on_a\" }",
                "module = \"test_mass\"\ninputs = { force = \"coupling/force_on_a\" }",
            ),
            ("x0_m = 1.0", &format!("x0_m = 1.0\n{param}")),
        ],
    )
}

/// Starts every process of a run (the clock at the default hang timeout, 1.5 s);
/// `env` goes to participant `env.0`.
fn start(
    d: &Path,
    scen: &Path,
    run_id: &str,
    out: &Path,
    env: Option<(&str, &str, &str)>,
) -> Group {
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(d);
    for who in ALL {
        let opts = if who == "clock" {
            hub_opts(&hub)
        } else {
            peer_opts(&hub)
        };
        let mut c = command(scen, run_id, who, out, &opts);
        if let Some((n, k, v)) = env {
            if n == who {
                c.env(k, v);
            }
        }
        g.spawn(who, c);
    }
    g
}

/// Waits until the clock has exited (at most `timeout`); returns its stderr.
fn clock_error(g: &mut Group, timeout: Duration) -> String {
    let t = Instant::now();
    while g.running("clock") {
        assert!(
            t.elapsed() < timeout,
            "the coordinator did not abort within {timeout:?}\n{}",
            g.all_stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    g.stderr("clock")
}

/// Every process but `except` exits non-zero within `timeout`.
fn others_fail(g: &mut Group, except: &str, timeout: Duration) {
    let t = Instant::now();
    for who in ALL.iter().filter(|w| **w != except) {
        while g.running(who) {
            assert!(
                t.elapsed() < timeout,
                "{who} still runs {timeout:?} after the abort\n{}",
                g.all_stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let st = g.child(who).try_wait().unwrap().unwrap();
        assert!(!st.success(), "{who} exited 0\n{}", g.all_stderr());
    }
}

#[test]
fn a_node_that_computes_for_ever_is_named() {
    let d = scratch("hang-compute");
    let scen = test_mass(&d, "hang.toml", 20.0, "hang_at_step = 300");
    let out = d.join("run.mcap");
    let t = Instant::now();
    let mut g = start(&d, &scen, "hang-compute", &out, None);
    let err = clock_error(&mut g, Duration::from_secs(30));
    // mass_a holds the force of step 300 stage 1 (coupling is past it) and never
    // finishes its derivatives there.
    assert!(
        err.contains("node 'mass_a'")
            && err.contains("every input of step 300 stage 1 had been sent to it")
            && err.contains("computing step 300 stage 1 for ever"),
        "coordinator said: {err}"
    );
    // Joining takes well under 2 s here; the abort comes 1.5 s after the hang.
    assert!(
        t.elapsed() < Duration::from_secs(15),
        "took {:?}",
        t.elapsed()
    );
    others_fail(&mut g, "mass_a", Duration::from_secs(5));
    // Its zenoh thread computes for ever, so it cannot hear the abort: the launcher
    // (here the test) ends it.
    assert!(g.running("mass_a"), "the hung node exited by itself");
    let rec = read_mcap(&out);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted", "{end:?}");
    // Every step before mass_a's last record batch is complete: the batch it was
    // filling (steps 296-300: one per RECORD_BATCH_STEPS steps) never left its process.
    let kept = 300 / RECORD_BATCH_STEPS * RECORD_BATCH_STEPS;
    assert_eq!(end["complete_steps"], kept.to_string(), "{end:?}");
}

#[test]
fn a_message_that_never_comes_is_named_with_its_sender() {
    let d = scratch("hang-drop");
    let scen = oscillator_variant(&d, "drop.toml", 20.0, &[]);
    let out = d.join("run.mcap");
    let mut g = start(
        &d,
        &scen,
        "hang-drop",
        &out,
        Some((
            "coupling",
            "ASESIM_TEST_DROP_OUTPUT",
            "coupling/force_on_a@300.2",
        )),
    );
    let err = clock_error(&mut g, Duration::from_secs(30));
    assert!(
        err.contains(
            "node 'mass_a' waits at step 300 stage 2 for input coupling/force_on_a, which 'coupling' has sent"
        ),
        "coordinator said: {err}"
    );
    assert!(err.contains("never arrived"), "coordinator said: {err}");
    others_fail(&mut g, "clock", Duration::from_secs(5));
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["complete_steps"], "301");
}

#[test]
fn a_slow_node_is_not_a_hung_node() {
    // 4 steps of 1.0 s each at mass_a: the run makes no progress for 1.0 s at a time,
    // and mass_a's heartbeats pause as long (its zenoh thread computes), both under
    // the 1.5 s hang timeout.
    let d = scratch("hang-slow");
    let scen = test_mass(&d, "slow.toml", 0.04, "sleep_ms_per_step = 1000.0");
    let full = reference(&scen, "hang-slow", &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let t = Instant::now();
    let mut g = start(&d, &scen, "hang-slow", &out, None);
    g.expect_success(Duration::from_secs(60));
    assert!(
        t.elapsed() > Duration::from_secs(4),
        "the slow node was not slow: {:?}",
        t.elapsed()
    );
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    dist::assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}
