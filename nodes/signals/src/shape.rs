//! The signal shapes, their closed forms and their configuration.

use crate::random;
use serde::Deserialize;
use std::f64::consts::{PI, TAU};

/// A configuration error in one signal: the field (relative to the signal's table, e.g.
/// `duration_s`) and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SignalError {
    pub field: String,
    pub message: String,
}

impl SignalError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The same error with `prefix.` in front of its field.
    pub fn within(self, prefix: &str) -> Self {
        Self {
            field: if self.field.is_empty() {
                prefix.to_owned()
            } else {
                format!("{prefix}.{}", self.field)
            },
            message: self.message,
        }
    }
}

/// How a chirp's frequency moves from `f0_hz` to `f1_hz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sweep {
    /// f(tau) = f0 + (f1 - f0) tau / T.
    Linear,
    /// f(tau) = f0 (f1/f0)^(tau/T): equal time per octave.
    Logarithmic,
}

/// The distribution of a random signal's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distribution {
    /// Uniform in [-amplitude, amplitude).
    Uniform,
    /// Normal with mean 0 and standard deviation `amplitude`.
    Gaussian,
}

/// How a schedule moves between its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Straight lines between the points.
    Linear,
    /// Each value held until the next point's time.
    Hold,
}

/// One shape and its parameters, as functions of `tau = t - start_s`.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// `amplitude` for tau >= 0.
    Step { amplitude: f64 },
    /// `amplitude` for 0 <= tau < duration.
    Pulse { amplitude: f64, duration_s: f64 },
    /// `+amplitude` for 0 <= tau < duration/2, `-amplitude` for duration/2 <= tau < duration.
    Doublet { amplitude: f64, duration_s: f64 },
    /// 0 to `amplitude` linearly over `duration_s`, then held.
    Ramp { amplitude: f64, duration_s: f64 },
    /// `amplitude sin(2 pi f tau + phase)` for tau >= 0.
    Sine {
        amplitude: f64,
        frequency_hz: f64,
        phase_rad: f64,
    },
    /// `amplitude sin(phi(tau) + phase)` for 0 <= tau <= duration, with phi the integral
    /// of 2 pi f(tau) (see [`Sweep`]).
    Chirp {
        amplitude: f64,
        f0_hz: f64,
        f1_hz: f64,
        duration_s: f64,
        sweep: Sweep,
        phase_rad: f64,
    },
    /// `sum_i a_i sin(2 pi f_i tau + phase_i)` for tau >= 0.
    SumOfSines {
        amplitudes: Vec<f64>,
        frequencies_hz: Vec<f64>,
        phases_rad: Vec<f64>,
    },
    /// Sample `floor(tau / hold_s)` of the counter-based sequence of `seed`, held for
    /// `hold_s`, for tau >= 0.
    Random {
        amplitude: f64,
        seed: u64,
        hold_s: f64,
        distribution: Distribution,
    },
    /// A piecewise-linear (or held) table of (tau, value); the first value before the
    /// first time, the last after the last.
    Schedule {
        times_s: Vec<f64>,
        values: Vec<f64>,
        interpolation: Interpolation,
    },
    /// The discrete gust of CS-25.341(a): `amplitude/2 (1 - cos(2 pi tau / duration))` for
    /// 0 <= tau <= duration (peak `amplitude` at duration/2; duration = 2H/V for a gust
    /// gradient distance H flown at true airspeed V).
    OneMinusCosine { amplitude: f64, duration_s: f64 },
}

/// A shape placed in time, with an offset: the value at `t` is
/// `offset + shape(t - start_s)`, and the shape is zero before `start_s` (a schedule holds
/// its first value instead) and, when `duration_s` is given to a sine, sum of sines or
/// random signal, zero from `start_s + duration_s` on.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub start_s: f64,
    pub offset: f64,
    /// End of the active window of a sine, sum of sines or random signal, relative to start.
    pub window_s: Option<f64>,
    pub shape: Shape,
}

/// Times within this fraction of max(1 s, |t|) of a discontinuity count as on it, so that
/// an edge placed on a step boundary switches at that step whatever the rounding of
/// `t0 + k dt` (which is within a few ulps of the decimal the user wrote).
pub const EDGE_TOLERANCE: f64 = 1e-9;

/// `a >= b` up to the edge tolerance `tol`.
fn at_or_after(a: f64, b: f64, tol: f64) -> bool {
    a >= b - tol
}

impl Signal {
    /// The value at time `t_s` (computed from the integer step, e.g. [`lockstep::Ctx`]'s
    /// `t_s`, or [`Signal::value_at_step`]).
    pub fn value(&self, t_s: f64) -> f64 {
        let tol = EDGE_TOLERANCE * t_s.abs().max(1.0);
        let tau = t_s - self.start_s;
        let active =
            at_or_after(tau, 0.0, tol) && self.window_s.is_none_or(|w| !at_or_after(tau, w, tol));
        let s = match &self.shape {
            Shape::Schedule {
                times_s,
                values,
                interpolation,
            } => schedule(times_s, values, *interpolation, tau, tol),
            _ if !active => 0.0,
            Shape::Step { amplitude } => *amplitude,
            Shape::Pulse {
                amplitude,
                duration_s,
            } => {
                if at_or_after(tau, *duration_s, tol) {
                    0.0
                } else {
                    *amplitude
                }
            }
            Shape::Doublet {
                amplitude,
                duration_s,
            } => {
                if at_or_after(tau, *duration_s, tol) {
                    0.0
                } else if at_or_after(tau, 0.5 * duration_s, tol) {
                    -amplitude
                } else {
                    *amplitude
                }
            }
            Shape::Ramp {
                amplitude,
                duration_s,
            } => amplitude * (tau / duration_s).clamp(0.0, 1.0),
            Shape::Sine {
                amplitude,
                frequency_hz,
                phase_rad,
            } => amplitude * (TAU * frequency_hz * tau + phase_rad).sin(),
            Shape::Chirp {
                amplitude,
                duration_s,
                phase_rad,
                ..
            } => {
                if tau > *duration_s {
                    0.0
                } else {
                    amplitude * (self.chirp_phase_rad(tau).unwrap_or(0.0) + phase_rad).sin()
                }
            }
            Shape::SumOfSines {
                amplitudes,
                frequencies_hz,
                phases_rad,
            } => amplitudes
                .iter()
                .zip(frequencies_hz)
                .zip(phases_rad)
                .map(|((a, f), p)| a * (TAU * f * tau + p).sin())
                .sum(),
            Shape::Random {
                amplitude,
                seed,
                hold_s,
                distribution,
            } => {
                let i = sample_index(tau, *hold_s);
                amplitude
                    * match distribution {
                        Distribution::Uniform => random::uniform(*seed, i),
                        Distribution::Gaussian => random::gaussian(*seed, i),
                    }
            }
            Shape::OneMinusCosine {
                amplitude,
                duration_s,
            } => {
                if tau > *duration_s {
                    0.0
                } else {
                    0.5 * amplitude * (1.0 - (TAU * tau / duration_s).cos())
                }
            }
        };
        self.offset + s
    }

    /// The value at fraction `frac` of step `step` (time `t0 + (step + frac) dt`, the one
    /// formula of [`lockstep::scenario::stage_time`]).
    pub fn value_at_step(&self, t0_s: f64, dt_s: f64, step: u64, frac: f64) -> f64 {
        self.value(lockstep::scenario::stage_time(t0_s, dt_s, step, frac))
    }

    /// A chirp's phase (without its constant phase) at `tau`, rad: the integral of
    /// 2 pi f from 0 to tau. `None` if this is not a chirp.
    pub fn chirp_phase_rad(&self, tau: f64) -> Option<f64> {
        let Shape::Chirp {
            f0_hz,
            f1_hz,
            duration_s,
            sweep,
            ..
        } = &self.shape
        else {
            return None;
        };
        let (f0, f1, d) = (*f0_hz, *f1_hz, *duration_s);
        Some(match sweep {
            Sweep::Linear => TAU * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / d),
            Sweep::Logarithmic => {
                let ln_k = (f1 / f0).ln();
                if ln_k.abs() < 1e-12 {
                    TAU * f0 * tau
                } else {
                    // exp_m1 keeps the phase accurate near tau = 0.
                    TAU * f0 * d / ln_k * (ln_k * tau / d).exp_m1()
                }
            }
        })
    }

    /// A chirp's instantaneous frequency at `tau`, Hz. `None` if this is not a chirp.
    pub fn chirp_frequency_hz(&self, tau: f64) -> Option<f64> {
        let Shape::Chirp {
            f0_hz,
            f1_hz,
            duration_s,
            sweep,
            ..
        } = &self.shape
        else {
            return None;
        };
        let x = tau / duration_s;
        Some(match sweep {
            Sweep::Linear => f0_hz + (f1_hz - f0_hz) * x,
            Sweep::Logarithmic => f0_hz * (f1_hz / f0_hz).powf(x),
        })
    }

    /// Multiplies every value of the signal by `k` (a unit conversion at load).
    pub fn scaled(mut self, k: f64) -> Self {
        self.offset *= k;
        match &mut self.shape {
            Shape::Step { amplitude }
            | Shape::Pulse { amplitude, .. }
            | Shape::Doublet { amplitude, .. }
            | Shape::Ramp { amplitude, .. }
            | Shape::Sine { amplitude, .. }
            | Shape::Chirp { amplitude, .. }
            | Shape::Random { amplitude, .. }
            | Shape::OneMinusCosine { amplitude, .. } => *amplitude *= k,
            Shape::SumOfSines { amplitudes, .. } => amplitudes.iter_mut().for_each(|a| *a *= k),
            Shape::Schedule { values, .. } => values.iter_mut().for_each(|v| *v *= k),
        }
        self
    }
}

/// The index of the hold period containing `tau >= 0`; a tau within the edge tolerance of
/// a period boundary belongs to the period that starts there.
fn sample_index(tau: f64, hold_s: f64) -> u64 {
    let q = (tau / hold_s).max(0.0);
    let r = q.round();
    let i = if (q - r).abs() <= EDGE_TOLERANCE * r.max(1.0) {
        r
    } else {
        q.floor()
    };
    // f64 -> u64 saturates; a run never gets near 2^64 samples.
    i as u64
}

fn schedule(times: &[f64], values: &[f64], interp: Interpolation, tau: f64, tol: f64) -> f64 {
    // Checked at load: at least one point, times strictly increasing, same lengths.
    let (Some(&first), Some(&last)) = (values.first(), values.last()) else {
        return 0.0;
    };
    // The last point at or before tau (binary search: tables can be long).
    let n = times.partition_point(|&ti| at_or_after(tau, ti, tol));
    if n == 0 {
        return first;
    }
    if n >= times.len() {
        return last;
    }
    let i = n - 1;
    match interp {
        Interpolation::Hold => values[i],
        Interpolation::Linear => {
            let w = ((tau - times[i]) / (times[i + 1] - times[i])).clamp(0.0, 1.0);
            values[i] + w * (values[i + 1] - values[i])
        }
    }
}

/// Every key a signal table may hold, for the raw parse (each shape takes a subset).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[serde(default)]
    start_s: f64,
    #[serde(default)]
    offset: f64,
    amplitude: Option<f64>,
    duration_s: Option<f64>,
    frequency_hz: Option<f64>,
    phase_rad: Option<f64>,
    f0_hz: Option<f64>,
    f1_hz: Option<f64>,
    sweep: Option<String>,
    amplitudes: Option<Vec<f64>>,
    frequencies_hz: Option<Vec<f64>>,
    phases_rad: Option<Vec<f64>>,
    seed: Option<u64>,
    hold_s: Option<f64>,
    distribution: Option<String>,
    times_s: Option<Vec<f64>>,
    values: Option<Vec<f64>>,
    interpolation: Option<String>,
}

/// The shape names and the keys each takes besides `start_s` and `offset`.
pub const SHAPES: &[(&str, &[&str])] = &[
    ("step", &["amplitude"]),
    ("pulse", &["amplitude", "duration_s"]),
    ("doublet", &["amplitude", "duration_s"]),
    ("ramp", &["amplitude", "duration_s"]),
    (
        "sine",
        &["amplitude", "frequency_hz", "phase_rad", "duration_s"],
    ),
    (
        "chirp",
        &[
            "amplitude",
            "f0_hz",
            "f1_hz",
            "duration_s",
            "sweep",
            "phase_rad",
        ],
    ),
    (
        "sum_of_sines",
        &["amplitudes", "frequencies_hz", "phases_rad", "duration_s"],
    ),
    (
        "random",
        &["amplitude", "seed", "hold_s", "distribution", "duration_s"],
    ),
    ("schedule", &["times_s", "values", "interpolation"]),
    ("one_minus_cosine", &["amplitude", "duration_s"]),
];

/// Keys every shape takes.
const COMMON: &[&str] = &["start_s", "offset"];

fn required<T>(v: Option<T>, name: &str, shape: &str) -> Result<T, SignalError> {
    v.ok_or_else(|| SignalError::new(name, format!("is required for shape '{shape}'")))
}

fn finite(v: f64, name: &str) -> Result<f64, SignalError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(SignalError::new(name, format!("must be finite, got {v}")))
    }
}

fn positive(v: f64, name: &str, unit: &str) -> Result<f64, SignalError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(SignalError::new(
            name,
            format!("must be a positive number of {unit}, got {v}"),
        ))
    }
}

impl Signal {
    /// Parses a signal from its table (the `shape` key names the shape; every other key
    /// must be one of that shape's, see [`SHAPES`]). Errors name the key.
    pub fn from_table(table: &toml::Table) -> Result<Self, SignalError> {
        let shape = match table.get("shape") {
            Some(toml::Value::String(s)) => s.as_str(),
            Some(other) => {
                return Err(SignalError::new(
                    "shape",
                    format!("must be a string, got {}", other.type_str()),
                ))
            }
            None => return Err(SignalError::new("shape", "is required")),
        };
        let names: Vec<&str> = SHAPES.iter().map(|(n, _)| *n).collect();
        let Some((_, keys)) = SHAPES.iter().find(|(n, _)| *n == shape) else {
            return Err(SignalError::new(
                "shape",
                format!("unknown shape '{shape}' (known: {})", names.join(", ")),
            ));
        };
        let mut rest = table.clone();
        rest.remove("shape");
        for k in rest.keys() {
            if !COMMON.contains(&k.as_str()) && !keys.contains(&k.as_str()) {
                let mut allowed: Vec<&str> = COMMON.to_vec();
                allowed.extend_from_slice(keys);
                return Err(SignalError::new(
                    k.as_str(),
                    format!(
                        "unknown field for shape '{shape}' (its fields: {})",
                        allowed.join(", ")
                    ),
                ));
            }
        }
        let raw: Raw =
            toml::Value::Table(rest.clone())
                .try_into()
                .map_err(|e: toml::de::Error| {
                    // serde's type errors do not say which key: find it by parsing each
                    // key alone (every key of Raw is optional).
                    let bad = rest.iter().find(|(k, v)| {
                        let mut one = toml::Table::new();
                        one.insert((*k).clone(), (*v).clone());
                        toml::Value::Table(one).try_into::<Raw>().is_err()
                    });
                    SignalError::new(
                        bad.map(|(k, _)| k.as_str()).unwrap_or(""),
                        e.message().to_owned(),
                    )
                })?;
        Self::from_raw(shape, raw)
    }

    fn from_raw(shape: &str, r: Raw) -> Result<Self, SignalError> {
        let start_s = finite(r.start_s, "start_s")?;
        let offset = finite(r.offset, "offset")?;
        let amp = |r: &Raw| -> Result<f64, SignalError> {
            finite(required(r.amplitude, "amplitude", shape)?, "amplitude")
        };
        let dur = |r: &Raw| -> Result<f64, SignalError> {
            positive(
                required(r.duration_s, "duration_s", shape)?,
                "duration_s",
                "s",
            )
        };
        let window = |r: &Raw| -> Result<Option<f64>, SignalError> {
            r.duration_s
                .map(|d| positive(d, "duration_s", "s"))
                .transpose()
        };
        let phase = |r: &Raw| finite(r.phase_rad.unwrap_or(0.0), "phase_rad");
        let mut window_s = None;
        let shape = match shape {
            "step" => Shape::Step {
                amplitude: amp(&r)?,
            },
            "pulse" => Shape::Pulse {
                amplitude: amp(&r)?,
                duration_s: dur(&r)?,
            },
            "doublet" => Shape::Doublet {
                amplitude: amp(&r)?,
                duration_s: dur(&r)?,
            },
            "ramp" => Shape::Ramp {
                amplitude: amp(&r)?,
                duration_s: dur(&r)?,
            },
            "one_minus_cosine" => Shape::OneMinusCosine {
                amplitude: amp(&r)?,
                duration_s: dur(&r)?,
            },
            "sine" => {
                window_s = window(&r)?;
                Shape::Sine {
                    amplitude: amp(&r)?,
                    frequency_hz: positive(
                        required(r.frequency_hz, "frequency_hz", shape)?,
                        "frequency_hz",
                        "Hz",
                    )?,
                    phase_rad: phase(&r)?,
                }
            }
            "chirp" => {
                let f0 = positive(required(r.f0_hz, "f0_hz", shape)?, "f0_hz", "Hz")?;
                let f1 = positive(required(r.f1_hz, "f1_hz", shape)?, "f1_hz", "Hz")?;
                let sweep = match r.sweep.as_deref().unwrap_or("linear") {
                    "linear" => Sweep::Linear,
                    "logarithmic" => Sweep::Logarithmic,
                    other => {
                        return Err(SignalError::new(
                            "sweep",
                            format!("unknown sweep '{other}' (known: linear, logarithmic)"),
                        ))
                    }
                };
                Shape::Chirp {
                    amplitude: amp(&r)?,
                    f0_hz: f0,
                    f1_hz: f1,
                    duration_s: dur(&r)?,
                    sweep,
                    phase_rad: phase(&r)?,
                }
            }
            "sum_of_sines" => {
                window_s = window(&r)?;
                let a = required(r.amplitudes, "amplitudes", shape)?;
                let f = required(r.frequencies_hz, "frequencies_hz", shape)?;
                if a.is_empty() {
                    return Err(SignalError::new("amplitudes", "must not be empty"));
                }
                if f.len() != a.len() {
                    return Err(SignalError::new(
                        "frequencies_hz",
                        format!("has {} entries, amplitudes has {}", f.len(), a.len()),
                    ));
                }
                let p = r.phases_rad.unwrap_or_else(|| vec![0.0; a.len()]);
                if p.len() != a.len() {
                    return Err(SignalError::new(
                        "phases_rad",
                        format!("has {} entries, amplitudes has {}", p.len(), a.len()),
                    ));
                }
                for (i, v) in a.iter().enumerate() {
                    finite(*v, &format!("amplitudes[{i}]"))?;
                }
                for (i, v) in f.iter().enumerate() {
                    positive(*v, &format!("frequencies_hz[{i}]"), "Hz")?;
                }
                for (i, v) in p.iter().enumerate() {
                    finite(*v, &format!("phases_rad[{i}]"))?;
                }
                Shape::SumOfSines {
                    amplitudes: a,
                    frequencies_hz: f,
                    phases_rad: p,
                }
            }
            "random" => {
                window_s = window(&r)?;
                let distribution = match r.distribution.as_deref().unwrap_or("uniform") {
                    "uniform" => Distribution::Uniform,
                    "gaussian" => Distribution::Gaussian,
                    other => {
                        return Err(SignalError::new(
                            "distribution",
                            format!("unknown distribution '{other}' (known: uniform, gaussian)"),
                        ))
                    }
                };
                Shape::Random {
                    amplitude: amp(&r)?,
                    seed: required(r.seed, "seed", shape)?,
                    hold_s: positive(required(r.hold_s, "hold_s", shape)?, "hold_s", "s")?,
                    distribution,
                }
            }
            "schedule" => {
                let t = required(r.times_s, "times_s", shape)?;
                let v = required(r.values, "values", shape)?;
                if t.is_empty() {
                    return Err(SignalError::new("times_s", "must have at least one point"));
                }
                if v.len() != t.len() {
                    return Err(SignalError::new(
                        "values",
                        format!("has {} entries, times_s has {}", v.len(), t.len()),
                    ));
                }
                for (i, x) in t.iter().enumerate() {
                    finite(*x, &format!("times_s[{i}]"))?;
                }
                for (i, x) in v.iter().enumerate() {
                    finite(*x, &format!("values[{i}]"))?;
                }
                if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
                    return Err(SignalError::new(
                        format!("times_s[{}]", i + 1),
                        format!(
                            "times must be strictly increasing, but {} s follows {} s",
                            t[i + 1],
                            t[i]
                        ),
                    ));
                }
                let interpolation = match r.interpolation.as_deref().unwrap_or("linear") {
                    "linear" => Interpolation::Linear,
                    "hold" => Interpolation::Hold,
                    other => {
                        return Err(SignalError::new(
                            "interpolation",
                            format!("unknown interpolation '{other}' (known: linear, hold)"),
                        ))
                    }
                };
                Shape::Schedule {
                    times_s: t,
                    values: v,
                    interpolation,
                }
            }
            // Unreachable: from_table checked the name against SHAPES.
            other => {
                return Err(SignalError::new(
                    "shape",
                    format!("unknown shape '{other}'"),
                ))
            }
        };
        Ok(Self {
            start_s,
            offset,
            window_s,
            shape,
        })
    }
}

/// Degrees to radians, for the `_deg` convenience fields.
pub const DEG_TO_RAD: f64 = PI / 180.0;
