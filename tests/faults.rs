//! Faults: a node that dies (kill -9) or hangs (SIGSTOP) mid-run. The coordinator must
//! abort within 2 s naming the node, every other process must exit non-zero, and the
//! recording must be finalized with every step completed before the fault.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{long_oscillator, read_mcap, scratch, spawn_run, wait_timeout, Procs};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::io::Read;
use std::time::{Duration, Instant};

fn pid(c: &std::process::Child) -> Pid {
    Pid::from_raw(i32::try_from(c.id()).unwrap())
}

/// Waits until the run is well under way (the coordinator only starts once every
/// process has joined; joining takes well under a second here).
fn let_it_run(p: &mut Procs) {
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        p.clock.try_wait().unwrap().is_none(),
        "the run ended before the fault"
    );
}

/// Every process but `except` exits non-zero; returns the coordinator's stderr and the
/// time from `t_fault` to the coordinator's exit.
fn all_fail(p: &mut Procs, except: &str, t_fault: Instant) -> (String, Duration) {
    let st = wait_timeout(&mut p.clock, Duration::from_secs(10));
    let took = t_fault.elapsed();
    let mut err = String::new();
    p.clock
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(!st.success(), "the coordinator exited 0");
    let st = wait_timeout(&mut p.recorder, Duration::from_secs(10));
    assert!(!st.success(), "the recorder exited 0");
    for (n, c) in p.nodes.iter_mut().filter(|(n, _)| n != except) {
        let st = wait_timeout(c, Duration::from_secs(10));
        assert!(!st.success(), "node {n} exited 0");
    }
    (err, took)
}

fn check_recording(path: &std::path::Path, node: &str) {
    let rec = read_mcap(path);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted");
    assert!(end["reason"].contains(node), "reason: {}", end["reason"]);
    let complete: usize = end["complete_steps"].parse().unwrap();
    assert!(complete > 10, "only {complete} steps recorded");
    // Every completed step is there, on every channel, in order.
    // (Besides the Foxglove log, which every recording carries by default.)
    let outputs: Vec<_> = rec
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
        .collect();
    assert_eq!(outputs.len(), 4, "{:?}", rec.messages.keys());
    for (topic, m) in outputs {
        assert!(
            m.len() >= complete,
            "{topic}: {} messages for {complete} complete steps",
            m.len()
        );
        for (i, msg) in m.iter().take(complete).enumerate() {
            assert_eq!(msg.log_time, i as u64 * 10_000_000, "{topic}: message {i}");
        }
    }
}

#[test]
fn a_killed_node_aborts_the_run_within_two_seconds() {
    let d = scratch("kill");
    let scen = long_oscillator(&d, 600.0);
    let out = d.join("killed.mcap");
    let mut p = spawn_run(&scen, "fault-kill", &out, &[]);
    let_it_run(&mut p);
    let t = Instant::now();
    kill(pid(p.node("mass_b")), Signal::SIGKILL).unwrap();
    let (err, took) = all_fail(&mut p, "mass_b", t);
    assert!(
        err.contains("mass_b") && err.contains("died"),
        "coordinator said: {err}"
    );
    assert!(
        took < Duration::from_secs(2),
        "the coordinator took {took:?} to abort"
    );
    check_recording(&out, "mass_b");
}

#[test]
fn a_hung_node_is_named_after_the_hang_timeout() {
    let d = scratch("stop");
    let scen = long_oscillator(&d, 600.0);
    let out = d.join("stopped.mcap");
    let mut p = spawn_run(&scen, "fault-stop", &out, &["--hang-timeout-s", "1.0"]);
    let_it_run(&mut p);
    let t = Instant::now();
    kill(pid(p.node("coupling")), Signal::SIGSTOP).unwrap();
    let (err, took) = all_fail(&mut p, "coupling", t);
    assert!(
        err.contains("coupling") && err.contains("stopped answering"),
        "coordinator said: {err}"
    );
    // 1 s of silence, plus up to one heartbeat period, plus the abort itself.
    assert!(
        took < Duration::from_secs(2),
        "the coordinator took {took:?} to abort"
    );
    // Resumed, the node finds its run gone and exits non-zero by itself.
    kill(pid(p.node("coupling")), Signal::SIGCONT).unwrap();
    let st = wait_timeout(p.node("coupling"), Duration::from_secs(15));
    assert!(!st.success());
    check_recording(&out, "coupling");
}
