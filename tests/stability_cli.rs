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

/// The number after `key` in `line` (up to the next space or comma).
fn after(line: &str, key: &str) -> f64 {
    let rest = line
        .split(key)
        .nth(1)
        .unwrap_or_else(|| panic!("no '{key}' in {line}"));
    rest.trim_start()
        .split([' ', ',', ')'])
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|e| panic!("{key} in {line}: {e}"))
}

#[test]
fn linearize_break_gives_the_analytic_loop() {
    // tests/configs/stability/third_order_loop.toml (K = 20) broken at the plant input:
    // L(s) = K/((s+1)(s+2)(s+3)), closed form. Phase crossover at w = sqrt(11) rad/s with
    // |L| = K/60, gain margin 20 log10(3) dB; the table's rows against the closed form.
    // Tolerances: the printed digits (6 decimals for Hz and |L| at the crossovers, 3 for
    // margins, 7 significant for the table's |L|, 4 decimals for its phase).
    let fig = scratch("break").join("bode.svg");
    let csv = scratch("break").join("bode.csv");
    let r = asesim(&[
        "linearize",
        "tests/configs/stability/third_order_loop.toml",
        "--break",
        "plant.u:values[0]",
        "--f0",
        "0.01",
        "--f1",
        "10",
        "--n",
        "13",
        "--plot",
        fig.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    eprintln!("{}", r.stdout);
    let k = 20.0;
    let two_pi = 2.0 * std::f64::consts::PI;
    let pc = r
        .stdout
        .lines()
        .find(|l| l.starts_with("phase crossover"))
        .unwrap();
    let f180 = 11f64.sqrt() / two_pi;
    assert!((after(pc, "f =") - f180).abs() < 1e-6, "{pc}");
    assert!((after(pc, "|L| =") - k / 60.0).abs() < 1e-6, "{pc}");
    assert!(
        (after(pc, "gain margin") - 20.0 * 3f64.log10()).abs() < 1e-3,
        "{pc}"
    );
    // Gain crossover: (w^2+1)(w^2+4)(w^2+9) = K^2, by bisection on that polynomial.
    let (mut a, mut b) = (0.0f64, 100.0f64);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if (m + 1.0) * (m + 4.0) * (m + 9.0) > k * k {
            b = m;
        } else {
            a = m;
        }
    }
    let wc = (0.5 * (a + b)).sqrt();
    let gc = r
        .stdout
        .lines()
        .find(|l| l.starts_with("gain crossover"))
        .unwrap();
    assert!((after(gc, "f =") - wc / two_pi).abs() < 1e-6, "{gc}");
    let pm = 180.0 - (wc.atan() + (wc / 2.0).atan() + (wc / 3.0).atan()).to_degrees();
    assert!((after(gc, "phase margin") - pm).abs() < 1e-3, "{gc}");
    // The table.
    let mut n = 0;
    for l in r.stdout.lines() {
        let w: Vec<f64> = l
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .unwrap_or_default();
        if w.len() != 4 {
            continue;
        }
        // The grid: 13 log-spaced points from 0.01 to 10 Hz, 4 per decade (the printed
        // frequency has 6 decimals only).
        let f = 0.01 * 10f64.powf(n as f64 / 4.0);
        assert!((w[0] - f).abs() < 1e-6, "{l} vs {f}");
        let w = [f, w[1], w[2], w[3]];
        let w2 = (two_pi * w[0]).powi(2);
        let mag = k / ((w2 + 1.0) * (w2 + 4.0) * (w2 + 9.0)).sqrt();
        let phase =
            -((two_pi * w[0]).atan() + (two_pi * w[0] / 2.0).atan() + (two_pi * w[0] / 3.0).atan())
                .to_degrees();
        assert!((w[1] - mag).abs() < 1e-6 * mag, "{l}");
        assert!((w[3] - phase).abs() < 1e-4, "{l} vs {phase}");
        n += 1;
    }
    assert_eq!(n, 13, "{}", r.stdout);
    assert!(std::fs::metadata(&fig).unwrap().len() > 1000);
    assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 14);

    // Bad input: a signal that is no input of any node lists the inputs; a field that
    // does not exist lists the payload's fields.
    let r = asesim(&[
        "linearize",
        "tests/configs/stability/third_order_loop.toml",
        "--break",
        "plant.y",
    ]);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("'plant.y' is not an input of any node")
            && r.stderr
                .contains("plant.u (from ctrl/u), ctrl.y (from plant/y)"),
        "{}",
        r.stderr
    );
    let r = asesim(&[
        "linearize",
        "tests/configs/stability/roll_loop_two_nodes.toml",
        "--break",
        "body.controls:aileron",
    ]);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("no numeric field 'aileron'")
            && r.stderr
                .contains("aileron_rad, elevator_rad, rudder_rad, throttle"),
        "{}",
        r.stderr
    );
}

#[test]
fn linearize_break_reproduces_the_roll_loop_budget() {
    // reference/f16/fcs_and_modes.md 2.4, loop "+ servo 52 rad/s, zeta 0.7": -180 deg
    // crossing 3.34 Hz, |L| there 0.392 at lda_scale 1 (tolerance half the last printed
    // digit: 0.005 Hz, 0.0005), neutral factor 2.55 (+- 0.01).
    let r = asesim(&[
        "linearize",
        "tests/configs/stability/roll_loop_two_nodes.toml",
        "--break",
        "body.controls:aileron_rad",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let pc = r
        .stdout
        .lines()
        .find(|l| l.starts_with("phase crossover"))
        .unwrap();
    eprintln!("{pc}");
    assert!((after(pc, "f =") - 3.34).abs() <= 0.005, "{pc}");
    assert!((after(pc, "|L| =") - 0.392).abs() <= 0.0005, "{pc}");
    assert!((after(pc, "(factor") - 2.55).abs() <= 0.01, "{pc}");
    assert!(r.stdout.contains("(stable)"), "{}", r.stdout);
}

/// The identified damping column of a sweep CSV, by swept value.
fn ident_damping(csv: &str) -> Vec<(f64, f64)> {
    csv.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].parse().unwrap(), c[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn distributed_sweep_identifies_the_same_damping_as_in_process() {
    // The runs are byte-identical by design (distributed == in-process), and the damping
    // of both comes from one identification of the same samples: equal to 1e-12.
    // --tol 0.5 stops the bisection at once (the grid's bracket is narrower), so only
    // the 3 grid points run. Also with both nodes of each point in one process
    // (`--colocate`): the same bits again.
    let d = scratch("sweep_distributed");
    let mut csvs = Vec::new();
    for (name, extra) in [
        ("inproc", &[][..]),
        ("dist", &["--distributed"][..]),
        ("grouped", &["--distributed", "--colocate", "wing,aero"][..]),
    ] {
        let out = d.join(name);
        let mut args = vec![
            "sweep",
            "configs/scenarios/typical_section_flutter.toml",
            "--vary",
            "aero.params.speed_m_s=1.8..2.6:3",
            "--channel",
            "/wing/strips:twist_rad[0]",
            "--tol",
            "0.5",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let r = asesim(&args);
        assert!(r.status.success(), "{name}: {}", r.stderr);
        eprintln!("{name}: {}", r.stdout);
        csvs.push(std::fs::read_to_string(out.with_extension("csv")).unwrap());
    }
    let a = ident_damping(&csvs[0]);
    assert_eq!(a.len(), 3);
    for other in &csvs[1..] {
        let b = ident_damping(other);
        assert_eq!(a.len(), b.len());
        for ((va, za), (vb, zb)) in a.iter().zip(&b) {
            assert_eq!(va, vb);
            assert!((za - zb).abs() <= 1e-12, "at {va}: {za} vs {zb}");
        }
    }
    // One recording per point, distinct run ids; the points' scenario files removed.
    for runs_dir in ["dist_runs", "grouped_runs"] {
        let runs: Vec<_> = std::fs::read_dir(d.join(runs_dir))
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            .collect();
        assert_eq!(runs.len(), 3, "{runs_dir}");
    }
    let left: Vec<_> = std::fs::read_dir(root().join("configs/scenarios"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".sweep-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn linearize_break_on_the_6dof_missiles_off_case() {
    // The whole 6-DOF F-16 with its full law, cut at the flaperon command into the aero
    // node. Against reference/f16/fcs_and_modes.md 2.4, loop "sensor + actuator" (no
    // second-order element, as in f16_missiles_off.toml): -180 deg at 5.84 Hz; the 6-DOF
    // coupling (Dutch roll, yaw law, I_xz) is outside the single-axis budget, so 2 %.
    // Closed-loop stability must agree with the sign of the gain margin (both cases have
    // one slow open-loop pole in the right half-plane, the spiral, far below crossover).
    let r = asesim(&[
        "linearize",
        "configs/scenarios/f16_missiles_off.toml",
        "--at",
        "trim",
        "--break",
        "aero.controls:aileron_rad",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let pc = r
        .stdout
        .lines()
        .find(|l| l.starts_with("phase crossover"))
        .unwrap();
    eprintln!("{pc}");
    assert!((after(pc, "f =") - 5.84).abs() < 0.02 * 5.84, "{pc}");
    let stable = r.stdout.contains("(stable)");
    assert_eq!(after(pc, "gain margin") > 0.0, stable, "{}", r.stdout);
    // With R11' at Mach 0.9 and scale 3.5 (past neutral): negative margin, unstable.
    let r = asesim(&[
        "linearize",
        "configs/scenarios/f16_missiles_off_inertia.toml",
        "--at",
        "trim",
        "--break",
        "aero.controls:aileron_rad",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let gm = r
        .stdout
        .lines()
        .find(|l| l.starts_with("gain margin"))
        .unwrap();
    eprintln!("{gm}");
    assert!(
        after(gm, "gain margin") < 0.0 && r.stdout.contains("(unstable)"),
        "{}",
        r.stdout
    );
}
