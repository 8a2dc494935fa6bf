//! The zenoh bus of the asesim lockstep: runs one participant of a scenario per
//! process (a discipline node, the recorder, the coordinator) and carries the staged
//! protocol of [`lockstep`] over zenoh.
//!
//! How a run comes together:
//! 1. every process loads and checks the same scenario, subscribes to the nodes it
//!    reads from, declares its liveliness token `asesim/{run}/alive/{name}` and starts a
//!    heartbeat (`asesim/{run}/status/{name}`, every 100 ms, from a thread of its own);
//! 2. it publishes hellos on its own data key until it has heard a hello from each node
//!    it reads from: proof that their messages reach it, so no first message is lost,
//!    whatever order the processes started in; then it reports `Ready`;
//! 3. when every participant is ready the coordinator sends `Start` (repeated until all
//!    run); nodes exchange stage outputs directly, peer to peer; the coordinator only
//!    paces (real-time grants) and watches liveliness and heartbeats;
//! 4. a node that dies (its token drops) or hangs (its heartbeat stops for
//!    `hang_timeout`) makes the coordinator abort the run naming it; every process then
//!    exits non-zero and the recorder finalizes its file with every completed step.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! let scenario = lockstep::Scenario::load("configs/scenarios/oscillator.toml".as_ref(), &[oscillator::DISCIPLINE])?;
//! let z = zbus::ZenohArgs { connect: vec!["tcp/127.0.0.1:7447".into()], ..Default::default() };
//! zbus::run_node(&scenario, "mass_a", "oscillator", &z)?;
//! # Ok(()) }
//! ```

pub mod cli;
mod coordinator;
mod node;
mod record;
mod session;

pub use coordinator::{run_coordinator, CoordinatorOptions, NodeFigures, RunSummary};
pub use node::run_node;
pub use record::run_recorder;
pub use session::{Endpoint, Event, ZenohArgs, COORDINATOR, HEARTBEAT, RECORDER};
