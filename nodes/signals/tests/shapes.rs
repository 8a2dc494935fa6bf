//! Each shape against its closed-form definition (sources named per test).
// Tests fail by panicking; the lints against panics are for code that reads config.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use signals::{random, Signal, SignalError};
use std::f64::consts::{PI, TAU};

fn sig(text: &str) -> Signal {
    let t: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(e) => panic!("test TOML does not parse: {e}"),
    };
    match Signal::from_table(&t) {
        Ok(s) => s,
        Err(e) => panic!("test signal rejected: {e}"),
    }
}

fn err(text: &str) -> SignalError {
    let t: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(e) => panic!("test TOML does not parse: {e}"),
    };
    match Signal::from_table(&t) {
        Ok(s) => panic!("accepted a bad signal: {s:?}"),
        Err(e) => e,
    }
}

// Tolerance for closed forms evaluated the same way: 1e-12 absolute on O(1) values
// (a few ulps of the trigonometric functions and of the products forming the argument).
const EPS: f64 = 1e-12;

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol,
        "{what}: got {a}, expected {b}, diff {}",
        (a - b).abs()
    );
}

#[test]
fn step_pulse_doublet_ramp_match_their_definitions() {
    // Definitions: a step of height A at t0 (Heaviside, right-continuous); a pulse of
    // width w; a doublet of total length d (+A then -A, each d/2); a ramp rising to A over d.
    let s = sig("shape = \"step\"\nstart_s = 2.0\namplitude = 3.0\noffset = 0.5");
    assert_eq!(s.value(1.999), 0.5);
    assert_eq!(s.value(2.0), 3.5);
    assert_eq!(s.value(100.0), 3.5);

    let p = sig("shape = \"pulse\"\nstart_s = 1.0\namplitude = -2.0\nduration_s = 0.5");
    assert_eq!(p.value(0.99), 0.0);
    assert_eq!(p.value(1.0), -2.0);
    assert_eq!(p.value(1.49), -2.0);
    assert_eq!(p.value(1.5), 0.0);

    let d = sig("shape = \"doublet\"\nstart_s = 1.0\namplitude = 0.1\nduration_s = 2.0");
    assert_eq!(d.value(0.5), 0.0);
    assert_eq!(d.value(1.0), 0.1);
    assert_eq!(d.value(1.99), 0.1);
    assert_eq!(d.value(2.0), -0.1);
    assert_eq!(d.value(2.99), -0.1);
    assert_eq!(d.value(3.0), 0.0);

    let r = sig("shape = \"ramp\"\nstart_s = 1.0\namplitude = 4.0\nduration_s = 2.0");
    assert_eq!(r.value(0.0), 0.0);
    close(r.value(1.5), 1.0, EPS, "ramp at 1/4");
    close(r.value(2.0), 2.0, EPS, "ramp at 1/2");
    assert_eq!(r.value(3.0), 4.0);
    assert_eq!(r.value(10.0), 4.0);
}

#[test]
fn edges_on_step_boundaries_switch_at_that_step() {
    // With t0 = 1 s and dt = 0.01 s, t0 + k dt in floating point falls one ulp below the
    // decimal 1 + k/100 for some k (k = 36: 1.3599999999999999 < 1.36): the edge tolerance
    // must make a step placed at that decimal switch exactly at step k in every case.
    let (t0, dt) = (1.0, 0.01);
    let mut below = 0;
    for k in 1u64..1000 {
        let edge: f64 = match format!("{}.{:02}", (100 + k) / 100, (100 + k) % 100).parse() {
            Ok(v) => v,
            Err(e) => panic!("{e}"),
        };
        let t = lockstep::scenario::stage_time(t0, dt, k, 0.0);
        if t < edge {
            below += 1;
        }
        let s = sig(&format!(
            "shape = \"step\"\nstart_s = {edge:?}\namplitude = 1.0"
        ));
        assert_eq!(s.value(t), 1.0, "step at {edge} s, step {k}");
        let before = lockstep::scenario::stage_time(t0, dt, k - 1, 0.5);
        assert_eq!(
            s.value(before),
            0.0,
            "step at {edge} s, step {} stage 2",
            k - 1
        );
    }
    // The case the tolerance is for does occur (else this test could not fail).
    assert!(below > 0);
}

#[test]
fn sine_and_sum_of_sines_match_their_definitions() {
    // y = A sin(2 pi f (t - t0) + phase), zero before t0 and after the window.
    let s = sig("shape = \"sine\"\nstart_s = 0.5\namplitude = 2.0\nfrequency_hz = 1.5\nphase_rad = 0.3\nduration_s = 4.0");
    assert_eq!(s.value(0.4), 0.0);
    for &t in &[0.5, 0.77, 1.0, 2.345, 4.4] {
        close(
            s.value(t),
            2.0 * (TAU * 1.5 * (t - 0.5) + 0.3).sin(),
            EPS,
            "sine",
        );
    }
    assert_eq!(s.value(4.5), 0.0);

    let m = sig("shape = \"sum_of_sines\"\namplitudes = [1.0, 0.5, 0.25]\nfrequencies_hz = [0.2, 1.1, 3.7]\nphases_rad = [0.0, 1.0, -2.0]");
    for &t in &[0.0, 0.3, 1.7, 9.9] {
        let e = (TAU * 0.2 * t).sin()
            + 0.5 * (TAU * 1.1 * t + 1.0).sin()
            + 0.25 * (TAU * 3.7 * t - 2.0).sin();
        close(m.value(t), e, EPS, "sum of sines");
    }
}

#[test]
fn chirps_match_their_closed_forms() {
    // Linear chirp: phi = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)).
    // Logarithmic chirp: phi = 2 pi f0 T / ln(f1/f0) ((f1/f0)^(tau/T) - 1).
    // (Both are the integral of 2 pi f(tau); e.g. scipy.signal.chirp's definitions.)
    let (f0, f1, d) = (0.1, 5.0, 20.0);
    let lin = sig("shape = \"chirp\"\namplitude = 1.5\nf0_hz = 0.1\nf1_hz = 5.0\nduration_s = 20.0\nstart_s = 1.0");
    let log = sig("shape = \"chirp\"\namplitude = 1.5\nf0_hz = 0.1\nf1_hz = 5.0\nduration_s = 20.0\nsweep = \"logarithmic\"\nstart_s = 1.0");
    let k: f64 = f1 / f0;
    for &tau in &[0.0, 0.01, 3.3, 10.0, 17.77, 20.0] {
        let t = 1.0 + tau;
        let pl = TAU * (f0 * tau + (f1 - f0) * tau * tau / (2.0 * d));
        let pg = TAU * f0 * d / k.ln() * (k.powf(tau / d) - 1.0);
        // Phases reach 2 pi * 51 rad: their rounding (~1e-14 rad) times A.
        close(lin.value(t), 1.5 * pl.sin(), 1e-11, "linear chirp");
        close(log.value(t), 1.5 * pg.sin(), 1e-11, "log chirp");
    }
    assert_eq!(lin.value(0.99), 0.0);
    assert_eq!(lin.value(21.01), 0.0);
}

/// The instantaneous frequency dphi/dtau / 2 pi by a central difference of the phase.
/// Error: h^2/6 |phi'''| / 2 pi; for these sweeps phi''' <= 2 pi f0 (ln k / T)^3 k (log) or
/// 0 (linear), so h = 1e-4 s gives truncation below 1e-9 Hz; rounding of the phase
/// (~1e-14 rad / 1e-4 s) adds ~1e-10 Hz. Tolerance 1e-8 Hz.
fn frequency(s: &Signal, tau: f64) -> f64 {
    let h = 1e-4;
    let p = |x: f64| s.chirp_phase_rad(x).unwrap_or(f64::NAN);
    (p(tau + h) - p(tau - h)) / (2.0 * h) / TAU
}

#[test]
fn chirp_instantaneous_frequency_at_start_and_end() {
    let lin =
        sig("shape = \"chirp\"\namplitude = 1.0\nf0_hz = 0.2\nf1_hz = 8.0\nduration_s = 30.0");
    close(frequency(&lin, 0.0), 0.2, 1e-8, "linear start");
    close(frequency(&lin, 30.0), 8.0, 1e-8, "linear end");
    close(
        frequency(&lin, 15.0),
        4.1,
        1e-8,
        "linear middle (arithmetic mean)",
    );
    close(
        lin.chirp_frequency_hz(30.0).unwrap_or(0.0),
        8.0,
        EPS,
        "stated end frequency",
    );

    let log = sig("shape = \"chirp\"\namplitude = 1.0\nf0_hz = 0.2\nf1_hz = 8.0\nduration_s = 30.0\nsweep = \"logarithmic\"");
    close(frequency(&log, 0.0), 0.2, 1e-8, "log start");
    close(frequency(&log, 30.0), 8.0, 1e-8, "log end");
    // Logarithmic sweep: the frequency ratio over equal times is constant, so the middle
    // is the geometric mean and each quarter multiplies by (f1/f0)^(1/4) = 40^(1/4).
    close(
        frequency(&log, 15.0),
        (0.2f64 * 8.0).sqrt(),
        1e-8,
        "log middle (geometric mean)",
    );
    let q = 40f64.powf(0.25);
    for i in 0..4 {
        let a = frequency(&log, 7.5 * i as f64);
        let b = frequency(&log, 7.5 * (i + 1) as f64);
        close(b / a, q, 1e-7, "log quarter ratio");
    }
    close(
        frequency(&log, 30.0) / frequency(&log, 0.0),
        40.0,
        1e-6,
        "log end/start ratio",
    );
}

#[test]
fn one_minus_cosine_gust_peak_and_duration() {
    // CS-25.341(a): U = U_ds/2 (1 - cos(pi s / H)) for 0 <= s <= 2H; in time at airspeed V
    // the gust lasts 2H/V and peaks at U_ds at its middle. Here U_ds = 10 m/s, H = 107 m
    // (CS-25's 350 ft maximum), V = 214 m/s: duration 1 s.
    let (u_ds, h, v) = (10.0, 107.0, 214.0);
    let d = 2.0 * h / v;
    let g = sig(&format!(
        "shape = \"one_minus_cosine\"\nstart_s = 2.0\namplitude = {u_ds:?}\nduration_s = {d:?}"
    ));
    assert_eq!(g.value(1.9), 0.0);
    assert_eq!(g.value(2.0), 0.0);
    close(g.value(2.0 + d / 2.0), u_ds, EPS, "peak at mid-duration");
    close(g.value(2.0 + d), 0.0, EPS, "back to zero at the end");
    assert_eq!(g.value(2.0 + d + 1e-3), 0.0);
    for &s in &[10.0, 53.5, 150.0] {
        let e = u_ds / 2.0 * (1.0 - (PI * s / h).cos());
        close(g.value(2.0 + s / v), e, EPS, "profile vs distance");
    }
    // The peak is the maximum over the gust (sampled at 1 ms).
    let max = (0..=1000)
        .map(|i| g.value(2.0 + d * i as f64 / 1000.0))
        .fold(f64::MIN, f64::max);
    close(max, u_ds, EPS, "maximum");
}

#[test]
fn schedule_interpolates_the_table() {
    // A pilot input table: linear between points, first value before, last after.
    let s = sig("shape = \"schedule\"\nstart_s = 1.0\ntimes_s = [0.0, 1.0, 3.0, 4.0]\nvalues = [0.0, 2.0, -2.0, -2.0]");
    assert_eq!(s.value(0.0), 0.0);
    close(s.value(1.5), 1.0, EPS, "first segment");
    assert_eq!(s.value(2.0), 2.0);
    close(s.value(3.0), 0.0, EPS, "second segment middle");
    close(s.value(3.5), -1.0, EPS, "second segment 3/4");
    assert_eq!(s.value(10.0), -2.0);
    let h = sig(
        "shape = \"schedule\"\ntimes_s = [0.0, 1.0]\nvalues = [3.0, 5.0]\ninterpolation = \"hold\"",
    );
    assert_eq!(h.value(0.99), 3.0);
    assert_eq!(h.value(1.0), 5.0);
}

#[test]
fn random_is_reproducible_and_order_independent() {
    let a = sig("shape = \"random\"\namplitude = 1.0\nseed = 42\nhold_s = 0.05");
    let b = sig("shape = \"random\"\namplitude = 1.0\nseed = 42\nhold_s = 0.05");
    let c = sig("shape = \"random\"\namplitude = 1.0\nseed = 43\nhold_s = 0.05");
    let (t0, dt, n) = (0.0, 0.01, 2000u64);
    let fwd: Vec<f64> = (0..n).map(|k| a.value_at_step(t0, dt, k, 0.5)).collect();
    let same: Vec<f64> = (0..n).map(|k| b.value_at_step(t0, dt, k, 0.5)).collect();
    let mut rev: Vec<f64> = (0..n)
        .rev()
        .map(|k| a.value_at_step(t0, dt, k, 0.5))
        .collect();
    rev.reverse();
    let other: Vec<f64> = (0..n).map(|k| c.value_at_step(t0, dt, k, 0.5)).collect();
    // Same seed: same bits; reverse evaluation order: same bits.
    assert!(fwd
        .iter()
        .zip(&same)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(fwd
        .iter()
        .zip(&rev)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    // Different seed: different samples (all 400 hold periods differ; equal doubles
    // from independent 53-bit draws have probability ~2^-53 each).
    let differ = fwd.iter().zip(&other).filter(|(x, y)| x != y).count();
    assert_eq!(differ, n as usize);
    // Held for hold_s = 5 steps: sample i covers steps 5i..5i+4, at every stage.
    for k in 0..n {
        let i = k / 5;
        let e = random::uniform(42, i);
        for &frac in &[0.0, 0.5, 1.0] {
            let kk = if frac == 1.0 && k % 5 == 4 {
                continue;
            } else {
                k
            };
            assert_eq!(a.value_at_step(t0, dt, kk, frac), e, "step {k} frac {frac}");
        }
    }
}

#[test]
fn random_mean_and_variance_are_within_statistical_bounds() {
    // N = 200000 independent samples. Uniform on [-A, A): mean 0, variance A^2/3,
    // Var(x^2) = A^4/5 - A^4/9 = 4 A^4 / 45. Normal(0, s): mean 0, variance s^2,
    // Var(x^2) = 2 s^4. Bounds: 5 standard errors (a false alarm once in ~1.7 million
    // seeds; the seeds here are fixed, so the test is deterministic).
    let n = 200_000u64;
    let nf = n as f64;
    let stats = |f: &dyn Fn(u64) -> f64| {
        let xs: Vec<f64> = (0..n).map(f).collect();
        let mean = xs.iter().sum::<f64>() / nf;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (nf - 1.0);
        // Lag-1 autocorrelation: 0 for independent samples, standard error 1/sqrt(N).
        let r1 = xs
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (nf - 1.0)
            / var;
        (mean, var, r1)
    };
    let a = 2.0;
    let u = sig("shape = \"random\"\namplitude = 2.0\nseed = 12345\nhold_s = 1.0");
    let (m, v, r1) = stats(&|i| u.value(i as f64 + 0.5));
    assert!(
        m.abs() < 5.0 * (a * a / 3.0 / nf).sqrt(),
        "uniform mean {m}"
    );
    assert!(
        (v - a * a / 3.0).abs() < 5.0 * (4.0 * a.powi(4) / 45.0 / nf).sqrt(),
        "uniform variance {v}"
    );
    assert!(r1.abs() < 5.0 / nf.sqrt(), "uniform lag-1 correlation {r1}");
    // Uniform samples stay in [-A, A).
    assert!((0..n).all(|i| {
        let x = u.value(i as f64 + 0.5);
        (-a..a).contains(&x)
    }));

    let s = 0.3;
    let g = sig("shape = \"random\"\namplitude = 0.3\nseed = 987654321\nhold_s = 1.0\ndistribution = \"gaussian\"");
    let (m, v, r1) = stats(&|i| g.value(i as f64 + 0.5));
    assert!(m.abs() < 5.0 * s / nf.sqrt(), "gaussian mean {m}");
    assert!(
        (v - s * s).abs() < 5.0 * (2.0f64).sqrt() * s * s / nf.sqrt(),
        "gaussian variance {v}"
    );
    assert!(
        r1.abs() < 5.0 / nf.sqrt(),
        "gaussian lag-1 correlation {r1}"
    );
}

#[test]
fn bad_signals_name_the_field() {
    let e = err("shape = \"wobble\"\namplitude = 1.0");
    assert_eq!(e.field, "shape");
    assert!(e.message.contains("unknown shape 'wobble'"), "{e}");
    assert!(e.message.contains("doublet"), "{e}");

    let e = err("shape = \"doublet\"\namplitude = 1.0\nduration_s = -1.0");
    assert_eq!(
        e.to_string(),
        "duration_s: must be a positive number of s, got -1"
    );

    let e = err("shape = \"doublet\"\namplitude = 1.0\nduration_s = 1.0\nf0_hz = 2.0");
    assert_eq!(e.field, "f0_hz");
    assert!(
        e.message.contains("unknown field for shape 'doublet'"),
        "{e}"
    );

    let e = err("shape = \"schedule\"\ntimes_s = [0.0, 2.0, 2.0]\nvalues = [0.0, 1.0, 2.0]");
    assert_eq!(
        e.to_string(),
        "times_s[2]: times must be strictly increasing, but 2 s follows 2 s"
    );

    let e = err("shape = \"schedule\"\ntimes_s = [0.0, 2.0]\nvalues = [0.0]");
    assert_eq!(e.field, "values");

    let e = err("shape = \"pulse\"\namplitude = 1.0");
    assert_eq!(e.to_string(), "duration_s: is required for shape 'pulse'");

    let e = err("shape = \"chirp\"\namplitude = 1.0\nf0_hz = 1.0\nf1_hz = 2.0\nduration_s = 1.0\nsweep = \"cubic\"");
    assert_eq!(e.field, "sweep");

    let e = err("shape = \"random\"\namplitude = 1.0\nseed = 1\nhold_s = 0.0");
    assert_eq!(e.field, "hold_s");

    let e = err("shape = \"step\"\namplitude = \"big\"");
    assert_eq!(
        e.to_string(),
        "amplitude: invalid type: string \"big\", expected f64"
    );
}
