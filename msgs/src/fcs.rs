//! Messages of the flight-control system.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Chosen internal signals of a flight-control diagram, for recording and for feeding
/// one diagram from another. `names[i]` names `values[i]`; the names (with their units
/// where the diagram states them) do not change during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FcsSignals {
    pub names: Vec<String>,
    pub values: Vec<f64>,
}
