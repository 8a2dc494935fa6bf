//! The F-16 control laws of configs/aircraft/f16/fcs/ against the numbers of
//! shared/reference/f16/fcs_and_modes.md.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use fcs::FcsModule;
use std::path::PathBuf;

fn f16() -> FcsModule {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/aircraft/f16/fcs/f16_fcs.toml");
    FcsModule::load(&p, &Default::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn f16_law_loads() {
    let m = f16();
    assert!(m.slot("roll/fp").is_some());
    assert!(m.slot("pitch.dh").is_some());
}

/// Magnitude and phase (deg) of the path at `f` Hz.
fn bode(m: &FcsModule, from: &str, to: &str, op: &[(&str, f64)], f: f64) -> (f64, f64) {
    let op: std::collections::BTreeMap<String, f64> =
        op.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    let g = m
        .frequency_response(from, to, &op, &[f])
        .unwrap_or_else(|e| panic!("{e}"))[0];
    (g.norm(), g.arg().to_degrees())
}

#[test]
fn element_responses_match_the_loop_budget_table() {
    // fcs_and_modes.md 2.4, "frequency response of the feedback-path elements", given
    // to 3 decimals in magnitude and 0.1 deg in phase: tolerance half a unit of the
    // last digit (5e-4, 0.05 deg). Each row is a path through the F-16 diagram:
    // sensor = rate gyro, actuator = right flaperon servo (limits inactive: linear
    // region), F_p = R5, prefilter = R3.
    let m = f16();
    let freqs = [3.25, 3.9, 6.4, 11.0];
    // (from, to, [(|G|, phase deg) at each frequency])
    type Row<'a> = (&'a str, &'a str, [(f64, f64); 4]);
    let rows: [Row; 4] = [
        (
            "p",
            "gyro_p",
            [
                (0.926, -22.2),
                (0.898, -26.1),
                (0.779, -38.8),
                (0.586, -54.1),
            ],
        ),
        (
            "roll.da_cmd",
            "roll/act_right.pos",
            [
                (0.703, -45.3),
                (0.636, -50.5),
                (0.449, -63.3),
                (0.281, -73.7),
            ],
        ),
        (
            "p_deg",
            "roll/fp",
            [(0.792, 0.2), (0.702, 2.7), (0.447, 57.6), (2.335, 87.2)],
        ),
        (
            "p_cmd_deg",
            "roll/cmd_f",
            [
                (0.440, -63.9),
                (0.378, -67.8),
                (0.241, -76.0),
                (0.143, -81.8),
            ],
        ),
    ];
    let mut worst = (0.0f64, 0.0f64);
    for (from, to, want) in rows {
        for (f, (mag, ph)) in freqs.iter().zip(want) {
            let (gm, gp) = bode(&m, from, to, &[], *f);
            assert!(
                (gm - mag).abs() <= 5e-4,
                "{from}->{to} at {f} Hz: |G| {gm} vs {mag}"
            );
            assert!(
                (gp - ph).abs() <= 0.05,
                "{from}->{to} at {f} Hz: phase {gp} vs {ph}"
            );
            worst = (worst.0.max((gm - mag).abs()), worst.1.max((gp - ph).abs()));
        }
    }
    eprintln!(
        "table 2.4 elements: max |G| error {:e}, max phase error {:e} deg",
        worst.0, worst.1
    );
}

/// A single-axis rigid roll loop around the F-16 roll law (fcs_and_modes.md 2.4):
/// p = -L_da / (s - L_p) * da_rad with L_p = -4.78 1/s, L_da = 111 1/s^2 per rad
/// (positive aileron rolls left, Stevens & Lewis), rate gyro 50/(s+50), K_p = 0.12,
/// the flaperon actuators. `m` is the plant input, a copy of da_rad, so that the loop
/// can be opened there.
fn roll_loop() -> (FcsModule, PathBuf) {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = format!(
        r#"
        include = ["{lib}", "{roll}"]
        [params]
        use_fp = 0.0
        use_servo = 0.0
        servo_wn = 52.0
        servo_zeta = 0.7
        lda = 111.0
        cmd = 10.0
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["p", "roll.da", "p_cmd_deg"]
        [[block]]
        name = "p_cmd_deg"
        type = "step"
        value = "cmd"
        unit = "deg/s"
        [[block]]
        name = "qbar"
        type = "constant"
        value = 38440.0
        unit = "Pa"
        [[block]]
        name = "zero"
        type = "constant"
        value = 0.0
        unit = "rad/s"
        [[block]]
        name = "gyro"
        type = "rate_gyro"
        inputs = {{ rigid = "p", elastic = "zero" }}
        [[block]]
        name = "p_deg"
        type = "gain"
        input = "gyro"
        gain = 57.29577951308232
        unit = "deg/s"
        [[block]]
        name = "roll"
        type = "f16_roll"
        inputs = {{ p_cmd = "p_cmd_deg", p_meas = "p_deg", qbar = "qbar" }}
        params = {{ use_fp = "use_fp", use_servo = "use_servo", servo_wn_rad_s = "servo_wn", servo_zeta = "servo_zeta" }}
        [[block]]
        name = "da_rad"
        type = "gain"
        input = "roll.da"
        gain = 0.017453292519943295
        unit = "rad"
        [[block]]
        name = "m"
        type = "gain"
        input = "da_rad"
        gain = 1.0
        [[block]]
        name = "p"
        type = "transfer_function"
        input = "m"
        num = ["-lda"]
        den = [1.0, 4.78]
        unit = "rad/s"
        "#,
        lib = root.join("configs/fcs/library.toml").display(),
        roll = root.join("configs/aircraft/f16/fcs/roll.toml").display(),
    );
    let dir = std::env::temp_dir().join(format!("fcs-f16-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("roll_loop.toml");
    std::fs::write(&path, text).unwrap();
    let m = FcsModule::load(&path, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    (m, path)
}

/// The loop transfer L = -(da_rad / m) with the loop opened at m, at `f` Hz.
fn loop_gain(m: &FcsModule, f: f64) -> nalgebra::Complex<f64> {
    let op = [("qbar".to_string(), 38440.0)].into_iter().collect();
    -m.frequency_response("m", "da_rad", &op, &[f])
        .unwrap_or_else(|e| panic!("{e}"))[0]
}

/// The frequency (Hz) in [lo, hi] where the loop's phase crosses -180 deg (L negative
/// real), by bisection on Im L, and |L| there.
fn crossing(m: &FcsModule, mut lo: f64, mut hi: f64) -> (f64, f64) {
    assert!(loop_gain(m, lo).im.signum() != loop_gain(m, hi).im.signum());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if loop_gain(m, mid).im.signum() == loop_gain(m, lo).im.signum() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let l = loop_gain(m, lo);
    assert!(l.re < 0.0);
    (lo, l.norm())
}

#[test]
fn roll_loop_phase_crossover_matches_the_loop_budget() {
    // fcs_and_modes.md 2.4 (D), the -180 deg crossing of the rigid roll loop and |L|
    // there, for each loop content. The table's crossings were evidently read off a
    // 0.01 Hz grid (the exact crossings of its own formula are 3.354 Hz for "servo +
    // F_p" and 3.703 Hz for "servo 70", listed as 3.36 and 3.71), so the tolerance is
    // one grid step, 0.01 Hz (0.1 Hz for 16.7, given to 0.1), and in |L| the change of
    // |L| over one step near the crossing, 0.002. Each crossing is searched in
    // [lo, 2 lo] (the last number of the row), which holds only it.
    let (_, path) = roll_loop();
    // (parameters set, crossing Hz, its tolerance, |L|, search from Hz)
    type Row<'a> = (&'a [(&'a str, f64)], f64, f64, f64, f64);
    let rows: [Row; 6] = [
        (&[], 5.84, 0.01, 0.140, 4.0),                   // sensor + actuator
        (&[("use_fp", 1.0)], 16.7, 0.1, 0.041, 12.0),    // + F_p
        (&[("use_servo", 1.0)], 3.34, 0.01, 0.392, 2.0), // + servo 52, 0.7
        (
            &[("use_servo", 1.0), ("use_fp", 1.0)],
            3.36,
            0.01,
            0.302,
            2.0,
        ), // + servo + F_p
        (
            &[("use_servo", 1.0), ("servo_wn", 70.0)],
            3.71,
            0.01,
            0.332,
            2.0,
        ), // + servo 70, 0.7
        (
            &[("use_servo", 1.0), ("servo_wn", 80.0), ("servo_zeta", 0.5)],
            4.18,
            0.01,
            0.284,
            3.0,
        ), // + servo 80, 0.5
    ];
    for (set, f_ref, f_tol, l_ref, lo) in rows {
        let set = set.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        let m = FcsModule::load(&path, &set).unwrap_or_else(|e| panic!("{e}"));
        let (f, l) = crossing(&m, lo, 2.0 * lo);
        eprintln!("{set:?}: -180 deg at {f:.4} Hz, |L| = {l:.4} (reference {f_ref} Hz, {l_ref})");
        assert!(
            (f - f_ref).abs() <= f_tol,
            "{set:?}: crossing at {f} Hz, reference {f_ref}"
        );
        assert!(
            (l - l_ref).abs() <= 2e-3,
            "{set:?}: |L| = {l}, reference {l_ref}"
        );
    }
}

#[test]
fn closed_loop_roll_rate_step_follows_the_linear_model() {
    // A 10 deg/s roll-rate command step, flown through the lockstep's RK4 stages at
    // h = 1 ms for 3 s, against the exact step response of the loop's linear model
    // (path p_cmd_deg -> p, discretized exactly with the matrix exponential). The
    // command is small enough that no limit is reached (max |da| and rate checked),
    // so the only difference is RK4's: bound N |lambda_max h|^5 / 120 times the
    // steady rate. Steady state and 10-90 % rise time must agree (rise time to one
    // step, 1 ms).
    let (m, _) = roll_loop();
    let ss = m
        .path_state_space(
            "p_cmd_deg",
            "p",
            &[("qbar".to_string(), 38440.0)].into_iter().collect(),
        )
        .unwrap();
    let n = ss.states();
    let h = 1e-3;
    let steps = 3000usize;
    // Exact discretization of x' = A x + B u for constant u: exp([[A, B], [0, 0]] h).
    let mut aug = nalgebra::DMatrix::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&ss.a);
    aug.view_mut((0, n), (n, 1)).copy_from(&ss.b);
    let e = (aug * h).exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gam = e.view((0, n), (n, 1)).into_owned();
    let mut x = nalgebra::DVector::zeros(n);
    let mut lin = Vec::with_capacity(steps + 1);
    for _ in 0..=steps {
        lin.push((&ss.c * &x)[(0, 0)] + ss.d[(0, 0)] * 10.0);
        x = &phi * &x + &gam * 10.0;
    }
    let lam =
        ss.a.complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
    let p_ss = *lin.last().unwrap();
    let tol = steps as f64 * (lam * h).powi(5) / 120.0 * p_ss.abs();

    let sim = {
        use lockstep::{Participant, Progress};
        let mut p = Participant::new("roll", Box::new(m), 0.0, h, steps as u64).unwrap();
        let mut out = Vec::new();
        assert_eq!(p.advance(&mut out).unwrap(), Progress::Finished);
        out.iter()
            .filter(|o| o.stage == 1)
            .map(|o| match &o.payload {
                msgs::Payload::FcsSignals(s) => (s.values[0], s.values[1]),
                _ => unreachable!(),
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(sim.len(), steps + 1);
    let mut max_err: f64 = 0.0;
    for (k, ((p, da), l)) in sim.iter().zip(&lin).enumerate() {
        max_err = max_err.max((p - l).abs());
        assert!(
            (p - l).abs() <= tol,
            "t {} s: p {p} vs linear {l} (tol {tol})",
            k as f64 * h
        );
        assert!(da.abs() < 21.5);
    }
    let rise = |y: &[f64]| {
        let t10 = y.iter().position(|&v| v.abs() >= 0.1 * p_ss.abs()).unwrap();
        let t90 = y.iter().position(|&v| v.abs() >= 0.9 * p_ss.abs()).unwrap();
        (t90 - t10) as f64 * h
    };
    let sim_p: Vec<f64> = sim.iter().map(|s| s.0).collect();
    assert!((rise(&sim_p) - rise(&lin)).abs() <= h);
    // The steady rate of this proportional law: p_ss/p_cmd = L0/(1 + L0) with
    // L0 = K_p L_da / |L_p| = 0.12 * 111 / 4.78 = 2.787 (2.4), i.e. 0.736.
    let l0 = 0.12 * 111.0 / 4.78;
    let want = 10.0f64.to_radians() * l0 / (1.0 + l0);
    assert!(
        (sim_p[steps] - want).abs() < 1e-3 * want.abs(),
        "p_ss {} vs {want}",
        sim_p[steps]
    );
    eprintln!(
        "max |p - linear| = {max_err:e} rad/s (tol {tol:e}), rise {} s",
        rise(&sim_p)
    );
}

#[test]
fn pitch_gain_schedules_at_15000_ft() {
    // fcs_and_modes.md 3.1 (D): at 15,000 ft K_q = 0.32 at both Mach numbers,
    // K_n = 0.527 at M 0.98 (qbar 38.44 kPa) and 0.637 at M 0.90 (32.42 kPa). The path
    // e0 -> e carries 1.5 K_n, and q_wo -> kq_q carries K_q. Given to 3 digits:
    // tolerance 5e-4.
    let m = f16();
    for (qbar, kn) in [(38440.0, 0.527), (32420.0, 0.637)] {
        let (g, ph) = bode(&m, "pitch/e0", "pitch/e", &[("qbar", qbar)], 1.0);
        assert!(
            (g / 1.5 - kn).abs() <= 5e-4 && ph.abs() < 1e-12,
            "K_n at {qbar} Pa: {}",
            g / 1.5
        );
        let (g, _) = bode(&m, "pitch/q_wo", "pitch/kq_q", &[("qbar", qbar)], 1.0);
        assert!((g - 0.32).abs() <= 5e-4, "K_q at {qbar} Pa: {g}");
    }
}

#[test]
fn axis_signs_follow_stevens_and_lewis() {
    // Stevens & Lewis (msgs::ControlInputs): elevator TE down positive (nose down),
    // aileron positive rolls left, rudder positive yaws left. So at low frequency a pull
    // (nz_cmd > 0) must give a negative elevator command, a roll-rate command to the
    // right a negative aileron, a nose-right yaw rate a positive rudder (damping), and
    // a right roll rate sensed in roll a positive aileron (feedback). Checked as the
    // sign of the real part of each path's response at 0.1 Hz, within the bandwidth.
    let m = f16();
    let op = [("qbar", 38440.0)];
    let re = |from: &str, to: &str| {
        let (g, ph) = bode(&m, from, to, &op, 0.1);
        g * ph.to_radians().cos()
    };
    assert!(re("nz_cmd", "pitch.dh_cmd") < 0.0);
    assert!(re("p_cmd", "roll.da_cmd") < 0.0);
    assert!(re("p", "roll.da_cmd") > 0.0);
    assert!(re("r", "yaw.dr_cmd") > 0.0);
}

/// Peak |p - p_end_mean| in the window [t0, t1) of a simulated p(t).
fn envelope(p: &[f64], h: f64, t0: f64, t1: f64) -> f64 {
    let (a, b) = ((t0 / h) as usize, (t1 / h) as usize);
    let mean = p[a..b].iter().sum::<f64>() / (b - a) as f64;
    p[a..b].iter().map(|v| (v - mean).abs()).fold(0.0, f64::max)
}

#[test]
fn roll_loop_neutral_stability_in_the_time_domain() {
    // fcs_and_modes.md 2.4 (D): with the command servo (52 rad/s, 0.7) the rigid roll
    // loop is neutrally stable when C_l_delta (here L_da) is multiplied by 2.6, at the
    // -180 deg crossing, 3.34 Hz. The factor is given to 2 digits (+-0.05, 2 %): flown
    // in the time domain through the RK4 stages at h = 1 ms, the loop with 0.95 x 2.6
    // must decay and with 1.05 x 2.6 grow (oscillation envelope over [2, 3) s vs
    // [3, 4) s), and the growing oscillation's period must be that of 3.34 Hz to within
    // the shift of the closed-loop poles off the crossing (checked to 0.1 Hz). A small
    // command (0.01 deg/s) keeps every limit inactive.
    let h = 1e-3;
    let steps = 4000u64;
    let (_, path) = roll_loop();
    let fly = |factor: f64| -> Vec<f64> {
        let set = [("use_servo", 1.0), ("lda", 111.0 * factor), ("cmd", 0.01)]
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect();
        let m = FcsModule::load(&path, &set).unwrap_or_else(|e| panic!("{e}"));
        let mut p = lockstep::Participant::new("roll", Box::new(m), 0.0, h, steps).unwrap();
        let mut out = Vec::new();
        assert_eq!(p.advance(&mut out).unwrap(), lockstep::Progress::Finished);
        out.iter()
            .filter(|o| o.stage == 1)
            .map(|o| match &o.payload {
                msgs::Payload::FcsSignals(s) => s.values[0],
                _ => unreachable!(),
            })
            .collect()
    };
    let stable = fly(0.95 * 2.6);
    let unstable = fly(1.05 * 2.6);
    let (s1, s2) = (
        envelope(&stable, h, 2.0, 3.0),
        envelope(&stable, h, 3.0, 4.0),
    );
    let (u1, u2) = (
        envelope(&unstable, h, 2.0, 3.0),
        envelope(&unstable, h, 3.0, 4.0),
    );
    eprintln!("envelopes: 0.95 x 2.6: {s1:e} -> {s2:e}; 1.05 x 2.6: {u1:e} -> {u2:e}");
    assert!(s2 < s1, "0.95 x 2.6 should decay");
    assert!(u2 > u1, "1.05 x 2.6 should grow");
    // Frequency from the upward zero crossings of p - mean over [2, 4) s.
    let w = &unstable[2000..4000];
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    let ups: Vec<usize> = (1..w.len())
        .filter(|&i| w[i - 1] < mean && w[i] >= mean)
        .collect();
    let f = (ups.len() - 1) as f64 / ((ups[ups.len() - 1] - ups[0]) as f64 * h);
    eprintln!("oscillation at {f:.3} Hz");
    assert!((f - 3.34).abs() < 0.1, "oscillation at {f} Hz");
}
