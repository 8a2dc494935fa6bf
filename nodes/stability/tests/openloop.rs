//! Loops broken at a named signal (`System::cut`, `stability::openloop`), against
//! numbers from outside this crate: an analytic loop K/((s+1)(s+2)(s+3)) (closed form)
//! and the F-16 rigid roll-loop budget of reference/f16/fcs_and_modes.md section 2.4.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::linear::System;
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{Discipline, Scenario};
use nalgebra::Complex;
use stability::linearize::linearize;
use stability::openloop::{open_loop, FreqGrid};
use stability::sweep::apply;
use std::path::{Path, PathBuf};

const ALL: &[Discipline] = &[fcs::DISCIPLINE, oscillator::DISCIPLINE];

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/configs/stability")
        .join(name)
}

fn scenario(name: &str, path: &str, v: f64) -> Scenario {
    let p = config(name);
    let (mut f, text): (ScenarioFile, String) = load_toml(&p).unwrap();
    apply(&mut f, path, v).unwrap();
    Scenario::from_file(&p, text, f, ALL).unwrap()
}

/// L(jw) = K / ((jw+1)(jw+2)(jw+3)), the closed form.
fn l_exact(k: f64, w: f64) -> Complex<f64> {
    let s = Complex::new(0.0, w);
    Complex::new(k, 0.0) / ((s + 1.0) * (s + 2.0) * (s + 3.0))
}

/// The gain crossover of K/((s+1)(s+2)(s+3)): the root W = w^2 of
/// (W+1)(W+4)(W+9) = K^2, by bisection on that polynomial (monotonic in W > 0).
fn gain_crossover_exact(k: f64) -> f64 {
    let g = |w2: f64| (w2 + 1.0) * (w2 + 4.0) * (w2 + 9.0) - k * k;
    let (mut a, mut b) = (0.0, 100.0);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if g(m) > 0.0 {
            b = m;
        } else {
            a = m;
        }
    }
    (0.5 * (a + b)).sqrt()
}

#[test]
fn analytic_loop_response_and_margins() {
    // tests/configs/stability/third_order_loop.toml, K = 20, broken at the plant input.
    // A linear loop: the numerical Jacobian is exact to round-off, so the response
    // within 1e-6 relative of the closed form (the brief's tolerance), the crossover
    // frequencies and margins to 1e-6 relative / 1e-6 deg.
    let k = 20.0;
    let s = scenario("third_order_loop.toml", "ctrl.params.set.k", k);
    let sys = System::new(&s).unwrap();
    let cut = sys.cut("plant.u:values[0]").unwrap();
    let grid = FreqGrid {
        f0_hz: 0.001,
        f1_hz: 10.0,
        n: 41,
    };
    let ol = open_loop(&sys, 0.0, &cut, &grid).unwrap();
    eprint!("{}", ol.table());
    for f in [0.001, 0.05, 0.2, 0.5, 1.0, 3.0, 10.0] {
        let w = 2.0 * std::f64::consts::PI * f;
        let got = ol.at(f).unwrap();
        let want = l_exact(k, w);
        let rel = (got - want).norm() / want.norm();
        eprintln!(
            "f = {f} Hz: |L| {} vs {}, rel err {rel:.1e}",
            got.norm(),
            want.norm()
        );
        assert!(rel < 1e-6, "at {f} Hz: {got} vs {want}");
        // Phase of L itself within 1e-6 rad (printed unwrapped on the grid).
        assert!((got.arg() - want.arg()).abs() < 1e-6);
    }
    // The unwrapped phase at the grid end: -(atan w + atan w/2 + atan w/3), below -180.
    let last = ol.response.last().unwrap();
    let w = 2.0 * std::f64::consts::PI * last.freq_hz;
    let want = -(w.atan() + (w / 2.0).atan() + (w / 3.0).atan()).to_degrees();
    assert!(
        (last.phase_deg - want).abs() < 1e-6,
        "{} vs {want}",
        last.phase_deg
    );

    // Phase crossover at w = sqrt(11), |L| = K/60; gain margin 20 log10(60/K) dB.
    assert_eq!(ol.phase_crossovers.len(), 1);
    let pc = ol.phase_crossovers[0];
    let f180 = 11f64.sqrt() / (2.0 * std::f64::consts::PI);
    assert!(
        (pc.freq_hz - f180).abs() < 1e-6 * f180,
        "{} vs {f180}",
        pc.freq_hz
    );
    assert!((pc.mag - k / 60.0).abs() < 1e-6 * k / 60.0);
    let gm = 20.0 * (60.0 / k).log10();
    assert!(
        (ol.gain_margin_db().unwrap() - gm).abs() < 1e-5,
        "GM vs {gm}"
    );
    // Gain crossover and phase margin 180 - (atan w + atan w/2 + atan w/3).
    assert_eq!(ol.gain_crossovers.len(), 1);
    let wc = gain_crossover_exact(k);
    let gc = ol.gain_crossovers[0];
    let fc = wc / (2.0 * std::f64::consts::PI);
    assert!(
        (gc.freq_hz - fc).abs() < 1e-6 * fc,
        "{} vs {fc}",
        gc.freq_hz
    );
    let pm = 180.0 - (wc.atan() + (wc / 2.0).atan() + (wc / 3.0).atan()).to_degrees();
    assert!(
        (ol.phase_margin_deg().unwrap() - pm).abs() < 1e-5,
        "PM vs {pm}"
    );
    assert_eq!(ol.unstable_open_poles(), 0);

    // The loop closed again (u = y) is the system linearized whole: same poles
    // (the roots of s^3 + 6s^2 + 11s + 6 + K), to round-off of the Jacobian.
    let whole = linearize(&sys, 0.0).unwrap();
    assert_eq!(whole.eigen.len(), ol.closed_poles.len());
    for (a, b) in whole.eigen.iter().zip(&ol.closed_poles) {
        assert!(
            (a.re - b.re).abs() < 1e-7 && (a.im - b.im).abs() < 1e-7,
            "{a:?} {b:?}"
        );
    }
    // At K = 60 (Routh) the closed loop is neutral with poles +-j sqrt(11), and the
    // gain margin is 0 dB.
    let s = scenario("third_order_loop.toml", "ctrl.params.set.k", 60.0);
    let sys = System::new(&s).unwrap();
    let ol = open_loop(&sys, 0.0, &sys.cut("plant.u:values[0]").unwrap(), &grid).unwrap();
    let e = ol.closed_least_damped().unwrap();
    eprintln!(
        "K = 60: closed-loop {} {:+}j, GM {:?} dB",
        e.re,
        e.im,
        ol.gain_margin_db()
    );
    assert!(e.re.abs() < 1e-7 && (e.im - 11f64.sqrt()).abs() < 1e-7);
    assert!(ol.gain_margin_db().unwrap().abs() < 1e-6);
}

#[test]
fn rigid_roll_loop_crossing_matches_the_loop_budget() {
    // reference/f16/fcs_and_modes.md 2.4, loop "+ servo 52 rad/s, zeta 0.7": the -180 deg
    // crossing at 3.34 Hz with |L| = 0.392 there (at lda_scale = 1; L scales with
    // lda_scale). Tolerance: half of the table's last printed digit, 0.005 Hz and
    // 0.0005. The model: tests/configs/stability/roll_loop_two_nodes.toml, the law of
    // configs/aircraft/f16/fcs/roll_loop_rigid.toml with the rigid body in its own node.
    let s = scenario("roll_loop_two_nodes.toml", "body.params.set.lda_scale", 1.0);
    let sys = System::new(&s).unwrap();
    let cut = sys.cut("body.controls:aileron_rad").unwrap();
    let ol = open_loop(&sys, 0.0, &cut, &FreqGrid::default()).unwrap();
    eprint!("{}", ol.table());
    let pc = ol.gain_margin().unwrap();
    eprintln!("phase crossover {} Hz, |L| {}", pc.freq_hz, pc.mag);
    assert!((pc.freq_hz - 3.34).abs() <= 0.005, "{}", pc.freq_hz);
    assert!((pc.mag - 0.392).abs() <= 0.0005, "{}", pc.mag);
    assert_eq!(ol.unstable_open_poles(), 0);
    // The closed loop stable at lda_scale = 1: GM > 0 dB and every pole in the left
    // half-plane.
    assert!(pc.margin > 0.0);
    assert!(ol.closed_poles.iter().all(|e| e.re < 0.0));

    // GM = 0 dB exactly where the closed-loop eigenvalue crosses zero damping: the
    // neutral lda_scale by bisection on the closed loop's least damping (the whole
    // system linearized, no cut) equals 1/|L(f_180)| (L is linear in lda_scale) to the
    // Jacobian's round-off and the 1e-10-of-modulus snap of a pole onto the imaginary axis
    // (1e-8 relative), and is the budget's 1/0.392 = 2.55 +- 0.01.
    let zeta = |v: f64| {
        let s = scenario("roll_loop_two_nodes.toml", "body.params.set.lda_scale", v);
        let sys = System::new(&s).unwrap();
        linearize(&sys, 0.0)
            .unwrap()
            .least_damped()
            .unwrap()
            .damping_ratio
    };
    let (mut lo, mut hi) = (2.0, 3.0);
    assert!(zeta(lo) > 0.0 && zeta(hi) < 0.0);
    while hi - lo > 1e-9 {
        let m = 0.5 * (lo + hi);
        if zeta(m) > 0.0 {
            lo = m;
        } else {
            hi = m;
        }
    }
    let neutral = 0.5 * (lo + hi);
    let factor = 1.0 / pc.mag;
    eprintln!("neutral lda_scale {neutral} (eigenvalues) vs 1/|L| {factor}");
    assert!((neutral - factor).abs() < 1e-8 * factor);
    assert!((neutral - 2.55).abs() <= 0.01);
    // And the margin there is 0 dB, at the same frequency as the neutral pole.
    let s = scenario(
        "roll_loop_two_nodes.toml",
        "body.params.set.lda_scale",
        neutral,
    );
    let sys = System::new(&s).unwrap();
    let ol = open_loop(
        &sys,
        0.0,
        &sys.cut("body.controls:aileron_rad").unwrap(),
        &FreqGrid::default(),
    )
    .unwrap();
    let gm = ol.gain_margin().unwrap();
    let e = ol.closed_least_damped().unwrap();
    eprintln!(
        "at the neutral scale: GM {} dB at {} Hz; pole {} Hz",
        gm.margin, gm.freq_hz, e.damped_freq_hz
    );
    assert!(gm.margin.abs() < 1e-6);
    assert!((gm.freq_hz - e.damped_freq_hz).abs() < 1e-6 * gm.freq_hz);
}

#[test]
fn bad_signals_list_what_there_is() {
    let s = scenario("roll_loop_two_nodes.toml", "body.params.set.lda_scale", 1.0);
    let sys = System::new(&s).unwrap();
    // Not an input of any node: the error lists the inputs (with what feeds them).
    let e = sys
        .cut("body.surfaces:aileron_rad")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("'body.surfaces' is not an input of any node")
            && e.contains("body.controls (from law/surfaces)")
            && e.contains("law.body (from body/p)"),
        "{e}"
    );
    // A field that does not exist: the error lists the payload's numeric fields.
    let e = sys
        .cut("body.controls:flaperon_rad")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no numeric field 'flaperon_rad'")
            && e.contains("aileron_rad, elevator_rad, rudder_rad, throttle"),
        "{e}"
    );
    // No field named where the payload has several.
    let e = sys.cut("body.controls").unwrap_err().to_string();
    assert!(e.contains("name one field"), "{e}");
    // One numeric field: the field may be left out.
    let c = sys.cut("law.body").unwrap();
    assert_eq!(c.signal, "law.body:values[0]");
}

#[test]
fn goland_linear_flutter_speed() {
    // configs/scenarios/goland_flutter.toml linearized (48 states; nalgebra's own Schur
    // iteration did not converge on this Jacobian): the speed where the torsion branch
    // crosses zero damping, by bisection, against reference/aeroelastic/goland_wing.toml
    // [flutter.computed.strip_jones_rho_1p225] U_F = 137.38 m/s, omega_F = 69.355 rad/s
    // (exact in span); the scenario has 20 strips and 4 beam modes: 0.5 % allowed.
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios/goland_flutter.toml");
    let all = [elastic::DISCIPLINE, strip::DISCIPLINE];
    let lin = |v: f64| {
        let (mut f, text): (ScenarioFile, String) = load_toml(&p).unwrap();
        apply(&mut f, "aero.params.speed_m_s", v).unwrap();
        let s = Scenario::from_file(&p, text, f, &all).unwrap();
        let sys = System::new(&s).unwrap();
        let l = linearize(&sys, 0.0).unwrap();
        let e = l.least_damped().unwrap().clone();
        e
    };
    let (mut lo, mut hi) = (120.0, 160.0);
    assert!(lin(lo).damping_ratio > 0.0 && lin(hi).damping_ratio < 0.0);
    while hi - lo > 1e-3 {
        let m = 0.5 * (lo + hi);
        if lin(m).damping_ratio > 0.0 {
            lo = m;
        } else {
            hi = m;
        }
    }
    let e = lin(0.5 * (lo + hi));
    let w = e.im;
    eprintln!("linear flutter {} m/s, {} rad/s", 0.5 * (lo + hi), w);
    assert!((0.5 * (lo + hi) - 137.38).abs() < 5e-3 * 137.38);
    assert!((w - 69.355).abs() < 5e-3 * 69.355);
}
