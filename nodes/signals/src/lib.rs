//! Control inputs and disturbances: signals that are pure functions of time, and the
//! `inputs` discipline whose modules publish them as messages.
//!
//! Every signal is a closed-form function of `t = t0 + (k + stage fraction) dt`, computed
//! from the integer step `k` (the lockstep's [`lockstep::Ctx`] `t_s`), and of a seed: no
//! state, nothing accumulated, so a run is reproducible, a module can be evaluated at any
//! step in any order, and the RK4 stages see the input at their own times.
//!
//! # Modules
//!
//! | module     | output port | message                 | fields                                              |
//! |------------|-------------|-------------------------|-----------------------------------------------------|
//! | `surfaces` | `controls`  | [`msgs::ControlInputs`] | `elevator_rad`, `aileron_rad`, `rudder_rad`, `throttle` |
//! | `pilot`    | `commands`  | [`msgs::PilotCommands`] | `nz_cmd_g`, `roll_rate_cmd_rad_s`, `pedal_rad`, `throttle` |
//! | `gust`     | `gust`      | [`msgs::Gust`]          | `wind_north_m_s`, `wind_east_m_s`, `wind_down_m_s`  |
//! | `turbulence` | `gust`    | [`msgs::Gust`]          | Dryden or von Karman turbulence, see below          |
//!
//! None has states, inputs or feedthrough. Each field is its `base` value plus the sum
//! of every channel on it. Values are in the field's unit; an angle or rate field may
//! be named in degrees instead (`elevator_deg`, `roll_rate_cmd_deg_s`), which
//! [`Source::from_params`] converts to radians once, at load. Nothing is clamped
//! (a throttle signal may leave [0, 1]): saturation belongs to the actuator or engine.
//!
//! # Configuration
//!
//! ```toml
//! [[node]]
//! name = "stick"
//! discipline = "inputs"
//! module = "surfaces"
//! [node.params.base]                 # constant part (e.g. the trim), default 0
//! elevator_rad = -0.0321
//! throttle = 0.1385
//! [[node.params.channel]]            # elevator doublet: +1 deg for 0.5 s, -1 deg for 0.5 s
//! field = "elevator_deg"
//! shape = "doublet"
//! start_s = 1.0
//! amplitude = 1.0
//! duration_s = 1.0
//! [[node.params.channel]]            # a second signal on the same field adds to it
//! field = "elevator_rad"
//! shape = "random"
//! amplitude = 0.001
//! seed = 7
//! hold_s = 0.05
//! ```
//!
//! Every channel takes `field`, `shape`, `start_s` (default 0) and `offset` (default 0;
//! added at all times); the value is `offset + shape(t - start_s)`, and each shape but the
//! schedule (which holds its first value) is zero before its start. The shapes and their keys (`tau = t - start_s`):
//!
//! | shape              | keys                                                          | value for tau >= 0 |
//! |--------------------|---------------------------------------------------------------|--------------------|
//! | `step`             | `amplitude`                                                   | `A` |
//! | `pulse`            | `amplitude`, `duration_s`                                     | `A` while tau < d |
//! | `doublet`          | `amplitude`, `duration_s` (total)                             | `A` for tau < d/2, `-A` for d/2 <= tau < d |
//! | `ramp`             | `amplitude`, `duration_s` (rise time)                         | `A min(tau/d, 1)` |
//! | `sine`             | `amplitude`, `frequency_hz`, `phase_rad`=0, `duration_s`?      | `A sin(2 pi f tau + phase)` |
//! | `chirp`            | `amplitude`, `f0_hz`, `f1_hz`, `duration_s`, `sweep`="linear" or "logarithmic", `phase_rad`=0 | `A sin(phi(tau) + phase)` for tau <= d, phi = integral of 2 pi f |
//! | `sum_of_sines`     | `amplitudes`, `frequencies_hz`, `phases_rad`=0, `duration_s`?  | `sum a_i sin(2 pi f_i tau + phase_i)` |
//! | `random`           | `amplitude`, `seed`, `hold_s`, `distribution`="uniform" or "gaussian", `duration_s`? | sample `floor(tau/hold)`: uniform in [-A, A), or normal with standard deviation A |
//! | `schedule`         | `times_s`, `values`, `interpolation`="linear" or "hold"       | the pilot input table through (tau_i, v_i); first value before, last after |
//! | `one_minus_cosine` | `amplitude`, `duration_s`                                     | `A/2 (1 - cos(2 pi tau / d))` for tau <= d (the CS-25.341 discrete gust) |
//!
//! A `duration_s` marked `?` is optional: the signal is zero from `start_s + duration_s`.
//! A module's `[node.params]` also takes `sampling = "stage"` (default: each RK4 stage sees the signal at
//! its own time, a continuous-time input) or `"step"` (the value at the start of the step,
//! held through its stages, as a frame-based simulator applies it); see [`Sampling`].
//!
//! A step gust is a `step` on a `gust` field. The random signal is the counter-based
//! SplitMix64 sequence ([`random`]) indexed by (seed, sample index), so a sample never
//! depends on the samples drawn before it; give each random channel its own seed.
//!
//! # Turbulence
//!
//! The `turbulence` module publishes continuous atmospheric turbulence of MIL-F-8785C /
//! MIL-HDBK-1797: `u_g, v_g, w_g` along the body axes (`axes = "body"`, default) or
//! north, east, down (`axes = "ned"`), their rates, and with `wingspan_m` the
//! rotational terms `p_g, q_g, r_g`; scale lengths and intensities by altitude and
//! probability of exceedance (`intensity = "light" | "moderate" | "severe"`, or
//! `probability_of_exceedance` of Fig. 7 with `wind_speed_20ft_m_s` below 2000 ft).
//! Dryden by its exact shaping filters, von Karman by the standard's rational
//! approximations, each discretized exactly and driven by the seeded Gaussian
//! sequence: a pure function of `seed` and the step. Keys, formulas, sources and
//! signs: [`turbulence`]; example: `configs/scenarios/f16_turbulence.toml`. Checked
//! against the standard's intensities and (Welch, long run) spectra in
//! `tests/turbulence.rs`.
//!
//! Discontinuities: a time within [`shape::EDGE_TOLERANCE`] (relative) of an edge is on
//! it, so an edge on a step boundary switches exactly at that step. A source is a
//! continuous-time input: RK4 stage 4 of step k is at t_{k+1} and sees an edge placed there.
//!
//! # Use as a library
//!
//! ```
//! use signals::{Signal, Source, SourceKind};
//! let params: toml::Table = toml::from_str(r#"
//!     base = { throttle = 0.5 }
//!     [[channel]]
//!     field = "elevator_rad"
//!     shape = "doublet"
//!     start_s = 1.0
//!     amplitude = 0.02
//!     duration_s = 2.0
//! "#).unwrap();
//! let s = Source::from_params(SourceKind::Surfaces, &params).unwrap();
//! assert_eq!(s.values(1.5), [0.02, 0.0, 0.0, 0.5]);
//! assert_eq!(s.values(2.5), [-0.02, 0.0, 0.0, 0.5]);
//! assert_eq!(s.values(3.5), [0.0, 0.0, 0.0, 0.5]);
//!
//! let gust: toml::Table = toml::from_str(
//!     r#"shape = "one_minus_cosine"
//!        amplitude = 5.0
//!        duration_s = 2.0"#).unwrap();
//! let g = Signal::from_table(&gust).unwrap();
//! assert_eq!(g.value(1.0), 5.0);
//! ```

pub mod random;
pub mod shape;
mod source;
pub mod turbulence;

pub use shape::{Distribution, Interpolation, Shape, Signal, SignalError, Sweep};
pub use source::{Channel, Sampling, Source, SourceKind};

use lockstep::{Discipline, Module, ModuleError, NodeConfig};
use std::path::Path;

/// The discipline entry for the scenario loader and the node binary.
pub const DISCIPLINE: Discipline = Discipline {
    name: "inputs",
    binary: "asesim-inputs",
    modules: &["surfaces", "pilot", "gust", "turbulence"],
    build,
};

fn build(node: &NodeConfig, _dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    let kind = match node.module.as_str() {
        "surfaces" => SourceKind::Surfaces,
        "pilot" => SourceKind::Pilot,
        "gust" => SourceKind::Gust,
        "turbulence" => {
            return turbulence::TurbulenceSpec::from_params(&node.params)
                .map(|s| Box::new(turbulence::Turbulence::new(s)) as Box<dyn Module>)
                .map_err(|e| ModuleError::new(e.to_string()));
        }
        other => return Err(ModuleError::new(format!("unknown module '{other}'"))),
    };
    // Errors already carry the field path from `params` down.
    Source::from_params(kind, &node.params)
        .map(|s| Box::new(s) as Box<dyn Module>)
        .map_err(|e| ModuleError::new(e.to_string()))
}
