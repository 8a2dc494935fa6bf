//! Messages of the proving problem (a two-mass spring-damper chain).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The state output of one mass: its position and velocity along the chain axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MassState {
    pub position_m: f64,
    pub velocity_m_s: f64,
}

/// A force along the chain axis, positive in the +x direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Force1D {
    pub force_n: f64,
}
