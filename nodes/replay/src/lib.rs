//! The replay discipline: a node that republishes chosen channels of a recording,
//! each message at the (step, stage) it was recorded at, so that one node (a new
//! flight-control law, a changed aerodynamics) can be run against the recorded
//! outputs of the others.
//!
//! ```toml
//! [[node]]
//! name = "rigid"            # the node it stands in for: its ports keep their topics
//! discipline = "replay"
//! module = "channels"
//! [node.params]
//! file = "../../recordings/f16_level_stages.mcap"   # relative to the scenario
//! outputs = { state = "/rigid/state" }             # port = recorded channel
//! ```
//!
//! A replayed output has no states and no feedthrough. Every RK4 stage is served
//! exactly when the recording has stages (`[record] stages = true`): the messages of a
//! channel are then in (step, stage) order, four per step. With boundary values only,
//! stages 2 to 4 get the value of the step they belong to (stage 4 that of the next
//! step), which is what a zero-order hold between recorded samples gives. A step past
//! the end of the recording is an error naming the file and the channel.

use lockstep::scenario::params;
use lockstep::{Ctx, Discipline, InputSpec, Inputs, Module, ModuleError, NodeConfig, OutputSpec};
use msgs::{Payload, PayloadKind};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

pub const DISCIPLINE: Discipline = Discipline {
    name: "replay",
    binary: "asesim-replay",
    modules: &["channels"],
    build,
};

/// `[node.params]` of a `channels` node.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayParams {
    /// The recording, relative to the scenario file.
    pub file: String,
    /// Output port name -> recorded channel (`/node/port`).
    pub outputs: BTreeMap<String, String>,
}

fn build(node: &NodeConfig, dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    match node.module.as_str() {
        "channels" => Ok(Box::new(Replay::new(&params(node)?, dir)?)),
        other => Err(ModuleError::new(format!("unknown module '{other}'"))),
    }
}

/// One replayed port: its kind and its payloads in recorded order.
#[derive(Debug)]
struct Port {
    name: String,
    topic: String,
    kind: PayloadKind,
    payloads: Vec<Payload>,
}

/// The replay module.
#[derive(Debug)]
pub struct Replay {
    file: String,
    ports: Vec<Port>,
    stages: bool,
}

impl Replay {
    /// Reads the channels of `p` from the recording (relative to `dir`).
    pub fn new(p: &ReplayParams, dir: &Path) -> Result<Self, ModuleError> {
        let path = dir.join(&p.file);
        let rec = mcaptools::Recording::open(&path)
            .map_err(|e| ModuleError::new(format!("params.file: {e}")))?;
        // A replay must be the same on every run: a file that is cut or damaged (or
        // still being written) is refused, not replayed as far as it goes.
        if let Some(t) = &rec.truncated {
            return Err(ModuleError::new(format!(
                "params.file: {}: {t}; a replay needs a whole recording: `asesim recover {}` writes one of its sound part",
                path.display(),
                path.display()
            )));
        }
        let stages = rec
            .metadata
            .get("asesim")
            .and_then(|m| m.get("record_stages"))
            .is_some_and(|s| s == "true");
        let mut ports = Vec::new();
        for (name, topic) in &p.outputs {
            let ch = rec
                .channel(topic)
                .map_err(|e| ModuleError::new(format!("params.outputs.{name}: {e}")))?;
            let schema = &rec.channels[ch].schema_name;
            let kind = schema
                .strip_prefix("asesim.")
                .and_then(PayloadKind::from_name)
                .ok_or_else(|| {
                    ModuleError::new(format!(
                        "params.outputs.{name}: {topic} has schema {schema}, not an asesim payload"
                    ))
                })?;
            let payloads = rec
                .messages_of(ch)
                .map(|m| Payload::from_json(kind, &m.data))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| {
                    ModuleError::new(format!("{}: {topic}: bad message: {e}", path.display()))
                })?;
            ports.push(Port {
                name: name.clone(),
                topic: rec.channels[ch].topic.clone(),
                kind,
                payloads,
            });
        }
        Ok(Self {
            file: path.display().to_string(),
            ports,
            stages,
        })
    }

    /// Index of the recorded message for (step, stage).
    fn index(&self, step: u64, stage: u8) -> u64 {
        if self.stages {
            4 * step + u64::from(stage.clamp(1, 4) - 1)
        } else if stage == 4 {
            step + 1
        } else {
            step
        }
    }
}

impl Module for Replay {
    fn inputs(&self) -> Vec<InputSpec> {
        Vec::new()
    }

    fn outputs(&self) -> Vec<OutputSpec> {
        self.ports
            .iter()
            .map(|p| OutputSpec::new(&p.name, p.kind, &[]))
            .collect()
    }

    fn output(
        &self,
        port: usize,
        ctx: &Ctx,
        _x: &[f64],
        _z: &[f64],
        _u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let p = self
            .ports
            .get(port)
            .ok_or_else(|| ModuleError::new(format!("no output port {port}")))?;
        let i = self.index(ctx.step, ctx.stage);
        usize::try_from(i)
            .ok()
            .and_then(|i| p.payloads.get(i))
            .cloned()
            .ok_or_else(|| {
                ModuleError::new(format!(
                    "{}: {} has {} messages; step {} stage {} is past its end",
                    self.file,
                    p.topic,
                    p.payloads.len(),
                    ctx.step,
                    ctx.stage
                ))
            })
    }
}
