//! The `inputs` discipline's modules: a message whose every field is a base value plus
//! the sum of the signals configured on it.

use crate::shape::{Signal, SignalError, DEG_TO_RAD};
use lockstep::{Ctx, InputSpec, Inputs, Module, ModuleError, OutputSpec};
use msgs::{ControlInputs, Gust, Payload, PayloadKind, PilotCommands};
use serde::Deserialize;

/// Which message a source publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// `msgs::ControlInputs` on port `controls`.
    Surfaces,
    /// `msgs::PilotCommands` on port `commands`.
    Pilot,
    /// `msgs::Gust` on port `gust`.
    Gust,
}

/// The most fields a source's message has.
const MAX_FIELDS: usize = 4;

impl SourceKind {
    /// The module name in a scenario.
    pub fn module(self) -> &'static str {
        match self {
            SourceKind::Surfaces => "surfaces",
            SourceKind::Pilot => "pilot",
            SourceKind::Gust => "gust",
        }
    }

    /// The config names of the message's fields, in the order [`SourceKind::payload`] takes
    /// them (the message's own field names; the gust's NED vector is split by axis).
    pub fn fields(self) -> &'static [&'static str] {
        match self {
            SourceKind::Surfaces => &["elevator_rad", "aileron_rad", "rudder_rad", "throttle"],
            SourceKind::Pilot => &["nz_cmd_g", "roll_rate_cmd_rad_s", "pedal_rad", "throttle"],
            SourceKind::Gust => &["wind_north_m_s", "wind_east_m_s", "wind_down_m_s"],
        }
    }

    /// The output port's name and kind.
    pub fn port(self) -> (&'static str, PayloadKind) {
        match self {
            SourceKind::Surfaces => ("controls", PayloadKind::ControlInputs),
            SourceKind::Pilot => ("commands", PayloadKind::PilotCommands),
            SourceKind::Gust => ("gust", PayloadKind::Gust),
        }
    }

    /// The message from field values in [`SourceKind::fields`] order.
    pub fn payload(self, v: &[f64; MAX_FIELDS]) -> Payload {
        match self {
            SourceKind::Surfaces => ControlInputs {
                elevator_rad: v[0],
                aileron_rad: v[1],
                rudder_rad: v[2],
                throttle: v[3],
            }
            .into(),
            SourceKind::Pilot => PilotCommands {
                nz_cmd_g: v[0],
                roll_rate_cmd_rad_s: v[1],
                pedal_rad: v[2],
                throttle: v[3],
            }
            .into(),
            SourceKind::Gust => Gust {
                wind_ned_m_s: [v[0], v[1], v[2]],
                ..Gust::default()
            }
            .into(),
        }
    }

    /// The field index and the factor into the field's unit for a config name: the
    /// field's own name (factor 1), or, for an angle (`_rad`) or angular rate (`_rad_s`)
    /// field, the same name in degrees (`_deg`, `_deg_s`), converted at load by pi/180.
    pub fn resolve(self, name: &str) -> Option<(usize, f64)> {
        let fields = self.fields();
        if let Some(i) = fields.iter().position(|f| *f == name) {
            return Some((i, 1.0));
        }
        let rad = if let Some(stem) = name.strip_suffix("_deg") {
            format!("{stem}_rad")
        } else if let Some(stem) = name.strip_suffix("_deg_s") {
            format!("{stem}_rad_s")
        } else {
            return None;
        };
        fields
            .iter()
            .position(|f| *f == rad)
            .map(|i| (i, DEG_TO_RAD))
    }

    fn field_list(self) -> String {
        format!(
            "{} (angles and rates also in degrees as _deg, _deg_s)",
            self.fields().join(", ")
        )
    }
}

/// `[node.params]` of a source: base values and channels, both by field name.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SourceParams {
    /// Field name -> constant value (e.g. the trim), in the field's unit.
    #[serde(default)]
    base: toml::Table,
    /// `[[node.params.channel]]`: `field = "..."` plus one signal's keys.
    #[serde(default)]
    channel: Vec<toml::Table>,
    /// "stage" (default) or "step", see [`Sampling`].
    #[serde(default)]
    sampling: Option<String>,
}

/// When the signals are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// At each RK4 stage's own time: a continuous-time input (a chirp keeps RK4's
    /// fourth order; stage 4 of step k, at t_{k+1}, sees an edge placed at t_{k+1}).
    Stage,
    /// At the start of the step, held through its four stages: the input a frame-based
    /// simulator (JSBSim, a Simulink block held in minor steps) applies over a frame.
    Step,
}

/// One signal on one field.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Index into [`SourceKind::fields`].
    pub field: usize,
    /// In the field's unit (degrees converted at load).
    pub signal: Signal,
}

/// A module that publishes one message, each field a base value plus the sum of its
/// channels' signals at the stage time. No states, no inputs, no feedthrough.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    pub kind: SourceKind,
    pub base: [f64; MAX_FIELDS],
    pub channels: Vec<Channel>,
    pub sampling: Sampling,
}

impl Source {
    /// Builds a source from its `[node.params]` table. Errors name the field, e.g.
    /// `params.channel[1].duration_s: must be a positive number of s, got -1`.
    pub fn from_params(kind: SourceKind, params: &toml::Table) -> Result<Self, SignalError> {
        let p: SourceParams = toml::Value::Table(params.clone())
            .try_into()
            .map_err(|e: toml::de::Error| SignalError::new("params", e.message().to_owned()))?;
        let sampling = match p.sampling.as_deref().unwrap_or("stage") {
            "stage" => Sampling::Stage,
            "step" => Sampling::Step,
            other => {
                return Err(SignalError::new(
                    "params.sampling",
                    format!("unknown sampling '{other}' (known: stage, step)"),
                ))
            }
        };
        let mut base = [0.0; MAX_FIELDS];
        let mut seen = [None::<&str>; MAX_FIELDS];
        for (name, v) in &p.base {
            let field = format!("params.base.{name}");
            let Some((i, k)) = kind.resolve(name) else {
                return Err(SignalError::new(
                    field,
                    format!(
                        "unknown field for module '{}' (its fields: {})",
                        kind.module(),
                        kind.field_list()
                    ),
                ));
            };
            if let Some(other) = seen[i] {
                return Err(SignalError::new(
                    field,
                    format!("sets the same field as '{other}'"),
                ));
            }
            seen[i] = Some(name);
            let x = match v {
                toml::Value::Float(x) => *x,
                toml::Value::Integer(n) => *n as f64,
                other => {
                    return Err(SignalError::new(
                        field,
                        format!("must be a number, got {}", other.type_str()),
                    ))
                }
            };
            if !x.is_finite() {
                return Err(SignalError::new(field, format!("must be finite, got {x}")));
            }
            base[i] = x * k;
        }
        let mut channels = Vec::with_capacity(p.channel.len());
        for (c, table) in p.channel.iter().enumerate() {
            let prefix = format!("params.channel[{c}]");
            let name = match table.get("field") {
                Some(toml::Value::String(s)) => s.as_str(),
                Some(other) => {
                    return Err(SignalError::new(
                        format!("{prefix}.field"),
                        format!("must be a string, got {}", other.type_str()),
                    ))
                }
                None => {
                    return Err(SignalError::new(
                        format!("{prefix}.field"),
                        format!("is required (one of: {})", kind.field_list()),
                    ))
                }
            };
            let Some((i, k)) = kind.resolve(name) else {
                return Err(SignalError::new(
                    format!("{prefix}.field"),
                    format!(
                        "unknown field '{name}' for module '{}' (its fields: {})",
                        kind.module(),
                        kind.field_list()
                    ),
                ));
            };
            let mut t = table.clone();
            t.remove("field");
            let signal = Signal::from_table(&t).map_err(|e| e.within(&prefix))?;
            channels.push(Channel {
                field: i,
                // Degrees to radians here, once, for `_deg` / `_deg_s` field names.
                signal: if k == 1.0 { signal } else { signal.scaled(k) },
            });
        }
        Ok(Self {
            kind,
            base,
            channels,
            sampling,
        })
    }

    /// The field values at `t_s`, in [`SourceKind::fields`] order.
    pub fn values(&self, t_s: f64) -> [f64; MAX_FIELDS] {
        let mut v = self.base;
        for c in &self.channels {
            v[c.field] += c.signal.value(t_s);
        }
        v
    }

    /// The message at `t_s`.
    pub fn message(&self, t_s: f64) -> Payload {
        self.kind.payload(&self.values(t_s))
    }
}

impl Module for Source {
    fn inputs(&self) -> Vec<InputSpec> {
        Vec::new()
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        let (name, kind) = self.kind.port();
        vec![OutputSpec::new(name, kind, &[])]
    }
    fn output(
        &self,
        _: usize,
        ctx: &Ctx,
        _: &[f64],
        _: &[f64],
        _: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        Ok(self.message(self.sample_time(ctx)))
    }
}

impl Source {
    /// The time at which the signals are evaluated at `ctx`.
    pub fn sample_time(&self, ctx: &Ctx) -> f64 {
        // ctx.t_s is t0 + (step + stage fraction) dt, computed from the integer step.
        match self.sampling {
            Sampling::Stage => ctx.t_s,
            // Ctx has no t0, so t_k is recovered as t_s - fraction dt: exact at stage 1,
            // within an ulp or two of t_k at the others (edges are matched with a
            // tolerance far above that, so piecewise-constant signals hold exactly).
            Sampling::Step => {
                let frac = lockstep::STAGE_FRACTION
                    .get(usize::from(ctx.stage.saturating_sub(1)))
                    .copied()
                    .unwrap_or(0.0);
                if frac == 0.0 {
                    ctx.t_s
                } else {
                    ctx.t_s - frac * ctx.dt_s
                }
            }
        }
    }
}
