//! Configuration checks: every shipped scenario loads; every malformed one under
//! tests/configs/bad/ is rejected, before any process starts, with an error naming the
//! file and the field (the text each must produce is on its first line, `# expect:`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, bin, root, run_with_timeout, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension().is_some_and(|e| e == "toml")
                && !p.file_name().unwrap().to_string_lossy().starts_with('.')
        })
        .collect();
    v.sort();
    v
}

#[test]
fn every_shipped_scenario_loads() {
    let files = toml_files(&root().join("configs/scenarios"));
    assert!(!files.is_empty());
    for f in files {
        if let Err(e) = lockstep::Scenario::load(&f, asesim_nodes::DISCIPLINES) {
            panic!("{e}");
        }
    }
}

#[test]
fn every_bad_config_gives_its_error() {
    let files = toml_files(&root().join("tests/configs/bad"));
    assert!(files.len() >= 20, "only {} bad configs", files.len());
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{}: first line must be `# expect: ...`", f.display()));
        let e = lockstep::Scenario::load(&f, asesim_nodes::DISCIPLINES)
            .err()
            .unwrap_or_else(|| panic!("{} was accepted", f.display()))
            .to_string();
        assert!(
            e.contains(&f.display().to_string()),
            "error does not name the file: {e}"
        );
        assert!(
            e.contains(expect),
            "{}:\n  expected: {expect}\n  got:      {e}",
            f.display()
        );
    }
}

#[test]
fn a_bad_scenario_stops_before_any_process_starts() {
    let d = scratch("bad-run");
    let bad = root().join("tests/configs/bad/negative_mass.toml");
    let out = d.join("never.mcap");
    let r = asesim_run(&bad, &out, &[], Duration::from_secs(30));
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("negative_mass.toml") && r.stderr.contains("mass_kg"),
        "{}",
        r.stderr
    );
    assert!(!out.exists(), "a recording was started");
    assert!(r.wall < Duration::from_secs(5), "took {:?}", r.wall);
}

#[test]
fn a_missing_scenario_is_named() {
    let mut c = Command::new(bin("asesim"));
    c.args(["check", "/no/such/scenario.toml"]);
    let r = run_with_timeout(c, Duration::from_secs(30));
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("/no/such/scenario.toml") && r.stderr.contains("cannot read"),
        "{}",
        r.stderr
    );
}

#[test]
fn a_node_binary_rejects_a_node_of_another_discipline() {
    let mut c = Command::new(bin("asesim-inputs"));
    c.arg("--scenario")
        .arg(root().join("configs/scenarios/oscillator.toml"));
    c.args(["--node", "mass_a"]);
    let r = run_with_timeout(c, Duration::from_secs(30));
    assert!(!r.status.success());
    assert!(r.stderr.contains("asesim-oscillator"), "{}", r.stderr);
}
