//! `asesim info | export | compare | plot | foxglove` on real recordings, through the
//! binary, with the bad inputs a user brings: not an MCAP, a truncated one, an
//! unknown channel.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, bin, root, run_with_timeout, scratch, Ran};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const T: Duration = Duration::from_secs(120);

fn asesim(args: &[&str], paths: &[&Path]) -> Ran {
    let mut c = Command::new(bin("asesim"));
    c.args(args);
    for p in paths {
        c.arg(p);
    }
    run_with_timeout(c, T)
}

#[test]
fn look_at_an_oscillator_run() {
    let dir = scratch("viz");
    let rec = dir.join("osc.mcap");
    let r = asesim_run(
        &root().join("configs/scenarios/oscillator.toml"),
        &rec,
        &["--in-process"],
        T,
    );
    assert!(r.status.success(), "{}", r.stderr);
    let info = asesim(&["info"], &[&rec]);
    assert!(info.status.success(), "{}", info.stderr);
    // 20 s at dt 0.01 s: 2001 boundary messages per channel.
    assert!(info.stdout.contains("/mass_a/state"), "{}", info.stdout);
    assert!(info.stdout.contains(" 2001 "), "{}", info.stdout);
    assert!(
        info.stdout.contains("ended:     complete"),
        "{}",
        info.stdout
    );
    // Export, with a channel filter.
    let csv = dir.join("csv");
    let e = asesim(&["export"], &[&rec]);
    assert!(!e.status.success(), "--csv is required");
    let mut c = Command::new(bin("asesim"));
    c.arg("export")
        .arg(&rec)
        .arg("--csv")
        .arg(&csv)
        .args(["--channel", "/mass_b/state"]);
    let e = run_with_timeout(c, T);
    assert!(e.status.success(), "{}", e.stderr);
    let text = std::fs::read_to_string(csv.join("mass_b.state.csv")).unwrap();
    assert!(
        text.starts_with("t_s [s],position_m [m],velocity_m_s [m/s]\n0,0,0.5\n"),
        "{}",
        &text[..80]
    );
    assert!(!csv.join("mass_a.state.csv").exists());
    // Plot.
    let png = dir.join("fig.png");
    let mut c = Command::new(bin("asesim"));
    c.arg("plot")
        .arg(&rec)
        .args([
            "--channel",
            "/mass_a/state:position_m",
            "--channel",
            "/coupling/force_on_a",
            "--out",
        ])
        .arg(&png);
    let p = run_with_timeout(c, T);
    assert!(p.status.success(), "{}", p.stderr);
    assert!(p.stdout.contains("(1000 x 560 px)"), "{}", p.stdout);
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    // Compare: a file with itself is within 0; a run with another initial position
    // (x0 1.0 -> 1.001 m) differs by exactly 1e-3 m at t = 0 in mass_a's position.
    let same = asesim(&["compare"], &[&rec, &rec]);
    assert!(same.status.success(), "{}{}", same.stdout, same.stderr);
    let scen = std::fs::read_to_string(root().join("configs/scenarios/oscillator.toml")).unwrap();
    let other_scen = dir.join("osc2.toml");
    std::fs::write(&other_scen, scen.replacen("x0_m = 1.0", "x0_m = 1.001", 1)).unwrap();
    let other = dir.join("osc2.mcap");
    assert!(asesim_run(&other_scen, &other, &["--in-process"], T)
        .status
        .success());
    let d = asesim(&["compare", "--tol", "1e-6"], &[&rec, &other]);
    assert!(!d.status.success(), "{}", d.stdout);
    assert!(
        d.stderr.contains("differ by more than 0.000001"),
        "{}",
        d.stderr
    );
    assert!(
        d.stdout.contains("/mass_a/state:position_m"),
        "{}",
        d.stdout
    );
    // The linear chain's response to a 1e-3 m start offset is at most 1e-3 m for mass_a
    // (damped, energy can only fall), reached at t = 0.
    let line = d
        .stdout
        .lines()
        .find(|l| l.contains("/mass_a/state:position_m "))
        .unwrap();
    assert!(line.contains("1.000000e-3"), "{line}");
    let loose = asesim(&["compare", "--tol", "1"], &[&rec, &other]);
    assert!(loose.status.success(), "{}", loose.stdout);
    // Foxglove channels added afterwards (the oscillator has no aircraft: log only).
    let fox = dir.join("osc.fox.mcap");
    let mut c = Command::new(bin("asesim"));
    c.arg("foxglove").arg(&rec).arg("--out").arg(&fox);
    let f = run_with_timeout(c, T);
    assert!(f.status.success(), "{}", f.stderr);
    let info = asesim(&["info"], &[&fox]);
    assert!(info.stdout.contains("/foxglove/log"), "{}", info.stdout);
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = scratch("viz-bad");
    let rec = dir.join("osc.mcap");
    let r = asesim_run(
        &root().join("configs/scenarios/oscillator.toml"),
        &rec,
        &["--in-process"],
        T,
    );
    assert!(r.status.success(), "{}", r.stderr);
    // Not an MCAP.
    let txt = dir.join("notes.mcap");
    std::fs::write(&txt, "hello\n").unwrap();
    let e = asesim(&["info"], &[&txt]);
    assert!(!e.status.success());
    assert!(e.stderr.contains("not an MCAP file"), "{}", e.stderr);
    // Unknown channel: the error lists those that exist.
    let mut c = Command::new(bin("asesim"));
    c.arg("plot")
        .arg(&rec)
        .args(["--channel", "/mass_c/state", "--out"])
        .arg(dir.join("x.png"));
    let e = run_with_timeout(c, T);
    assert!(!e.status.success());
    assert!(
        e.stderr
            .contains("no channel \"/mass_c/state\"; channels: /mass_a/state, /mass_b/state"),
        "{}",
        e.stderr
    );
    // Truncated: read what is there and say so. The whole oscillator run is one chunk,
    // so cutting inside it leaves the header and nothing else readable; cutting the
    // summary off (the last 40 %) keeps every message.
    let bytes = std::fs::read(&rec).unwrap();
    let cut = dir.join("cut.mcap");
    let full = asesim(&["info"], &[&rec]);
    let mut n = bytes.len() * 6 / 10;
    let mut last = String::new();
    // Find a cut that still holds messages (after the chunk), from 60 % upwards.
    while n < bytes.len() - 8 {
        std::fs::write(&cut, &bytes[..n]).unwrap();
        let i = asesim(&["info"], &[&cut]);
        last = format!("{}{}", i.stdout, i.stderr);
        if i.status.success() && i.stdout.contains(" 2001 ") {
            assert!(
                i.stdout.contains("WARNING:   the file is truncated"),
                "{last}"
            );
            break;
        }
        n += bytes.len() / 50;
    }
    assert!(
        n < bytes.len() - 8,
        "no cut kept the messages: {last}\n{}",
        full.stdout
    );
    let mut c = Command::new(bin("asesim"));
    c.arg("export").arg(&cut).arg("--csv").arg(dir.join("csv"));
    let e = run_with_timeout(c, T);
    assert!(e.status.success(), "{}", e.stderr);
    assert!(e.stderr.contains("truncated"), "{}", e.stderr);
}
