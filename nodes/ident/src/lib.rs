//! Modal identification of a sampled signal: the frequency, damping ratio, amplitude
//! and phase of each mode in a free response, by the matrix pencil method (Hua & Sarkar,
//! IEEE Trans. ASSP 38(5), 1990, with the SVD filtering of Sarkar & Pereira, IEEE
//! Antennas Propag. Mag. 37(1), 1995). For one channel this is the same fit as the
//! eigensystem realization algorithm (ERA) on the signal's Hankel matrix.
//!
//! The signal is modelled as a sum of damped exponentials
//!
//! ```text
//! y_k = sum_i R_i z_i^k,   z_i = exp(s_i dt),   s_i = -zeta_i omega_i + j omega_i sqrt(1 - zeta_i^2)
//! ```
//!
//! The model order (the number of poles, two per oscillatory mode) is taken from the
//! singular values of the Hankel matrix ([`Order::Auto`]: every singular value above a
//! fraction of the largest) or given ([`Order::Fixed`]). Complex-conjugate pole pairs
//! are reported once, as one [`Mode`] with its real amplitude `2 |R_i|`; real poles
//! (pure growth or decay, e.g. divergence) are reported with zero damped frequency.
//! [`identify_multi`] fits several channels of one response (several sensors) with
//! common poles.
//!
//! # Example
//!
//! ```
//! // 2 Hz, 3 % damping, amplitude 1.5, sampled at 100 Hz for 4 s.
//! let (f, zeta, dt) = (2.0_f64, 0.03_f64, 0.01_f64);
//! let w = 2.0 * std::f64::consts::PI * f;
//! let wd = w * (1.0 - zeta * zeta).sqrt();
//! let y: Vec<f64> = (0..400)
//!     .map(|k| { let t = k as f64 * dt; 1.5 * (-zeta * w * t).exp() * (wd * t).cos() })
//!     .collect();
//! let modes = ident::identify(&y, dt, &ident::Options::default()).unwrap();
//! let m = &modes[0];
//! assert!((m.freq_hz - 2.0).abs() < 1e-6);
//! assert!((m.damping_ratio - 0.03).abs() < 1e-6);
//! assert!((m.amplitude - 1.5).abs() < 1e-6);
//! ```

use nalgebra::{Complex, DMatrix};
use std::f64::consts::PI;

/// Why identification failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentError {
    #[error("{samples} samples are too few for model order {order}: the matrix pencil needs at least {needed}")]
    TooFewSamples {
        samples: usize,
        order: usize,
        needed: usize,
    },
    #[error("the time step must be positive and finite, got {0} s")]
    BadTimeStep(f64),
    #[error("sample {index} is not finite ({value})")]
    NonFinite { index: usize, value: f64 },
    #[error("option {field}: {message}")]
    BadOption {
        field: &'static str,
        message: String,
    },
    #[error("the signal is identically zero: there is nothing to identify")]
    ZeroSignal,
    #[error("linear algebra failed: {0}")]
    Numerical(&'static str),
}

/// How many poles to fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Order {
    /// Every singular value of the Hankel matrix above `rel_threshold` times the largest
    /// counts as one pole (at most [`Options::max_order`]). Noise raises the floor of the
    /// singular values: pick the threshold above it (about `3 sigma_noise / amplitude`).
    Auto { rel_threshold: f64 },
    /// Exactly this many poles (two per oscillatory mode, one per real pole).
    Fixed(usize),
}

/// Options of [`identify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    pub order: Order,
    /// The pencil parameter L as a fraction of the number of samples; Hua & Sarkar
    /// find the noise sensitivity least between N/3 and N/2.
    pub pencil_fraction: f64,
    /// The largest order [`Order::Auto`] may choose.
    pub max_order: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            order: Order::Auto {
                rel_threshold: 1e-3,
            },
            pencil_fraction: 1.0 / 3.0,
            max_order: 20,
        }
    }
}

impl Options {
    /// Options with a fixed model order and the default pencil.
    pub fn fixed(order: usize) -> Self {
        Self {
            order: Order::Fixed(order),
            ..Self::default()
        }
    }
}

/// One identified mode (a complex-conjugate pole pair, or one real pole).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Undamped natural frequency |s| / (2 pi), Hz.
    pub freq_hz: f64,
    /// Damped frequency Im(s) / (2 pi), Hz; zero for a real pole.
    pub damped_freq_hz: f64,
    /// Damping ratio -Re(s) / |s|: negative for a growing mode; +1 or -1 for a real pole.
    pub damping_ratio: f64,
    /// Re(s), 1/s: the exponential growth (> 0) or decay (< 0) rate.
    pub growth_rate_1_s: f64,
    /// Amplitude at the first sample in the signal's units: the mode's contribution is
    /// `amplitude exp(Re(s) t) cos(Im(s) t + phase_rad)`, t from the first sample.
    pub amplitude: f64,
    pub phase_rad: f64,
    /// The continuous-time pole s (the one with Im(s) >= 0), 1/s.
    pub pole_re_1_s: f64,
    pub pole_im_rad_s: f64,
}

/// Identifies the modes of `samples` (equally spaced by `dt_s`, seconds), sorted by
/// increasing natural frequency.
pub fn identify(samples: &[f64], dt_s: f64, opts: &Options) -> Result<Vec<Mode>, IdentError> {
    let mut all = identify_multi(&[samples], dt_s, opts)?;
    Ok(all.pop().unwrap_or_default())
}

/// Identifies the modes common to several channels of one free response (e.g. several
/// sensors), all of the same length and time step: the poles come from the stacked
/// Hankel matrices of every channel (for a free decay this is the eigensystem
/// realization algorithm with one input and several outputs), the amplitude and phase
/// of each mode from each channel. Returns, per channel, its modes in one order (by
/// increasing natural frequency), so `result[c][i]` is mode i seen in channel c.
pub fn identify_multi(
    channels: &[&[f64]],
    dt_s: f64,
    opts: &Options,
) -> Result<Vec<Vec<Mode>>, IdentError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(IdentError::BadTimeStep(dt_s));
    }
    let Some(first) = channels.first() else {
        return Err(IdentError::BadOption {
            field: "channels",
            message: "no channel given".into(),
        });
    };
    if let Some(c) = channels.iter().position(|c| c.len() != first.len()) {
        return Err(IdentError::BadOption {
            field: "channels",
            message: format!(
                "channel {c} has {} samples, channel 0 has {}",
                channels[c].len(),
                first.len()
            ),
        });
    }
    for c in channels {
        if let Some((index, &value)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(IdentError::NonFinite { index, value });
        }
    }
    if !(opts.pencil_fraction > 0.0 && opts.pencil_fraction < 1.0) {
        return Err(IdentError::BadOption {
            field: "pencil_fraction",
            message: format!("must lie in (0, 1), got {}", opts.pencil_fraction),
        });
    }
    let n = first.len();
    let nch = channels.len();
    let min_order = match opts.order {
        Order::Fixed(0) => {
            return Err(IdentError::BadOption {
                field: "order",
                message: "a fixed order must be at least 1".into(),
            })
        }
        Order::Fixed(m) => m,
        Order::Auto { rel_threshold } => {
            if !(rel_threshold > 0.0 && rel_threshold < 1.0) {
                return Err(IdentError::BadOption {
                    field: "order.rel_threshold",
                    message: format!("must lie in (0, 1), got {rel_threshold}"),
                });
            }
            1
        }
    };
    // The pencil needs L >= M and N - L >= M (Hua & Sarkar): N >= 2M + 1 at the least;
    // with L = fraction * N that is N >= M / min(fraction, 1 - fraction) + 1.
    let frac = opts.pencil_fraction.min(1.0 - opts.pencil_fraction);
    let needed = ((min_order as f64 / frac).ceil() as usize + 1).max(2 * min_order + 1);
    if n < needed {
        return Err(IdentError::TooFewSamples {
            samples: n,
            order: min_order,
            needed,
        });
    }
    let l = ((n as f64 * opts.pencil_fraction).round() as usize).clamp(min_order, n - min_order);
    let rows = n - l;
    // Hankel matrices Y (rows x (L+1)), Y[i][j] = y[i + j], of every channel, stacked.
    let y = DMatrix::from_fn(rows * nch, l + 1, |i, j| channels[i / rows][i % rows + j]);
    let svd = y.svd(true, true);
    let v_t = svd.v_t.ok_or(IdentError::Numerical("SVD without V"))?;
    let sv = &svd.singular_values;
    // nalgebra sorts singular values in decreasing order.
    let smax = sv.iter().cloned().fold(0.0, f64::max);
    if smax == 0.0 {
        return Err(IdentError::ZeroSignal);
    }
    let rank_limit = sv.len().min(rows).min(l);
    let m = match opts.order {
        Order::Fixed(m) => m,
        Order::Auto { rel_threshold } => sv
            .iter()
            .take_while(|&&s| s > rel_threshold * smax)
            .count()
            .clamp(1, opts.max_order.max(1)),
    };
    if m > rank_limit {
        return Err(IdentError::TooFewSamples {
            samples: n,
            order: m,
            needed: ((m as f64 / frac).ceil() as usize + 1).max(2 * m + 1),
        });
    }
    // V' = first m right singular vectors as columns, (L+1) x m.
    let vp = v_t.rows(0, m).transpose();
    let v1 = vp.rows(0, l).into_owned();
    let v2 = vp.rows(1, l).into_owned();
    // The poles z_i are the eigenvalues of pinv(V1') V2' (m x m), by least squares.
    // (nalgebra 0.33's SVD-based pseudo_inverse loses accuracy on these nearly
    // orthonormal columns, 6e-4 in one case: QR does not.)
    let a = lstsq(v1, v2).ok_or(IdentError::Numerical("pencil least squares"))?;
    let schur = nalgebra::linalg::Schur::try_new(a, 1e-14, 10_000)
        .ok_or(IdentError::Numerical("eigenvalues did not converge"))?;
    let z: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();

    // Residues by least squares on all samples: sum_i R_i z_i^k = y_k, per channel.
    let vander = DMatrix::from_fn(n, m, |k, i| z[i].powu(k as u32));
    let rhs = DMatrix::from_fn(n, nch, |k, c| Complex::new(channels[c][k], 0.0));
    let res = lstsq(vander, rhs).ok_or(IdentError::Numerical("residues"))?;

    // The poles to report: the upper member of each conjugate pair, real poles once. A
    // pole at z = 0 or on the negative real axis has no continuous-time image within
    // the band (noise at the Nyquist frequency, or an artefact): skipped.
    let mut keep: Vec<(usize, Complex<f64>)> = z
        .iter()
        .enumerate()
        .filter(|(_, zi)| zi.im > 0.0 || (zi.im == 0.0 && zi.re > 0.0))
        .map(|(i, zi)| (i, zi.ln() / dt_s))
        .collect();
    keep.sort_by(|a, b| a.1.norm().total_cmp(&b.1.norm()));
    let modes = (0..nch)
        .map(|c| {
            keep.iter()
                .map(|&(i, s)| {
                    let r = res[(i, c)];
                    let real_pole = z[i].im == 0.0;
                    let wn = s.norm();
                    let (amplitude, phase) = if real_pole {
                        (r.re.abs(), if r.re < 0.0 { PI } else { 0.0 })
                    } else {
                        (2.0 * r.norm(), r.arg())
                    };
                    Mode {
                        freq_hz: wn / (2.0 * PI),
                        damped_freq_hz: if real_pole { 0.0 } else { s.im / (2.0 * PI) },
                        damping_ratio: if wn > 0.0 { -s.re / wn } else { 0.0 },
                        growth_rate_1_s: s.re,
                        amplitude,
                        phase_rad: phase,
                        pole_re_1_s: s.re,
                        pole_im_rad_s: if real_pole { 0.0 } else { s.im },
                    }
                })
                .collect()
        })
        .collect();
    Ok(modes)
}

/// The least-squares solution of `a x = b` (a tall, full column rank) by Householder QR.
fn lstsq<T: nalgebra::ComplexField>(a: DMatrix<T>, b: DMatrix<T>) -> Option<DMatrix<T>> {
    let qr = a.qr();
    let q = qr.q();
    let r = qr.r();
    r.solve_upper_triangular(&(q.adjoint() * b))
}

/// The identified mode whose damped frequency is closest to `freq_hz`, among modes
/// whose amplitude is at least `min_rel_amplitude` of the largest (to pass over the
/// weak noise poles a generous model order brings).
pub fn closest_mode(modes: &[Mode], freq_hz: f64, min_rel_amplitude: f64) -> Option<Mode> {
    let amax = modes.iter().map(|m| m.amplitude).fold(0.0, f64::max);
    modes
        .iter()
        .filter(|m| m.amplitude >= min_rel_amplitude * amax && m.damped_freq_hz > 0.0)
        .min_by(|a, b| {
            (a.damped_freq_hz - freq_hz)
                .abs()
                .total_cmp(&(b.damped_freq_hz - freq_hz).abs())
        })
        .copied()
}

/// The oscillatory mode with the lowest damping ratio (the first to cross zero as a
/// flutter speed is approached), among modes whose amplitude is at least
/// `min_rel_amplitude` of the largest.
pub fn least_damped(modes: &[Mode], min_rel_amplitude: f64) -> Option<Mode> {
    let amax = modes.iter().map(|m| m.amplitude).fold(0.0, f64::max);
    modes
        .iter()
        .filter(|m| m.amplitude >= min_rel_amplitude * amax && m.damped_freq_hz > 0.0)
        .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
        .copied()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    /// SplitMix64 (Steele, Lea & Flood, OOPSLA 2014) with Box-Muller normal deviates:
    /// a seeded generator, so a noisy test gives the same numbers on every machine.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self) -> f64 {
            ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
        }
    }

    /// Sum of damped cosines a exp(-zeta w t) cos(w_d t + phi), the analytic free
    /// response of uncoupled modes of natural frequency f and damping zeta.
    fn signal(modes: &[(f64, f64, f64, f64)], dt: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                modes
                    .iter()
                    .map(|&(f, zeta, a, phi)| {
                        let w = 2.0 * PI * f;
                        let wd = w * (1.0 - zeta * zeta).sqrt();
                        a * (-zeta * w * t).exp() * (wd * t + phi).cos()
                    })
                    .sum::<f64>()
            })
            .collect()
    }

    #[test]
    fn two_modes_with_noise() {
        // Issue 5: a synthetic two-mode signal with noise; frequency within 0.1 %,
        // damping ratio within 0.002 absolute. Modes 1.3 Hz / 4 % and 3.7 Hz / 1.5 %,
        // sampled at 50 Hz for 12 s, white noise of 2 % of the larger amplitude.
        let truth = [(1.3, 0.04, 1.0, 0.3), (3.7, 0.015, 0.6, -1.1)];
        let dt = 0.02;
        let mut y = vec![0.0; 600];
        for seed in [1u64, 2, 3, 4, 5] {
            let mut rng = Rng(seed);
            let clean = signal(&truth, dt, 600);
            for (v, c) in y.iter_mut().zip(&clean) {
                *v = c + 0.02 * rng.normal();
            }
            // Four poles: two oscillatory modes.
            let modes = identify(&y, dt, &Options::fixed(4)).unwrap();
            assert_eq!(modes.len(), 2, "seed {seed}: {modes:?}");
            for (m, &(f, zeta, a, _)) in modes.iter().zip(&truth) {
                eprintln!(
                    "seed {seed}: f rel err {:.2e}, zeta err {:.2e}, amp rel err {:.2e}",
                    (m.freq_hz - f) / f,
                    m.damping_ratio - zeta,
                    (m.amplitude - a) / a
                );
                assert!((m.freq_hz - f).abs() / f < 1e-3, "seed {seed}: {m:?}");
                assert!((m.damping_ratio - zeta).abs() < 0.002, "seed {seed}: {m:?}");
                // Amplitude: the noise is 2 % of the largest amplitude; 5 % is a loose
                // but failing bound for a fit over hundreds of samples.
                assert!((m.amplitude - a).abs() / a < 0.05, "seed {seed}: {m:?}");
            }
            // The automatic order, with the threshold above the noise floor, finds the
            // same two modes.
            let auto = Options {
                order: Order::Auto {
                    rel_threshold: 0.05,
                },
                ..Options::default()
            };
            let modes = identify(&y, dt, &auto).unwrap();
            assert_eq!(modes.len(), 2, "seed {seed}: {modes:?}");
            for (m, &(f, zeta, _, _)) in modes.iter().zip(&truth) {
                assert!((m.freq_hz - f).abs() / f < 1e-3, "seed {seed}: {m:?}");
                assert!((m.damping_ratio - zeta).abs() < 0.002, "seed {seed}: {m:?}");
            }
        }
    }

    #[test]
    fn clean_signal_is_exact() {
        // Noise-free exponentials are fitted exactly (to rounding): 1e-8.
        let truth = [(0.8, 0.1, 2.0, 0.0), (2.5, -0.01, 0.5, 0.7)];
        let dt = 0.05;
        let y = signal(&truth, dt, 300);
        let modes = identify(&y, dt, &Options::default()).unwrap();
        assert_eq!(modes.len(), 2, "{modes:?}");
        for (m, &(f, zeta, a, phi)) in modes.iter().zip(&truth) {
            assert!((m.freq_hz - f).abs() < 1e-8 * f, "{m:?}");
            assert!((m.damping_ratio - zeta).abs() < 1e-8, "{m:?}");
            assert!((m.amplitude - a).abs() < 1e-8, "{m:?}");
            assert!((m.phase_rad - phi).abs() < 1e-8, "{m:?}");
        }
        // The growing mode (zeta < 0) has a positive growth rate -zeta w.
        assert!(modes[1].growth_rate_1_s > 0.0);
    }

    #[test]
    fn two_channels_share_poles() {
        // Two sensors seeing the same two modes (1.3 Hz / 4 %, 3.7 Hz / 1.5 %) with
        // different amplitudes, each with 2 % noise of its largest amplitude: issue 5's
        // 0.1 % in frequency and 0.002 in damping; amplitudes within 5 %.
        let dt = 0.02;
        let a = signal(&[(1.3, 0.04, 1.0, 0.3), (3.7, 0.015, 0.6, -1.1)], dt, 600);
        let b = signal(&[(1.3, 0.04, 0.2, 2.0), (3.7, 0.015, 1.5, 0.4)], dt, 600);
        let mut rng = Rng(11);
        let a: Vec<f64> = a.iter().map(|v| v + 0.02 * rng.normal()).collect();
        let b: Vec<f64> = b.iter().map(|v| v + 0.03 * rng.normal()).collect();
        let m = identify_multi(&[&a, &b], dt, &Options::fixed(4)).unwrap();
        assert_eq!(m.len(), 2);
        for (c, amps) in [(0, [1.0, 0.6]), (1, [0.2, 1.5])] {
            assert_eq!(m[c].len(), 2, "{m:?}");
            for (i, (f, zeta)) in [(1.3, 0.04), (3.7, 0.015)].into_iter().enumerate() {
                let md = &m[c][i];
                assert!((md.freq_hz - f).abs() < 1e-3 * f, "{md:?}");
                assert!((md.damping_ratio - zeta).abs() < 0.002, "{md:?}");
                assert!(
                    (md.amplitude - amps[i]).abs() < 0.05 * amps[i],
                    "channel {c}: {md:?}"
                );
            }
        }
        assert!(matches!(
            identify_multi(&[&a, &b[..10]], dt, &Options::fixed(4)),
            Err(IdentError::BadOption {
                field: "channels",
                ..
            })
        ));
    }

    #[test]
    fn clean_signal_at_every_pencil_parameter() {
        // Noise-free exponentials are fitted exactly whatever the pencil parameter L
        // (Hua & Sarkar: any M <= L <= N - M); 1e-9. A regression: L = 167 of N = 500
        // once gave 1e-3 errors through an inaccurate pseudo-inverse.
        let truth = [(1.0, 0.02, 1.0, 0.0), (3.0, -0.01, 0.1, 0.0)];
        let y = signal(&truth, 0.02, 500);
        for frac in [0.2, 0.3, 1.0 / 3.0, 0.4, 0.5, 0.6] {
            let o = Options {
                pencil_fraction: frac,
                ..Options::fixed(4)
            };
            let modes = identify(&y, 0.02, &o).unwrap();
            for (m, &(f, zeta, a, _)) in modes.iter().zip(&truth) {
                assert!((m.freq_hz - f).abs() < 1e-9 * f, "L/N {frac}: {m:?}");
                assert!((m.damping_ratio - zeta).abs() < 1e-9, "L/N {frac}: {m:?}");
                assert!((m.amplitude - a).abs() < 1e-9, "L/N {frac}: {m:?}");
            }
        }
    }

    #[test]
    fn real_pole_is_reported() {
        // y = 3 exp(0.2 t): a real pole s = 0.2 (divergence), damping ratio -1.
        let dt = 0.1;
        let y: Vec<f64> = (0..50).map(|k| 3.0 * (0.2 * k as f64 * dt).exp()).collect();
        let modes = identify(&y, dt, &Options::default()).unwrap();
        assert_eq!(modes.len(), 1);
        assert!((modes[0].growth_rate_1_s - 0.2).abs() < 1e-9);
        assert_eq!(modes[0].damped_freq_hz, 0.0);
        assert!((modes[0].damping_ratio + 1.0).abs() < 1e-9);
        assert!((modes[0].amplitude - 3.0).abs() < 1e-9);
    }

    #[test]
    fn too_few_samples_for_the_order() {
        let y = [1.0, 0.5, 0.2, 0.1, 0.0, -0.1];
        match identify(&y, 0.1, &Options::fixed(4)) {
            Err(IdentError::TooFewSamples {
                samples: 6,
                order: 4,
                ..
            }) => {}
            other => panic!("expected TooFewSamples, got {other:?}"),
        }
        assert!(matches!(
            identify(&y, 0.0, &Options::fixed(1)),
            Err(IdentError::BadTimeStep(_))
        ));
        assert!(matches!(
            identify(&[0.0; 30], 0.1, &Options::default()),
            Err(IdentError::ZeroSignal)
        ));
        assert!(matches!(
            identify(
                &[1.0, f64::NAN, 0.0, 0.0, 1.0, 2.0, 3.0],
                0.1,
                &Options::fixed(1)
            ),
            Err(IdentError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn closest_mode_skips_weak_poles() {
        let modes = identify(
            &signal(&[(1.0, 0.02, 1.0, 0.0), (3.0, 0.02, 1e-4, 0.0)], 0.02, 500),
            0.02,
            &Options::fixed(4),
        )
        .unwrap();
        // The 3 Hz mode is weaker than 1 % of the largest: skipped.
        let m = closest_mode(&modes, 2.9, 0.01).unwrap();
        assert!((m.freq_hz - 1.0).abs() < 1e-6);
        // Least damped: 3 Hz (zeta -0.01, growing) over 1 Hz (0.02) when both count.
        let modes = identify(
            &signal(&[(1.0, 0.02, 1.0, 0.0), (3.0, -0.01, 0.1, 0.0)], 0.02, 500),
            0.02,
            &Options::fixed(4),
        )
        .unwrap();
        assert!((least_damped(&modes, 0.01).unwrap().freq_hz - 3.0).abs() < 1e-6);
        assert!((least_damped(&modes, 0.5).unwrap().freq_hz - 1.0).abs() < 1e-6);
    }
}
