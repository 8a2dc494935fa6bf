//! The complete model (configs/scenarios/f16_complete.toml: 6-DOF F-16 with tip missiles,
//! 10 elastic modes of both sets, Jones strip aerodynamics, the full FCS) and the
//! missiles-on check case, run distributed with every discipline a node process of its
//! own: the recordings equal the in-process runs byte for byte (issue 6 item 4, and the
//! foundation's promise that the layout never changes the result).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch};
use std::path::{Path, PathBuf};
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(300);

/// A copy of a shipped scenario, cut to `t_end_s`, with its relative paths made absolute.
fn short_copy(name: &str, t_end_s: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/scenarios").join(name)).unwrap();
    let r = root();
    let text = text
        .replace("\"../../", &format!("\"{}/", r.display()))
        .replace("\"../", &format!("\"{}/configs/", r.display()))
        .replace("t_end_s = 3.0", &format!("t_end_s = {t_end_s}"));
    let out = dir.join(name);
    std::fs::write(&out, text).unwrap();
    out
}

fn distributed_equals_in_process(name: &str, t_end_s: f64, nodes: usize) {
    let dir = scratch(&format!("complete-{name}"));
    let s = short_copy(name, t_end_s, &dir);
    let (a, b) = (dir.join("distributed.mcap"), dir.join("in_process.mcap"));
    let r = asesim_run(&s, &a, &[], TIMEOUT);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    // Every discipline ran as a process of its own (the summary lists each node).
    let lines = r
        .stdout
        .lines()
        .filter(|l| l.trim_end().ends_with('%'))
        .count();
    assert_eq!(lines, nodes, "{}", r.stdout);
    let r = asesim_run(&s, &b, &["--in-process"], TIMEOUT);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let (ra, rb) = (read_mcap(&a), read_mcap(&b));
    assert_eq!(
        ra.messages.keys().collect::<Vec<_>>(),
        rb.messages.keys().collect::<Vec<_>>()
    );
    let steps = (t_end_s / 0.001).round() as usize + 1;
    assert_eq!(ra.messages["/rigid/state"].len(), steps);
    for (topic, msgs) in &ra.messages {
        assert!(
            msgs == &rb.messages[topic],
            "{topic} differs between the distributed and the in-process run"
        );
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "the files differ"
    );
}

#[test]
fn complete_model_distributed_equals_in_process() {
    // 5001 steps, more than the recorder holds pending (recorder::MAX_PENDING_SLOTS):
    // the pilot node has no inputs and, but for the coordinator's run-ahead bound,
    // would compute the whole run ahead of the others (a 5 s run aborted so).
    distributed_equals_in_process("f16_complete.toml", 5.0, 7);
}

#[test]
fn missiles_on_distributed_equals_in_process() {
    distributed_equals_in_process("f16_missiles_on.toml", 0.3, 5);
}

/// Co-location (issue 12 item 4): the complete model with its nodes grouped into
/// processes four ways gives the in-process file byte for byte, and each run's summary
/// names its processes and the critical path that remains, as
/// `Scenario::critical_path` computes it from the feedthrough graph.
#[test]
fn complete_model_grouped_four_ways_equals_in_process() {
    let dir = scratch("complete-colocated");
    let s = short_copy("f16_complete.toml", 0.2, &dir);
    let reference = dir.join("in_process.mcap");
    let r = asesim_run(&s, &reference, &["--in-process"], TIMEOUT);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let reference = std::fs::read(&reference).unwrap();
    // (groups, processes, hops per stage): the aerodynamics with the rigid body; every
    // discipline but the structure in one process (the loop modes -> wing -> modes
    // crosses twice a stage); the structure with the wing and the flight-control law
    // with the rigid body (each feedthrough loop closes inside a process but the state
    // -> increment -> acceleration chain crosses twice); everything but the pilot in one
    // process (no wire of a loop crosses: the process computes up to the coordinator's
    // grant on the pilot's commands at once, more than zenoh's queue to the recorder
    // holds, which deadlocked zenoh's one thread in a data callback before the process
    // took such messages on its main thread).
    let cases: [(&[&str], usize, usize); 4] = [
        (&["rigid,aero,engine"], 5, 3),
        (&["rigid,aero,engine,wing,fcs,pilot"], 2, 2),
        (&["modes,wing", "rigid,aero,engine,fcs"], 3, 2),
        (&["rigid,aero,engine,wing,fcs,modes"], 2, 0),
    ];
    for (i, (groups, procs, hops)) in cases.iter().enumerate() {
        let out = dir.join(format!("grouped{i}.mcap"));
        let mut args = Vec::new();
        for g in *groups {
            args.push("--colocate");
            args.push(*g);
        }
        let r = asesim_run(&s, &out, &args, TIMEOUT);
        assert!(r.status.success(), "{groups:?}: {}\n{}", r.stdout, r.stderr);
        assert!(
            r.stdout.contains(&format!("processes: {procs} (")),
            "{groups:?}: {}",
            r.stdout
        );
        assert!(
            r.stdout.contains(&format!(
                "critical path {hops} hops/stage, {} per step",
                4 * hops
            )),
            "{groups:?}: {}",
            r.stdout
        );
        assert!(
            std::fs::read(&out).unwrap() == reference,
            "{groups:?}: the recording differs from the in-process one"
        );
    }
}

/// The critical path by hand (configs/scenarios/oscillator.toml: mass_a, mass_b ->
/// coupling -> mass_a, mass_b): two one-way hops a stage with a process per node; still
/// two with mass_a beside the coupling (mass_b -> coupling -> mass_b crosses twice);
/// none with all three in one process. The complete model's pilot has no inputs, so it
/// computes ahead and its wire to the flight-control law is on no chain.
#[test]
fn critical_path_counts_only_wires_between_processes() {
    let s = shipped("oscillator.toml");
    let one = s.critical_path(&|n| n.to_owned());
    assert_eq!((one.hops_per_stage, s.hops_per_stage), (2, 2));
    assert_eq!(one.crossing.len(), 4, "{:?}", one.crossing);
    let pair = s.critical_path(&|n| {
        if n == "mass_b" {
            "b".into()
        } else {
            "a".into()
        }
    });
    assert_eq!(pair.hops_per_stage, 2, "{pair:?}");
    assert_eq!(
        pair.chain,
        ["mass_b/state", "coupling/force_on_b", "mass_b"]
    );
    let all = s.critical_path(&|_| "all".into());
    assert_eq!((all.hops_per_stage, all.crossing.len()), (0, 0));
    let c = shipped("f16_complete.toml");
    let cp = c.critical_path(&|n| {
        if n == "pilot" {
            "p".into()
        } else {
            "rest".into()
        }
    });
    assert_eq!(cp.hops_per_stage, 0, "{cp:?}");
    assert_eq!(
        cp.crossing,
        [("pilot/commands".to_owned(), "fcs".to_owned())]
    );
}

/// Which processes take their messages on the main thread (`Scenario::feeds_back`
/// false: nothing they write comes back to them), by hand from the wiring: in the
/// oscillator every node's output returns through the coupling; in the complete model
/// the pilot (no inputs) and everything but the pilot (its one outside input is the
/// pilot's) are fed by nothing they write, while the structure alone or the flight
/// control law alone sit in loops through the others.
#[test]
fn feedback_through_other_processes_by_hand() {
    let names = |g: &[&str]| g.iter().map(|n| (*n).to_owned()).collect::<Vec<_>>();
    let s = shipped("oscillator.toml");
    for n in ["mass_a", "mass_b", "coupling"] {
        assert!(s.feeds_back(&names(&[n])), "{n}");
    }
    assert!(s.feeds_back(&names(&["mass_a", "coupling"])));
    assert!(!s.feeds_back(&names(&["mass_a", "mass_b", "coupling"])));
    let c = shipped("f16_complete.toml");
    assert!(!c.feeds_back(&names(&["pilot"])));
    assert!(!c.feeds_back(&names(&["rigid", "aero", "engine", "wing", "fcs", "modes"])));
    for n in ["modes", "fcs", "rigid", "wing"] {
        assert!(c.feeds_back(&names(&[n])), "{n}");
    }
    assert!(c.feeds_back(&names(&["rigid", "aero", "engine", "wing", "fcs", "pilot"])));
}

/// A shipped scenario, loaded and checked.
fn shipped(name: &str) -> lockstep::Scenario {
    lockstep::Scenario::load(
        &root().join("configs/scenarios").join(name),
        asesim_nodes::DISCIPLINES,
    )
    .unwrap()
}
