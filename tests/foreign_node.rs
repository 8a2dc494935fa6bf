//! A node in another language: the oscillator's `coupling` node replaced by
//! tests/py/coupling_node.py (eclipse-zenoh for Python, pinned in
//! tests/requirements.txt), which knows only the documented envelope layout (msgs crate
//! docs) and node protocol (zbus crate docs). The recording must equal the all-Rust
//! run byte for byte: the Python node does the same IEEE 754 double operations in the
//! same order (k*(x_b - x_a) + c*(v_b - v_a), then negation), and CPython, like rustc,
//! does not fuse a*b+c, so the tolerance is zero.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{read_mcap, root, scratch};
use dist::{
    assert_same_payloads, command, free_port, hub_opts, oscillator_variant, peer_opts, reference,
    Group,
};
use std::process::Command;
use std::time::Duration;

fn python_coupling(scen: &std::path::Path, run_id: &str, zenoh: &[String]) -> Command {
    let mut c = Command::new("python3");
    c.arg(root().join("tests/py/coupling_node.py"))
        .arg("--scenario")
        .arg(scen)
        .args(["--node", "coupling", "--run-id", run_id])
        .args(zenoh);
    c
}

#[test]
fn a_python_coupling_node_gives_the_rust_nodes_recording_byte_for_byte() {
    let d = scratch("python-coupling");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "py-coupling";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    g.spawn(
        "clock",
        command(&scen, run_id, "clock", &out, &hub_opts(&hub)),
    );
    for who in ["recorder", "mass_a", "mass_b"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    g.spawn("coupling", python_coupling(&scen, run_id, &peer_opts(&hub)));
    g.expect_success(Duration::from_secs(180));
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    assert_eq!(rec.messages["/coupling/force_on_a"].len(), 2001);
    assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}

#[test]
fn the_python_node_is_named_when_it_is_killed() {
    // The Python node's liveliness token is what the coordinator watches, as for a
    // Rust node: kill -9 mid-run is detected and named.
    let d = scratch("python-kill");
    let scen = oscillator_variant(&d, "osc.toml", 300.0, &[]);
    let run_id = "py-kill";
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    let mut c = command(&scen, run_id, "clock", &out, &hub_opts(&hub));
    c.args(["--realtime", "50"]);
    g.spawn("clock", c);
    for who in ["recorder", "mass_a", "mass_b"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    g.spawn("coupling", python_coupling(&scen, run_id, &peer_opts(&hub)));
    std::thread::sleep(Duration::from_millis(3000));
    assert!(g.running("clock"), "{}", g.all_stderr());
    nix::sys::signal::kill(g.pid("coupling"), nix::sys::signal::Signal::SIGKILL).unwrap();
    let st = g.wait_all(Duration::from_secs(20));
    for (n, s) in &st {
        assert!(!s.success(), "{n} exited 0");
    }
    let err = g.stderr("clock");
    assert!(
        err.contains("coupling") && err.contains("died"),
        "coordinator said: {err}"
    );
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "aborted");
}
