//! Assessment, linearization and sweep of real scenarios (configs/scenarios/), run
//! in-process, against numbers from outside this crate: the exact 4x4 system of the
//! oscillator (its eigenvalues, by an eigen-solver on the matrix written from the
//! equations of motion) and reference/aeroelastic/typical_section.toml.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::linear::System;
use lockstep::scenario::{params, ScenarioFile};
use lockstep::{Discipline, InProcess, Scenario};
use nalgebra::{Complex, Matrix4};
use oscillator::{CouplingParams, MassParams};
use stability::assess::{assess_series, AssessOptions};
use stability::linearize::linearize;
use stability::record;
use stability::sweep::{apply, sweep, SweepOptions, Vary};
use stability::StabilityError;
use std::path::{Path, PathBuf};

const ALL: &[Discipline] = &[
    oscillator::DISCIPLINE,
    elastic::DISCIPLINE,
    strip::DISCIPLINE,
    fcs::DISCIPLINE,
];

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/scenarios")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asesim-stability-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// The eigenvalues (Im >= 0) of the oscillator's 4x4 system, written from the equations
/// of motion of the chain (the matrix of oscillator::exact), by nalgebra's solver.
fn oscillator_eigenvalues(s: &Scenario) -> Vec<Complex<f64>> {
    let a: MassParams = params(&s.node("mass_a").unwrap().config).unwrap();
    let b: MassParams = params(&s.node("mass_b").unwrap().config).unwrap();
    let c: CouplingParams = params(&s.node("coupling").unwrap().config).unwrap();
    let (ma, mb, k, d) = (a.mass_kg, b.mass_kg, c.stiffness_n_m, c.damping_n_s_m);
    #[rustfmt::skip]
    let sys = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        -(a.anchor_stiffness_n_m + k) / ma, -(a.anchor_damping_n_s_m + d) / ma, k / ma, d / ma,
        0.0, 0.0, 0.0, 1.0,
        k / mb, d / mb, -(b.anchor_stiffness_n_m + k) / mb, -(b.anchor_damping_n_s_m + d) / mb,
    );
    let mut e: Vec<Complex<f64>> = sys
        .complex_eigenvalues()
        .iter()
        .copied()
        .filter(|l| l.im > 0.0)
        .collect();
    e.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
    e
}

fn zeta(l: Complex<f64>) -> f64 {
    -l.re / l.norm()
}

fn hz(l: Complex<f64>) -> f64 {
    l.norm() / (2.0 * std::f64::consts::PI)
}

/// Records a scenario in-process to MCAP.
fn record_run(s: &Scenario, out: &Path) {
    let mut rec = recorder::Recorder::create(out, s, &recorder::RunMeta::default()).unwrap();
    InProcess::new(s).unwrap().run(&mut rec).unwrap();
    rec.finish(recorder::Ending::Complete).unwrap();
}

#[test]
fn assess_oscillator_recording_matches_exact_eigenvalues() {
    // Both modes of the chain, identified from the recorded positions of both masses,
    // against the eigenvalues of the exact 4x4 matrix. README
    // (reference/aeroelastic/README.md, identified vs eigenvalue): frequency 0.5 %,
    // damping 0.002 absolute (both zetas are below 0.05).
    let s = Scenario::load(&scenario_path("oscillator.toml"), ALL).unwrap();
    let out = scratch("osc.mcap");
    record_run(&s, &out);
    let series = record::read(&out).unwrap();
    assert!(series.truncated.is_none(), "{:?}", series.truncated);
    assert_eq!(series.len() as u64, s.last_step + 1);
    let mut chans = series.select("/mass_a/state:position_m").unwrap();
    chans.extend(series.select("/mass_b/state").unwrap());
    let a = assess_series(&series, &chans, &AssessOptions::default()).unwrap();
    eprintln!("{}", a.table());
    let exact = oscillator_eigenvalues(&s);
    assert_eq!(exact.len(), 2);
    let osc: Vec<_> = a.modes.iter().filter(|m| m.is_oscillatory()).collect();
    assert_eq!(osc.len(), 2, "{}", a.table());
    for (m, l) in osc.iter().zip(&exact) {
        let (f, z) = (hz(*l), zeta(*l));
        eprintln!(
            "f {} vs {f} ({:.1e}), zeta {} vs {z} ({:.1e})",
            m.freq_hz,
            (m.freq_hz - f) / f,
            m.damping_ratio,
            m.damping_ratio - z
        );
        assert!(z < 0.05);
        assert!((m.freq_hz - f).abs() < 5e-3 * f);
        assert!((m.damping_ratio - z).abs() < 0.002);
        assert_eq!(m.status(20.0), "stable");
    }
}

#[test]
fn assess_errors_name_the_channel_and_the_window() {
    let s = Scenario::load(&scenario_path("oscillator.toml"), ALL).unwrap();
    let out = scratch("osc_err.mcap");
    record_run(&s, &out);
    let series = record::read(&out).unwrap();
    match series.select("/mass_c/state:position_m") {
        Err(StabilityError::UnknownChannel { known, .. }) => {
            assert!(known.contains(&"/mass_a/state:position_m".to_owned()))
        }
        other => panic!("{other:?}"),
    }
    let chans = series.select("/mass_a/state").unwrap();
    // 0.05 s = 6 samples at dt = 0.01 s: too few for order 4.
    let opts = AssessOptions {
        window: Some((1.0, 1.05)),
        order: Some(4),
        ..Default::default()
    };
    let e = assess_series(&series, &chans, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("too few for model order 4"), "{e}");
    let opts = AssessOptions {
        window: Some((30.0, 40.0)),
        ..Default::default()
    };
    let e = assess_series(&series, &chans, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("outside the recording"), "{e}");
}

#[test]
fn linearize_oscillator_matches_exact_matrix() {
    // The Jacobian of the three-node scenario at its initial state: the chain is linear,
    // so its eigenvalues are those of the exact 4x4 matrix; 1e-6 relative (central
    // differences of a linear map are exact to round-off).
    let s = Scenario::load(&scenario_path("oscillator.toml"), ALL).unwrap();
    let sys = System::new(&s).unwrap();
    let lin = linearize(&sys, 0.0).unwrap();
    eprintln!("{}", lin.table(2));
    let exact = oscillator_eigenvalues(&s);
    let osc: Vec<_> = lin.eigen.iter().filter(|e| e.is_oscillatory()).collect();
    assert_eq!(osc.len(), 2);
    for (e, l) in osc.iter().zip(&exact) {
        let d = (Complex::new(e.re, e.im) - l).norm() / l.norm();
        eprintln!("{e:?} vs {l}: {d:.1e}");
        assert!(d < 1e-6);
    }
    // Participation factors are normalized to sum to 1.
    for e in &osc {
        let sum: f64 = e.participation.iter().map(|p| p.1).sum();
        assert!((sum - 1.0).abs() < 1e-9);
    }
    // Not an equilibrium (x_a = 1 m): the residual says so.
    let (r, at) = lin.trim_residual();
    assert!(r > 0.1, "{r}");
    assert!(at.is_some());
}

/// The typical section at speed `v` (the strip node's speed_m_s).
fn typical_section(v: f64) -> Scenario {
    let path = scenario_path("typical_section_flutter.toml");
    let (mut f, text): (ScenarioFile, String) = lockstep::scenario::load_toml(&path).unwrap();
    apply(&mut f, "aero.params.speed_m_s", v).unwrap();
    Scenario::from_file(&path, text, f, ALL).unwrap()
}

#[test]
fn linearize_typical_section_matches_strip_model_and_reference() {
    // The elastic + strip scenario linearized through its modules at V = 2.0 (b = 1 m,
    // omega_theta = 1 rad/s: s is already nondimensional). Against
    // typical_section.toml [[results.jones_state_space_modes]] V = 2.0, 5-digit values:
    // 2e-4 (README); and against strip::linear's eigenvalues of the same model: 1e-6.
    let s = typical_section(2.0);
    let sys = System::new(&s).unwrap();
    let lin = linearize(&sys, 0.0).unwrap();
    eprintln!("{}", lin.table(3));
    let osc: Vec<_> = lin.eigen.iter().filter(|e| e.is_oscillatory()).collect();
    assert_eq!(osc.len(), 2, "{}", lin.table(3));
    let reference = [
        Complex::new(-0.17274, 0.52149),
        Complex::new(-0.066052, 0.70299),
    ];
    for (e, r) in osc.iter().zip(&reference) {
        let d = (Complex::new(e.re, e.im) - r).norm() / r.norm();
        eprintln!("{e:?} vs {r}: {d:.1e}");
        assert!(d < 2e-4);
    }

    // strip::linear assembled from the same scenario's modules.
    let dir = s.path.parent().unwrap();
    let wing = elastic::Elastic::from_node(&s.node("wing").unwrap().config, dir).unwrap();
    let p = wing.prepared();
    let aero = strip::StripAero::with_dir(
        params::<strip::StripParams>(&s.node("aero").unwrap().config).unwrap(),
        dir,
    )
    .unwrap();
    let model = strip::linear::System::from_modal(
        &p.generalized_mass_kg,
        &p.omega_rad_s,
        &p.zeta,
        &p.strip_plunge,
        &p.strip_twist,
        aero.sections(),
        aero.model(),
        aero.rho_kg_m3(),
    );
    let mut want: Vec<Complex<f64>> = model
        .eigenvalues(2.0)
        .unwrap()
        .into_iter()
        .filter(|l| l.im >= 0.0)
        .collect();
    want.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    let mut got: Vec<Complex<f64>> = lin.eigen.iter().map(|e| Complex::new(e.re, e.im)).collect();
    got.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(&want) {
        let d = (g - w).norm() / w.norm();
        assert!(d < 1e-6, "{g} vs {w}: {d:.1e}");
    }
}

#[test]
fn sweep_finds_typical_section_flutter_speed() {
    // Sweep the airspeed, identify the damping of the twist response at each point and
    // bisect: typical_section.toml [results.flutter.jones_state_space] V_F = 2.17036189;
    // README, time-domain bisection: 0.5 %. The eigenvalue boundary of the same sweep:
    // 1e-6 (exact eigen-solver).
    let vary: Vary = "aero.params.speed_m_s=1.8..2.6:5".parse().unwrap();
    let opts = SweepOptions {
        channels: vec!["/wing/strips:twist_rad[0]".into()],
        tol_rel: 1e-3,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let sw = sweep(
        &scenario_path("typical_section_flutter.toml"),
        &vary,
        ALL,
        &opts,
    )
    .unwrap();
    eprintln!("{}({:.1} s)", sw.summary(), t.elapsed().as_secs_f64());
    let vf = 2.17036189;
    let b = sw.boundary.clone().unwrap();
    eprintln!("time domain {:.2e}", (b.value - vf) / vf);
    assert!((b.value - vf).abs() < 5e-3 * vf);
    let lv = sw.linear_boundary.unwrap();
    assert!((lv - vf).abs() < 1e-6 * vf, "{lv}");
    let csv = sw.csv();
    assert_eq!(csv.lines().count(), 6);
    let fig = scratch("sweep.svg");
    stability::plot::plot(&sw, "typical section", &fig).unwrap();
    assert!(std::fs::metadata(&fig).unwrap().len() > 1000);
}

#[test]
fn sweep_path_errors_name_the_path() {
    let path = scenario_path("typical_section_flutter.toml");
    let opts = SweepOptions::default();
    for (p, want) in [
        (
            "aero.params.speed_mps=1..2:2",
            "names no field the module accepts",
        ),
        ("nose.params.speed_m_s=1..2:2", "no node 'nose'"),
        ("run.dt=0.01..0.02:2", "run has no numeric field 'dt'"),
        ("aero.params.model=1..2:2", "not a number"),
    ] {
        let vary: Vary = p.parse().unwrap();
        let e = sweep(&path, &vary, ALL, &opts).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains(&vary.path), "{p}: {e}");
    }
    assert!("aero.params.speed_m_s=1..".parse::<Vary>().is_err());
}

#[test]
fn missiles_off_roll_loop_boundary_identified_and_linearized() {
    // The missiles-off check case, rigid roll loop (configs/scenarios/
    // f16_roll_loop_missiles_off.toml), swept over the flaperons' rolling-moment scale.
    // Issue 6 item 4: at every point the identified frequency within 0.5 % and damping
    // within 0.005 of the linearized eigenvalue of the same model. Against
    // reference/f16/fcs_and_modes.md 2.4 (servo 52 rad/s, 0.7): neutral stability at
    // 1/|L| = 1/0.392 = 2.551 (|L| to 3 digits read off a 0.01 Hz grid, where |L|
    // changes by 0.002 per step: 0.5 %; the time-domain bisection adds 0.5 %, README)
    // and the -180 deg crossing 3.34 Hz (one 0.01 Hz grid step, plus the 0.5 % of an
    // identified frequency).
    let vary: Vary = "roll.params.set.lda_scale=2.2..3.0:5".parse().unwrap();
    let opts = SweepOptions {
        channels: vec!["/roll/s:values[0]".into()],
        tol_rel: 1e-3,
        ..Default::default()
    };
    let sw = sweep(
        &scenario_path("f16_roll_loop_missiles_off.toml"),
        &vary,
        ALL,
        &opts,
    )
    .unwrap();
    eprintln!("{}", sw.summary());
    for p in &sw.points {
        let m = p.identified.as_ref().unwrap();
        let e = p.linear_least_damped().unwrap();
        eprintln!(
            "{}: f {:.2e}, zeta {:.2e}",
            p.value,
            (m.freq_hz - e.freq_hz) / e.freq_hz,
            m.damping_ratio - e.damping_ratio
        );
        assert!((m.freq_hz - e.freq_hz).abs() < 5e-3 * e.freq_hz);
        assert!((m.damping_ratio - e.damping_ratio).abs() < 0.005);
    }
    let b = sw.boundary.clone().unwrap();
    let lb = sw.linear_boundary.unwrap();
    let want = 1.0 / 0.392;
    eprintln!(
        "boundary: time domain {} ({:.2e}), eigenvalues {lb} ({:.2e}) vs {want}",
        b.value,
        (b.value - want) / want,
        (lb - want) / want
    );
    assert!((lb - want).abs() < 5e-3 * want);
    assert!((b.value - want).abs() < 1e-2 * want);
    // The frequency at the boundary.
    let f = {
        let s = scenario_with_scale(lb);
        let sys = System::new(&s).unwrap();
        linearize(&sys, 0.0)
            .unwrap()
            .least_damped()
            .unwrap()
            .freq_hz
    };
    eprintln!("linearized frequency at the boundary {f} Hz vs 3.34");
    assert!((f - 3.34).abs() < 0.01 + 5e-3 * 3.34);
}

fn scenario_with_scale(v: f64) -> Scenario {
    let path = scenario_path("f16_roll_loop_missiles_off.toml");
    let (mut f, text): (ScenarioFile, String) = lockstep::scenario::load_toml(&path).unwrap();
    apply(&mut f, "roll.params.set.lda_scale", v).unwrap();
    Scenario::from_file(&path, text, f, ALL).unwrap()
}

#[test]
fn assess_reads_a_recording_cut_short() {
    // A run in progress (or killed) leaves an MCAP with no summary and a torn last
    // chunk: the reader keeps what is complete and says so, and the modes of what is
    // there are still the chain's (README tolerances, as above).
    let s = Scenario::load(&scenario_path("oscillator.toml"), ALL).unwrap();
    let out = scratch("osc_cut.mcap");
    record_run(&s, &out);
    let bytes = std::fs::read(&out).unwrap();
    let cut = &bytes[..bytes.len() / 3];
    let series = record::from_bytes(&out, cut).unwrap();
    eprintln!("{} samples; {:?}", series.len(), series.truncated);
    assert!(series.truncated.is_some());
    assert!(series.len() > 200 && (series.len() as u64) <= s.last_step + 1);
    let chans = series.select("/mass_a/state").unwrap();
    let a = assess_series(&series, &chans, &AssessOptions::default()).unwrap();
    let exact = oscillator_eigenvalues(&s);
    let osc: Vec<_> = a.modes.iter().filter(|m| m.is_oscillatory()).collect();
    assert_eq!(osc.len(), 2, "{}", a.table());
    for (m, l) in osc.iter().zip(&exact) {
        assert!((m.freq_hz - hz(*l)).abs() < 5e-3 * hz(*l));
        assert!((m.damping_ratio - zeta(*l)).abs() < 0.002);
    }
}
