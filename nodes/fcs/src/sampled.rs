//! Sampled parts of a diagram (`[[sampled]]` tables): a digital law that samples its
//! inputs at the start of a step and holds its outputs over every RK4 stage until its
//! next sample. See the crate docs, "Sampled parts", for the timing.
//!
//! Each continuous block of a sampled part is replaced by its zero-order-hold
//! (step-invariant) equivalent at the part's period `T`: a linear block
//! `x' = A x + B u, y = C x + D u` by `s_{j+1} = e^{AT} s_j + (int_0^T e^{As} ds) B u_j`,
//! `y_j = C s_j + D u_j` (for the integrator this is forward Euler, `s + k T u`, the
//! default method of Simulink's Discrete-Time Integrator). It is exact for an input
//! held over the sample, keeps every block's direct feedthrough as in the continuous
//! diagram (so a loop closed through a lag or an integrator stays free of algebraic
//! loops, which Tustin's D term would not), keeps the DC gain and maps stable poles to
//! stable poles at any `T`.

use crate::error::FcsError;
use crate::expr::{self, Scope};
use crate::linear::StateSpace;
use nalgebra::DMatrix;
use serde::Deserialize;
use std::path::Path;

/// A `[[sampled]]` table as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSampled {
    /// The sample period, s (a number or a parameter expression); a whole multiple
    /// of the run's step.
    pub period_s: toml::Value,
    /// "none" (default) or "one_sample".
    #[serde(default)]
    pub delay: Option<String>,
    /// Top-level blocks or subsystem instances in the part; absent: the whole diagram.
    #[serde(default)]
    pub blocks: Option<Vec<String>>,
}

/// The computation delay of a sampled part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delay {
    /// The outputs computed from the sample at `t_j` are seen from `t_j` on (at
    /// every stage of the sample's step and of the steps until the next sample).
    None,
    /// The outputs computed from the sample at `t_j` are seen from `t_{j+1} = t_j + T`
    /// on (one sample of computation delay; they start at zero).
    OneSample,
}

/// A checked `[[sampled]]` table.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sampling {
    pub period_s: f64,
    pub delay: Delay,
    pub blocks: Option<Vec<String>>,
}

/// Checks the `[[sampled]]` tables of `file`, evaluating periods in `scope`.
pub(crate) fn check(
    raw: &[RawSampled],
    scope: &Scope,
    file: &Path,
) -> Result<Vec<Sampling>, FcsError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, r) in raw.iter().enumerate() {
        let err =
            |field: &str, m: String| FcsError::new(file, "", format!("sampled[{i}].{field}"), m);
        let period_s = match &r.period_s {
            toml::Value::Integer(v) => Ok(*v as f64),
            toml::Value::Float(v) => Ok(*v),
            toml::Value::String(s) => expr::eval(s, scope),
            other => Err(format!(
                "expected a number or a parameter expression, got {}",
                other.type_str()
            )),
        }
        .map_err(|m| err("period_s", m))?;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(err(
                "period_s",
                format!("must be a positive number of seconds, got {period_s}"),
            ));
        }
        let delay = match r.delay.as_deref() {
            None | Some("none") => Delay::None,
            Some("one_sample") => Delay::OneSample,
            Some(o) => {
                return Err(err(
                    "delay",
                    format!("'{o}' is not a delay (\"none\" or \"one_sample\")"),
                ))
            }
        };
        if r.blocks.is_none() && raw.len() > 1 {
            return Err(err(
                "blocks",
                "a sampled table without `blocks` takes the whole diagram, so it must be the only one".into(),
            ));
        }
        if let Some(b) = &r.blocks {
            if b.is_empty() {
                return Err(err("blocks", "names no block".into()));
            }
        }
        out.push(Sampling {
            period_s,
            delay,
            blocks: r.blocks.clone(),
        });
    }
    Ok(out)
}

/// The zero-order-hold equivalent `(Ad, Bd)` of `x' = A x + B u` at period `t_s`,
/// from the exponential of the augmented matrix `[[A, B], [0, 0]] T`.
pub(crate) fn zoh(ss: &StateSpace, t_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = ss.states();
    let m = ss.b.ncols();
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(&ss.a * t_s));
    aug.view_mut((0, n), (n, m)).copy_from(&(&ss.b * t_s));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_of_a_lag_is_the_exponential() {
        // 1/(tau s + 1) with tau = 0.05 at T = 0.02: a = e^{-T/tau}, b = 1 - a (times
        // the realization's B/C split, so compare the discrete step response).
        let tau = 0.05;
        let ss = StateSpace {
            a: DMatrix::from_element(1, 1, -1.0 / tau),
            b: DMatrix::from_element(1, 1, 1.0 / tau),
            c: DMatrix::from_element(1, 1, 1.0),
            d: DMatrix::zeros(1, 1),
        };
        let (ad, bd) = zoh(&ss, 0.02);
        let a = (-0.02f64 / tau).exp();
        // Round-off of the Pade approximant of the exponential: a few ulps.
        assert!((ad[(0, 0)] - a).abs() < 4.0 * f64::EPSILON);
        assert!((bd[(0, 0)] - (1.0 - a)).abs() < 4.0 * f64::EPSILON);
    }
}
