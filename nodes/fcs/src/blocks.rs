//! The primitive blocks: what each computes, which states it owns, and its linear form.
//!
//! Three kinds of memory:
//!
//! * **continuous states** (`x`) of the linear dynamic blocks and the integrator,
//!   integrated by the runner's RK4 stages together with the rest of the aircraft;
//! * **discrete states** (`z`) of the sampled blocks (zero-order hold, discrete
//!   transfer function, delay buffer), updated at their own sample period on step
//!   boundaries. Their output is held between updates and does not depend on the
//!   current input (no direct feedthrough): a value computed from the sample at `t_k`
//!   is seen from `t_{k+1}` on, one base step later, which is the computation delay of
//!   a digital flight-control computer of frame time `dt`;
//! * **memory** of the rate limiter, backlash and relay: the block's output at the
//!   previous step boundary, kept in `z` and updated every step. These blocks have
//!   direct feedthrough (as Simulink's Rate Limiter, Backlash and Relay).

use crate::linear::StateSpace;
use lockstep::{Ctx, STAGE_FRACTION};
use nalgebra::DMatrix;

/// What a block does, with its parameters (already evaluated and checked).
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    Constant {
        value: f64,
    },
    Step {
        time_s: f64,
        initial: f64,
        final_value: f64,
    },
    Ramp {
        start_s: f64,
        slope: f64,
        initial: f64,
    },
    Sine {
        amplitude: f64,
        frequency_hz: f64,
        phase_rad: f64,
        bias: f64,
    },
    Clock,
    Gain {
        k: f64,
    },
    /// Sum of the inputs, each times its sign (+1 or -1).
    Sum {
        signs: Vec<f64>,
    },
    /// A single-input single-output linear system (lag, lead-lag, washout, second
    /// order, transfer function, Padé delay) in the realization of [`crate::linear`].
    Lti {
        ss: StateSpace,
        /// Initial state (empty: zero).
        x0: Vec<f64>,
    },
    /// `x' = k u`, output `clamp(x, min, max)`; integration stops while the state is at
    /// a limit and the input drives it further (clamping anti-windup).
    Integrator {
        k: f64,
        min: f64,
        max: f64,
        initial: f64,
    },
    ZeroOrderHold {
        period_s: f64,
        initial: f64,
    },
    /// Discrete transfer function in `z`; `z` holds its state and then its held output.
    DiscreteTf {
        period_s: f64,
        ss: StateSpace,
    },
    /// Pure delay of `n` samples of `period_s`, as a shift register.
    DelayBuffer {
        period_s: f64,
        n: usize,
        initial: f64,
    },
    /// Output moves toward the input at most `rising` (> 0) per second up and
    /// `falling` (< 0) down.
    RateLimit {
        rising: f64,
        falling: f64,
        initial: f64,
    },
    /// Play of total width `width`: the output follows the input once the input has
    /// moved `width/2` away from it.
    Backlash {
        width: f64,
        initial: f64,
    },
    /// Relay with hysteresis: on when the input reaches `on_point`, off when it falls
    /// to `off_point` (`off_point <= on_point`).
    Relay {
        on_point: f64,
        off_point: f64,
        on_value: f64,
        off_value: f64,
        initially_on: bool,
    },
    Saturation {
        min: f64,
        max: f64,
    },
    /// Zero between `lower` and `upper`, the excess outside.
    DeadZone {
        lower: f64,
        upper: f64,
    },
    /// Inputs `[a, control, b]`: `a` when the control passes the criterion, else `b`.
    Switch {
        threshold: f64,
        criterion: Criterion,
    },
    Min,
    Max,
    Abs,
    /// Product of the inputs; `divide[i]` makes input `i` a divisor.
    Product {
        divide: Vec<bool>,
    },
    /// A table of the inputs (one axis per input, in order): the shared
    /// [`tables::Grid`] of the aerodynamics.
    Lookup1 {
        table: tables::Grid,
    },
    Lookup2 {
        table: tables::Grid,
    },
    /// Inputs `[u, v]` (or `[u, v1, v2]`): `K(v) u`, `K` interpolated in a table.
    Schedule {
        table: tables::Grid,
    },
    /// Accelerometer: inputs `[n_x, n_y, n_z (g), p, q, r, p', q', r']` and optionally
    /// the point's elastic acceleration `[a_x, a_y, a_z]` (structural frame); the load
    /// factor along `axis` (0, 1, 2) at `r_m` ([`crate::sensors::load_factors_at`]).
    SpecificForce {
        r_m: [f64; 3],
        axis: usize,
    },
    /// Vane: inputs `[V, alpha, beta, p, q, r]`; the local alpha (or beta) at `r_m`.
    FlowAngle {
        r_m: [f64; 3],
        beta: bool,
    },
    /// Pitot-static probe: inputs `[V (true airspeed), h]`; the static or the total
    /// pressure, Pa.
    PitotStatic {
        atmosphere: atmos::Atmosphere,
        total: bool,
    },
    /// Air-data computer: inputs `[static, total pressure]`; impact pressure (Pa), Mach
    /// or calibrated airspeed (m/s).
    AirData {
        measure: AirMeasure,
    },
}

/// What an `air_data_computer` block computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AirMeasure {
    ImpactPressure,
    Mach,
    CalibratedAirspeed,
}

/// When a switch passes its first input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    GreaterEqual,
    Greater,
    NonZero,
}

/// A block's linear form.
#[derive(Debug, Clone, PartialEq)]
pub enum Linear {
    Continuous(StateSpace),
    Discrete { ss: StateSpace, period_s: f64 },
}

impl Kind {
    /// Number of continuous states.
    pub fn n_states(&self) -> usize {
        match self {
            Kind::Lti { ss, .. } => ss.states(),
            Kind::Integrator { .. } => 1,
            _ => 0,
        }
    }

    /// Number of discrete states (including memories).
    pub fn n_discrete(&self) -> usize {
        match self {
            Kind::ZeroOrderHold { .. } => 1,
            Kind::DiscreteTf { ss, .. } => ss.states() + 1,
            Kind::DelayBuffer { n, .. } => *n,
            Kind::RateLimit { .. } | Kind::Backlash { .. } | Kind::Relay { .. } => 1,
            _ => 0,
        }
    }

    pub fn initial_state(&self) -> Vec<f64> {
        match self {
            Kind::Integrator { initial, .. } => vec![*initial],
            Kind::Lti { x0, .. } if !x0.is_empty() => x0.clone(),
            k => vec![0.0; k.n_states()],
        }
    }

    pub fn initial_discrete(&self) -> Vec<f64> {
        match self {
            Kind::ZeroOrderHold { initial, .. } => vec![*initial],
            Kind::DelayBuffer { n, initial, .. } => vec![*initial; *n],
            Kind::RateLimit { initial, .. } | Kind::Backlash { initial, .. } => vec![*initial],
            Kind::Relay { initially_on, .. } => vec![if *initially_on { 1.0 } else { 0.0 }],
            k => vec![0.0; k.n_discrete()],
        }
    }

    /// Sample period of a discrete block (memory blocks update every base step).
    pub fn sample_period(&self) -> Option<f64> {
        match self {
            Kind::ZeroOrderHold { period_s, .. }
            | Kind::DiscreteTf { period_s, .. }
            | Kind::DelayBuffer { period_s, .. } => Some(*period_s),
            _ => None,
        }
    }

    /// Whether the block has memory updated every step (rate limit, backlash, relay).
    pub fn has_memory(&self) -> bool {
        matches!(
            self,
            Kind::RateLimit { .. } | Kind::Backlash { .. } | Kind::Relay { .. }
        )
    }

    /// Whether the output depends directly on the inputs at the same instant.
    pub fn feedthrough(&self) -> bool {
        match self {
            Kind::Lti { ss, .. } => ss.d[(0, 0)] != 0.0,
            Kind::Integrator { .. }
            | Kind::ZeroOrderHold { .. }
            | Kind::DiscreteTf { .. }
            | Kind::DelayBuffer { .. } => false,
            _ => true,
        }
    }

    /// The output at `ctx` from the block's states and inputs.
    pub fn output(&self, ctx: &Ctx, x: &[f64], z: &[f64], u: &[f64]) -> f64 {
        let t = ctx.t_s;
        match self {
            Kind::Constant { value } => *value,
            Kind::Step {
                time_s,
                initial,
                final_value,
            } => {
                if t >= *time_s {
                    *final_value
                } else {
                    *initial
                }
            }
            Kind::Ramp {
                start_s,
                slope,
                initial,
            } => initial + slope * (t - start_s).max(0.0),
            Kind::Sine {
                amplitude,
                frequency_hz,
                phase_rad,
                bias,
            } => {
                bias + amplitude * (2.0 * std::f64::consts::PI * frequency_hz * t + phase_rad).sin()
            }
            Kind::Clock => t,
            Kind::Gain { k } => k * u[0],
            Kind::Sum { signs } => signs.iter().zip(u).map(|(s, v)| s * v).sum(),
            Kind::Lti { ss, .. } => {
                // No direct feedthrough: the input is not read (it may not be computed).
                let d = ss.d[(0, 0)];
                let mut y = if d != 0.0 { d * u[0] } else { 0.0 };
                for (j, xj) in x.iter().enumerate() {
                    y += ss.c[(0, j)] * xj;
                }
                y
            }
            Kind::Integrator { min, max, .. } => x[0].clamp(*min, *max),
            Kind::ZeroOrderHold { .. } => z[0],
            Kind::DiscreteTf { .. } => z[z.len() - 1],
            Kind::DelayBuffer { n, .. } => z[n - 1],
            Kind::RateLimit {
                rising, falling, ..
            } => {
                // z holds the output at the previous step boundary (t_{k-1}), or the
                // initial output at t0 during step 0.
                let frac = STAGE_FRACTION[usize::from(ctx.stage.clamp(1, 4) - 1)];
                let elapsed = if ctx.step == 0 { frac } else { 1.0 + frac } * ctx.dt_s;
                z[0] + (u[0] - z[0]).clamp(falling * elapsed, rising * elapsed)
            }
            Kind::Backlash { width, .. } => {
                let h = 0.5 * width;
                if u[0] - z[0] > h {
                    u[0] - h
                } else if u[0] - z[0] < -h {
                    u[0] + h
                } else {
                    z[0]
                }
            }
            Kind::Relay {
                on_point,
                off_point,
                on_value,
                off_value,
                ..
            } => {
                if self.relay_on(z[0], u[0], *on_point, *off_point) {
                    *on_value
                } else {
                    *off_value
                }
            }
            Kind::Saturation { min, max } => u[0].clamp(*min, *max),
            Kind::DeadZone { lower, upper } => {
                if u[0] > *upper {
                    u[0] - upper
                } else if u[0] < *lower {
                    u[0] - lower
                } else {
                    0.0
                }
            }
            Kind::Switch {
                threshold,
                criterion,
            } => {
                let pass = match criterion {
                    Criterion::GreaterEqual => u[1] >= *threshold,
                    Criterion::Greater => u[1] > *threshold,
                    Criterion::NonZero => u[1] != 0.0,
                };
                if pass {
                    u[0]
                } else {
                    u[2]
                }
            }
            Kind::Min => u.iter().copied().fold(f64::INFINITY, f64::min),
            Kind::Max => u.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            Kind::Abs => u[0].abs(),
            Kind::Product { divide } => {
                divide
                    .iter()
                    .zip(u)
                    .fold(1.0, |acc, (&d, &v)| if d { acc / v } else { acc * v })
            }
            Kind::Lookup1 { table } | Kind::Lookup2 { table } => table.eval_by(|k| u[k]),
            Kind::Schedule { table } => table.eval_by(|k| u[1 + k]) * u[0],
            Kind::SpecificForce { r_m, axis } => {
                let el = if u.len() >= 12 {
                    [u[9], u[10], u[11]]
                } else {
                    [0.0; 3]
                };
                let n = crate::sensors::load_factors_at(
                    [u[0], u[1], u[2]],
                    [u[3], u[4], u[5]],
                    [u[6], u[7], u[8]],
                    *r_m,
                    el,
                );
                n[*axis]
            }
            Kind::FlowAngle { r_m, beta } => {
                let (a, b) =
                    crate::sensors::flow_angles_at(u[0], u[1], u[2], [u[3], u[4], u[5]], *r_m);
                if *beta {
                    b
                } else {
                    a
                }
            }
            Kind::PitotStatic { atmosphere, total } => {
                let air = atmosphere.at(u[1]);
                if *total {
                    air.pressure_pa
                        * crate::sensors::total_over_static(u[0] / air.speed_of_sound_m_s)
                } else {
                    air.pressure_pa
                }
            }
            Kind::AirData { measure } => match measure {
                AirMeasure::ImpactPressure => u[1] - u[0],
                AirMeasure::Mach => crate::sensors::mach_of_total_over_static(u[1] / u[0]),
                AirMeasure::CalibratedAirspeed => crate::sensors::calibrated_airspeed(u[1] - u[0]),
            },
        }
    }

    fn relay_on(&self, was_on: f64, u: f64, on_point: f64, off_point: f64) -> bool {
        if u >= on_point {
            true
        } else if u <= off_point {
            false
        } else {
            was_on != 0.0
        }
    }

    /// The state derivatives.
    pub fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        match self {
            Kind::Lti { ss, .. } => {
                for (i, d) in dx.iter_mut().enumerate() {
                    *d = ss.b[(i, 0)] * u[0]
                        + x.iter()
                            .enumerate()
                            .map(|(j, xj)| ss.a[(i, j)] * xj)
                            .sum::<f64>();
                }
            }
            Kind::Integrator { k, min, max, .. } => {
                let rate = k * u[0];
                // Strictly beyond: a state that reaches the limit exactly at a stage keeps the
                // RK4 step exact; `project` clamps what overshoots within the step.
                dx[0] = if (x[0] > *max && rate > 0.0) || (x[0] < *min && rate < 0.0) {
                    0.0
                } else {
                    rate
                };
            }
            _ => {}
        }
    }

    /// The step-boundary update of discrete states and memories, from the inputs `u`
    /// and the block's own output `y` at `t_k`. `hit` says whether `t_k` is a sample
    /// instant of a sampled block.
    pub fn update(&self, z: &mut [f64], u: &[f64], y: f64, hit: bool) {
        match self {
            Kind::ZeroOrderHold { .. } if hit => z[0] = u[0],
            Kind::DiscreteTf { ss, .. } if hit => {
                let n = ss.states();
                let (state, held) = z.split_at_mut(n);
                held[0] = ss.d[(0, 0)] * u[0]
                    + state
                        .iter()
                        .enumerate()
                        .map(|(j, zj)| ss.c[(0, j)] * zj)
                        .sum::<f64>();
                let next: Vec<f64> = (0..n)
                    .map(|i| {
                        ss.b[(i, 0)] * u[0]
                            + state
                                .iter()
                                .enumerate()
                                .map(|(j, zj)| ss.a[(i, j)] * zj)
                                .sum::<f64>()
                    })
                    .collect();
                state.copy_from_slice(&next);
            }
            Kind::DelayBuffer { n, .. } if hit => {
                z.copy_within(0..n - 1, 1);
                z[0] = u[0];
            }
            Kind::RateLimit { .. } | Kind::Backlash { .. } => z[0] = y,
            Kind::Relay {
                on_point,
                off_point,
                ..
            } => {
                z[0] = if self.relay_on(z[0], u[0], *on_point, *off_point) {
                    1.0
                } else {
                    0.0
                };
            }
            _ => {}
        }
    }

    /// Keeps a limited integrator's state within its limits after each step (RK4
    /// stages may overshoot a limit by a fraction of a step).
    pub fn project(&self, x: &mut [f64]) {
        if let Kind::Integrator { min, max, .. } = self {
            x[0] = x[0].clamp(*min, *max);
        }
    }

    /// The exact linear form of a linear block (`None` for nonlinear blocks and
    /// sources). The integrator's form is that inside its limits.
    pub fn linear(&self) -> Option<Linear> {
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        Some(match self {
            Kind::Gain { k } => Linear::Continuous(StateSpace::gain(one(*k))),
            Kind::Sum { signs } => Linear::Continuous(StateSpace::gain(DMatrix::from_row_slice(
                1,
                signs.len(),
                signs,
            ))),
            Kind::Lti { ss, .. } => Linear::Continuous(ss.clone()),
            Kind::Integrator { k, .. } => Linear::Continuous(StateSpace {
                a: DMatrix::zeros(1, 1),
                b: one(*k),
                c: one(1.0),
                d: DMatrix::zeros(1, 1),
            }),
            Kind::DiscreteTf { ss, period_s } => Linear::Discrete {
                ss: ss.clone(),
                period_s: *period_s,
            },
            _ => return None,
        })
    }

    /// The small-signal form about zero of a nonlinear block whose linear region
    /// contains zero (saturation, rate limit, backlash of zero width: gain 1; dead zone:
    /// gain 0), for frequency responses of paths that contain limiters.
    pub fn small_signal(&self) -> Option<StateSpace> {
        let g = |v: f64| Some(StateSpace::gain(DMatrix::from_element(1, 1, v)));
        match self {
            Kind::Saturation { min, max } if *min < 0.0 && *max > 0.0 => g(1.0),
            Kind::RateLimit { .. } => g(1.0),
            Kind::DeadZone { lower, upper } if *lower <= 0.0 && *upper >= 0.0 => g(0.0),
            Kind::DeadZone { .. } => g(1.0),
            _ => None,
        }
    }

    /// Whether the output has the unit of the (first) input.
    pub fn preserves_unit(&self) -> bool {
        !matches!(
            self,
            Kind::Constant { .. }
                | Kind::Step { .. }
                | Kind::Ramp { .. }
                | Kind::Sine { .. }
                | Kind::Clock
                | Kind::Gain { .. }
                | Kind::Integrator { .. }
                | Kind::Product { .. }
                | Kind::Lookup1 { .. }
                | Kind::Lookup2 { .. }
                | Kind::Relay { .. }
                | Kind::Schedule { .. }
                | Kind::SpecificForce { .. }
                | Kind::FlowAngle { .. }
                | Kind::PitotStatic { .. }
                | Kind::AirData { .. }
        )
    }

    /// Whether all inputs must have the same unit (sums, min/max, switch data inputs).
    pub fn same_unit_inputs(&self) -> Vec<usize> {
        match self {
            Kind::Sum { signs } => (0..signs.len()).collect(),
            Kind::Min | Kind::Max => (0..64).collect(),
            Kind::Switch { .. } => vec![0, 2],
            _ => Vec::new(),
        }
    }
}
