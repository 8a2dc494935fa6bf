//! Messages of the elastic-modal discipline (besides the shared `StripMotion` /
//! `StripLoads` in `aircraft.rs`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Motion of the elastic structure at a set of points (the sensors of a modal file, or
/// every grid point), relative to the mean axes, in the structural frame of the modal
/// file (x aft, y right/spanwise, z up). One entry per point, in file order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ElasticMotion {
    /// Modal coordinates q of the selected modes (units of the mode shapes' scaling:
    /// with shapes normalized to a unit largest component, q is in m or rad).
    pub modal_q: Vec<f64>,
    /// dq/dt, per second.
    pub modal_q_rate_per_s: Vec<f64>,
    /// Elastic translation [x, y, z] at each point, m.
    pub displacement_m: Vec<[f64; 3]>,
    /// Elastic rotation (small angles) [about x, about y, about z] at each point, rad:
    /// about y is the local twist (nose up), about x the bending slope dz/dy.
    pub rotation_rad: Vec<[f64; 3]>,
    pub velocity_m_s: Vec<[f64; 3]>,
    pub rotation_rate_rad_s: Vec<[f64; 3]>,
}

/// Elastic accelerations at the sensors of a modal file (for accelerometers), relative
/// to the mean axes, in the structural frame; one entry per sensor, in file order.
/// Depends directly on the strip loads (the apparent mass makes q'' a function of them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ElasticAcceleration {
    /// d^2q/dt^2 of the selected modes, per s^2.
    pub modal_q_accel_per_s2: Vec<f64>,
    /// Elastic translational acceleration [x, y, z] at each sensor, m/s^2.
    pub acceleration_m_s2: Vec<[f64; 3]>,
    /// Elastic angular acceleration [about x, y, z] at each sensor, rad/s^2.
    pub angular_acceleration_rad_s2: Vec<[f64; 3]>,
}
