//! The turbulence source against outside numbers: intensities and scale lengths against
//! MIL-F-8785C (Fig. 7 as tabulated in JSBSim's FGWinds.cpp `POE_Table`; 3.7.2.1-3.7.2.3
//! low-altitude formulas), and a long run's Welch spectra against the standard's
//! analytic spectra.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use signals::turbulence::{
    intensity, spectrum, Axes, Intensity, Model, Turbulence, TurbulenceSpec, FT_TO_M,
};
use std::f64::consts::PI;

fn spec(extra: &str) -> TurbulenceSpec {
    let t: toml::Table = toml::from_str(extra).unwrap();
    TurbulenceSpec::from_params(&t).unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs()
}

#[test]
fn intensities_and_scale_lengths_are_the_standards() {
    let kt = 1852.0 / 3600.0;
    // MIL-F-8785C Fig. 7 points (ft/s): moderate (1e-3) at 15000 ft 8.0; severe (1e-5) at
    // 25000 ft 20.0; light (1e-2) at 7500 ft 6.7; 1e-4 at 10000 ft between the 7500 ft
    // (15.1) and 15000 ft (11.6) points: 15.1 - 3.5/3 = 13.9333.
    let cases = [
        (2, 7500.0, 6.7),
        (3, 15000.0, 8.0),
        (5, 25000.0, 20.0),
        (4, 10000.0, 15.1 - 3.5 / 3.0),
    ];
    for (row, h_ft, sigma_ft_s) in cases {
        for (model, l_ft) in [(Model::Dryden, 1750.0), (Model::VonKarman, 2500.0)] {
            let i = intensity(model, h_ft * FT_TO_M, row, 0.0);
            for k in 0..3 {
                assert!(close(i.sigma_m_s[k], sigma_ft_s * FT_TO_M, 1e-12), "{i:?}");
                // MIL-F-8785C 3.7.2.1: 1750 ft (Dryden), 2500 ft (von Karman) above 2000 ft.
                assert!(close(i.scale_m[k], l_ft * FT_TO_M, 1e-12), "{i:?}");
            }
        }
    }
    // Low altitude, 500 ft, moderate (W20 = 30 kt): sigma_w = 0.1 W20 = 3 kt,
    // sigma_u = sigma_v = sigma_w / (0.177 + 0.000823*500)^0.4 = sigma_w / 0.808906,
    // L_w = 500 ft, L_u = L_v = 500 / 0.5885^1.2 = 944.657 ft (hand values).
    let i = intensity(Model::Dryden, 500.0 * FT_TO_M, 3, 30.0 * kt);
    assert!(close(i.sigma_m_s[2], 3.0 * kt, 1e-12));
    assert!(close(i.sigma_m_s[0], 3.0 * kt / 0.808906, 1e-5), "{i:?}");
    assert!(close(i.sigma_m_s[1], i.sigma_m_s[0], 1e-15));
    assert!(close(i.scale_m[2], 500.0 * FT_TO_M, 1e-12));
    assert!(close(i.scale_m[0], 944.657 * FT_TO_M, 1e-5), "{i:?}");
    // 1500 ft, moderate, Dryden: halfway between 1000 ft (L = 1000 ft, sigma = 3 kt =
    // 5.0634 ft/s) and 2000 ft (L = 1750 ft, Fig. 7 at 2000 ft: 9.6 + 0.125*1.0 = 9.725).
    let i = intensity(Model::Dryden, 1500.0 * FT_TO_M, 3, 30.0 * kt);
    let s_mid = 0.5 * (3.0 * kt / FT_TO_M + 9.725) * FT_TO_M;
    for k in 0..3 {
        assert!(close(i.sigma_m_s[k], s_mid, 1e-12), "{i:?}");
        assert!(close(i.scale_m[k], 1375.0 * FT_TO_M, 1e-12), "{i:?}");
    }
    // The config names: moderate is Fig. 7's 1e-3 and W20 = 30 kt.
    let s = spec("model = 'dryden'\nseed = 1\naltitude_m = 152.4\nairspeed_m_s = 100.0\nintensity = 'moderate'");
    assert_eq!(s.poe_row, 3);
    assert!(close(s.wind_speed_20ft_m_s, 30.0 * kt, 1e-15));
}

#[test]
fn config_errors_name_the_field() {
    let err = |src: &str| {
        let t: toml::Table = toml::from_str(src).unwrap();
        TurbulenceSpec::from_params(&t).unwrap_err().to_string()
    };
    let base = "seed = 1\naltitude_m = 3000.0\nairspeed_m_s = 150.0\n";
    let e = err(&format!("{base}model = 'kolmogorov'\nintensity = 'light'"));
    assert!(
        e.starts_with("params.model: unknown model 'kolmogorov'"),
        "{e}"
    );
    let e = err(&format!("{base}model = 'dryden'"));
    assert!(e.starts_with("params.intensity: is required"), "{e}");
    let e = err(&format!(
        "{base}model = 'dryden'\nprobability_of_exceedance = 0.003"
    ));
    assert!(
        e.starts_with("params.probability_of_exceedance: must be one of"),
        "{e}"
    );
    let e = err("model = 'dryden'\nseed = 1\naltitude_m = 100.0\nairspeed_m_s = 150.0\nprobability_of_exceedance = 1e-4");
    assert!(
        e.starts_with("params.wind_speed_20ft_m_s: is required below 2000 ft"),
        "{e}"
    );
    let e = err(&format!(
        "{base}model = 'dryden'\nintensity = 'light'\naxes = 'wind'"
    ));
    assert!(e.starts_with("params.axes: unknown axes 'wind'"), "{e}");
    let e = err(&format!(
        "{base}model = 'dryden'\nintensity = 'light'\nwingspan_m = -1.0"
    ));
    assert!(
        e.starts_with("params.wingspan_m: must be a positive number of m"),
        "{e}"
    );
    let e = err(&format!(
        "{base}model = 'dryden'\nintensity = 'light'\nsigma = 1.0"
    ));
    assert!(e.starts_with("params: unknown field `sigma`"), "{e}");
}

#[test]
fn a_pure_function_of_seed_and_sample_in_any_order() {
    let src = "model = 'von_karman'\nseed = 42\naltitude_m = 3048.0\nairspeed_m_s = 150.0\nwingspan_m = 9.144\nintensity = 'severe'\nsample_s = 0.01";
    let a = Turbulence::new(spec(src));
    let b = Turbulence::new(spec(src));
    let forward: Vec<[f64; 6]> = (0..5000).map(|n| a.sample(0.01, n)).collect();
    // Backwards, and jumping across blocks, on a fresh instance: the same bits.
    for n in (0..5000).rev().step_by(7) {
        assert_eq!(b.sample(0.01, n), forward[n as usize], "sample {n}");
    }
    let c = Turbulence::new(spec(&src.replace("seed = 42", "seed = 43")));
    assert_ne!(c.sample(0.01, 10), forward[10]);
    // Between samples: the straight line, its slope the rate; zero before start.
    let (v, r) = a.at(0.01, 0.1025);
    for k in 0..6 {
        let (y0, y1) = (forward[10][k], forward[11][k]);
        assert!((v[k] - (y0 + 0.25 * (y1 - y0))).abs() <= 1e-12 * y0.abs().max(1.0));
        assert!((r[k] - (y1 - y0) / 0.01).abs() <= 1e-9 * r[k].abs().max(1.0));
    }
    assert_eq!(
        a.at(0.01, 0.3).0,
        forward[30],
        "on a sample: the sample itself"
    );
    // On a sample, stage 4 (a step's end) takes the slope before it, the others after.
    let (v_end, r_end) = a.at_end(0.01, 0.3);
    assert_eq!(v_end, forward[30]);
    assert_eq!(r_end[2], (forward[30][2] - forward[29][2]) / 0.01);
    assert_eq!(
        a.at(0.01, 0.3).1[2],
        (forward[31][2] - forward[30][2]) / 0.01
    );
    let late = Turbulence::new(spec(&format!("{src}\nstart_s = 1.0")));
    assert_eq!(late.at(0.01, 0.5), ([0.0; 6], [0.0; 6]));
    // The message: body axes by default, rotation as the air's angular velocity.
    let g = a.message(0.3, 0.01, 1);
    assert_eq!(
        g.wind_body_m_s,
        [forward[30][0], forward[30][1], forward[30][2]]
    );
    assert_eq!(g.wind_ned_m_s, [0.0; 3]);
    assert_eq!(
        g.rotation_body_rad_s,
        [forward[30][3], -forward[30][4], -forward[30][5]]
    );
    let ned = Turbulence::new(spec(&format!("{src}\naxes = 'ned'")));
    assert_eq!(ned.spec.axes, Axes::Ned);
    let g = ned.message(0.3, 0.01, 1);
    assert_eq!(
        g.wind_ned_m_s,
        [forward[30][0], forward[30][1], forward[30][2]]
    );
    assert_eq!(g.wind_body_m_s, [0.0; 3]);
}

/// The sampled filters' stationary variances, at sample intervals from 1 ms to 0.1 s,
/// against the integrals of the standard's spectra (deterministic: no run). Dryden's
/// linear components: sigma^2 to 1e-9; p: the closed form of the integral of Phi_p,
/// sigma_w^2 0.8 (pi/(4b))^(1/3) pi^2 / (8 b L_w^(2/3)); q, r: the integral of Phi_q,
/// Phi_r on a log grid (midpoint rule, 1e-4).
#[test]
fn sampled_filters_keep_the_standards_variances_at_any_interval() {
    let src = "model = 'dryden'\nseed = 3\naltitude_m = 150.0\nairspeed_m_s = 80.0\nwingspan_m = 11.0\nintensity = 'severe'";
    let t = Turbulence::new(spec(src));
    let i = t.spec.intensity;
    let (v, b) = (80.0, 11.0);
    let integral = |c: usize| -> f64 {
        let (lo, hi, n) = ((1e-6f64).ln(), (1e5f64).ln(), 400_000);
        let h = (hi - lo) / n as f64;
        (0..n)
            .map(|k| {
                let w = (lo + (k as f64 + 0.5) * h).exp();
                spectrum(Model::Dryden, &i, v, b, c, w) * w * h
            })
            .sum()
    };
    let (sw, lw) = (i.sigma_m_s[2], i.scale_m[2]);
    let var_p =
        sw * sw * 0.8 * (PI / (4.0 * b)).powf(1.0 / 3.0) * PI * PI / (8.0 * b * lw.powf(2.0 / 3.0));
    assert!(
        close(integral(3), var_p, 1e-4),
        "{} vs {var_p}",
        integral(3)
    );
    let (var_q, var_r) = (integral(4), integral(5));
    for ts in [0.001, 0.005, 0.01, 0.1] {
        let var = t.stationary_variances(ts);
        for (k, sk) in i.sigma_m_s.iter().enumerate() {
            let s2 = sk * sk;
            assert!(
                close(var[k], s2, 1e-9),
                "T {ts}: component {k}: {} vs {s2}",
                var[k]
            );
        }
        assert!(
            close(var[3], var_p, 1e-9),
            "T {ts}: p: {} vs {var_p}",
            var[3]
        );
        assert!(
            close(var[4], var_q, 1e-4),
            "T {ts}: q: {} vs {var_q}",
            var[4]
        );
        assert!(
            close(var[5], var_r, 1e-4),
            "T {ts}: r: {} vs {var_r}",
            var[5]
        );
    }
}

// ---------------------------------------------------------------------------------
// Welch

fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (s, c) = (ang * k as f64).sin_cos();
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * c - im[b] * s;
                let ti = re[b] * s + im[b] * c;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len <<= 1;
    }
}

/// One-sided Welch estimate (Hann, 50 % overlap, segment mean removed), units^2/Hz, at
/// bins 0..n/2 of frequency k fs/n; and the number of segments.
fn welch(x: &[f64], n: usize, fs: f64) -> (Vec<f64>, usize) {
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect();
    let u: f64 = w.iter().map(|v| v * v).sum();
    let mut g = vec![0.0; n / 2 + 1];
    let mut k = 0;
    let mut start = 0;
    while start + n <= x.len() {
        let seg = &x[start..start + n];
        let mean = seg.iter().sum::<f64>() / n as f64;
        let mut re: Vec<f64> = seg.iter().zip(&w).map(|(v, w)| (v - mean) * w).collect();
        let mut im = vec![0.0; n];
        fft(&mut re, &mut im);
        for (b, gb) in g.iter_mut().enumerate() {
            let p = (re[b] * re[b] + im[b] * im[b]) / (fs * u);
            *gb += if b == 0 || b == n / 2 { p } else { 2.0 * p };
        }
        k += 1;
        start += n / 2;
    }
    for gb in g.iter_mut() {
        *gb /= k as f64;
    }
    (g, k)
}

/// The sampled sequence's one-sided spectrum, units^2/Hz: the continuous one
/// (`2 pi Phi(2 pi f)`) folded at the sampling rate (aliases to 200 fs).
fn analytic_sampled(model: Model, i: &Intensity, v: f64, b: f64, c: usize, f: f64, fs: f64) -> f64 {
    let g = |f: f64| 2.0 * PI * spectrum(model, i, v, b, c, 2.0 * PI * f.abs());
    let mut s = g(f);
    for k in 1..=200 {
        let k = k as f64;
        s += g(f + k * fs) + g(f - k * fs);
    }
    s
}

/// The check of one model: every component's band means of the estimate against the
/// standard's, within 4 standard deviations of the estimator plus `model_error`
/// (the rational approximation's), in the bands where the standard's form applies.
fn check_spectra(model: Model, model_error: f64, x_max: f64) {
    let (v, b, t) = (150.0, 9.144, 0.01);
    let src = format!(
        "model = '{}'\nseed = 2026\naltitude_m = 3048.0\nairspeed_m_s = {v}\nwingspan_m = {b}\nintensity = 'moderate'",
        match model {
            Model::Dryden => "dryden",
            Model::VonKarman => "von_karman",
        }
    );
    let turb = Turbulence::new(spec(&src));
    let i = turb.spec.intensity;
    let n_seg = 1 << 14;
    let k_seg = 96;
    let total = (k_seg + 1) * n_seg / 2;
    let mut x: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(total)).collect();
    for n in 0..total as u64 {
        let y = turb.sample(t, n);
        for c in 0..6 {
            x[c].push(y[c]);
        }
    }
    let fs = 1.0 / t;
    let names = ["u", "v", "w", "p", "q", "r"];
    // Intensities: the rms of the long run against sigma. The variance estimate of a
    // process with correlation time L/V over a record T has relative standard deviation
    // sqrt(2 (L/V) / T) at most (Dryden u; v and w have 0.625 of it), so sigma's is half
    // that; 4 of them plus the approximation's variance deficit (von Karman).
    let dur = total as f64 * t;
    for c in 0..3 {
        let rms = (x[c].iter().map(|v| v * v).sum::<f64>() / total as f64).sqrt();
        let sd = 0.5 * (2.0 * i.scale_m[c] / v / dur).sqrt();
        let tol = 4.0 * sd + model_error;
        let ratio = rms / i.sigma_m_s[c];
        println!(
            "{model:?} {}: rms {rms:.5} m/s, sigma {:.5}, ratio {ratio:.4} (tol {tol:.4})",
            names[c], i.sigma_m_s[c]
        );
        assert!(
            (ratio - 1.0).abs() <= tol,
            "{model:?} {}: rms/sigma {ratio}",
            names[c]
        );
    }
    let bands = [
        (0.02, 0.1),
        (0.1, 0.3),
        (0.3, 1.0),
        (1.0, 3.0),
        (3.0, 10.0),
        (10.0, 30.0),
    ];
    let df = fs / n_seg as f64;
    let mut checked = 0;
    for c in 0..6 {
        let (g, k) = welch(&x[c], n_seg, fs);
        // The scale length the component's spectral shape is in (p, q: L_w; r: L_v).
        let l = i.scale_m[[0, 1, 2, 2, 2, 1][c]];
        for &(f0, f1) in &bands {
            if 2.0 * PI * f1 * l / v > x_max {
                continue;
            }
            let bins: Vec<usize> = (1..=n_seg / 2)
                .filter(|&j| (j as f64 * df) >= f0 && (j as f64 * df) < f1)
                .collect();
            let est = bins.iter().map(|&j| g[j]).sum::<f64>() / bins.len() as f64;
            let ana = bins
                .iter()
                .map(|&j| analytic_sampled(model, &i, v, b, c, j as f64 * df, fs))
                .sum::<f64>()
                / bins.len() as f64;
            // Welch (1967), Hann with 50 % overlap: a bin's variance is 1.056/K of its
            // square; adjacent bins correlate 4/9, next 1/36, so a mean of B bins has
            // relative standard deviation sqrt(1.056 * 1.944 / (K B)).
            let sd = (1.056 * 1.944 / (k as f64 * bins.len() as f64)).sqrt();
            let tol = 4.0 * sd + model_error;
            let ratio = est / ana;
            println!(
                "{model:?} {} {f0:>5}-{f1:<5} Hz: {:4} bins, estimate/standard {ratio:.4} (tol {tol:.4})",
                names[c],
                bins.len()
            );
            assert!(
                (ratio - 1.0).abs() <= tol,
                "{model:?} {} band {f0}-{f1} Hz: estimate/standard {ratio} beyond {tol}",
                names[c]
            );
            checked += 1;
        }
    }
    assert!(checked >= 12, "{checked} bands checked");
}

#[test]
fn dryden_spectra_match_mil_f_8785c() {
    // The Dryden filters are the spectra exactly: no model error; every band to 30 Hz.
    check_spectra(Model::Dryden, 0.0, f64::INFINITY);
}

#[test]
fn von_karman_spectra_match_mil_f_8785c() {
    // MIL-HDBK-1797's rational approximations differ from the exact von Karman spectra
    // by at most 3.3 % (u) and 4.5 % (v, w) for L w / V <= 10 (computed from their
    // printed coefficients on a log grid of 4001 points from 1e-3) and fall off faster
    // above; their variances are 3.1 % (u) and 3.8 % (v, w) short of sigma^2 (sigma
    // 1.6 % and 1.9 %). Checked in the bands below L w / V = 10, with 5 % model error.
    check_spectra(Model::VonKarman, 0.05, 10.0);
}
