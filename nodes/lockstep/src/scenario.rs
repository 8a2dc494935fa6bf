//! Scenario files: what runs (nodes, their modules and parameters), how they are wired,
//! for how long. Loaded and checked whole before any process starts.
//!
//! ```toml
//! [run]
//! name = "oscillator"        # default run id
//! dt_s = 0.01
//! t_end_s = 10.0
//!
//! [record]
//! stages = false             # true: record every RK4 stage, not only step boundaries
//!
//! [[node]]
//! name = "mass_a"            # unique; becomes part of topic keys
//! discipline = "oscillator"  # which library (and node binary) runs it
//! module = "mass"            # which module of that discipline
//! inputs = { force = "coupling/force_on_a" }   # input port = "node/output_port"
//! [node.params]              # the module's parameters, checked by the module
//! mass_kg = 1.0
//! ```

use crate::module::{InputSpec, Module, ModuleError, OutputSpec};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// An error in a configuration file, naming the file, the field and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConfigError {
    pub file: PathBuf,
    pub field: String,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else {
            write!(
                f,
                "{}: {}: {}",
                self.file.display(),
                self.field,
                self.message
            )
        }
    }
}

impl ConfigError {
    pub fn new(file: &Path, field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            file: file.to_owned(),
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Reads and parses a TOML file into `T` (which should `deny_unknown_fields`), with an
/// error naming the file, the line and the field.
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<(T, String), ConfigError> {
    let text = crate::files::read_to_string(path)
        .map_err(|e| ConfigError::new(path, "", format!("cannot read: {e}")))?;
    let value = parse_toml(path, &text)?;
    Ok((value, text))
}

/// Parses TOML text into `T`, with an error naming the file, the line and the field.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, ConfigError> {
    let value: T = serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| {
            let field = e.path().to_string();
            let e = e.into_inner();
            let mut at = e
                .span()
                .map(|s| {
                    let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                    format!("line {line}")
                })
                .unwrap_or_default();
            // The field as well as the line: a wrong unit or variant names its key.
            if !(field.is_empty() || field == ".") {
                at = if at.is_empty() {
                    field
                } else {
                    format!("{at}: {field}")
                };
            }
            ConfigError::new(path, at, e.message().to_owned())
        },
    )?;
    finite_numbers(path, text)?;
    Ok(value)
}

/// The largest configuration or data file read, bytes (64 MiB; the largest shipped
/// one is under 100 kB).
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// Reads a whole configuration or data file, refusing one larger than
/// [`MAX_FILE_BYTES`] or one that is not a regular file (a device or a pipe, which
/// would be read for ever) before its size becomes an allocation.
pub fn read_bounded(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let f = std::fs::File::open(path)?;
    if !f.metadata()?.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    let mut bytes = Vec::new();
    f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than the limit of {MAX_FILE_BYTES} bytes for a configuration or data file"
            ),
        ));
    }
    Ok(bytes)
}

/// Refuses NaN and infinities anywhere in a TOML file (TOML spells them `nan`, `inf`):
/// no quantity of a configuration or data file is meant to be one, and a non-finite
/// number found here names its file and field instead of surfacing later as a
/// non-finite state with neither.
pub fn finite_numbers(path: &Path, text: &str) -> Result<(), ConfigError> {
    fn walk(v: &toml::Value, at: &mut String) -> Option<(String, f64)> {
        match v {
            toml::Value::Float(x) if !x.is_finite() => Some((at.clone(), *x)),
            toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, x)| {
                let n = at.len();
                at.push_str(&format!("[{i}]"));
                let r = walk(x, at);
                at.truncate(n);
                r
            }),
            toml::Value::Table(t) => t.iter().find_map(|(k, x)| {
                let n = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                let r = walk(x, at);
                at.truncate(n);
                r
            }),
            _ => None,
        }
    }
    let Ok(t) = text.parse::<toml::Table>() else {
        return Ok(());
    };
    match walk(&toml::Value::Table(t), &mut String::new()) {
        Some((field, x)) => Err(ConfigError::new(
            path,
            field,
            format!("{x} is not a finite number (every number of a configuration file must be)"),
        )),
        None => Ok(()),
    }
}

/// Deserializes a module's `[node.params]` table, naming the node on error.
///
/// The error names the nested field, e.g. `params.locations[0].position_m: invalid
/// length 2, expected an array of length 3`.
pub fn params<T: serde::de::DeserializeOwned>(node: &NodeConfig) -> Result<T, ModuleError> {
    serde_path_to_error::deserialize(toml::Value::Table(node.params.clone())).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| {
            let path = e.path().to_string();
            let msg = e.into_inner().message().to_owned();
            if path == "." || path.is_empty() {
                ModuleError::new(format!("params: {msg}"))
            } else {
                ModuleError::new(format!("params.{path}: {msg}"))
            }
        },
    )
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The default run id (topic keys carry it); `--run-id` overrides.
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub t0_s: f64,
    pub dt_s: f64,
    pub t_end_s: f64,
    /// End the run early when a mode of a channel is certainly diverging (the
    /// recorder watches; see `recorder::divergence`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_on_divergence: Option<StopOnDivergence>,
}

/// `[run.stop_on_divergence]`: identify the dominant mode of `channel` on a sliding
/// window and end the run (status "diverged") when its damping ratio is below
/// `damping_below` and its amplitude has grown by more than `growth_factor` over the
/// window. Checked by `recorder::divergence`, which documents the details.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopOnDivergence {
    /// A numeric field of a recorded channel, `/node/port:field` (e.g.
    /// `/wing/sensors:modal_q[0]`).
    pub channel: String,
    /// Length of the identification window, s.
    pub window_s: f64,
    /// Identify every this many seconds of simulated time (default: window_s / 4).
    #[serde(default)]
    pub every_s: Option<f64>,
    /// Damping ratio below which a mode counts as diverging (default 0).
    #[serde(default)]
    pub damping_below: f64,
    /// Growth of the mode's amplitude over one window that makes the divergence
    /// certain (default 2).
    #[serde(default = "two")]
    pub growth_factor: f64,
}

fn two() -> f64 {
    2.0
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// Record every RK4 stage, not only the step boundaries (stage 1).
    #[serde(default)]
    pub stages: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    pub name: String,
    pub discipline: String,
    pub module: String,
    /// Input port name -> "node/output_port".
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    #[serde(default)]
    pub params: toml::Table,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub run: RunConfig,
    #[serde(default)]
    pub record: RecordConfig,
    pub node: Vec<NodeConfig>,
    /// `[visual]`: drawing-only geometry of the Foxglove scene (format and checks in
    /// `recorder::geometry`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visual: Option<toml::Table>,
}

/// Builds a module of one discipline from its node entry. `dir` is the scenario file's
/// folder, against which the module resolves relative paths (aircraft files, tables).
pub type BuildFn = fn(node: &NodeConfig, dir: &Path) -> Result<Box<dyn Module>, ModuleError>;

/// A discipline: a library of modules, and the node binary that serves them.
#[derive(Debug, Clone, Copy)]
pub struct Discipline {
    pub name: &'static str,
    /// The node binary that runs this discipline's modules over zenoh.
    pub binary: &'static str,
    pub modules: &'static [&'static str],
    pub build: BuildFn,
}

/// Where an input comes from.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Source {
    pub node: String,
    pub port: String,
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.node, self.port)
    }
}

/// One node of a checked scenario.
#[derive(Debug, Clone)]
pub struct NodeInfo {
    pub config: NodeConfig,
    pub discipline: Discipline,
    pub inputs: Vec<InputSpec>,
    pub outputs: Vec<OutputSpec>,
    /// For each input port, where it comes from.
    pub sources: Vec<Source>,
}

/// A scenario that has been loaded, every module built, the wiring and the direct
/// feedthrough graph checked.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub path: PathBuf,
    pub text: String,
    pub file: ScenarioFile,
    pub nodes: Vec<NodeInfo>,
    /// The last step: steps 0..=last_step are evaluated (the last for outputs only).
    pub last_step: u64,
    /// Longest chain of one-way network hops in one RK4 stage with one process per
    /// node ([`Scenario::critical_path`]); a step's critical path is 4 times this.
    pub hops_per_stage: usize,
    /// Every file the loading read (the scenario's own file too, when loaded from one),
    /// with its hash: what a recording attaches so that it can be rerun.
    pub files: crate::files::InputFiles,
}

impl Scenario {
    /// Loads and checks the scenario at `path` with the given disciplines.
    pub fn load(path: &Path, disciplines: &[Discipline]) -> Result<Self, ConfigError> {
        let (s, files) = crate::files::collect(|| {
            let (file, text): (ScenarioFile, String) = load_toml(path)?;
            Self::from_file(path, text, file, disciplines)
        });
        let mut s = s?;
        s.files = files;
        Ok(s)
    }

    /// Checks an already-parsed scenario (`path` is used for errors and relative paths).
    /// [`Scenario::files`] then holds the files the modules read (not `path` itself).
    pub fn from_file(
        path: &Path,
        text: String,
        file: ScenarioFile,
        disciplines: &[Discipline],
    ) -> Result<Self, ConfigError> {
        let (s, files) = crate::files::collect(|| Self::check_file(path, text, file, disciplines));
        let mut s = s?;
        s.files = files;
        Ok(s)
    }

    fn check_file(
        path: &Path,
        text: String,
        file: ScenarioFile,
        disciplines: &[Discipline],
    ) -> Result<Self, ConfigError> {
        let err = |field: String, msg: String| ConfigError::new(path, field, msg);
        let dir = path.parent().unwrap_or(Path::new("."));
        let run = &file.run;
        if !msgs::valid_name(&run.name) {
            return Err(err(
                "run.name".into(),
                format!(
                    "'{}' is not a valid run id (letters, digits, _ and -, not starting with _)",
                    run.name
                ),
            ));
        }
        let last_step = steps(run).map_err(|m| err("run".into(), m))?;
        if let Some(d) = &run.stop_on_divergence {
            let every = d.every_s.unwrap_or(d.window_s);
            if !(d.window_s.is_finite() && d.window_s > 0.0 && every.is_finite() && every > 0.0) {
                return Err(err(
                    "run.stop_on_divergence".into(),
                    "window_s and every_s must be positive numbers of seconds".into(),
                ));
            }
            if !(d.growth_factor.is_finite()
                && d.growth_factor > 1.0
                && d.damping_below.is_finite())
            {
                return Err(err(
                    "run.stop_on_divergence".into(),
                    format!("growth_factor must be a finite number above 1 (got {}), damping_below finite", d.growth_factor),
                ));
            }
        }
        if file.node.is_empty() {
            return Err(err("node".into(), "the scenario names no node".into()));
        }

        let mut nodes = Vec::with_capacity(file.node.len());
        for (i, n) in file.node.iter().enumerate() {
            let field = format!("node[{i}] ('{}')", n.name);
            if !msgs::valid_name(&n.name) {
                return Err(err(
                    format!("node[{i}].name"),
                    format!("'{}' is not a valid node name (letters, digits, _ and -, not starting with _)", n.name),
                ));
            }
            if file.node[..i].iter().any(|m| m.name == n.name) {
                return Err(err(
                    format!("node[{i}].name"),
                    format!("node '{}' is named twice", n.name),
                ));
            }
            let Some(d) = disciplines.iter().find(|d| d.name == n.discipline) else {
                let known: Vec<_> = disciplines.iter().map(|d| d.name).collect();
                return Err(err(
                    format!("{field}.discipline"),
                    format!(
                        "unknown discipline '{}' (known: {})",
                        n.discipline,
                        known.join(", ")
                    ),
                ));
            };
            if !d.modules.contains(&n.module.as_str()) {
                return Err(err(
                    format!("{field}.module"),
                    format!(
                        "discipline '{}' has no module '{}' (it has: {})",
                        d.name,
                        n.module,
                        d.modules.join(", ")
                    ),
                ));
            }
            let m = (d.build)(n, dir).map_err(|e| err(field.clone(), e.0))?;
            let inputs = m.inputs();
            let outputs = m.outputs();
            for o in &outputs {
                if !msgs::valid_name(&o.name) {
                    return Err(err(
                        field.clone(),
                        format!("module declares an invalid output name '{}'", o.name),
                    ));
                }
                if let Some(bad) = o.feedthrough.iter().find(|&&p| p >= inputs.len()) {
                    return Err(err(
                        field.clone(),
                        format!("output '{}' declares feedthrough from input {bad}, which does not exist", o.name),
                    ));
                }
            }
            nodes.push(NodeInfo {
                config: n.clone(),
                discipline: *d,
                inputs,
                outputs,
                sources: Vec::new(),
            });
        }

        // Wiring: every input wired, to an existing output of the same type.
        for i in 0..nodes.len() {
            let n = &nodes[i];
            let field = format!("node[{i}] ('{}').inputs", n.config.name);
            for name in n.config.inputs.keys() {
                if !n.inputs.iter().any(|s| &s.name == name) {
                    let have: Vec<_> = n.inputs.iter().map(|s| s.name.as_str()).collect();
                    return Err(err(
                        format!("{field}.{name}"),
                        format!(
                            "module '{}' has no input '{name}' (its inputs: {})",
                            n.config.module,
                            if have.is_empty() {
                                "none".into()
                            } else {
                                have.join(", ")
                            }
                        ),
                    ));
                }
            }
            let mut sources = Vec::with_capacity(n.inputs.len());
            for spec in &n.inputs {
                let Some(wire) = n.config.inputs.get(&spec.name) else {
                    return Err(err(
                        format!("{field}.{}", spec.name),
                        format!("input '{}' ({}) is not wired", spec.name, spec.kind.name()),
                    ));
                };
                let Some((sn, sp)) = wire.split_once('/') else {
                    return Err(err(
                        format!("{field}.{}", spec.name),
                        format!("'{wire}' is not of the form node/port"),
                    ));
                };
                let Some(src) = nodes.iter().find(|m| m.config.name == sn) else {
                    return Err(err(
                        format!("{field}.{}", spec.name),
                        format!("no node named '{sn}'"),
                    ));
                };
                let Some(out) = src.outputs.iter().find(|o| o.name == sp) else {
                    let have: Vec<_> = src.outputs.iter().map(|o| o.name.as_str()).collect();
                    return Err(err(
                        format!("{field}.{}", spec.name),
                        format!(
                            "node '{sn}' has no output '{sp}' (its outputs: {})",
                            have.join(", ")
                        ),
                    ));
                };
                if out.kind != spec.kind {
                    return Err(err(
                        format!("{field}.{}", spec.name),
                        format!(
                            "'{wire}' carries {}, but input '{}' takes {}",
                            out.kind.name(),
                            spec.name,
                            spec.kind.name()
                        ),
                    ));
                }
                sources.push(Source {
                    node: sn.to_owned(),
                    port: sp.to_owned(),
                });
            }
            nodes[i].sources = sources;
        }

        // Checks the graph for cycles; the critical path proper is computed below.
        feedthrough_depth(&nodes).map_err(|m| err("node".into(), m))?;
        if let Some(d) = &run.stop_on_divergence {
            // The watched channel must be one of the run's outputs (its field is
            // checked against the first recorded value).
            let topic = d.channel.split(':').next().unwrap_or_default();
            let topics: Vec<String> = nodes
                .iter()
                .flat_map(|n| {
                    n.outputs
                        .iter()
                        .map(|o| format!("/{}/{}", n.config.name, o.name))
                })
                .collect();
            if !d.channel.contains(':') || !topics.iter().any(|t| t == topic) {
                return Err(err(
                    "run.stop_on_divergence.channel".into(),
                    format!(
                        "'{}' is not /node/port:field of an output; outputs: {}",
                        d.channel,
                        topics.join(", ")
                    ),
                ));
            }
        }
        let mut s = Self {
            path: path.to_owned(),
            text,
            file,
            nodes,
            last_step,
            hops_per_stage: 0,
            files: Default::default(),
        };
        s.hops_per_stage = s.critical_path(&|n| n.to_owned()).hops_per_stage;
        Ok(s)
    }

    pub fn run(&self) -> &RunConfig {
        &self.file.run
    }

    pub fn node(&self, name: &str) -> Option<&NodeInfo> {
        self.nodes.iter().find(|n| n.config.name == name)
    }

    /// Whether the nodes of `group` (one process) read, through nodes outside it, what
    /// they themselves write. Such a process advances about a stage per message it
    /// receives; one that does not (its inputs come only from upstream of it: a pilot, a
    /// gust, nothing) may compute up to the coordinator's grant at once on what it has
    /// received. Every node outside `group` is taken as a process of its own; grouping
    /// them can only add such loops, never remove one.
    pub fn feeds_back(&self, group: &[String]) -> bool {
        let inside = |n: &str| group.iter().any(|g| g == n);
        // Readers of each node (node -> the nodes with an input from it).
        let readers = |n: &str| -> Vec<&str> {
            self.nodes
                .iter()
                .filter(|r| r.sources.iter().any(|s| s.node == n))
                .map(|r| r.config.name.as_str())
                .collect()
        };
        let mut seen: Vec<&str> = Vec::new();
        let mut todo: Vec<&str> = group
            .iter()
            .flat_map(|g| readers(g))
            .filter(|r| !inside(r))
            .collect();
        while let Some(n) = todo.pop() {
            if seen.contains(&n) {
                continue;
            }
            seen.push(n);
            for r in readers(n) {
                if inside(r) {
                    return true;
                }
                todo.push(r);
            }
        }
        false
    }

    /// Every output channel of the run, in scenario order: (node, port, kind).
    pub fn channels(&self) -> Vec<(String, String, msgs::PayloadKind)> {
        self.nodes
            .iter()
            .flat_map(|n| {
                n.outputs
                    .iter()
                    .map(|o| (n.config.name.clone(), o.name.clone(), o.kind))
            })
            .collect()
    }

    /// Builds the module of node `name` again (each process builds its own).
    pub fn build_module(&self, name: &str) -> Result<Box<dyn Module>, ConfigError> {
        let Some(n) = self.node(name) else {
            return Err(ConfigError::new(
                &self.path,
                "node",
                format!("the scenario has no node '{name}'"),
            ));
        };
        let dir = self.path.parent().unwrap_or(Path::new("."));
        (n.discipline.build)(&n.config, dir)
            .map_err(|e| ConfigError::new(&self.path, format!("node '{name}'"), e.0))
    }

    /// Simulation time of step `k` at a given fraction of the step, from the integer.
    pub fn time(&self, k: u64, frac: f64) -> f64 {
        stage_time(self.run().t0_s, self.run().dt_s, k, frac)
    }
}

/// The latest simulation time a run may reach, s (2^21 s): see `steps`.
pub const MAX_TIME_S: f64 = 2_097_152.0;

/// `t0 + (k + frac) dt`, the one formula for time.
pub fn stage_time(t0_s: f64, dt_s: f64, k: u64, frac: f64) -> f64 {
    t0_s + (k as f64 + frac) * dt_s
}

fn steps(run: &RunConfig) -> Result<u64, String> {
    if !(run.dt_s.is_finite() && run.dt_s > 0.0) {
        return Err(format!(
            "dt_s must be a positive number of seconds, got {}",
            run.dt_s
        ));
    }
    if !(run.t0_s.is_finite() && run.t_end_s.is_finite() && run.t_end_s > run.t0_s) {
        return Err(format!(
            "t_end_s ({}) must be after t0_s ({})",
            run.t_end_s, run.t0_s
        ));
    }
    // The recorder's log time is the simulation time in whole ns (u64, from 0): t0 must
    // not be negative, and up to 2^21 s (24 days) an f64 time resolves better than
    // half a ns and t * 1e9 is an exact integer, so every step's log time is exact.
    if run.t0_s < 0.0 {
        return Err(format!(
            "t0_s = {} s: the log clock starts at 0, t0_s must be >= 0",
            run.t0_s
        ));
    }
    if run.t_end_s > MAX_TIME_S {
        return Err(format!(
            "t_end_s = {} s (t0_s = {} s) is beyond the log clock's exact range: t0_s and t_end_s must be <= {MAX_TIME_S} s (2^21 s, 24 days)",
            run.t_end_s, run.t0_s
        ));
    }
    if run.dt_s < 1e-9 {
        return Err(format!(
            "dt_s = {} s is below the log clock's resolution of 1 ns",
            run.dt_s
        ));
    }
    let n = ((run.t_end_s - run.t0_s) / run.dt_s).round();
    let back = n * run.dt_s;
    if (back - (run.t_end_s - run.t0_s)).abs() > 1e-9 * (run.t_end_s - run.t0_s).abs().max(1.0) {
        return Err(format!(
            "t_end_s - t0_s = {} s is not a whole number of steps of dt_s = {} s",
            run.t_end_s - run.t0_s,
            run.dt_s
        ));
    }
    if n > 1e12 {
        return Err(format!("{n} steps is more than this tool runs"));
    }
    Ok(n as u64)
}

/// Checks the direct-feedthrough graph across nodes for cycles and returns the longest
/// chain of one-way hops in a stage (the last hop being to the modules that take the
/// final outputs into their derivatives).
/// The critical path of one stage when the nodes run in processes: `process[i]` is
/// the process of node `i` (same value: same process, their exchange is free). Each
/// edge between processes is one one-way network hop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CriticalPath {
    /// The longest chain of one-way network hops in one RK4 stage.
    pub hops_per_stage: usize,
    /// That chain, as `node/port` outputs and the reader at its end.
    pub chain: Vec<String>,
    /// Every wire that crosses processes: (`src/port`, reader node), sorted.
    pub crossing: Vec<(String, String)>,
}

impl Scenario {
    /// The critical path with the nodes grouped into processes by `process_of` (a
    /// process label per node name; one process per node gives
    /// [`Scenario::hops_per_stage`]).
    pub fn critical_path(&self, process_of: &dyn Fn(&str) -> String) -> CriticalPath {
        let proc: Vec<String> = self
            .nodes
            .iter()
            .map(|n| process_of(&n.config.name))
            .collect();
        let cost = |a: usize, b: usize| usize::from(proc[a] != proc[b]);
        let OutputGraph {
            ids,
            names,
            node_of,
            preds,
            readers,
        } = OutputGraph::new(&self.nodes);
        // A node with no inputs at all (a pilot's commands, a gust) computes ahead of
        // the others: its messages are there before a stage needs them, so no chain
        // runs through its wires.
        let free: Vec<bool> = node_of
            .iter()
            .map(|&n| self.nodes[n].sources.is_empty())
            .collect();
        let cost = |v: usize, a: usize, b: usize| if free[v] { 0 } else { cost(a, b) };
        // The graph is acyclic (checked at load): levels by memoized recursion.
        fn level(
            v: usize,
            preds: &[Vec<usize>],
            node_of: &[usize],
            cost: &dyn Fn(usize, usize, usize) -> usize,
            memo: &mut [Option<(usize, Option<usize>)>],
            depth: usize,
        ) -> usize {
            if let Some((l, _)) = memo[v] {
                return l;
            }
            let mut best = (0, None);
            if depth <= preds.len() {
                for &p in &preds[v] {
                    let l = level(p, preds, node_of, cost, memo, depth + 1)
                        + cost(p, node_of[p], node_of[v]);
                    if best.1.is_none() || l > best.0 {
                        best = (l, Some(p));
                    }
                }
            }
            memo[v] = Some(best);
            best.0
        }
        let mut memo = vec![None; names.len()];
        let mut best: Option<(usize, usize, usize)> = None; // (hops, output, reader)
        let mut crossing = Vec::new();
        for v in 0..names.len() {
            let l = level(v, &preds, &node_of, &cost, &mut memo, 0);
            for &r in &readers[v] {
                if proc[node_of[v]] != proc[r] {
                    crossing.push((names[v].clone(), self.nodes[r].config.name.clone()));
                }
                let c = cost(v, node_of[v], r);
                if best.is_none_or(|b| l + c > b.0) {
                    best = Some((l + c, v, r));
                }
            }
        }
        crossing.sort();
        crossing.dedup();
        let mut chain = Vec::new();
        if let Some((_, v, r)) = best {
            let mut at = Some(v);
            while let Some(x) = at {
                chain.push(names[x].clone());
                at = memo[x].and_then(|m| m.1);
            }
            chain.reverse();
            // Wires of input-free nodes cost nothing: the chain starts after them.
            while chain.len() > 1
                && ids
                    .iter()
                    .find(|(_, &i)| names[i] == chain[0])
                    .is_some_and(|(_, &i)| free[i])
            {
                chain.remove(0);
            }
            chain.push(self.nodes[r].config.name.clone());
        }
        CriticalPath {
            hops_per_stage: best.map_or(0, |b| b.0),
            chain,
            crossing,
        }
    }
}

/// The direct-feedthrough graph of a scenario's outputs: a vertex per output port,
/// `preds[v]` the outputs that v's feedthrough inputs read, `readers[v]` the nodes
/// that read v.
struct OutputGraph<'a> {
    ids: BTreeMap<(&'a str, &'a str), usize>,
    names: Vec<String>,
    node_of: Vec<usize>,
    preds: Vec<Vec<usize>>,
    readers: Vec<Vec<usize>>,
}

impl<'a> OutputGraph<'a> {
    fn new(nodes: &'a [NodeInfo]) -> Self {
        let mut ids = BTreeMap::new();
        let mut names = Vec::new();
        let mut node_of = Vec::new();
        for (ni, n) in nodes.iter().enumerate() {
            for o in &n.outputs {
                ids.insert((n.config.name.as_str(), o.name.as_str()), names.len());
                names.push(format!("{}/{}", n.config.name, o.name));
                node_of.push(ni);
            }
        }
        let mut preds: Vec<Vec<usize>> = vec![Vec::new(); names.len()];
        let mut readers: Vec<Vec<usize>> = vec![Vec::new(); names.len()];
        for (ni, n) in nodes.iter().enumerate() {
            for src in &n.sources {
                if let Some(&s) = ids.get(&(src.node.as_str(), src.port.as_str())) {
                    readers[s].push(ni);
                }
            }
            for o in &n.outputs {
                let Some(&d) = ids.get(&(n.config.name.as_str(), o.name.as_str())) else {
                    continue;
                };
                for &p in &o.feedthrough {
                    if let Some(src) = n.sources.get(p) {
                        if let Some(&s) = ids.get(&(src.node.as_str(), src.port.as_str())) {
                            preds[d].push(s);
                        }
                    }
                }
            }
        }
        Self {
            ids,
            names,
            node_of,
            preds,
            readers,
        }
    }
}

fn feedthrough_depth(nodes: &[NodeInfo]) -> Result<usize, String> {
    let OutputGraph {
        names,
        preds,
        readers,
        ..
    } = OutputGraph::new(nodes);
    let consumed: Vec<bool> = readers.iter().map(|r| !r.is_empty()).collect();
    // Depth-first search with colours; a grey vertex reached again closes a cycle.
    let mut level = vec![usize::MAX; names.len()];
    let mut colour = vec![0u8; names.len()];
    fn visit(
        v: usize,
        preds: &[Vec<usize>],
        colour: &mut [u8],
        level: &mut [usize],
        path: &mut Vec<usize>,
        names: &[String],
    ) -> Result<usize, String> {
        if colour[v] == 2 {
            return Ok(level[v]);
        }
        if colour[v] == 1 {
            let start = path.iter().position(|&p| p == v).unwrap_or(0);
            let mut cyc: Vec<_> = path[start..].iter().map(|&p| names[p].clone()).collect();
            cyc.reverse();
            cyc.push(names[v].clone());
            return Err(format!(
                "direct-feedthrough cycle across nodes (an algebraic loop no module breaks): {}",
                cyc.join(" -> ")
            ));
        }
        colour[v] = 1;
        path.push(v);
        let mut l = 0;
        for &p in &preds[v] {
            l = l.max(visit(p, preds, colour, level, path, names)? + 1);
        }
        path.pop();
        colour[v] = 2;
        level[v] = l;
        Ok(l)
    }
    let mut depth = 0;
    for (v, &used) in consumed.iter().enumerate() {
        let mut path = Vec::new();
        let l = visit(v, &preds, &mut colour, &mut level, &mut path, &names)?;
        if used {
            depth = depth.max(l + 1);
        }
    }
    Ok(depth)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod limits {
    use super::*;

    /// A file one byte over the limit (sparse: nothing is written) is refused by size,
    /// and a folder as not a regular file.
    #[test]
    fn a_file_over_the_size_limit_is_refused_before_it_is_read() {
        let d = std::env::temp_dir().join(format!("lockstep-limits-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("big.toml");
        let f = std::fs::File::create(&p).unwrap();
        f.set_len(MAX_FILE_BYTES + 1).unwrap();
        let e = read_bounded(&p).unwrap_err();
        assert!(e.to_string().contains("larger than the limit"), "{e}");
        assert!(read_bounded(&d)
            .unwrap_err()
            .to_string()
            .contains("not a regular file"));
        let _ = std::fs::remove_dir_all(&d);
    }

    /// NaN and infinities are found at any depth and named by their dotted path.
    #[test]
    fn a_non_finite_number_is_named_by_its_path() {
        let p = Path::new("x.toml");
        let e = finite_numbers(p, "a = 1.0\n[t]\nv = [[1.0, 2.0], [3.0, -inf]]\n").unwrap_err();
        assert_eq!(e.field, "t.v[1][1]");
        assert!(e.message.contains("-inf"), "{e}");
        let e = finite_numbers(p, "[[m]]\nf = 1.0\n[[m]]\nf = nan\n").unwrap_err();
        assert_eq!(e.field, "m[1].f");
        assert!(finite_numbers(p, "a = 1e308\nb = -1e-308\nc = 3\n").is_ok());
    }
}
