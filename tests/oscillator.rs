//! The proving problem in-process: the staged RK4 lockstep against the exact solution
//! of the two-mass chain (matrix exponential of its 4x4 system, `oscillator::exact`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::root;
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, NullSink, Scenario};

fn scenario_with_dt(dt_s: f64, t_end_s: f64) -> Scenario {
    let path = root().join("configs/scenarios/oscillator.toml");
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.dt_s = dt_s;
    f.run.t_end_s = t_end_s;
    Scenario::from_file(&path, text, f, asesim_nodes::DISCIPLINES).unwrap()
}

/// Max-norm error of the state at t_end against the exact solution.
fn error_at_end(dt_s: f64) -> f64 {
    let s = scenario_with_dt(dt_s, 10.0);
    let mut ip = InProcess::new(&s).unwrap();
    ip.run(&mut NullSink).unwrap();
    let (a, b, c) = asesim_tests::oscillator_params(&s);
    let x = oscillator::exact(&a, &b, &c, 10.0);
    let parts = ip.participants();
    let xa = parts.iter().find(|p| p.name() == "mass_a").unwrap().state();
    let xb = parts.iter().find(|p| p.name() == "mass_b").unwrap().state();
    let got = [xa[0], xa[1], xb[0], xb[1]];
    (0..4).map(|i| (got[i] - x[i]).abs()).fold(0.0, f64::max)
}

#[test]
fn matches_the_exact_solution() {
    // The chain's modes are omega = 1 and 2.345 rad/s (K M^-1 eigenvalues 1 and 5.5).
    // RK4's leading phase error after time t is (omega dt)^4 omega t / 120 per unit
    // amplitude: 5.9e-8 for the faster mode at dt = 0.01 s, t = 10 s. Tolerance: twice
    // that. (A lagged, Jacobi-coupled exchange misses by ~1e-3 at this step.)
    let e = error_at_end(0.01);
    assert!(e < 1.2e-7, "error {e:e}");
}

#[test]
fn error_falls_at_fourth_order() {
    // Halving dt three times: the classical RK4 error ratio is 2^4 = 16; the issue asks
    // for 16 +- 20%.
    let dts = [0.2, 0.1, 0.05, 0.025];
    let errs: Vec<f64> = dts.iter().map(|&dt| error_at_end(dt)).collect();
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (ratio - 16.0).abs() <= 0.2 * 16.0,
            "errors {errs:?}: ratio {ratio}"
        );
    }
}

#[test]
fn in_process_runs_are_identical() {
    let s = scenario_with_dt(0.01, 5.0);
    let mut a = InProcess::new(&s).unwrap();
    a.run(&mut NullSink).unwrap();
    let mut b = InProcess::new(&s).unwrap();
    b.run(&mut NullSink).unwrap();
    for (p, q) in a.participants().iter().zip(b.participants()) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(p.state()), bits(q.state()));
    }
}
