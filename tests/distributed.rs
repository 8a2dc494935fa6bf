//! The oscillator as real processes (coordinator, recorder, three nodes over zenoh on
//! loopback), read back with the mcap crate's reader.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch, Recording};
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(120);

fn run(out: &std::path::Path, extra: &[&str]) -> Recording {
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let r = asesim_run(&scenario, out, extra, TIMEOUT);
    assert!(
        r.status.success(),
        "asesim run failed: {}\n{}",
        r.stdout,
        r.stderr
    );
    read_mcap(out)
}

fn assert_same_payloads(a: &Recording, b: &Recording) {
    assert_eq!(a.channels, b.channels);
    for (topic, ma) in &a.messages {
        // The Foxglove log's first line names the run id (which differs between the
        // runs compared here); the recorded outputs are the payloads.
        if topic == "/foxglove/log" {
            continue;
        }
        let mb = &b.messages[topic];
        assert_eq!(ma.len(), mb.len(), "{topic}: message counts differ");
        for (i, (x, y)) in ma.iter().zip(mb).enumerate() {
            assert_eq!(x, y, "{topic}: message {i} differs");
        }
    }
}

#[test]
fn distributed_equals_in_process_byte_for_byte() {
    let d = scratch("dist-vs-inproc");
    let dist = run(&d.join("dist.mcap"), &[]);
    let inproc = run(&d.join("inproc.mcap"), &["--in-process"]);
    assert_same_payloads(&dist, &inproc);
    // 2000 steps of 0.01 s: 2001 boundary values (t = 0 .. 20 s) on each of 4 channels.
    // (Besides the Foxglove log, which every recording carries by default.)
    let outputs: Vec<_> = dist
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
        .collect();
    assert_eq!(outputs.len(), 4, "{:?}", dist.messages.keys());
    for (topic, m) in outputs {
        assert_eq!(m.len(), 2001, "{topic}");
    }
    // The whole file is the same: messages are written in (step, stage, channel) order
    // whatever order they arrived in, and the metadata holds no wall-clock time.
    assert_eq!(
        std::fs::read(d.join("dist.mcap")).unwrap(),
        std::fs::read(d.join("inproc.mcap")).unwrap()
    );
}

#[test]
fn two_distributed_runs_are_identical() {
    let d = scratch("dist-twice");
    let a = run(&d.join("a.mcap"), &[]);
    let b = run(&d.join("b.mcap"), &["--run-id", "second-run"]);
    assert_same_payloads(&a, &b);
}

#[test]
fn realtime_pacing_takes_the_simulated_time() {
    // 20 s simulated at 20x real time: at least 1 s of wall time (pacing can only
    // slow a run down), and the same payloads as an unpaced run.
    let d = scratch("realtime");
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let r = asesim_run(
        &scenario,
        &d.join("rt.mcap"),
        &["--realtime", "20"],
        TIMEOUT,
    );
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    assert!(r.wall >= Duration::from_millis(1000), "took {:?}", r.wall);
    let paced = read_mcap(&d.join("rt.mcap"));
    let unpaced = run(&d.join("fast.mcap"), &["--in-process"]);
    assert_same_payloads(&paced, &unpaced);
}

#[test]
fn recording_has_schemas_metadata_and_the_exact_final_state() {
    let d = scratch("recording");
    let rec = run(&d.join("osc.mcap"), &[]);
    for (topic, (schema, schema_enc, msg_enc)) in &rec.channels {
        // The outputs' own schemas, and the Foxglove log's (on by default).
        let want = if topic.starts_with("/foxglove/") {
            "foxglove."
        } else {
            "asesim."
        };
        assert!(schema.starts_with(want), "{topic}: schema {schema}");
        assert_eq!(schema_enc, "jsonschema", "{topic}");
        assert_eq!(msg_enc, "json", "{topic}");
    }
    let md = &rec.metadata["asesim"];
    for k in [
        "asesim_version",
        "git_revision",
        "scenario",
        "run_id",
        "dt_s",
    ] {
        assert!(md.contains_key(k), "metadata lacks {k}");
    }
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    // log_time is simulation time in ns.
    let m = &rec.messages["/mass_a/state"];
    assert_eq!(m[0].log_time, 0);
    assert_eq!(m[100].log_time, 1_000_000_000);
    assert_eq!(m.last().unwrap().log_time, 20_000_000_000);
    // Final state against the matrix exponential. Tolerance: twice RK4's leading phase
    // error (omega dt)^4 omega t / 120 = 1.2e-7 for the faster mode (2.345 rad/s) at
    // dt = 0.01 s, t = 20 s (see tests/oscillator.rs).
    let s = lockstep::Scenario::load(
        &root().join("configs/scenarios/oscillator.toml"),
        asesim_nodes::DISCIPLINES,
    )
    .unwrap();
    let (a, b, c) = asesim_tests::oscillator_params(&s);
    let x = oscillator::exact(&a, &b, &c, 20.0);
    let got = [
        asesim_tests::last_field(&rec, "/mass_a/state", "position_m"),
        asesim_tests::last_field(&rec, "/mass_a/state", "velocity_m_s"),
        asesim_tests::last_field(&rec, "/mass_b/state", "position_m"),
        asesim_tests::last_field(&rec, "/mass_b/state", "velocity_m_s"),
    ];
    for i in 0..4 {
        assert!(
            (got[i] - x[i]).abs() < 1e-7,
            "state {i}: {} vs exact {}",
            got[i],
            x[i]
        );
    }
}
