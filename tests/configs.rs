//! Configuration checks: every shipped scenario loads; every malformed file under
//! tests/configs/bad/ (scenarios and deployments, one fault each, their bad data files
//! in data/) is refused by `asesim check` and by every way of running it (`run`,
//! `run --in-process`; `deploy --check`, `deploy --host`) before any process starts,
//! with exit status 1 (no panic, no abort), nothing written, and an error naming the
//! file and the field (the text each must produce is on its first line, `# expect:`).
//! The rules are docs/configs.md.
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

/// The text a bad config's error must contain: its first line, `# expect: ...`.
fn expected(f: &Path) -> String {
    let text = std::fs::read_to_string(f).unwrap();
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| panic!("{}: first line must be `# expect: ...`", f.display()))
        .to_owned()
}

/// The commands a bad file goes through, each to run in a folder of its own (given
/// by `dir(i)`, where its outputs would go): `asesim check` and the ways it is run. A
/// scenario: `run` (distributed) and `run --in-process`; a deployment (a file with
/// `[[host]]`): `deploy --check` and `deploy --host` of its first host.
fn commands(f: &Path, dir: &dyn Fn(usize) -> PathBuf) -> Vec<(String, PathBuf, Command)> {
    let deployment = std::fs::read_to_string(f).unwrap().contains("[[host]]");
    let mut v: Vec<(String, PathBuf, Command)> = Vec::new();
    let mut add = |what: &str, args: Vec<std::ffi::OsString>| {
        let d = dir(v.len());
        std::fs::create_dir_all(&d).unwrap();
        let mut c = Command::new(bin("asesim"));
        // Relative outputs (a deployment's `out`) would land in this folder too.
        c.current_dir(&d).args(args);
        v.push((what.to_owned(), d, c));
    };
    let file = f.as_os_str().to_owned();
    add("check", vec!["check".into(), file.clone()]);
    if deployment {
        add(
            "deploy --check",
            vec!["deploy".into(), file.clone(), "--check".into()],
        );
        add(
            "deploy --host one",
            vec!["deploy".into(), file, "--host".into(), "one".into()],
        );
    } else {
        for (k, extra) in [None, Some("--in-process")].into_iter().enumerate() {
            // The folder `add` gives it: after `check`'s.
            let d = dir(1 + k);
            let mut args = vec![
                "run".into(),
                file.clone(),
                "--out".into(),
                d.join("never.mcap").into_os_string(),
                "--out-dir".into(),
                d.join("never").into_os_string(),
            ];
            args.extend(extra.map(Into::into));
            add(&format!("run {}", extra.unwrap_or("")), args);
        }
    }
    v
}

/// What went wrong with one bad file, if anything.
fn refused(f: &Path, scratch_dir: &Path) -> Vec<String> {
    let expect = expected(f);
    let name = f.file_stem().unwrap().to_string_lossy().into_owned();
    let mut faults = Vec::new();
    for (what, dir, c) in commands(f, &|i| scratch_dir.join(format!("{name}-{i}"))) {
        let r = run_with_timeout(c, Duration::from_secs(60));
        let err = &r.stderr;
        let mut fault = |m: String| faults.push(format!("{} [{what}]: {m}", f.display()));
        // Exit 1 from the error path: not a panic (101), not a signal (an abort: 134).
        if r.status.code() != Some(1) {
            fault(format!("exited with {} (want 1): {err}", r.status));
        }
        if err.contains("panicked") {
            fault(format!("panicked: {err}"));
        }
        if !err.contains(&f.display().to_string()) {
            fault(format!("the error does not name the file: {err}"));
        }
        if !err.contains(&expect) {
            fault(format!("\n  expected: {expect}\n  got:      {err}"));
        }
        // Before any process starts: nothing written (no recording, no run folder).
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        if !left.is_empty() {
            fault(format!("it left {left:?}: a process started"));
        }
        // Loading and checking only (the F-16 cases read their tables, some compute a
        // beam's modes): well under a second alone, 10 s on a loaded 2-core machine.
        if r.wall > Duration::from_secs(10) {
            fault(format!("took {:?}: more than checking", r.wall));
        }
    }
    faults
}

#[test]
fn every_bad_config_is_refused_by_check_and_run_naming_file_and_field() {
    let files = toml_files(&root().join("tests/configs/bad"));
    assert!(files.len() >= 40, "only {} bad configs", files.len());
    let d = scratch("bad-corpus");
    // Four threads share the files: each case is a few short processes.
    let next = std::sync::atomic::AtomicUsize::new(0);
    let faults = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(f) = files.get(i) else { break };
                let got = refused(f, &d);
                faults.lock().unwrap().extend(got);
            });
        }
    });
    let faults = faults.into_inner().unwrap();
    assert!(
        faults.is_empty(),
        "{} of {} commands failed:\n{}",
        faults.len(),
        files.len(),
        faults.join("\n")
    );
}

#[test]
fn every_bad_config_gives_its_error_from_the_loader() {
    // The library's own loader (what every process calls) gives the same error.
    let files = toml_files(&root().join("tests/configs/bad"));
    for f in files {
        if std::fs::read_to_string(&f).unwrap().contains("[[host]]") {
            continue;
        }
        let expect = expected(&f);
        let e = lockstep::Scenario::load(&f, asesim_nodes::DISCIPLINES)
            .err()
            .unwrap_or_else(|| panic!("{} was accepted", f.display()))
            .to_string();
        assert!(
            e.contains(&f.display().to_string()),
            "error does not name the file: {e}"
        );
        assert!(
            e.contains(&expect),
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
