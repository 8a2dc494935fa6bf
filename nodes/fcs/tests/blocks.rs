//! Every block's response against its analytic solution, run through
//! lockstep::Participant so the continuous blocks are integrated by the real RK4 stages.
//!
//! Tolerances. For `y' = lambda y` classical RK4 has local error
//! `|lambda h|^5 / 120` (relative, the first omitted Taylor term), so after `N` steps the
//! error is at most `N |lambda h|^5 / 120` times the amplitude. Each test states the
//! bound for its step and poles; the assertions use that bound (rounded up to the next
//! power of ten, which also covers rounding, ~1e-15 per step).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use util::run;

fn rk4_bound(lambda_h: f64, steps: f64) -> f64 {
    steps * lambda_h.powi(5) / 120.0
}

#[test]
fn lag_step_response() {
    // y = K (1 - exp(-t/tau)) (step at t = 0). tau = 0.1 s, h = 1 ms: |lambda h| = 0.01,
    // 1000 steps: bound 1000 * 1e-10 / 120 = 8.3e-10 of K = 2 -> tolerance 2e-9.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["f"]
        [[block]]
        name = "u"
        type = "step"
        value = 1.0
        [[block]]
        name = "f"
        type = "lag"
        input = "u"
        tau_s = 0.1
        gain = 2.0
        "#,
        1e-3,
        1000,
    );
    let tol = 2.0 * rk4_bound(0.01, 1000.0);
    let mut worst: f64 = 0.0;
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let exact = 2.0 * (1.0 - (-t / 0.1).exp());
        assert!((v[0] - exact).abs() < tol, "t {t}: {} vs {exact}", v[0]);
        worst = worst.max((v[0] - exact).abs());
    }
    eprintln!("lag: max error {worst:e} (tolerance {tol:e})");
}

#[test]
fn lead_lag_and_washout_step_responses() {
    // Lead-lag K (T1 s + 1)/(T2 s + 1): y = K (1 + (T1/T2 - 1) exp(-t/T2)).
    // Washout K tau s/(tau s + 1): y = K exp(-t/tau).
    // T2 = tau = 0.05 s, h = 1 ms: |lambda h| = 0.02, 500 steps:
    // bound 500 * 3.2e-9 / 120 = 1.3e-8 times the exponential's amplitude (2 for the
    // lead-lag, 1.5 for the washout): tolerance 2.7e-8.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["ll", "wo"]
        [[block]]
        name = "u"
        type = "step"
        value = 1.0
        [[block]]
        name = "ll"
        type = "lead_lag"
        input = "u"
        lead_s = 0.15
        lag_s = 0.05
        gain = 1.0
        [[block]]
        name = "wo"
        type = "washout"
        input = "u"
        tau_s = 0.05
        gain = 1.5
        "#,
        1e-3,
        500,
    );
    let tol = 2.0 * rk4_bound(0.02, 500.0);
    let mut worst: f64 = 0.0;
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let ll = 1.0 + (0.15 / 0.05 - 1.0) * (-t / 0.05).exp();
        let wo = 1.5 * (-t / 0.05).exp();
        assert!((v[0] - ll).abs() < tol, "lead-lag t {t}: {} vs {ll}", v[0]);
        assert!((v[1] - wo).abs() < tol, "washout t {t}: {} vs {wo}", v[1]);
        worst = worst.max((v[0] - ll).abs()).max((v[1] - wo).abs());
    }
    eprintln!("lead-lag/washout: max error {worst:e} (tolerance {tol:e})");
}

#[test]
fn second_order_step_complex_and_real_poles() {
    // Complex poles: wn = 20 rad/s, zeta = 0.3:
    //   y = 1 - exp(-zeta wn t)/sqrt(1-zeta^2) sin(wd t + acos zeta), wd = wn sqrt(1-zeta^2).
    // Real poles: wn = 20, zeta = 2: p1,2 = -wn (zeta -+ sqrt(zeta^2-1)),
    //   y = 1 + (p2 e^{p1 t} - p1 e^{p2 t}) / (p1 - p2).
    // Tolerance: see the bound worked out below the run.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["c", "r"]
        [[block]]
        name = "u"
        type = "step"
        value = 1.0
        [[block]]
        name = "c"
        type = "second_order"
        input = "u"
        wn_rad_s = 20.0
        zeta = 0.3
        [[block]]
        name = "r"
        type = "second_order"
        input = "u"
        wn_rad_s = 20.0
        zeta = 2.0
        "#,
        1e-3,
        1000,
    );
    let (wn, z) = (20.0f64, 0.3f64);
    let wd = wn * (1.0 - z * z).sqrt();
    let z2 = 2.0f64;
    let p1 = -wn * (z2 - (z2 * z2 - 1.0).sqrt());
    let p2 = -wn * (z2 + (z2 * z2 - 1.0).sqrt());
    // RK4 bound at h = 1 ms over 1000 steps. Complex pair, |lambda| = 20 1/s:
    // 1000 * 0.02^5 / 120 = 2.7e-8. Real poles -5.36 and -74.6 1/s: the fast mode has
    // |lambda h| = 0.0746, local error 0.0746^5/120 = 1.9e-8 per step times its residue
    // |p1/(p1 - p2)| = 0.077, and it decays, so its errors sum to at most
    // 0.077 * 1.9e-8 / (1 - exp(-0.0746)) = 2.0e-8; the slow mode adds
    // 1000 * 0.00536^5/120 = 3.7e-11. Tolerance 5e-8 for both.
    assert!(rk4_bound(0.02, 1000.0) < 5e-8);
    let mut worst: f64 = 0.0;
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let c = 1.0 - (-z * wn * t).exp() / (1.0 - z * z).sqrt() * (wd * t + z.acos()).sin();
        let r = 1.0 + (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p1 - p2);
        assert!((v[0] - c).abs() < 5e-8, "complex t {t}: {} vs {c}", v[0]);
        assert!((v[1] - r).abs() < 5e-8, "real t {t}: {} vs {r}", v[1]);
        worst = worst.max((v[0] - c).abs()).max((v[1] - r).abs());
    }
    eprintln!("second order: max error {worst:e} (tolerance 5e-8)");
}

#[test]
fn integrator_ramp_limits_and_anti_windup() {
    // Ramp input u = t: y = t^2/2, which RK4 integrates exactly (it is exact for
    // polynomials up to degree 4): tolerance 1e-12 (rounding over 2000 steps).
    // Limited integrator (max 1) of u = +2, switching to -2 at t = 1.0005 s (mid-step):
    // y = min(2t, 1) for t <= 1, then 1 - 2 (t - 1.0005) at once (anti-windup: no
    // wind-up to unwind). The switch falls inside one step, whose RK4 stages see the
    // input jump of 4 at different times: error at most |jump| h = 4e-3 once, then
    // exact (constant input). Tolerance 4e-3 after the switch, 2e-3 in the step that
    // reaches the limit, 1e-12 elsewhere.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["i1", "i2"]
        [[block]]
        name = "t"
        type = "clock"
        [[block]]
        name = "i1"
        type = "integrator"
        input = "t"
        [[block]]
        name = "u"
        type = "step"
        initial = 2.0
        value = -2.0
        time_s = 1.0005
        [[block]]
        name = "i2"
        type = "integrator"
        input = "u"
        max = 1.0
        min = -5.0
        "#,
        1e-3,
        1500,
    );
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        assert!((v[0] - t * t / 2.0).abs() < 1e-12, "ramp t {t}");
        let (exact, tol) = if (0.4995..0.5015).contains(&t) {
            // The limit is reached at a stage of the step ending at t = 0.5 (to
            // rounding): the derivative's kink inside that step costs at most
            // |k u| h = 2e-3, removed by the clamp one step later.
            (1.0, 2e-3)
        } else if t <= 1.0 {
            ((2.0 * t).min(1.0), 1e-12)
        } else {
            (1.0 - 2.0 * (t - 1.0005), 4e-3)
        };
        // The clamp at the limit (t = 0.5) is reached exactly at a step boundary.
        assert!(
            (v[1] - exact).abs() < tol,
            "limited t {t}: {} vs {exact}",
            v[1]
        );
        assert!(v[1] <= 1.0);
    }
    // Without anti-windup the state would have wound up to 2.001 by the switch and the
    // output would stay at 1 for another 0.5 s; here it falls within two steps.
    assert!(y[1002][1] < 1.0 - 1e-3);
}

#[test]
fn rate_limiter_slope() {
    // Step 0 -> 1 at t = 0 through a rate limit of +2/s up: y = min(2t, 1). Then the
    // input steps to -1 at t = 0.8 s, with falling -4/s. As Simulink's Rate Limiter the
    // block moves from its output at the previous step boundary by at most
    // rate * (t - t_prev), so the descent starts from t_prev = 0.8 - h:
    // y = max(1 - 4 (t - 0.8 + h), -1). Slopes exact at step boundaries: tolerance 1e-12.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["r"]
        [[block]]
        name = "u1"
        type = "step"
        value = 1.0
        [[block]]
        name = "u2"
        type = "step"
        time_s = 0.8
        value = -2.0
        [[block]]
        name = "u"
        type = "sum"
        inputs = ["u1", "u2"]
        [[block]]
        name = "r"
        type = "rate_limit"
        input = "u"
        rising = 2.0
        falling = -4.0
        "#,
        1e-3,
        1500,
    );
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let exact = if t < 0.8 - 1e-9 {
            (2.0 * t).min(1.0)
        } else {
            (1.0 - 4.0 * (t - 0.8 + 1e-3)).max(-1.0)
        };
        assert!((v[0] - exact).abs() < 1e-12, "t {t}: {} vs {exact}", v[0]);
    }
}

#[test]
fn dead_zone_and_saturation_are_exact() {
    // u = -2 + t over 4 s; dead zone [-0.5, 0.5]; saturation [-1, 0.7]. Static maps,
    // exact: tolerance 1e-12.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["u", "dz", "sat", "a"]
        [[block]]
        name = "u"
        type = "ramp"
        slope = 1.0
        initial = -2.0
        [[block]]
        name = "dz"
        type = "dead_zone"
        input = "u"
        lower = -0.5
        upper = 0.5
        [[block]]
        name = "sat"
        type = "saturation"
        input = "u"
        min = -1.0
        max = 0.7
        [[block]]
        name = "a"
        type = "abs"
        input = "u"
        "#,
        0.01,
        400,
    );
    for v in &y {
        let u = v[0];
        let dz = if u > 0.5 {
            u - 0.5
        } else if u < -0.5 {
            u + 0.5
        } else {
            0.0
        };
        assert!((v[1] - dz).abs() < 1e-12);
        assert!((v[2] - u.clamp(-1.0, 0.7)).abs() < 1e-12);
        assert!((v[3] - u.abs()).abs() < 1e-12);
    }
}

#[test]
fn hysteresis_and_backlash_loops() {
    // Input u = sin(2 pi t). Relay on at 0.5, off at -0.5 (on = 1, off = 0): at step
    // boundaries exactly the continuous relay sampled, since u is monotonic between
    // thresholds (tolerance 0: it is 0 or 1).
    // Backlash of width 0.4: the continuous play operator gives y = u - 0.2 while u
    // rises past y + 0.2, holds at peak - 0.2 after a peak until u = peak - 0.4, then
    // y = u + 0.2. Sampling misses the true peak by at most A (w h)^2 / 2 = 2e-5 for
    // h = 1 ms: tolerance 2e-5.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["u", "relay", "play"]
        [[block]]
        name = "u"
        type = "sine"
        amplitude = 1.0
        frequency_hz = 1.0
        [[block]]
        name = "relay"
        type = "hysteresis"
        input = "u"
        on_point = 0.5
        off_point = -0.5
        [[block]]
        name = "play"
        type = "backlash"
        input = "u"
        width = 0.4
        "#,
        1e-3,
        2500,
    );
    let mut on = false;
    let mut seen_on = false;
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let u = (2.0 * std::f64::consts::PI * t).sin();
        if u >= 0.5 {
            on = true;
        } else if u <= -0.5 {
            on = false;
        }
        seen_on |= on;
        assert_eq!(v[1], if on { 1.0 } else { 0.0 }, "relay t {t}");
        // Continuous play operator of a sine from y(0) = 0: first engagement at
        // u = 0.2 rising; cycle phase in [0, 1).
        let ph = t.fract();
        let play = if t < 0.25 {
            (u - 0.2).max(0.0)
        } else if ph < 0.25 {
            // rising from the trough: held at -1 + 0.2 until u = -0.6
            (u - 0.2).max(-0.8)
        } else if ph < 0.75 {
            (u + 0.2).min(0.8)
        } else {
            (u - 0.2).max(-0.8)
        };
        assert!(
            (v[2] - play).abs() < 2e-5,
            "backlash t {t}: {} vs {play}",
            v[2]
        );
    }
    assert!(seen_on);
}

#[test]
fn switch_minmax_product_lookup_schedule() {
    // Static blocks, exact to rounding (tolerance 1e-12). The schedule's gain against
    // dynamic pressure is K(q) = 1.0 up to 5250 Pa, linear to 0.32 at 15280 Pa (the
    // F-16 K_q schedule, fcs_and_modes.md 3.1), times the input 2.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["t", "sw", "mn", "mx", "pr", "lk", "lk2", "sch"]
        [[block]]
        name = "t"
        type = "clock"
        unit = "s"
        [[block]]
        name = "two"
        type = "constant"
        value = 2.0
        [[block]]
        name = "sw"
        type = "switch"
        inputs = ["two", "t", "t"]
        threshold = 0.5
        [[block]]
        name = "mn"
        type = "min"
        inputs = ["two", "t"]
        [[block]]
        name = "mx"
        type = "max"
        inputs = ["two", "t"]
        [[block]]
        name = "pr"
        type = "product"
        inputs = ["two", "t", "two"]
        ops = "**/"
        [[block]]
        name = "lk"
        type = "lookup"
        input = "t"
        breakpoints = [0.0, 1.0, 3.0]
        values = [0.0, 10.0, 0.0]
        [[block]]
        name = "lk2"
        type = "lookup_2d"
        inputs = ["t", "two"]
        breakpoints1 = [0.0, 4.0]
        breakpoints2 = [0.0, 4.0]
        values = [[0.0, 40.0], [4.0, 44.0]]
        [[block]]
        name = "q"
        type = "gain"
        input = "t"
        gain = 5000.0
        unit = "Pa"
        [[block]]
        name = "sch"
        type = "schedule"
        input = "two"
        by = "q"
        variable = "dynamic_pressure"
        breakpoints = [5250.0, 15280.0]
        gains = [1.0, 0.32]
        "#,
        0.01,
        400,
    );
    for v in &y {
        let t = v[0];
        assert!((v[1] - if t >= 0.5 { 2.0 } else { t }).abs() < 1e-12);
        assert!((v[2] - t.min(2.0)).abs() < 1e-12);
        assert!((v[3] - t.max(2.0)).abs() < 1e-12);
        assert!((v[4] - 2.0 * t / 2.0).abs() < 1e-12);
        let lk = if t <= 1.0 {
            10.0 * t
        } else if t <= 3.0 {
            10.0 - 5.0 * (t - 1.0)
        } else {
            0.0
        };
        assert!((v[5] - lk).abs() < 1e-12);
        // f(x1, x2) = x1 + 10 x2 on the grid: bilinear interpolation is exact.
        assert!((v[6] - (t + 20.0)).abs() < 1e-12);
        let q = 5000.0 * t;
        let k = if q <= 5250.0 {
            1.0
        } else if q >= 15280.0 {
            0.32
        } else {
            1.0 - 0.68 * (q - 5250.0) / 10030.0
        };
        assert!(
            (v[7] - 2.0 * k).abs() < 1e-12,
            "t {t}: {} vs {}",
            v[7],
            2.0 * k
        );
    }
}

#[test]
fn zero_order_hold_discrete_tf_and_buffer_delay() {
    // h = 10 ms. ZOH at 50 ms of u = t: output at step j is u at the last sample
    // instant (a multiple of 50 ms) at or before step j-1 (one base step of computation
    // delay, documented). Discrete TF b z/(z - a) at 10 ms, a = 0.8, b = 0.5, of a unit
    // step: y[n] = b (1 - a^{n+1})/(1 - a), seen at step n+1. Buffer delay of 30 ms at
    // 10 ms of u = t: output at step j is u(t_j - 0.03) (0 before). All exact to
    // rounding: tolerance 1e-12.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["zoh", "dtf", "buf"]
        [[block]]
        name = "t"
        type = "clock"
        [[block]]
        name = "one"
        type = "step"
        value = 1.0
        [[block]]
        name = "zoh"
        type = "zero_order_hold"
        input = "t"
        sample_period_s = 0.05
        [[block]]
        name = "dtf"
        type = "discrete_tf"
        input = "one"
        sample_period_s = 0.01
        num = [0.5, 0.0]
        den = [1.0, -0.8]
        [[block]]
        name = "buf"
        type = "delay"
        method = "buffer"
        input = "t"
        delay_s = 0.03
        sample_period_s = 0.01
        "#,
        0.01,
        200,
    );
    for (j, v) in y.iter().enumerate() {
        let zoh = if j == 0 {
            0.0
        } else {
            ((j - 1) / 5 * 5) as f64 * 0.01
        };
        assert!(
            (v[0] - zoh).abs() < 1e-12,
            "zoh step {j}: {} vs {zoh}",
            v[0]
        );
        let dtf = if j == 0 {
            0.0
        } else {
            0.5 * (1.0 - 0.8f64.powi(j as i32)) / 0.2
        };
        assert!(
            (v[1] - dtf).abs() < 1e-12,
            "dtf step {j}: {} vs {dtf}",
            v[1]
        );
        let buf = if j < 3 { 0.0 } else { (j - 3) as f64 * 0.01 };
        assert!(
            (v[2] - buf).abs() < 1e-12,
            "buffer step {j}: {} vs {buf}",
            v[2]
        );
    }
}

#[test]
fn pade_delay_matches_exp_at_low_frequency() {
    // Padé (3,3) of exp(-sT): all-pass (|G| = 1 to rounding), and the phase error
    // against -wT is (wT)^7 / (2^2 * 3!^2 ... ) small: for wT <= 0.5 the (n,n) Padé
    // phase error is below (wT)^(2n+1)/((2n)!(2n+1)!/(n!)^2) = 0.5^7/100800 = 7.8e-8
    // rad. Tolerance 1e-7 rad and 1e-12 in magnitude.
    let m = util::load(
        r#"
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = { "values[0]" = "u" }
        [[block]]
        name = "d"
        type = "delay"
        input = "u"
        delay_s = 0.01
        order = 3
        "#,
    )
    .unwrap();
    let freqs: Vec<f64> = (1..=8).map(|i| i as f64).collect();
    let g = m
        .frequency_response("u", "d", &Default::default(), &freqs)
        .unwrap();
    for (f, g) in freqs.iter().zip(g) {
        let wt = 2.0 * std::f64::consts::PI * f * 0.01;
        assert!((g.norm() - 1.0).abs() < 1e-12);
        assert!(
            (g.arg() + wt).abs() < 1e-7,
            "{f} Hz: {} vs {}",
            g.arg(),
            -wt
        );
    }
}

#[test]
fn steady_input_starts_in_equilibrium() {
    // A filter started with steady_input = its constant input stays at its DC gain
    // times that input (the state is the equilibrium x0 = -A^-1 B u0): lag (DC gain 1),
    // second order (gain 3), washout (DC gain 0). Exact to rounding: tolerance 1e-12.
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["a", "b", "c"]
        [[block]]
        name = "u"
        type = "constant"
        value = 2.0
        [[block]]
        name = "a"
        type = "lag"
        input = "u"
        tau_s = 0.1
        steady_input = 2.0
        [[block]]
        name = "b"
        type = "second_order"
        input = "u"
        wn_rad_s = 30.0
        zeta = 0.4
        gain = 3.0
        steady_input = 2.0
        [[block]]
        name = "c"
        type = "washout"
        input = "u"
        tau_s = 1.0
        steady_input = 2.0
        "#,
        1e-3,
        500,
    );
    for v in &y {
        assert!(
            (v[0] - 2.0).abs() < 1e-12 && (v[1] - 6.0).abs() < 1e-12 && v[2].abs() < 1e-12,
            "{v:?}"
        );
    }
}
