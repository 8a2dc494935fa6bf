//! Continuous atmospheric turbulence: the Dryden and von Karman models of MIL-F-8785C
//! (section 3.7, "Atmospheric disturbances") and MIL-HDBK-1797, as the `inputs`
//! discipline's `turbulence` module.
//!
//! # What it produces
//!
//! The three linear components `u_g, v_g, w_g` (m/s) and the rotational terms
//! `p_g, q_g, r_g` (rad/s) of a frozen field flown through at the configured airspeed
//! `V` (Taylor's hypothesis), with the standard's spectra (one-sided, temporal frequency
//! `omega = V Omega`, `L` the MIL-F-8785C scale lengths):
//!
//! | | Dryden | von Karman |
//! |---|---|---|
//! | `Phi_u` | `sigma_u^2 2 L_u/(pi V) / (1 + (L_u w/V)^2)` | `sigma_u^2 2 L_u/(pi V) / (1 + (1.339 L_u w/V)^2)^(5/6)` |
//! | `Phi_v`, `Phi_w` | `sigma^2 L/(pi V) (1 + 3 (L w/V)^2) / (1 + (L w/V)^2)^2` | `sigma^2 L/(pi V) (1 + 8/3 (1.339 L w/V)^2) / (1 + (1.339 L w/V)^2)^(11/6)` |
//! | `Phi_p` | `sigma_w^2 0.8 (pi/(4b))^(1/3) / (V L_w^(2/3)) / (1 + (4 b w/(pi V))^2)` | the same |
//! | `Phi_q` | `(w/V)^2 / (1 + (4 b w/(pi V))^2) Phi_w` | the same, of the von Karman `Phi_w` |
//! | `Phi_r` | `(w/V)^2 / (1 + (3 b w/(pi V))^2) Phi_v` | the same, of the von Karman `Phi_v` |
//!
//! MIL-HDBK-1797 writes the same spectra with half the lateral and vertical scale
//! lengths (its `2 L_v`, `2 L_w` are MIL-F-8785C's `L_v`, `L_w`); the lengths here are
//! MIL-F-8785C's throughout.
//!
//! **Scale lengths and intensities by altitude** (`h` above ground, in feet inside the
//! formulas, converted from metres at load):
//! - below 1000 ft: `L_w = h`, `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`;
//!   `sigma_w = 0.1 W20`, `sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4`, with
//!   `W20` the wind speed at 20 ft (MIL-F-8785C Fig. 10-11; light 15 kt, moderate 30 kt,
//!   severe 45 kt);
//! - above 2000 ft: `L_u = L_v = L_w` = 1750 ft (Dryden) or 2500 ft (von Karman);
//!   `sigma_u = sigma_v = sigma_w` from MIL-F-8785C Fig. 7 (the "probability of
//!   exceedance of high-altitude intensities" curves, [`POE_SIGMA_FT_S`]) at the
//!   probability of exceedance (light 1e-2, moderate 1e-3, severe 1e-5), linear in
//!   altitude between the figure's points;
//! - between: each scale length and intensity linear in altitude between its values at
//!   1000 ft and at 2000 ft.
//!
//! # How (state it once)
//!
//! Each spectrum is that of a rational shaping filter driven by unit white noise,
//! `Phi(w) = |H(jw)|^2 / pi`: Dryden exactly (`H_u = sigma_u sqrt(2 L_u/V)/(1 + L_u s/V)`,
//! `H_w = sigma_w sqrt(L_w/V) (1 + sqrt(3) L_w s/V)/(1 + L_w s/V)^2`, `H_p` first order,
//! `H_q = (s/V)/(1 + 4 b s/(pi V)) H_w`, `H_r = (s/V)/(1 + 3 b s/(pi V)) H_v`), von Karman
//! by the rational approximations MIL-HDBK-1797 gives (`H_u` of order 1/2 with 0.25,
//! 1.357, 0.1987; `H_v`, `H_w` of order 2/3 with 2.7478, 0.3398 / 2.9958, 1.9754, 0.1539;
//! within 3.3 % (u) and 4.5 % (v, w) of the exact spectra for `L w/V <= 10`, falling
//! off faster above, with variances 3.1 % and 3.8 % short of `sigma^2`).
//! The filters are discretized *exactly* at the sample interval `T` (Van Loan's
//! matrix exponential: the sampled state has exactly the continuous filter's
//! covariance), driven by the counter-based Gaussian numbers of [`crate::random`],
//! and started from their stationary covariance, so there is no start-up transient.
//! Between samples the wind is the straight line through them and its rate the slope:
//! continuous, and the rate the aerodynamics put in alpha-dot is that of the wind
//! the stages see.
//!
//! The value at a time is a pure function of the seed, the sample interval and the
//! sample index; the module keeps checkpoints of the filter states so that evaluating
//! in step order costs O(1) per step, and any step can be evaluated in any order.
//!
//! Sign of the rotational terms: MIL-F-8785C's `q_g = dw_g/dx`, `r_g = -dv_g/dx`, `p_g`
//! the spanwise gradient of `w_g`. The message's `rotation_body_rad_s` is the air mass's
//! angular velocity, `(p_g, -q_g, -r_g)`, so that the aerodynamics use the body rates
//! less it: `q - (-q_g) = q + dw_g/dx` is the pitch rate relative to the air.

use crate::random;
use crate::shape::SignalError;
use lockstep::{Ctx, InputSpec, Inputs, Module, ModuleError, OutputSpec};
use msgs::{Gust, Payload, PayloadKind};
use serde::Deserialize;
use std::f64::consts::PI;
use std::sync::Mutex;

/// ft -> m (exact).
pub const FT_TO_M: f64 = 0.3048;
/// knot -> m/s (exact: 1852 m per hour).
pub const KT_TO_M_S: f64 = 1852.0 / 3600.0;

/// Altitudes (ft) of the points of MIL-F-8785C Fig. 7.
pub const POE_ALTITUDES_FT: [f64; 12] = [
    500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0, 75000.0,
    80000.0,
];
/// The probabilities of exceedance of the curves of MIL-F-8785C Fig. 7, one per row of
/// [`POE_SIGMA_FT_S`].
pub const POE_VALUES: [f64; 7] = [2e-1, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6];
/// MIL-F-8785C Fig. 7: the rms turbulence intensity `sigma_u = sigma_v = sigma_w`
/// (ft/s) at the altitudes [`POE_ALTITUDES_FT`], one row per probability of exceedance
/// [`POE_VALUES`] (the figure as tabulated in JSBSim's FGWinds, "POE_Table").
pub const POE_SIGMA_FT_S: [[f64; 12]; 7] = [
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],
    [
        11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1,
    ],
    [
        15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1,
    ],
    [
        18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2,
    ],
];

/// The spectral form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    Dryden,
    VonKarman,
}

/// The axes of the linear components.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axes {
    /// `u_g, v_g, w_g` along the body axes (the message's `wind_body_m_s`).
    Body,
    /// `u_g, v_g, w_g` along north, east, down (the message's `wind_ned_m_s`).
    Ned,
}

/// Scale lengths and intensities of the three linear components (u, v, w), SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intensity {
    /// MIL-F-8785C scale lengths `L_u, L_v, L_w`, m.
    pub scale_m: [f64; 3],
    /// rms intensities `sigma_u, sigma_v, sigma_w`, m/s.
    pub sigma_m_s: [f64; 3],
}

/// The MIL-F-8785C Fig. 7 intensity (ft/s) of row `row` of [`POE_VALUES`] at `h_ft`,
/// linear in altitude between the figure's points (its end values outside them).
pub fn high_altitude_sigma_ft_s(row: usize, h_ft: f64) -> f64 {
    let Some(v) = POE_SIGMA_FT_S.get(row) else {
        return 0.0;
    };
    let a = &POE_ALTITUDES_FT;
    if h_ft <= a[0] {
        return v[0];
    }
    for i in 1..a.len() {
        if h_ft <= a[i] {
            let f = (h_ft - a[i - 1]) / (a[i] - a[i - 1]);
            return v[i - 1] + f * (v[i] - v[i - 1]);
        }
    }
    v[a.len() - 1]
}

/// Scale lengths and intensities at altitude `h_m` above ground (MIL-F-8785C 3.7.2 and
/// Figs. 7, 10, 11; see the module docs), for the Fig. 7 row `poe_row` and the wind
/// speed at 20 ft `w20_m_s` (used below 2000 ft).
pub fn intensity(model: Model, h_m: f64, poe_row: usize, w20_m_s: f64) -> Intensity {
    // The standard's formulas are in feet: converted here, once, and back to SI below.
    let h_ft = h_m / FT_TO_M;
    let w20_ft_s = w20_m_s / FT_TO_M;
    let low = |h: f64| -> ([f64; 3], [f64; 3]) {
        let k = 0.177 + 0.000823 * h;
        let lu = h / k.powf(1.2);
        let sw = 0.1 * w20_ft_s;
        let su = sw / k.powf(0.4);
        ([lu, lu, h], [su, su, sw])
    };
    let high = |h: f64| -> ([f64; 3], [f64; 3]) {
        let l = match model {
            Model::Dryden => 1750.0,
            Model::VonKarman => 2500.0,
        };
        let s = high_altitude_sigma_ft_s(poe_row, h);
        ([l; 3], [s; 3])
    };
    let (l_ft, s_ft) = if h_ft <= 1000.0 {
        low(h_ft)
    } else if h_ft >= 2000.0 {
        high(h_ft)
    } else {
        let (l0, s0) = low(1000.0);
        let (l1, s1) = high(2000.0);
        let f = (h_ft - 1000.0) / 1000.0;
        (
            std::array::from_fn(|i| l0[i] + f * (l1[i] - l0[i])),
            std::array::from_fn(|i| s0[i] + f * (s1[i] - s0[i])),
        )
    };
    Intensity {
        scale_m: l_ft.map(|x| x * FT_TO_M),
        sigma_m_s: s_ft.map(|x| x * FT_TO_M),
    }
}

/// The standard's one-sided spectrum (per rad/s of temporal frequency `w_rad_s`) of
/// component `c` (0..6: u, v, w, p, q, r; units^2 per rad/s), for scale lengths and
/// intensities `i`, airspeed `v_m_s` and wingspan `b_m`. The closed forms of the
/// module docs (von Karman: the exact spectra, not the filters' approximations).
pub fn spectrum(model: Model, i: &Intensity, v_m_s: f64, b_m: f64, c: usize, w_rad_s: f64) -> f64 {
    let lin = |k: usize| -> f64 {
        let (l, s) = (i.scale_m[k], i.sigma_m_s[k]);
        let x = l * w_rad_s / v_m_s;
        match (model, k) {
            (Model::Dryden, 0) => s * s * 2.0 * l / (PI * v_m_s) / (1.0 + x * x),
            (Model::Dryden, _) => {
                s * s * l / (PI * v_m_s) * (1.0 + 3.0 * x * x) / (1.0 + x * x).powi(2)
            }
            (Model::VonKarman, 0) => {
                s * s * 2.0 * l / (PI * v_m_s) / (1.0 + (1.339 * x).powi(2)).powf(5.0 / 6.0)
            }
            (Model::VonKarman, _) => {
                let a = (1.339 * x).powi(2);
                s * s * l / (PI * v_m_s) * (1.0 + 8.0 / 3.0 * a) / (1.0 + a).powf(11.0 / 6.0)
            }
        }
    };
    let rot = |tau_s: f64, k: usize| -> f64 {
        (w_rad_s / v_m_s).powi(2) / (1.0 + (tau_s * w_rad_s).powi(2)) * lin(k)
    };
    match c {
        0..=2 => lin(c),
        3 => {
            let (sw, lw) = (i.sigma_m_s[2], i.scale_m[2]);
            sw * sw * 0.8 * (PI / (4.0 * b_m)).powf(1.0 / 3.0)
                / (v_m_s * lw.powf(2.0 / 3.0))
                / (1.0 + (4.0 * b_m * w_rad_s / (PI * v_m_s)).powi(2))
        }
        4 => rot(4.0 * b_m / (PI * v_m_s), 2),
        5 => rot(3.0 * b_m / (PI * v_m_s), 1),
        _ => 0.0,
    }
}

// ---------------------------------------------------------------------------------
// Small dense matrices (row-major n x n)

type Mat = Vec<f64>;

fn mat_mul(a: &Mat, b: &Mat, n: usize) -> Mat {
    let mut c = vec![0.0; n * n];
    for i in 0..n {
        for k in 0..n {
            let aik = a[i * n + k];
            if aik != 0.0 {
                for j in 0..n {
                    c[i * n + j] += aik * b[k * n + j];
                }
            }
        }
    }
    c
}

fn transpose(a: &Mat, n: usize) -> Mat {
    let mut t = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            t[j * n + i] = a[i * n + j];
        }
    }
    t
}

/// exp(a) by scaling and squaring of the Taylor series (to round-off for the norms
/// scaled below 1/2 with 20 terms).
fn expm(a: &Mat, n: usize) -> Mat {
    let norm = (0..n)
        .map(|i| (0..n).map(|j| a[i * n + j].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut s = 0u32;
    while norm / f64::from(1u32 << s.min(30)) > 0.5 && s < 60 {
        s += 1;
    }
    let scale = 0.5f64.powi(s as i32);
    let a_s: Mat = a.iter().map(|x| x * scale).collect();
    let mut e: Mat = (0..n * n)
        .map(|k| if k / n == k % n { 1.0 } else { 0.0 })
        .collect();
    let mut term = e.clone();
    for k in 1..=20 {
        term = mat_mul(&term, &a_s, n);
        let f = 1.0 / f64::from(k);
        for t in term.iter_mut() {
            *t *= f;
        }
        for (x, t) in e.iter_mut().zip(&term) {
            *x += t;
        }
    }
    for _ in 0..s {
        e = mat_mul(&e, &e, n);
    }
    e
}

/// The lower Cholesky factor of a symmetric positive semi-definite matrix (pivots
/// that round-off makes slightly negative are taken as zero).
fn cholesky(p: &Mat, n: usize) -> Mat {
    let mut l = vec![0.0; n * n];
    for j in 0..n {
        let mut d = p[j * n + j];
        for k in 0..j {
            d -= l[j * n + k] * l[j * n + k];
        }
        let ljj = if d > 0.0 { d.sqrt() } else { 0.0 };
        l[j * n + j] = ljj;
        for i in j + 1..n {
            let mut s = p[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = if ljj > 0.0 { s / ljj } else { 0.0 };
        }
    }
    l
}

/// A single-input shaping filter `x' = A x + B n` (n unit white noise) with up to two
/// outputs `y = C x`, sampled exactly at interval `T`.
#[derive(Debug, Clone)]
struct Filter {
    n: usize,
    /// exp(A T).
    phi: Mat,
    /// Cholesky factor of the sampled noise covariance int_0^T e^{At} B B' e^{A't} dt.
    noise: Mat,
    /// Cholesky factor of the stationary covariance of the sampled state.
    stationary: Mat,
    /// Output rows (one or two), length n each.
    c: Vec<Vec<f64>>,
}

impl Filter {
    fn new(a: &Mat, b: &[f64], c: Vec<Vec<f64>>, n: usize, t_s: f64) -> Self {
        // Van Loan (1978): exp([[-A, B B'], [0, A']] T) = [[., F12], [0, F22]],
        // Phi = F22', Qd = Phi F12.
        let m = 2 * n;
        let mut big = vec![0.0; m * m];
        for i in 0..n {
            for j in 0..n {
                big[i * m + j] = -a[i * n + j] * t_s;
                big[i * m + n + j] = b[i] * b[j] * t_s;
                big[(n + i) * m + n + j] = a[j * n + i] * t_s;
            }
        }
        let e = expm(&big, m);
        let mut f22 = vec![0.0; n * n];
        let mut f12 = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                f22[i * n + j] = e[(n + i) * m + n + j];
                f12[i * n + j] = e[i * m + n + j];
            }
        }
        let phi = transpose(&f22, n);
        let mut q = mat_mul(&phi, &f12, n);
        for i in 0..n {
            for j in 0..i {
                let s = 0.5 * (q[i * n + j] + q[j * n + i]);
                q[i * n + j] = s;
                q[j * n + i] = s;
            }
        }
        // Stationary covariance P = sum_k Phi^k Q Phi'^k, by doubling.
        let mut p = q.clone();
        let mut f = phi.clone();
        for _ in 0..64 {
            let fp = mat_mul(&f, &p, n);
            let fpf = mat_mul(&fp, &transpose(&f, n), n);
            let change = fpf.iter().map(|x| x.abs()).fold(0.0, f64::max);
            for (x, d) in p.iter_mut().zip(&fpf) {
                *x += d;
            }
            f = mat_mul(&f, &f, n);
            let size = p.iter().map(|x| x.abs()).fold(0.0, f64::max);
            if change <= 1e-17 * size {
                break;
            }
        }
        Self {
            n,
            noise: cholesky(&q, n),
            stationary: cholesky(&p, n),
            phi,
            c,
        }
    }

    /// `L xi` for the lower factor `l` and the Gaussian numbers of `seed` from `i0`.
    fn draw(&self, l: &Mat, seed: u64, i0: u64, out: &mut [f64]) {
        let n = self.n;
        let xi: Vec<f64> = (0..n as u64)
            .map(|j| random::gaussian(seed, i0 + j))
            .collect();
        for i in 0..n {
            out[i] = (0..=i).map(|k| l[i * n + k] * xi[k]).sum();
        }
    }

    fn step(&self, x: &mut [f64], seed: u64, sample: u64) {
        let n = self.n;
        let mut w = vec![0.0; n];
        self.draw(&self.noise, seed, sample * n as u64, &mut w);
        let old = x.to_vec();
        for i in 0..n {
            x[i] = w[i] + (0..n).map(|k| self.phi[i * n + k] * old[k]).sum::<f64>();
        }
    }
}

/// The continuous-time filter `(A, B, C)` of a numerator and denominator in powers of
/// `s` (ascending), strictly proper, in controllable canonical form.
fn canonical(num: &[f64], den: &[f64]) -> (Mat, Vec<f64>, Vec<f64>) {
    let n = den.len() - 1;
    let lead = den[n];
    let mut a = vec![0.0; n * n];
    for i in 0..n - 1 {
        a[i * n + i + 1] = 1.0;
    }
    for j in 0..n {
        a[(n - 1) * n + j] = -den[j] / lead;
    }
    let mut b = vec![0.0; n];
    b[n - 1] = 1.0;
    let c = (0..n)
        .map(|j| num.get(j).copied().unwrap_or(0.0) / lead)
        .collect();
    (a, b, c)
}

/// A linear component's filter, optionally with a rotational output
/// `(1/V) s/(1 + tau s)` of it (the states of the lag appended).
fn component(num: &[f64], den: &[f64], rot: Option<(f64, f64)>, t_s: f64) -> Filter {
    let (a, b, c) = canonical(num, den);
    let n = c.len();
    match rot {
        None => Filter::new(&a, &b, vec![c], n, t_s),
        Some((tau_s, v_m_s)) => {
            // z' = (y - z)/tau, r = (y - z)/(tau V).
            let m = n + 1;
            let mut a2 = vec![0.0; m * m];
            for i in 0..n {
                for j in 0..n {
                    a2[i * m + j] = a[i * n + j];
                }
            }
            for j in 0..n {
                a2[n * m + j] = c[j] / tau_s;
            }
            a2[n * m + n] = -1.0 / tau_s;
            let mut b2 = b.clone();
            b2.push(0.0);
            let mut c1 = c.clone();
            c1.push(0.0);
            let mut c2: Vec<f64> = c.iter().map(|x| x / (tau_s * v_m_s)).collect();
            c2.push(-1.0 / (tau_s * v_m_s));
            Filter::new(&a2, &b2, vec![c1, c2], m, t_s)
        }
    }
}

/// The four independent filter groups (u; v with r; w with q; p) of a configuration,
/// sampled at `t_s`.
fn filters(p: &TurbulenceSpec, t_s: f64) -> [Filter; 4] {
    let v = p.airspeed_m_s;
    let i = &p.intensity;
    let lin = |k: usize| -> (Vec<f64>, Vec<f64>) {
        let (l, s) = (i.scale_m[k], i.sigma_m_s[k]);
        let tl = l / v;
        match (p.model, k) {
            (Model::Dryden, 0) => (vec![s * (2.0 * tl).sqrt()], vec![1.0, tl]),
            (Model::Dryden, _) => {
                let g = s * tl.sqrt();
                (vec![g, g * 3f64.sqrt() * tl], vec![1.0, 2.0 * tl, tl * tl])
            }
            (Model::VonKarman, 0) => {
                let g = s * (2.0 * tl).sqrt();
                (
                    vec![g, g * 0.25 * tl],
                    vec![1.0, 1.357 * tl, 0.1987 * tl * tl],
                )
            }
            (Model::VonKarman, _) => {
                let g = s * tl.sqrt();
                (
                    vec![g, g * 2.7478 * tl, g * 0.3398 * tl * tl],
                    vec![1.0, 2.9958 * tl, 1.9754 * tl * tl, 0.1539 * tl * tl * tl],
                )
            }
        }
    };
    let b = p.wingspan_m;
    let rot = |tau: f64| b.map(|_| (tau, v));
    let b_or = b.unwrap_or(1.0);
    let (nu, du) = lin(0);
    let (nv, dv) = lin(1);
    let (nw, dw) = lin(2);
    // p: sigma_w sqrt(pi 0.8/V) (pi/(4b))^(1/6) / L_w^(1/3) / (1 + 4b s/(pi V)), so that
    // |H_p|^2/pi is MIL-F-8785C's Phi_p; zero without a wingspan.
    let kp = match b {
        Some(b) => {
            i.sigma_m_s[2] * (PI * 0.8 / v).sqrt() * (PI / (4.0 * b)).powf(1.0 / 6.0)
                / i.scale_m[2].powf(1.0 / 3.0)
        }
        None => 0.0,
    };
    [
        component(&nu, &du, None, t_s),
        component(&nv, &dv, rot(3.0 * b_or / (PI * v)), t_s),
        component(&nw, &dw, rot(4.0 * b_or / (PI * v)), t_s),
        component(&[kp], &[1.0, 4.0 * b_or / (PI * v)], None, t_s),
    ]
}

// ---------------------------------------------------------------------------------
// Configuration

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    model: String,
    seed: u64,
    altitude_m: f64,
    airspeed_m_s: f64,
    #[serde(default)]
    wingspan_m: Option<f64>,
    #[serde(default)]
    intensity: Option<String>,
    #[serde(default)]
    probability_of_exceedance: Option<f64>,
    #[serde(default)]
    wind_speed_20ft_m_s: Option<f64>,
    #[serde(default)]
    axes: Option<String>,
    #[serde(default)]
    sample_s: Option<f64>,
    #[serde(default)]
    start_s: Option<f64>,
}

/// A turbulence source's configuration, resolved (SI).
#[derive(Debug, Clone, PartialEq)]
pub struct TurbulenceSpec {
    pub model: Model,
    pub seed: u64,
    pub altitude_m: f64,
    pub airspeed_m_s: f64,
    /// Wingspan for the rotational terms; none: `p_g = q_g = r_g = 0`.
    pub wingspan_m: Option<f64>,
    /// The row of [`POE_VALUES`].
    pub poe_row: usize,
    /// Wind speed at 20 ft (the low-altitude intensity), m/s.
    pub wind_speed_20ft_m_s: f64,
    pub axes: Axes,
    /// Sample interval; none: the run's step.
    pub sample_s: Option<f64>,
    /// Zero before this time.
    pub start_s: f64,
    pub intensity: Intensity,
}

fn positive(field: &str, x: f64, unit: &str) -> Result<f64, SignalError> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(SignalError::new(
            format!("params.{field}"),
            format!("must be a positive number of {unit}, got {x}"),
        ))
    }
}

impl TurbulenceSpec {
    /// From a `turbulence` node's `[node.params]`; errors name the field.
    pub fn from_params(params: &toml::Table) -> Result<Self, SignalError> {
        let p: Params = toml::Value::Table(params.clone())
            .try_into()
            .map_err(|e: toml::de::Error| SignalError::new("params", e.message().to_owned()))?;
        let model = match p.model.as_str() {
            "dryden" => Model::Dryden,
            "von_karman" => Model::VonKarman,
            other => {
                return Err(SignalError::new(
                    "params.model",
                    format!("unknown model '{other}' (known: dryden, von_karman)"),
                ))
            }
        };
        let altitude_m = positive("altitude_m", p.altitude_m, "m")?;
        if altitude_m < 10.0 * FT_TO_M {
            return Err(SignalError::new(
                "params.altitude_m",
                format!("the low-altitude model holds from 10 ft (3.048 m) up, got {altitude_m} m"),
            ));
        }
        let airspeed_m_s = positive("airspeed_m_s", p.airspeed_m_s, "m/s")?;
        let wingspan_m = match p.wingspan_m {
            Some(b) => Some(positive("wingspan_m", b, "m")?),
            None => None,
        };
        // Named intensities: MIL-F-8785C 3.7.2.3 (W20) and Fig. 7 (the curves).
        let (mut poe, mut w20) = match p.intensity.as_deref() {
            None => (None, None),
            Some("light") => (Some(1e-2), Some(15.0 * KT_TO_M_S)),
            Some("moderate") => (Some(1e-3), Some(30.0 * KT_TO_M_S)),
            Some("severe") => (Some(1e-5), Some(45.0 * KT_TO_M_S)),
            Some(other) => {
                return Err(SignalError::new(
                    "params.intensity",
                    format!("unknown intensity '{other}' (known: light, moderate, severe)"),
                ))
            }
        };
        if let Some(x) = p.probability_of_exceedance {
            if poe.is_some() {
                return Err(SignalError::new(
                    "params.probability_of_exceedance",
                    "give either intensity or probability_of_exceedance, not both",
                ));
            }
            poe = Some(x);
        }
        if let Some(x) = p.wind_speed_20ft_m_s {
            if !(x.is_finite() && x >= 0.0) {
                return Err(SignalError::new(
                    "params.wind_speed_20ft_m_s",
                    format!("must be a number of m/s >= 0, got {x}"),
                ));
            }
            w20 = Some(x);
        }
        let Some(poe) = poe else {
            return Err(SignalError::new(
                "params.intensity",
                "is required (light, moderate, severe), or give probability_of_exceedance",
            ));
        };
        let Some(poe_row) = POE_VALUES.iter().position(|v| (v - poe).abs() <= 1e-9 * v) else {
            return Err(SignalError::new(
                "params.probability_of_exceedance",
                format!("must be one of MIL-F-8785C Fig. 7's curves {POE_VALUES:?}, got {poe}"),
            ));
        };
        let low = altitude_m < 2000.0 * FT_TO_M;
        let wind_speed_20ft_m_s = match w20 {
            Some(w) => w,
            None if low => {
                return Err(SignalError::new(
                    "params.wind_speed_20ft_m_s",
                    "is required below 2000 ft with probability_of_exceedance (the low-altitude intensity is 0.1 W20)",
                ))
            }
            None => 0.0,
        };
        let axes = match p.axes.as_deref().unwrap_or("body") {
            "body" => Axes::Body,
            "ned" => Axes::Ned,
            other => {
                return Err(SignalError::new(
                    "params.axes",
                    format!("unknown axes '{other}' (known: body, ned)"),
                ))
            }
        };
        let sample_s = match p.sample_s {
            Some(t) => Some(positive("sample_s", t, "s")?),
            None => None,
        };
        let start_s = p.start_s.unwrap_or(0.0);
        if !start_s.is_finite() {
            return Err(SignalError::new(
                "params.start_s",
                format!("must be finite, got {start_s}"),
            ));
        }
        Ok(Self {
            model,
            seed: p.seed,
            altitude_m,
            airspeed_m_s,
            wingspan_m,
            poe_row,
            wind_speed_20ft_m_s,
            axes,
            sample_s,
            start_s,
            intensity: intensity(model, altitude_m, poe_row, wind_speed_20ft_m_s),
        })
    }
}

// ---------------------------------------------------------------------------------
// The sequence

/// Samples per checkpoint block.
const BLOCK: u64 = 1024;

#[derive(Debug)]
struct Cache {
    sample_s: f64,
    filters: [Filter; 4],
    /// Filter states (u, v+r, w+q, p concatenated) at samples 0, BLOCK, 2 BLOCK, ...
    checkpoints: Vec<Vec<f64>>,
    /// The block whose outputs are in `outputs` (samples block*BLOCK ..= (block+1)*BLOCK).
    block: Option<u64>,
    outputs: Vec<[f64; 6]>,
}

/// The `turbulence` module: a Gust message of Dryden or von Karman turbulence.
#[derive(Debug)]
pub struct Turbulence {
    pub spec: TurbulenceSpec,
    seeds: [u64; 4],
    cache: Mutex<Option<Cache>>,
}

impl Turbulence {
    pub fn new(spec: TurbulenceSpec) -> Self {
        let seeds = std::array::from_fn(|g| random::splitmix64(spec.seed, g as u64));
        Self {
            spec,
            seeds,
            cache: Mutex::new(None),
        }
    }

    fn outputs_of(filters: &[Filter; 4], x: &[f64]) -> [f64; 6] {
        let mut y = [0.0; 6];
        let mut off = 0;
        // u; v, r; w, q; p -> order u, v, w, p, q, r.
        let slots: [&[usize]; 4] = [&[0], &[1, 5], &[2, 4], &[3]];
        for (f, s) in filters.iter().zip(slots) {
            for (row, &k) in f.c.iter().zip(s) {
                y[k] = row.iter().zip(&x[off..off + f.n]).map(|(c, v)| c * v).sum();
            }
            off += f.n;
        }
        // The filter gives dv_g/dx (lagged); MIL-F-8785C's r_g is its negative.
        y[5] = -y[5];
        y
    }

    fn advance(&self, filters: &[Filter; 4], x: &mut [f64], sample: u64) {
        let mut off = 0;
        for (f, &seed) in filters.iter().zip(&self.seeds) {
            f.step(&mut x[off..off + f.n], seed, sample);
            off += f.n;
        }
    }

    fn initial(&self, filters: &[Filter; 4]) -> Vec<f64> {
        let mut x = Vec::new();
        for (f, &seed) in filters.iter().zip(&self.seeds) {
            let mut x0 = vec![0.0; f.n];
            // The initial draw uses its own stream (seed mixed once more).
            f.draw(
                &f.stationary,
                random::splitmix64(seed, u64::MAX),
                0,
                &mut x0,
            );
            x.extend(x0);
        }
        x
    }

    /// The turbulence (u, v, w m/s; p, q, r rad/s, MIL-F-8785C signs) at sample `n` of
    /// interval `sample_s`.
    pub fn sample(&self, sample_s: f64, n: u64) -> [f64; 6] {
        let mut guard = match self.cache.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        if guard.as_ref().is_none_or(|c| c.sample_s != sample_s) {
            let filters = filters(&self.spec, sample_s);
            let x0 = self.initial(&filters);
            *guard = Some(Cache {
                sample_s,
                filters,
                checkpoints: vec![x0],
                block: None,
                outputs: Vec::new(),
            });
        }
        let Some(c) = guard.as_mut() else {
            return [0.0; 6];
        };
        let b = n / BLOCK;
        if c.block != Some(b) {
            while (c.checkpoints.len() as u64) <= b {
                let k = c.checkpoints.len() as u64 - 1;
                let mut x = c.checkpoints[k as usize].clone();
                for s in k * BLOCK..(k + 1) * BLOCK {
                    self.advance(&c.filters, &mut x, s);
                }
                c.checkpoints.push(x);
            }
            let mut x = c.checkpoints[b as usize].clone();
            c.outputs.clear();
            for s in b * BLOCK..=(b + 1) * BLOCK {
                c.outputs.push(Self::outputs_of(&c.filters, &x));
                self.advance(&c.filters, &mut x, s);
            }
            c.block = Some(b);
        }
        c.outputs[(n - b * BLOCK) as usize]
    }

    /// The variances of the six outputs (u, v, w, p, q, r) of the sampled filters in
    /// their stationary state at sample interval `sample_s`: those of the continuous
    /// filters (sampling keeps a stationary process's variance), so the standard's
    /// `sigma^2` for the Dryden linear components at any interval.
    pub fn stationary_variances(&self, sample_s: f64) -> [f64; 6] {
        let filters = filters(&self.spec, sample_s);
        let slots: [&[usize]; 4] = [&[0], &[1, 5], &[2, 4], &[3]];
        let mut var = [0.0; 6];
        for (f, s) in filters.iter().zip(slots) {
            let n = f.n;
            for (row, &k) in f.c.iter().zip(s) {
                // c' L L' c = |L' c|^2.
                var[k] = (0..n)
                    .map(|j| {
                        let v: f64 = (j..n).map(|i| f.stationary[i * n + j] * row[i]).sum();
                        v * v
                    })
                    .sum();
            }
        }
        var
    }

    /// The values and their rates (per s) at `t_s`: the straight line between the
    /// samples on either side; zero before `start_s`. On a sample the rate is that of
    /// the segment after it ([`Turbulence::at_end`]: before it).
    pub fn at(&self, sample_s: f64, t_s: f64) -> ([f64; 6], [f64; 6]) {
        self.at_side(sample_s, t_s, false)
    }

    /// [`Turbulence::at`] with the rate on a sample taken from the segment before it:
    /// what RK4 stage 4 of a step (at its end) sees of the wind over that step.
    pub fn at_end(&self, sample_s: f64, t_s: f64) -> ([f64; 6], [f64; 6]) {
        self.at_side(sample_s, t_s, true)
    }

    fn at_side(&self, sample_s: f64, t_s: f64, left: bool) -> ([f64; 6], [f64; 6]) {
        let tau = t_s - self.spec.start_s;
        let tol = crate::shape::EDGE_TOLERANCE * t_s.abs().max(1.0);
        if tau < -tol {
            return ([0.0; 6], [0.0; 6]);
        }
        let pos = (tau / sample_s).max(0.0);
        let mut n = pos.floor();
        let mut frac = pos - n;
        if frac > 1.0 - tol / sample_s {
            n += 1.0;
            frac = 0.0;
        } else if frac < tol / sample_s {
            frac = 0.0;
        }
        let n = n as u64;
        if left && frac == 0.0 && n > 0 {
            let (yp, y) = (self.sample(sample_s, n - 1), self.sample(sample_s, n));
            return (y, std::array::from_fn(|k| (y[k] - yp[k]) / sample_s));
        }
        let y0 = self.sample(sample_s, n);
        let y1 = self.sample(sample_s, n + 1);
        let value = std::array::from_fn(|k| {
            if frac == 0.0 {
                y0[k]
            } else {
                y0[k] + frac * (y1[k] - y0[k])
            }
        });
        let rate = std::array::from_fn(|k| (y1[k] - y0[k]) / sample_s);
        (value, rate)
    }

    /// The message at `t_s` of RK4 stage `stage` (run step `dt_s`, the sample interval
    /// when none is set; stage 4, at the step's end, takes the rate of the segment
    /// before it, the others that after).
    pub fn message(&self, t_s: f64, dt_s: f64, stage: u8) -> Gust {
        let ts = self.spec.sample_s.unwrap_or(dt_s);
        let (y, yd) = self.at_side(ts, t_s, stage == 4);
        let lin = [y[0], y[1], y[2]];
        let lin_rate = [yd[0], yd[1], yd[2]];
        let mut g = Gust {
            rotation_body_rad_s: [y[3], -y[4], -y[5]],
            ..Gust::default()
        };
        match self.spec.axes {
            Axes::Body => {
                g.wind_body_m_s = lin;
                g.wind_rate_body_m_s2 = lin_rate;
            }
            Axes::Ned => {
                g.wind_ned_m_s = lin;
                g.wind_rate_ned_m_s2 = lin_rate;
            }
        }
        g
    }
}

impl Module for Turbulence {
    fn inputs(&self) -> Vec<InputSpec> {
        Vec::new()
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        vec![OutputSpec::new("gust", PayloadKind::Gust, &[])]
    }
    fn output(
        &self,
        _: usize,
        ctx: &Ctx,
        _: &[f64],
        _: &[f64],
        _: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        if !(ctx.dt_s.is_finite() && ctx.dt_s > 0.0) {
            return Err(ModuleError::new(format!(
                "turbulence: the run's step must be > 0 s, got {}",
                ctx.dt_s
            )));
        }
        Ok(self.message(ctx.t_s, ctx.dt_s, ctx.stage).into())
    }
}
