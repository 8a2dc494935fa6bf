//! Linear forms: the general transfer function's state-space realization against the
//! polynomial ratio, and the frequency response of a path through a diagram.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use fcs::{linear, Kind, Linear};
use nalgebra::Complex;

fn tf_block(num: &str, den: &str) -> fcs::StateSpace {
    let m = util::load(&format!(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = {{ "values[0]" = "u" }}
        [[block]]
        name = "g"
        type = "transfer_function"
        input = "u"
        num = {num}
        den = {den}
        "#
    ))
    .unwrap_or_else(|e| panic!("{e}"));
    match m.blocks()[0].kind.linear() {
        Some(Linear::Continuous(ss)) => ss,
        other => panic!("expected a continuous linear form, got {other:?}"),
    }
}

#[test]
fn transfer_function_state_space_matches_polynomial_ratio() {
    // A 5th-order biproper TF (leading coefficients not 1, a complex pole pair and real
    // poles) and a 4th-order strictly proper one. The realization is exact, so its
    // response C (jwI - A)^-1 B + D equals num(jw)/den(jw) to rounding: relative
    // tolerance 1e-9 (the issue's figure) at 20 frequencies from 0.01 to 100 Hz.
    let cases = [
        (
            "[2.0, 3.0, 50.0, 10.0, 400.0, 100.0]",
            vec![2.0, 3.0, 50.0, 10.0, 400.0, 100.0],
            "[0.5, 12.0, 130.0, 900.0, 2500.0, 1800.0]",
            vec![0.5, 12.0, 130.0, 900.0, 2500.0, 1800.0],
        ),
        (
            "[3.0, 0.0, 7.0]",
            vec![3.0, 0.0, 7.0],
            "[1.0, 6.0, 40.0, 90.0, 120.0]",
            vec![1.0, 6.0, 40.0, 90.0, 120.0],
        ),
    ];
    let freqs = linear::logspace(0.01, 100.0, 20);
    assert_eq!(freqs.len(), 20);
    for (ns, n, ds, d) in cases {
        let ss = tf_block(ns, ds);
        assert_eq!(ss.states(), d.len() - 1);
        let g = linear::siso_response(&ss, &freqs);
        for (f, g) in freqs.iter().zip(g) {
            let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
            let want = linear::polyval(&n, s) / linear::polyval(&d, s);
            let got = g.unwrap();
            assert!(
                ((got - want) / want).norm() < 1e-9,
                "{f} Hz: {got} vs {want}"
            );
        }
    }
}

#[test]
fn lti_kinds_have_the_published_forms() {
    // Each shorthand against its transfer function, at 20 frequencies, relative 1e-9:
    // lag K/(tau s+1), lead-lag K(T1 s+1)/(T2 s+1), washout K tau s/(tau s+1),
    // second order K wn^2/(s^2+2 zeta wn s+wn^2).
    let m = util::load(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = { "values[0]" = "u" }
        [[block]]
        name = "a"
        type = "lag"
        input = "u"
        tau_s = 0.05
        gain = 3.0
        [[block]]
        name = "b"
        type = "lead_lag"
        input = "u"
        lead_s = 0.25
        lag_s = 0.0833
        gain = 2.0
        [[block]]
        name = "c"
        type = "washout"
        input = "u"
        tau_s = 1.0
        gain = 1.5
        [[block]]
        name = "d"
        type = "second_order"
        input = "u"
        wn_rad_s = 52.0
        zeta = 0.7
        "#,
    )
    .unwrap();
    let tfs: [(Vec<f64>, Vec<f64>); 4] = [
        (vec![3.0], vec![0.05, 1.0]),
        (vec![0.5, 2.0], vec![0.0833, 1.0]),
        (vec![1.5, 0.0], vec![1.0, 1.0]),
        (vec![2704.0], vec![1.0, 72.8, 2704.0]),
    ];
    let freqs = linear::logspace(0.01, 100.0, 20);
    for (b, (n, d)) in m.blocks().iter().zip(tfs) {
        let Some(Linear::Continuous(ss)) = b.kind.linear() else {
            panic!()
        };
        assert!(matches!(b.kind, Kind::Lti { .. }));
        for (f, g) in freqs.iter().zip(linear::siso_response(&ss, &freqs)) {
            let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
            let want = linear::polyval(&n, s) / linear::polyval(&d, s);
            assert!(
                ((g.unwrap() - want) / want).norm() < 1e-9,
                "{} at {f} Hz",
                b.name
            );
        }
    }
}

#[test]
fn path_response_closes_inner_loops() {
    // A unity-feedback loop around an integrator k/s is the lag k/(s+k): the path from
    // the reference to the output must be k/(s + k) (relative 1e-12 at 20 frequencies).
    let m = util::load(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = { "values[0]" = "r" }
        [[block]]
        name = "e"
        type = "sum"
        inputs = ["r", "y"]
        signs = "+-"
        [[block]]
        name = "y"
        type = "integrator"
        input = "e"
        gain = 7.0
        "#,
    )
    .unwrap();
    let freqs = linear::logspace(0.01, 100.0, 20);
    let g = m
        .frequency_response("r", "y", &Default::default(), &freqs)
        .unwrap();
    for (f, g) in freqs.iter().zip(g) {
        let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
        let want = Complex::new(7.0, 0.0) / (s + 7.0);
        assert!(((g - want) / want).norm() < 1e-12);
    }
}

#[test]
fn bode_phase_is_unwrapped_past_minus_180() {
    // Three equal lags 1/(s/10 + 1)^3: phase -3 atan(w/10), which passes -180 deg at
    // w = 10 sqrt(3) and tends to -270 deg; magnitude -30 log10(1 + (w/10)^2) dB.
    // Exact to rounding: tolerance 1e-9 deg and 1e-9 dB.
    let m = util::load(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = { "values[0]" = "u" }
        [[block]]
        name = "a"
        type = "lag"
        input = "u"
        tau_s = 0.1
        [[block]]
        name = "b"
        type = "lag"
        input = "a"
        tau_s = 0.1
        [[block]]
        name = "c"
        type = "lag"
        input = "b"
        tau_s = 0.1
        "#,
    )
    .unwrap();
    let freqs = linear::logspace(0.01, 100.0, 20);
    let t = m.bode("u", "c", &Default::default(), &freqs).unwrap();
    for p in &t {
        let w = 2.0 * std::f64::consts::PI * p.freq_hz;
        assert!((p.phase_deg + 3.0 * (w / 10.0).atan().to_degrees()).abs() < 1e-9);
        assert!((p.mag_db + 30.0 * (1.0 + (w / 10.0).powi(2)).log10()).abs() < 1e-9);
    }
    assert!(t.last().unwrap().phase_deg < -260.0);
}

#[test]
fn mimo_linear_model_maps_to_module_states() {
    // Two inputs into a sum, then a lag 1/(0.5 s + 1), plus a separate gain 3 of the
    // second input: from [a, b] to [f, g] the model is
    //   f = (a - b)/(0.5 s + 1),  g = 3 b,
    // so at s = 0: D-part [[0, 0], [0, 3]] and DC gain [[1, -1], [0, 3]] (exact:
    // tolerance 1e-12); its one state is module state 0 (the lag's).
    let m = util::load(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = { "values[0]" = "a", "values[1]" = "b" }
        [[block]]
        name = "e"
        type = "sum"
        inputs = ["a", "b"]
        signs = "+-"
        [[block]]
        name = "f"
        type = "lag"
        input = "e"
        tau_s = 0.5
        [[block]]
        name = "g"
        type = "gain"
        input = "b"
        gain = 3.0
        "#,
    )
    .unwrap();
    let lm = m
        .linear_model(&["a", "b"], &["f", "g"], &Default::default())
        .unwrap();
    assert_eq!(lm.states, vec![0]);
    let dc = lm.ss.eval(Complex::new(0.0, 0.0)).unwrap();
    let want = [[1.0, -1.0], [0.0, 3.0]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((dc[(i, j)] - Complex::new(want[i][j], 0.0)).norm() < 1e-12);
        }
    }
    assert!((lm.ss.d[(1, 1)] - 3.0).abs() < 1e-12 && lm.ss.d[(0, 0)].abs() < 1e-12);
}
