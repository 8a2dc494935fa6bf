//! Flight-control system: a block-diagram module defined entirely in TOML, run under
//! the lockstep contract so its continuous blocks are integrated by the same RK4
//! stages as the rest of the aircraft.
//!
//! A control engineer changes a control law, or the whole flight-control node, by
//! editing files: the F-16 laws are in `configs/aircraft/f16/fcs/`, the actuator and
//! sensor subsystems in `configs/fcs/library.toml`.
//!
//! # Use
//!
//! In a scenario, a node of discipline `fcs`, module `diagram`:
//!
//! ```toml
//! [[node]]
//! name = "fcs"
//! discipline = "fcs"
//! module = "diagram"
//! inputs = { pilot = "stim/pilot", sensors = "rigid/sensed" }
//! [node.params]
//! diagram = "../aircraft/f16/fcs/f16_fcs.toml"   # relative to the scenario file
//! set = { kp_low = 0.2, kp_high = 0.1 }          # overrides of the diagram's [params]
//! ```
//!
//! Closed around the rigid aircraft (configs/scenarios/f16_closed_loop_*.toml), the
//! diagram's input ports read the rigid-body and aero messages directly (any message
//! kind, field by field; see `configs/aircraft/f16/fcs/f16_fcs_closed_loop.toml`):
//!
//! ```toml
//! inputs = { pilot = "pilot/commands", state = "rigid/state", accel = "rigid/accel", air = "aero/loads" }
//! ```
//!
//! Each output port feeds through only the input ports its signals reach without a
//! state in between, so a law whose surfaces are actuator positions closes the loop
//! through the rigid body's load factors (which feed through from the loads) without
//! an algebraic loop across the nodes.
//!
//! From the command line, `asesim fcs bode DIAGRAM --from SIGNAL --to SIGNAL [--f0 HZ
//! --f1 HZ --n N] [--at qbar=38440] [--plot out.png]` prints (and plots) the Bode table
//! of a path.
//!
//! In code (a unit test, a tool): [`FcsModule::load`], then run it with
//! `lockstep::Participant` / `lockstep::InProcess`, or ask it for the frequency
//! response of a path ([`FcsModule::frequency_response`], [`FcsModule::bode`],
//! [`format_bode`]) or the linear model between signals ([`FcsModule::linear_model`],
//! built from each block's exact form [`Kind::linear`]):
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("fcs-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let file = dir.join("lag.toml");
//! std::fs::write(&file, r#"
//!     [[input]]
//!     port = "in"
//!     kind = "PilotCommands"
//!     fields = { roll_rate_cmd_rad_s = "p_cmd" }
//!     [[output]]
//!     port = "out"
//!     kind = "FcsSignals"
//!     signals = ["f"]
//!     [[block]]
//!     name = "f"
//!     type = "lag"        # 1/(0.1 s + 1)
//!     input = "p_cmd"
//!     tau_s = 0.1
//! "#).unwrap();
//! let m = fcs::FcsModule::load(&file, &Default::default()).unwrap();
//! // |G| at the corner frequency 1/(2 pi 0.1) Hz is 1/sqrt(2).
//! let g = m.frequency_response("p_cmd", "f", &Default::default(), &[10.0 / (2.0 * std::f64::consts::PI)]).unwrap();
//! assert!((g[0].norm() - 0.5f64.sqrt()).abs() < 1e-12);
//! ```
//!
//! # Diagram files
//!
//! ```toml
//! include = ["../../../fcs/library.toml"]   # files of [subsystem.*] definitions
//!
//! [params]                 # the diagram's parameters (numbers), usable in any field
//! kp = 0.12
//!
//! [[input]]                # a module input port: message kind, field -> signal
//! port = "pilot"
//! kind = "PilotCommands"
//! fields = { roll_rate_cmd_rad_s = "p_cmd" }      # unit from the suffix: rad/s
//! # units = { p_cmd = "rad/s" }                   # where the field name does not say
//!
//! [[output]]               # ControlInputs / PilotCommands: every field fed by a signal
//! port = "surfaces"
//! kind = "ControlInputs"
//! fields = { elevator_rad = "dh", aileron_rad = "da", rudder_rad = "dr", throttle = "thr" }
//!
//! [[output]]               # FcsSignals: chosen signals, for recording
//! port = "signals"
//! kind = "FcsSignals"
//! signals = ["err", "act.pos"]
//!
//! [[block]]                # a primitive block
//! name = "err"
//! type = "sum"
//! inputs = ["p_meas", "p_cmd"]
//! signs = "+-"
//!
//! [[block]]                # a subsystem instance
//! name = "act"
//! type = "servo1"
//! inputs = { cmd = "err" }
//! params = { bandwidth_rad_s = 20.2, pos_max = 21.5, rate_max = "4 * 20" }
//!
//! [subsystem.my_filter]    # a subsystem (the paper's MACRO)
//! inputs = [{ name = "u", unit = "deg" }]        # or just ["u"]
//! outputs = { y = "f" }
//! required = ["tau_s"]                           # every instance gives these
//! params = { gain = 1.0 }                        # defaults
//! [[subsystem.my_filter.block]]
//! name = "f"
//! type = "lag"
//! input = "u"
//! tau_s = "tau_s"
//! gain = "gain"
//! ```
//!
//! Signals are named by block (`err`), by subsystem instance and output (`act.pos`; an
//! instance with one output also by its name), or, from outside, by path
//! (`roll/act_left/rate`). A numeric field takes a number or an expression of the
//! parameters in scope (`"2 * zeta * wn_rad_s"`, see [`expr`]). Any block may state the
//! `unit` of its output.
//!
//! # Blocks
//!
//! | type | fields (defaults) | |
//! |---|---|---|
//! | `constant`, `step`, `ramp`, `sine`, `clock` | `value`; `time_s` (0) `initial` (0) `value`; `slope` `start_s` `initial`; `amplitude` `frequency_hz` `phase_rad` `bias` | sources |
//! | `gain` | `input` `gain` | |
//! | `sum` | `inputs` `signs` ("++..") | |
//! | `integrator` | `input` `gain` (1) `min` `max` (none) `initial` (0) | clamping anti-windup |
//! | `lag` | `input` `tau_s` `gain` (1) | K/(tau s + 1) |
//! | `lead_lag` | `input` `lead_s` `lag_s` `gain` (1) | K(T1 s + 1)/(T2 s + 1) |
//! | `washout` | `input` `tau_s` `gain` (1) | K tau s/(tau s + 1) |
//! | `second_order` | `input` `wn_rad_s` `zeta` `gain` (1) | K wn^2/(s^2 + 2 zeta wn s + wn^2) |
//! | `transfer_function` | `input` `num` `den` (descending powers) `allow_unstable` (false) | proper; [`linear`] |
//! | `delay` | `input` `delay_s` `method` ("pade": `order` (3); "buffer": `sample_period_s`) | |
//! | `zero_order_hold` | `input` `sample_period_s` `initial` | sampled, one step late (see [Sampled parts](#sampled-parts) for no delay) |
//! | `discrete_tf` | `input` `num` `den` (powers of z) `sample_period_s` | sampled |
//! | `saturation` | `input` `min` `max` | |
//! | `rate_limit` | `input` `rising` `falling` (-rising) `initial` | Simulink's Rate Limiter |
//! | `dead_zone` | `input` `lower` `upper` | |
//! | `backlash` | `input` `width` `initial` | play |
//! | `hysteresis` | `input` `on_point` `off_point` `on_value` (1) `off_value` (0) `initially_on` | relay |
//! | `switch` | `inputs` [a, control, b] `threshold` (0) `criterion` (">=", ">", "!=0") | |
//! | `min`, `max`, `abs` | `inputs` / `input` | |
//! | `product` | `inputs` `ops` ("**/") | |
//! | `lookup`, `lookup_2d` | `input` `breakpoints` `values`; `inputs` `breakpoints1` `breakpoints2` `values` (rows); `extrapolate` ("clamp") | linear between breakpoints |
//! | `schedule` | `input` `by` (1 or 2 signals) `variable` ("dynamic_pressure", "mach", "altitude") `breakpoints` `gains` (or `breakpoints1` `breakpoints2` `gains` rows); `extrapolate` ("clamp") | K(v) u |
//! | `specific_force` | `inputs` [n_x, n_y, n_z, p, q, r, p', q', r'] (+ [a_x, a_y, a_z] elastic, structural frame) `position_m` [x, y, z] from the c.g. `axis` ("x", "y", "z") | accelerometer: load factor at the point, g ([`sensors`]) |
//! | `flow_angle` | `inputs` [V, alpha, beta, p, q, r] `position_m` `angle` ("alpha", "beta") | vane: local flow angle, rad |
//! | `pitot_static` | `inputs` [V, h] `measure` ("static_pressure", "total_pressure") `atmosphere` ("us76") | Pa; Rayleigh's pitot formula above Mach 1 |
//! | `air_data_computer` | `inputs` [static, total pressure] `measure` ("impact_pressure", "mach", "calibrated_airspeed") | Pa, 1, m/s |
//!
//! The library (`configs/fcs/library.toml`) puts the sensor blocks together with their
//! lags: `accelerometer_at` (three axes at a point, the whole rigid-body kinematics plus
//! the elastic acceleration), `vanes_at` (alpha and beta), `pitot_static_system`
//! (pneumatic lags, then impact pressure, Mach and calibrated airspeed).
//!
//! Lookups and schedules are tables of the shared [`tables`] crate, the aerodynamic
//! tables' implementation: `extrapolate = "clamp"` (the default) holds the end value,
//! `"linear"` continues the end interval; an array (`["clamp", "linear"]`) gives one per
//! axis, as in an aero file.
//!
//! Linear dynamic blocks take `steady_input`: start in the steady state of that
//! constant input (a sensor filter that reads a trim value at t0).
//!
//! # States and timing
//!
//! Continuous states of every block are module states (`x`), integrated by the
//! runner's RK4 stages. Sampled blocks update at their own period `T` (sample instants
//! `t0 + j T`; `T` must be a whole multiple of the run's step), on step boundaries, and
//! hold their output between
//! updates; a value sampled at `t_k` is seen from `t_{k+1}` (one base step of
//! computation delay, as in a digital flight computer of that frame time). The rate
//! limiter, backlash and relay keep their output at the last step boundary. The order
//! at a step boundary is documented on [`FcsModule`]'s `end_step`.
//!
//! Everything else is evaluated at every RK4 stage, from that stage's inputs and
//! states: a continuous law.
//!
//! # Sampled parts
//!
//! A digital law that samples its inputs once per frame and holds its commands (as
//! Simulink's zero-order hold with no computation delay, or a flight computer that
//! outputs within its frame) is a sampled part of the diagram:
//!
//! ```toml
//! [[sampled]]
//! period_s = 0.02          # a whole multiple of the run's step (number or expression)
//! delay = "none"           # or "one_sample"; default "none"
//! blocks = ["pitch"]       # blocks or subsystem instances, by path; absent: the whole diagram
//! ```
//!
//! Several tables give several parts (each block in one at most; a table without
//! `blocks` must be the only one). A part samples at `t0 + j T` (`T = period_s`, a
//! whole multiple `n` of the step): at stage 1 of step `j n`, from the states at the
//! step start and the stage-1 inputs (sources in or upstream of the part read
//! `t_{jn}`), it computes its signals once; they are held over every RK4 stage of the
//! `n` steps until the next sample. With `delay = "none"` the values of the sample at
//! `t_{jn}` are seen from `t_{jn}` on (at all four stages of that step: stages 2..4
//! reuse the stage-1 inputs, so the part never depends on stage-2..4 inputs); with
//! `delay = "one_sample"` they are seen from `t_{(j+1)n}` on (zero before), and the
//! part's outputs have no direct feedthrough at all.
//!
//! Feedthrough: with no delay, a port that reads a part's signal feeds through from
//! the inputs the part reads directly (at stage 1 the command is a function of the
//! sample); the scenario orders the nodes by it and refuses a loop through it (as
//! Simulink's algebraic-loop check does for a hold with no delay). A one-sample delay,
//! or a state in the path (a lag, an integrator, an actuator outside the part),
//! removes it.
//!
//! Discretization: the part's states advance once per sample. Each continuous block
//! in it is replaced by its zero-order-hold (step-invariant) equivalent at `T`:
//! `s_{j+1} = e^{A T} s_j + int_0^T e^{A s} ds B u_j`, `y_j = C s_j + D u_j`; the
//! integrator becomes forward Euler `s + k T u` (clamped to its limits), which is
//! Simulink's Discrete-Time Integrator default; the rate limiter moves at most `rate T`
//! per sample; backlash and relay update their memory per sample. The ZOH equivalent is
//! exact for inputs held over the sample, keeps DC gain and stability at any `T`, and
//! keeps each block's feedthrough as in the continuous diagram (Tustin would give every
//! lag a direct term, turning a loop closed through a lag into an algebraic loop); a
//! law designed in `z` is written as gains, sums and these blocks, or kept outside
//! (a part cannot hold `zero_order_hold`, `discrete_tf` or a buffer `delay`, which
//! sample at their own period). The linear model and Bode tools refuse a path through
//! a sampled part. Checked against an independent RK4 + hold computation in
//! `nodes/fcs/tests/sampled.rs` (to round-off, 1e-12 of the peak).
//!
//! # Checks before the run
//!
//! Every input wired; no unknown signal, block type, field or parameter; no algebraic
//! loop (a cycle of blocks that all pass their input straight through); units equal
//! where stated (carried through unit-preserving blocks such as filters and limiters);
//! limits ordered; transfer functions proper, and stable unless `allow_unstable`; no
//! subsystem that instantiates itself. Errors ([`FcsError`]) name the file, the block
//! (by path) and the field or port.

mod blocks;
mod config;
mod diagram;
mod error;
pub mod expr;
pub mod fields;
pub mod linear;
mod sampled;
pub mod sensors;
pub mod table;

pub use blocks::{AirMeasure, Criterion, Kind, Linear};
pub use config::{unit_from_field, BLOCK_TYPES};
pub use diagram::{Block, BodePoint, FcsModule, LinearModel};
pub use error::FcsError;
pub use linear::StateSpace;
pub use sampled::Delay;

/// A Bode table as text (frequency Hz, magnitude dB, phase deg), one line per point,
/// for `asesim fcs bode`.
pub fn format_bode(from: &str, to: &str, points: &[BodePoint]) -> String {
    let mut s = format!("# {to} / {from}\n# freq_hz  mag_db  phase_deg\n");
    for p in points {
        s.push_str(&format!(
            "{:.6e}  {:.4}  {:.3}\n",
            p.freq_hz, p.mag_db, p.phase_deg
        ));
    }
    s
}

use lockstep::{Discipline, Module, ModuleError, NodeConfig};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The discipline entry for the scenario loader and the node binary.
pub const DISCIPLINE: Discipline = Discipline {
    name: "fcs",
    binary: "asesim-fcs",
    modules: &["diagram"],
    build,
};

/// Parameters of a `diagram` node (`[node.params]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiagramParams {
    /// The diagram file, relative to the scenario file.
    pub diagram: String,
    /// Values overriding the diagram's `[params]`.
    #[serde(default)]
    pub set: BTreeMap<String, f64>,
}

fn build(node: &NodeConfig, dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    match node.module.as_str() {
        "diagram" => {
            let p: DiagramParams = lockstep::scenario::params(node)?;
            let m = FcsModule::load(&dir.join(&p.diagram), &p.set)
                .map_err(|e| ModuleError::new(e.to_string()))?;
            Ok(Box::new(m))
        }
        other => Err(ModuleError::new(format!("unknown module '{other}'"))),
    }
}
