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
    distributed_equals_in_process("f16_complete.toml", 0.4, 7);
}

#[test]
fn missiles_on_distributed_equals_in_process() {
    distributed_equals_in_process("f16_missiles_on.toml", 0.3, 5);
}
