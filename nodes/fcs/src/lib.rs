//! Flight-control system: a block-diagram module defined entirely in TOML.
//! (Full documentation below is filled in as the crate settles.)

mod blocks;
mod config;
mod diagram;
mod error;
pub mod expr;
pub mod linear;
pub mod table;

pub use blocks::{Criterion, Kind, Linear};
pub use config::{unit_from_field, BLOCK_TYPES};
pub use diagram::{Block, FcsModule};
pub use error::FcsError;
pub use linear::StateSpace;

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
