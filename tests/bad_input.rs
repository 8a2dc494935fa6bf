//! Bad input end to end (the decoder's own property test is tests/decode_fuzz.rs):
//! - a message of a foreign schema version, put on a run's data key by a stranger
//!   mid-run: a node that receives it stops the run with an error naming both
//!   versions, and the recording is kept;
//! - a parameter that makes a state non-finite (a spring too stiff for the step: RK4
//!   is unstable for omega dt > 2.83, and at omega dt = 10 the state grows about 400x
//!   per step until it overflows): the run stops naming node, state and step, at the
//!   same step as the in-process run, with the steps before it recorded byte for byte
//!   as the in-process run recorded them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{asesim_run, read_mcap, scratch};
use dist::{
    assert_prefix, command, free_port, hub_opts, oscillator_variant, peer_opts, reference, Group,
};
use msgs::{encode, key, Envelope, MassState, Payload, Topic};
use std::time::Duration;
use zenoh::Wait;

#[test]
fn a_foreign_schema_version_stops_the_run_naming_both_versions() {
    let d = scratch("foreign-version");
    // 300 s simulated at 50x: the stranger's message lands mid-run.
    let scen = oscillator_variant(&d, "osc.toml", 300.0, &[]);
    let run_id = "foreign-version";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    let mut c = command(&scen, run_id, "clock", &out, &hub_opts(&hub));
    c.args(["--realtime", "50"]);
    g.spawn("clock", c);
    for who in ["recorder", "mass_a", "mass_b", "coupling"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    std::thread::sleep(Duration::from_millis(2000));
    assert!(g.running("clock"), "{}", g.all_stderr());

    // A stranger on the same network speaks version SCHEMA_VERSION + 1.
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"").unwrap();
    cfg.insert_json5("connect/endpoints", &format!("[\"{hub}\"]"))
        .unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let session = zenoh::open(cfg).wait().unwrap();
    let foreign = msgs::SCHEMA_VERSION + 1;
    let mut env = Envelope::new(
        run_id,
        1_000_000,
        1,
        Payload::MassState(MassState {
            position_m: 9.0,
            velocity_m_s: 9.0,
        }),
    );
    env.version = foreign;
    let k = key(
        run_id,
        Topic::Data {
            node: "mass_a",
            port: "state",
            stage: 1,
        },
    );
    // Repeated: the stranger's routes to the subscribers take a moment to form.
    for _ in 0..20 {
        session.put(&k, encode(&env)).wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        if !g.running("clock") {
            break;
        }
    }
    let st = g.wait_all(Duration::from_secs(20));
    let _ = session.close().wait();
    for (n, s) in &st {
        assert!(!s.success(), "{n} exited 0");
    }
    let err = g.stderr("clock");
    let want = format!(
        "message has schema version {foreign}, but this build speaks version {}",
        msgs::SCHEMA_VERSION
    );
    assert!(err.contains(&want), "coordinator said: {err}");
    // The node that received it (the coupling reads mass_a/state; so does the recorder).
    assert!(
        err.contains("node 'coupling'") || err.contains("node '_recorder'"),
        "coordinator said: {err}"
    );
    // Kept: finalized, every completed step the undisturbed run's.
    let rec = read_mcap(&out);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted");
    let complete: usize = end["complete_steps"].parse().unwrap();
    // Mid-run: some steps done (how many depends on the machine's load).
    assert!(complete > 10, "{complete}");
    assert_prefix(&rec, &full, complete);
}

/// N of the first "state '...' is X at step N" in `err`: the step whose state is not
/// finite (the coordinator's own "failed at step M" is the node's last heartbeat).
fn non_finite_step(err: &str) -> u64 {
    let i = err
        .find("state '")
        .unwrap_or_else(|| panic!("no state named: {err}"));
    let j = err[i..].find(" at step ").unwrap() + i + 9;
    err[j..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("no step in: {err}"))
}

#[test]
fn a_non_finite_state_stops_the_run_naming_node_state_and_step() {
    let d = scratch("non-finite");
    // mass_a's anchor spring: omega = sqrt(1e6 / 1) = 1000 rad/s, omega dt = 10.
    let scen = oscillator_variant(
        &d,
        "unstable.toml",
        20.0,
        &[("anchor_stiffness_n_m = 1.0", "anchor_stiffness_n_m = 1.0e6")],
    );
    let inproc = asesim_run(
        &scen,
        &d.join("inproc.mcap"),
        &["--in-process"],
        Duration::from_secs(60),
    );
    assert!(!inproc.status.success());
    let step_ip = non_finite_step(&inproc.stderr);
    let dist = asesim_run(&scen, &d.join("dist.mcap"), &[], Duration::from_secs(60));
    assert!(!dist.status.success(), "{}", dist.stderr);
    let step = non_finite_step(&dist.stderr);
    for (what, err) in [
        ("in-process", &inproc.stderr),
        ("distributed", &dist.stderr),
    ] {
        assert!(
            (err.contains("node 'mass_a'") || err.contains("node 'mass_b'"))
                && (err.contains("state 'position_m'") || err.contains("state 'velocity_m_s'"))
                && (err.contains(" is inf") || err.contains(" is NaN") || err.contains(" is -inf")),
            "{what} run said: {err}"
        );
        assert!(
            err.contains("dist.mcap") || err.contains("inproc.mcap"),
            "{what}: {err}"
        );
    }
    // Growth ~400x per step from O(1): overflow (1.8e308) after ~118 steps, not at once.
    assert!((100..140).contains(&step), "non-finite at step {step}");
    assert_eq!(
        step, step_ip,
        "distributed and in-process runs fail at different steps"
    );
    let a = read_mcap(&d.join("dist.mcap"));
    let b = read_mcap(&d.join("inproc.mcap"));
    for r in [&a, &b] {
        assert_eq!(r.metadata["asesim.end"]["status"], "aborted");
        // Steps 0..step-1 are complete; the state at `step` is the non-finite one.
        assert_eq!(r.metadata["asesim.end"]["complete_steps"], step.to_string());
    }
    assert_prefix(&a, &b, step as usize);
}
