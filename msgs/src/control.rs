//! The control plane: what the coordinator says to the nodes, and what the nodes
//! report back.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A coordinator command, on [`crate::Topic::Control`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub enum Control {
    /// Begin the run: steps `0..=last_step` (step `last_step` evaluates outputs only),
    /// of which steps `<= granted_step` may begin now. Repeated until every node reports
    /// running, so that none can miss it.
    Start { last_step: u64, granted_step: u64 },
    /// A node may begin any step `<= up_to_step` (real-time pacing).
    Grant { up_to_step: u64 },
    /// Stop at once and exit non-zero: something failed.
    Abort { reason: String },
    /// The run is complete: exit cleanly.
    End,
}

/// What a node is doing, as its heartbeat says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum NodePhase {
    /// Subscribed, but not yet hearing every node it reads from.
    Joining,
    /// Hears every node it reads from: may start.
    Ready,
    Running,
    /// Has published its last step.
    Done,
    Failed,
}

/// A node's heartbeat, on [`crate::Topic::Status`], sent periodically from a thread of
/// its own: a node whose heartbeats stop is hung, and the coordinator says which.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Status {
    pub node: String,
    pub phase: NodePhase,
    /// The step the node is working on.
    pub step: u64,
    pub stage: u8,
    /// Wall time spent in the module's own computation since the start, ns.
    pub compute_ns: u64,
    /// Wall time spent waiting for inputs since the start, ns.
    pub wait_ns: u64,
    /// Why the node failed, if it did; or, for a recorder `Done` before the last step,
    /// why the run was stopped (`[run.stop_on_divergence]`).
    pub error: Option<String>,
}

/// Where a participant's time went, sent once on its [`crate::Topic::Status`] key when
/// it is done (after its last `Done` heartbeat, before the run ends), so that the
/// coordinator's summary and `asesim bench` can show the compute / messaging / waiting
/// split per node and count deliveries. Optional for a node in another language: the
/// coordinator only prints what it gets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct HopFigures {
    pub node: String,
    /// Data messages zenoh delivered to this process and this participant used.
    pub deliveries: u64,
    /// Data messages delivered that it did not use (a stage it does not read).
    pub unused_deliveries: u64,
    /// Data messages it published.
    pub publications: u64,
    /// Wall time from the start of the run to its last step, ns.
    pub running_ns: u64,
    /// Time spent computing (the module's outputs and derivatives, encoding), ns.
    pub compute_ns: u64,
    /// Time spent handing messages to zenoh (`put`), ns.
    pub publish_ns: u64,
    /// Sum over the delivered messages that carried a send time (a `--hop-timing`
    /// run) of their transit, publication to delivery, ns; and how many did.
    pub transit_ns: u64,
    pub timed_deliveries: u64,
}

/// What a participant holds and waits for, sent on its [`crate::Topic::Status`] key
/// right after each heartbeat ([`Status`]), so that the coordinator can tell a node
/// that computes for ever from one whose input never comes (and name that input and
/// its sender). Optional for a node in another language: without it the coordinator
/// watches that node by heartbeat silence alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WaitState {
    pub node: String,
    /// The step and stage it works on (as in its [`Status`]).
    pub step: u64,
    pub stage: u8,
    /// How long its current computation has run, ns; 0 when it is not computing
    /// (waiting for an input, a grant or the start).
    pub computing_ns: u64,
    /// The inputs of (step, stage) it has not received, each `sender/port`.
    pub missing: Vec<String>,
    /// Its output ports already published at (step, stage).
    pub sent: Vec<String>,
    /// The coordinator's only (0 from a node): its hang timeout, ns. Nodes take the
    /// coordinator for gone when its heartbeat is silent this long.
    pub hang_timeout_ns: u64,
}
