//! Messages of the rigid-body flight dynamics, the aerodynamics and the propulsion.
//!
//! Frames: body axes x forward, y right, z down, origin at the centre of gravity;
//! NED (north-east-down) over a flat Earth. Load factors are specific force over
//! standard gravity (9.80665 m/s^2), with `n_z` positive UP (+1 in level flight), as
//! flight dynamicists read an accelerometer; `n_x`, `n_y` are along +x, +y.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The rigid body's state outputs (no direct feedthrough: a function of its states).
/// Speeds and angles here are relative to the Earth; the aerodynamics forms the
/// air-relative ones with the wind (see [`AeroLoads`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RigidBodyState {
    /// Speed of the c.g. relative to the Earth, m/s (the airspeed in still air).
    pub v_m_s: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    /// Velocity of the c.g. relative to the Earth, in body axes, m/s.
    pub velocity_body_m_s: [f64; 3],
    pub p_rad_s: f64,
    pub q_rad_s: f64,
    pub r_rad_s: f64,
    /// Euler angles (yaw-pitch-roll, 3-2-1) from the attitude quaternion.
    pub phi_rad: f64,
    pub theta_rad: f64,
    pub psi_rad: f64,
    /// Attitude as a unit quaternion [w, x, y, z]: the rotation from NED to body axes
    /// (the direction-cosine matrix it gives maps NED components to body components).
    pub body_from_ned: [f64; 4],
    /// Position of the c.g. over the flat Earth, north-east-down, m.
    pub position_ned_m: [f64; 3],
    /// Altitude above the reference (sea level), m (= -down).
    pub h_m: f64,
    /// Gravitational acceleration at this altitude, m/s^2.
    pub gravity_m_s2: f64,
    /// Norm of the attitude quaternion state (1 after the step-boundary
    /// renormalization; [`RigidBodyState::body_from_ned`] is that state divided by it).
    pub quaternion_norm: f64,
}

/// The rigid body's accelerations and load factors. These depend directly on the
/// loads (feedthrough), so they are a separate output from [`RigidBodyState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct BodyAccelerations {
    pub v_dot_m_s2: f64,
    pub alpha_dot_rad_s: f64,
    pub beta_dot_rad_s: f64,
    /// Time derivative of the body-axis velocity components (u', v', w'), m/s^2.
    pub velocity_body_dot_m_s2: [f64; 3],
    /// Angular acceleration in body axes (p', q', r'), rad/s^2.
    pub omega_dot_body_rad_s2: [f64; 3],
    /// Load factors at the c.g., g (specific force / 9.80665; n_z positive up).
    pub n_x: f64,
    pub n_y: f64,
    pub n_z: f64,
    /// Names of the body locations of `n_*_at`, in the rigid module's parameter order.
    pub location_names: Vec<String>,
    /// Load factors at the named body locations, g, same conventions.
    pub n_x_at: Vec<f64>,
    pub n_y_at: Vec<f64>,
    pub n_z_at: Vec<f64>,
}

/// Aerodynamic loads on the aircraft, about its c.g., in body axes.
///
/// The loads are affine in the rate of change of the angle of attack (the alpha-dot
/// terms of the coefficient build-up), which depends on the loads: an algebraic loop
/// between the aerodynamics and the rigid body. It is solved exactly, with no lag: the
/// total load is `force_body_n + force_per_alpha_dot_n_s * alpha_dot` (and likewise the
/// moment), and the rigid body solves its translational equation for alpha-dot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AeroLoads {
    /// Force, the part independent of alpha-dot, N.
    pub force_body_n: [f64; 3],
    /// Moment about the c.g., the part independent of alpha-dot, N m.
    pub moment_body_n_m: [f64; 3],
    /// d(force)/d(alpha-dot), N per rad/s.
    pub force_per_alpha_dot_n_s: [f64; 3],
    /// d(moment)/d(alpha-dot), N m per rad/s.
    pub moment_per_alpha_dot_n_m_s: [f64; 3],
    /// The wind (air-mass velocity) the loads were computed with, in body axes, m/s:
    /// the rigid body needs it for the air-relative alpha-dot.
    pub wind_body_m_s: [f64; 3],
    /// Air data the loads were computed with.
    pub airspeed_m_s: f64,
    pub alpha_air_rad: f64,
    pub beta_air_rad: f64,
    pub mach: f64,
    pub qbar_pa: f64,
}

/// Propulsion output: thrust and the engine's angular momentum, body axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EngineOutput {
    pub thrust_n: f64,
    pub force_body_n: [f64; 3],
    /// Moment of the thrust about the c.g., N m.
    pub moment_body_n_m: [f64; 3],
    /// Angular momentum of the rotating machinery, body axes, kg m^2/s.
    pub angular_momentum_body_kg_m2_s: [f64; 3],
    /// Engine power level, percent (0..100).
    pub power_pct: f64,
}
