//! `asesim assess`, `asesim linearize` and `asesim sweep` end to end: the real binary on
//! real scenarios, its printed numbers against numbers from outside the project.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, root, run_with_timeout, scratch, Ran};
use std::process::Command;
use std::time::Duration;

/// The oscillator's eigenvalues (Im > 0): the 4x4 matrix of oscillator::exact with the
/// scenario's values, its characteristic polynomial by Faddeev-LeVerrier and the roots
/// by Durand-Kerner, in Python, independently of this project's code.
const OSC_EIG: [(f64, f64); 2] = [
    (-0.011666154593769584, 0.9999714414090564),
    (-0.0933338454062304, 2.3432572249387422),
];

fn asesim(args: &[&str]) -> Ran {
    let mut c = Command::new(bin("asesim"));
    c.args(args).current_dir(root());
    run_with_timeout(c, Duration::from_secs(300))
}

/// The numbers of the table rows that start with a mode number.
fn rows(out: &str) -> Vec<Vec<String>> {
    out.lines()
        .map(|l| l.split_whitespace().map(str::to_owned).collect::<Vec<_>>())
        .filter(|w| {
            w.len() > 3
                && w[0].parse::<usize>().is_ok()
                && (w[1].parse::<f64>().is_ok() || w[1] == "real")
        })
        .collect()
}

#[test]
fn assess_prints_the_oscillator_modes() {
    // README (reference/aeroelastic): identified frequency within 0.5 %, damping within
    // 0.002 absolute (zeta < 0.05).
    let d = scratch("assess");
    let rec = d.join("osc.mcap");
    let r = asesim(&[
        "run",
        "configs/scenarios/oscillator.toml",
        "--in-process",
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let r = asesim(&[
        "assess",
        rec.to_str().unwrap(),
        "--channel",
        "/mass_a/state",
        "--channel",
        "/mass_b/state:position_m",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    eprintln!("{}", r.stdout);
    let rows = rows(&r.stdout);
    assert_eq!(rows.len(), 2, "{}", r.stdout);
    for (row, (re, im)) in rows.iter().zip(OSC_EIG) {
        let f = (re * re + im * im).sqrt() / (2.0 * std::f64::consts::PI);
        let z = -re / (re * re + im * im).sqrt();
        let fi: f64 = row[1].parse().unwrap();
        let zi: f64 = row[3].parse().unwrap();
        assert!((fi - f).abs() < 5e-3 * f, "{fi} vs {f}");
        assert!((zi - z).abs() < 0.002, "{zi} vs {z}");
        assert!(row.contains(&"stable".to_owned()));
    }

    // Bad input: an unknown channel (the error lists those there are), a window too
    // short for the order.
    let r = asesim(&[
        "assess",
        rec.to_str().unwrap(),
        "--channel",
        "/mass_c/state",
    ]);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("no channel '/mass_c/state'")
            && r.stderr.contains("/mass_a/state:position_m"),
        "{}",
        r.stderr
    );
    let r = asesim(&[
        "assess",
        rec.to_str().unwrap(),
        "--window",
        "1..1.05",
        "--order",
        "6",
    ]);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("too few for model order 6"),
        "{}",
        r.stderr
    );
}

#[test]
fn linearize_prints_the_oscillator_eigenvalues() {
    // A linear system: its Jacobian eigenvalues equal the exact ones to round-off; the
    // table prints 6 decimals, so 1e-6 absolute.
    let r = asesim(&["linearize", "configs/scenarios/oscillator.toml"]);
    assert!(r.status.success(), "{}", r.stderr);
    eprintln!("{}{}", r.stdout, r.stderr);
    let rows = rows(&r.stdout);
    assert_eq!(rows.len(), 2);
    for (row, (re, im)) in rows.iter().zip(OSC_EIG) {
        let a: f64 = row[1].parse().unwrap();
        let b: f64 = row[2].parse().unwrap();
        assert!((a - re).abs() < 1e-6 && (b - im).abs() < 1e-6, "{row:?}");
    }
    // The initial state (x_a = 1 m) is no equilibrium: a note by default, an error
    // with --at trim, naming the residual.
    assert!(r.stderr.contains("not a trim"), "{}", r.stderr);
    let r = asesim(&[
        "linearize",
        "configs/scenarios/oscillator.toml",
        "--at",
        "trim",
    ]);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("not a trim: d(mass_a.velocity_m_s)/dt"),
        "{}",
        r.stderr
    );
    // At a later instant (t = 5 s, reached by a run) the same eigenvalues.
    let r = asesim(&[
        "linearize",
        "configs/scenarios/oscillator.toml",
        "--at",
        "t=5",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(r.stdout.contains("at t = 5 s"), "{}", r.stdout);
}

#[test]
fn sweep_finds_the_typical_section_flutter_speed() {
    // typical_section.toml [results.flutter.jones_state_space] V_F = 2.17036189; README:
    // time-domain bisection within 0.5 %.
    let d = scratch("sweep");
    let out = d.join("ts");
    let r = asesim(&[
        "sweep",
        "configs/scenarios/typical_section_flutter.toml",
        "--vary",
        "aero.params.speed_m_s=1.8..2.6:5",
        "--channel",
        "/wing/strips:twist_rad[0]",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    eprintln!("{}", r.stdout);
    let line = r
        .stdout
        .lines()
        .find(|l| l.starts_with("stability boundary (identified"))
        .unwrap();
    let v: f64 = line
        .split(" = ")
        .nth(2)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((v - 2.17036189).abs() < 5e-3 * 2.17036189, "{v}");
    let csv = std::fs::read_to_string(d.join("ts.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6);
    assert!(std::fs::metadata(d.join("ts.svg")).unwrap().len() > 1000);
    assert!(std::fs::metadata(d.join("ts_eigen.csv")).unwrap().len() > 100);

    // A path that names no field.
    let r = asesim(&[
        "sweep",
        "configs/scenarios/typical_section_flutter.toml",
        "--vary",
        "aero.params.sped_m_s=1.8..2.6:3",
    ]);
    assert!(!r.status.success());
    assert!(r.stderr.contains("'aero.params.sped_m_s'"), "{}", r.stderr);
}
