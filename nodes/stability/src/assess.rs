//! Modes of recorded channels: frequency, damping, amplitude, which channels carry each
//! mode, stable or not, and the time to double or halve.
//!
//! All selected channels are fitted together with common poles ([`ident::identify_multi`],
//! the matrix pencil / ERA of the elastic issue), each channel first divided by its RMS
//! so that units do not weigh the fit. The model order comes from the singular values
//! (every one above `threshold` times the largest), capped at `max_order`.

use crate::record::Series;
use crate::StabilityError;
use std::fmt::Write as _;

/// Options of an assessment.
#[derive(Debug, Clone, PartialEq)]
pub struct AssessOptions {
    /// Time window `t0..t1`, s (default: the whole recording).
    pub window: Option<(f64, f64)>,
    /// Relative singular-value threshold of the order selection.
    pub threshold: f64,
    /// The largest model order (poles; two per oscillatory mode).
    pub max_order: usize,
    /// A fixed model order instead of the automatic one.
    pub order: Option<usize>,
    /// Decimate so that at most this many samples per channel enter the fit.
    pub max_samples: usize,
    /// Modes whose amplitude (in RMS units of their strongest channel) is below this
    /// fraction of the strongest mode's are dropped as fit residue.
    pub min_rel_amplitude: f64,
}

impl Default for AssessOptions {
    fn default() -> Self {
        Self {
            window: None,
            // Simulated signals are noise-free: the floor is round-off and integration
            // error, far below 1e-6 of the response.
            threshold: 1e-7,
            max_order: 16,
            order: None,
            max_samples: 600,
            min_rel_amplitude: 1e-3,
        }
    }
}

/// One identified mode.
#[derive(Debug, Clone, PartialEq)]
pub struct AssessedMode {
    /// Undamped natural frequency, Hz (0 for a real pole).
    pub freq_hz: f64,
    /// Damped frequency, Hz (0 for a real pole).
    pub damped_freq_hz: f64,
    /// Damping ratio; negative when the mode grows; +1/-1 for a real pole.
    pub damping_ratio: f64,
    /// Re(s), 1/s.
    pub growth_rate_1_s: f64,
    /// (channel name, amplitude in its units at the window start), strongest first
    /// (strength measured in RMS units of each channel).
    pub channels: Vec<(String, f64)>,
    /// Largest amplitude in RMS units of a channel.
    pub strength: f64,
}

impl AssessedMode {
    pub fn is_oscillatory(&self) -> bool {
        self.damped_freq_hz > 0.0
    }

    /// Time to double (growing) or to halve (decaying) amplitude, s; infinite when neutral.
    pub fn time_to_double_or_half_s(&self) -> f64 {
        std::f64::consts::LN_2 / self.growth_rate_1_s.abs()
    }

    /// "stable", "unstable", or "neutral" when the amplitude changes by less than 0.1 %
    /// over `window_s`.
    pub fn status(&self, window_s: f64) -> &'static str {
        if (self.growth_rate_1_s * window_s).abs() < 1e-3 {
            "neutral"
        } else if self.growth_rate_1_s > 0.0 {
            "unstable"
        } else {
            "stable"
        }
    }
}

/// The result of an assessment.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// Window actually used, s.
    pub t_start_s: f64,
    pub t_end_s: f64,
    /// Samples per channel in the fit, and their spacing, s.
    pub samples: usize,
    pub dt_s: f64,
    /// Channels fitted.
    pub channels: Vec<String>,
    /// Modes, by increasing natural frequency.
    pub modes: Vec<AssessedMode>,
}

impl Assessment {
    /// The least damped oscillatory mode.
    pub fn least_damped(&self) -> Option<&AssessedMode> {
        self.modes
            .iter()
            .filter(|m| m.is_oscillatory())
            .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
    }

    /// The table that `asesim assess` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let span = self.t_end_s - self.t_start_s;
        let _ = writeln!(
            s,
            "window {:.6} .. {:.6} s, {} samples per channel every {} s (modes above {:.4} Hz alias), {} channels",
            self.t_start_s,
            self.t_end_s,
            self.samples,
            self.dt_s,
            0.5 / self.dt_s,
            self.channels.len()
        );
        let _ = writeln!(
            s,
            "{:>3} {:>11} {:>11} {:>10} {:>11} {:>12} {:>9} {:>18}  channels (amplitude)",
            "#",
            "f_n [Hz]",
            "f_d [Hz]",
            "zeta",
            "Re(s) [1/s]",
            "amplitude",
            "status",
            "t_double/half [s]"
        );
        for (i, m) in self.modes.iter().enumerate() {
            let status = m.status(span);
            let t2 = m.time_to_double_or_half_s();
            let t2s = if status == "neutral" {
                "-".to_owned()
            } else {
                format!(
                    "{} {:.4}",
                    if m.growth_rate_1_s > 0.0 {
                        "double"
                    } else {
                        "half"
                    },
                    t2
                )
            };
            let (f_n, f_d) = if m.is_oscillatory() {
                (
                    format!("{:.6}", m.freq_hz),
                    format!("{:.6}", m.damped_freq_hz),
                )
            } else {
                ("real".to_owned(), "-".to_owned())
            };
            let amp = m.channels.first().map_or(0.0, |c| c.1);
            let chans: Vec<String> = m
                .channels
                .iter()
                .take(3)
                .map(|(n, a)| format!("{n} ({a:.4e})"))
                .collect();
            let more = if m.channels.len() > 3 {
                format!(" +{} more", m.channels.len() - 3)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:>3} {:>11} {:>11} {:>10.6} {:>11.5} {:>12.4e} {:>9} {:>18}  {}{}",
                i + 1,
                f_n,
                f_d,
                m.damping_ratio,
                m.growth_rate_1_s,
                amp,
                status,
                t2s,
                chans.join(", "),
                more
            );
        }
        if let Some(m) = self.least_damped() {
            let _ = writeln!(
                s,
                "least damped oscillatory mode: {:.6} Hz, zeta {:.6}: {}",
                m.freq_hz,
                m.damping_ratio,
                m.status(span)
            );
        }
        s
    }
}

/// Assesses channels `channels` (indices into `series`) of a recording.
pub fn assess_series(
    series: &Series,
    channels: &[usize],
    opts: &AssessOptions,
) -> Result<Assessment, StabilityError> {
    let n = series.len();
    let (k0, k1) = match opts.window {
        None => (0, n),
        Some((a, b)) => {
            let t_last = series.time(n.saturating_sub(1));
            if !(a.is_finite() && b.is_finite() && b > a) {
                return Err(StabilityError::Window(format!(
                    "window {a}..{b} s: the end must be after the start"
                )));
            }
            if b < series.t0_s || a > t_last {
                return Err(StabilityError::Window(format!(
                    "window {a}..{b} s is outside the recording ({} .. {} s)",
                    series.t0_s, t_last
                )));
            }
            let k0 = ((a - series.t0_s) / series.dt_s).ceil().max(0.0) as usize;
            let k1 = (((b - series.t0_s) / series.dt_s).floor() as usize + 1).min(n);
            (k0, k1)
        }
    };
    let names: Vec<String> = channels.iter().map(|&c| series.names[c].clone()).collect();
    let sig: Vec<&[f64]> = channels
        .iter()
        .map(|&c| &series.data[c][k0..k1.max(k0)])
        .collect();
    let mut a = assess_signals(&names, &sig, series.dt_s, opts)?;
    a.t_start_s = series.time(k0);
    a.t_end_s = series.time(k1.max(k0 + 1) - 1);
    Ok(a)
}

/// Assesses signals sampled every `dt_s` (named `names`), all from t = 0.
pub fn assess_signals(
    names: &[String],
    signals: &[&[f64]],
    dt_s: f64,
    opts: &AssessOptions,
) -> Result<Assessment, StabilityError> {
    let n = signals.first().map_or(0, |s| s.len());
    let decimate = n.div_ceil(opts.max_samples.max(8)).max(1);
    let mut used_names = Vec::new();
    let mut scaled: Vec<Vec<f64>> = Vec::new();
    let mut rms = Vec::new();
    for (name, s) in names.iter().zip(signals) {
        if let Some(i) = s.iter().position(|x| !x.is_finite()) {
            return Err(StabilityError::Window(format!(
                "{name}: sample {i} of the window is not finite ({})",
                s[i]
            )));
        }
        let y: Vec<f64> = s.iter().step_by(decimate).copied().collect();
        let r = (y.iter().map(|x| x * x).sum::<f64>() / y.len().max(1) as f64).sqrt();
        if r == 0.0 {
            continue;
        }
        used_names.push(name.clone());
        scaled.push(y.iter().map(|x| x / r).collect());
        rms.push(r);
    }
    if scaled.is_empty() {
        return Err(StabilityError::Window(
            "every selected channel is identically zero in the window: nothing to identify".into(),
        ));
    }
    let samples = scaled[0].len();
    let dt = dt_s * decimate as f64;
    let iopts = ident::Options {
        order: match opts.order {
            Some(o) => ident::Order::Fixed(o),
            None => ident::Order::Auto {
                rel_threshold: opts.threshold,
            },
        },
        max_order: opts.max_order,
        ..ident::Options::default()
    };
    let refs: Vec<&[f64]> = scaled.iter().map(Vec::as_slice).collect();
    let per_channel = ident::identify_multi(&refs, dt, &iopts).map_err(|e| match e {
        ident::IdentError::TooFewSamples {
            samples,
            order,
            needed,
        } => StabilityError::Window(format!(
            "the window has {samples} samples per channel (after decimating by {decimate}), too few for model order {order}: at least {needed} are needed (widen the window or lower the order)"
        )),
        other => StabilityError::Ident(other),
    })?;
    let n_modes = per_channel.first().map_or(0, Vec::len);
    let mut modes = Vec::with_capacity(n_modes);
    for (i, &m0) in per_channel[0].iter().enumerate().take(n_modes) {
        let mut chans: Vec<(String, f64, f64)> = (0..used_names.len())
            .map(|c| {
                let a = per_channel[c][i].amplitude;
                (used_names[c].clone(), a * rms[c], a)
            })
            .collect();
        chans.sort_by(|a, b| b.2.total_cmp(&a.2));
        let strength = chans.first().map_or(0.0, |c| c.2);
        // Channels that carry the mode: within a factor 100 of its strongest channel.
        let channels = chans
            .into_iter()
            .filter(|c| c.2 >= 1e-2 * strength)
            .map(|c| (c.0, c.1))
            .collect();
        modes.push(AssessedMode {
            freq_hz: m0.freq_hz,
            damped_freq_hz: m0.damped_freq_hz,
            damping_ratio: m0.damping_ratio,
            growth_rate_1_s: m0.growth_rate_1_s,
            channels,
            strength,
        });
    }
    let top = modes.iter().map(|m| m.strength).fold(0.0, f64::max);
    modes.retain(|m| m.strength >= opts.min_rel_amplitude * top);
    Ok(Assessment {
        t_start_s: 0.0,
        t_end_s: (n.max(1) - 1) as f64 * dt_s,
        samples,
        dt_s: dt,
        channels: used_names,
        modes,
    })
}
