//! Opening a zenoh session from the command-line options, and the pieces every
//! participant process shares: the event channel, the heartbeat thread, the hello
//! handshake and the coordinator's liveliness.

use crate::wire::{run_key, SealedPublisher, Wire};
use anyhow::{anyhow, bail, Context, Result};
use msgs::{
    decode, encode, key, Control, Envelope, Join, NodePhase, Payload, Stamped, Status, Topic,
    WaitState,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// The name under which the coordinator declares its liveliness and heartbeats.
pub const COORDINATOR: &str = "_clock";
/// The name under which the recorder takes part.
pub const RECORDER: &str = "_recorder";

/// How often a participant says it is alive.
pub const HEARTBEAT: Duration = Duration::from_millis(100);

/// The zenoh options every asesim process takes.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// zenoh mode: `peer`, `client` (through a zenoh router) or `router`. Default: the
    /// mode of --zenoh-config if one is given, else `peer`.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub mode: String,
    /// An endpoint to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// An endpoint to listen on, e.g. `tcp/127.0.0.1:0` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// A zenoh JSON5 configuration file; the options above override its fields.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Enable zenoh multicast scouting (off by default: a run is wired by explicit
    /// endpoints and works where multicast does not).
    #[arg(long)]
    pub multicast_scouting: bool,
    /// The run key, a file of 64 hex digits (`asesim keygen FILE`); without it, the
    /// environment variable ASESIM_RUN_KEY. Every message of a run is sealed with it
    /// (msgs `auth` docs); `asesim run` and `asesim deploy` give their processes one.
    #[arg(long, value_name = "FILE")]
    pub key_file: Option<PathBuf>,
}

impl ZenohArgs {
    /// The zenoh configuration these options describe.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut c = match &self.zenoh_config {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(|e| anyhow!("{}: zenoh configuration: {e}", p.display()))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v)
                .map_err(|e| anyhow!("zenoh option {k} = {v}: {e}"))
        };
        // An empty mode (no --mode) means the configuration file's, or else peer.
        let mode = match (self.mode.as_str(), &self.zenoh_config) {
            ("", Some(_)) => None,
            ("", None) => Some("peer"),
            (m, _) => Some(m),
        };
        if let Some(mode) = mode {
            if !matches!(mode, "peer" | "client" | "router") {
                bail!("--mode must be peer, client or router, got '{mode}'");
            }
            set(&mut c, "mode", format!("{mode:?}"))?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", json_list(&self.listen))?;
        }
        if self.zenoh_config.is_none() {
            // Room for 16 batches (of 64 KiB, allocated as needed) instead of 2 on each
            // link's data queue: a callback that publishes never waits for free batches
            // in practice, since zenoh's transmit task shares its one thread.
            set(&mut c, "transport/link/tx/queue/size/data", "16".into())?;
            // A peer started before the one it connects to (a node before the
            // coordinator listens) retries after 10 ms, doubling to 100 ms, instead of
            // zenoh's first retry after 1 s (then 2 s, 4 s): that second was most of the
            // start of a run whenever the race was lost (one start in three, measured
            // under load). A refused local connect costs microseconds.
            set(
                &mut c,
                "connect/retry",
                "{period_init_ms: 10, period_max_ms: 100, period_increase_factor: 2}".into(),
            )?;
        }
        if self.zenoh_config.is_none() || self.multicast_scouting {
            set(
                &mut c,
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            )?;
        }
        Ok(c)
    }

    /// Opens a session.
    pub fn open(&self) -> Result<Session> {
        let c = self.config()?;
        zenoh::open(c)
            .wait()
            .map_err(|e| anyhow!("cannot open a zenoh session: {e}"))
    }
}

/// zenoh's runtime as every asesim process runs it unless `ZENOH_RUNTIME` says
/// otherwise: one worker thread, to which every other zenoh runtime (transmit,
/// network, acceptor, application) is handed over. A lockstep process mostly waits,
/// and every hand-over between threads is a scheduler wake-up: measured on the
/// oscillator (BENCHMARKS.md), context switches per step fell from about 75 to 22 and
/// the step time by 1.6x against zenoh's default of six threads.
pub const ZENOH_RUNTIME_DEFAULT: &str =
    "(rx: (worker_threads: 1), tx: (handover: rx), net: (handover: rx), acc: (handover: rx), app: (handover: rx))";

/// Sets `ZENOH_RUNTIME` to [`ZENOH_RUNTIME_DEFAULT`] unless the user has set it: the
/// runtime of a discipline node. zenoh reads it once, when it first starts a runtime,
/// so call this first thing in `main`, before any other thread exists.
///
/// Only for processes whose callbacks publish a bounded amount (a lockstep node: at
/// most a step or two in flight). A process that forwards others' traffic (a router)
/// or sends unboundedly must keep zenoh's own transmit thread ([`default_runtime`]):
/// on one thread, a receive callback blocked on a full transmit queue would wait for a
/// transmit task that cannot run.
pub fn configure_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME_DEFAULT);
    }
}

/// zenoh's own runtime (several threads) for this process, unless the user chose one:
/// removes `ZENOH_RUNTIME` if it is [`ZENOH_RUNTIME_DEFAULT`] (inherited from a parent
/// that set it). For the coordinator, the recorder and a router. Call it first thing in
/// `main`, before any other thread exists.
pub fn default_runtime() {
    if std::env::var("ZENOH_RUNTIME").is_ok_and(|v| v == ZENOH_RUNTIME_DEFAULT) {
        std::env::remove_var("ZENOH_RUNTIME");
    }
}

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", items.join(","))
}

/// What arrives at a participant's main thread. A discipline node takes its data in
/// the subscriber callbacks themselves (see `node.rs`): only the recorder's data and
/// the control plane travel through this channel.
#[derive(Debug)]
pub enum Event {
    /// A message on a data key: the node and port it came from, and its bytes.
    Data {
        node: String,
        port: String,
        bytes: Vec<u8>,
    },
    /// A data message for the main thread of a node process that takes its messages
    /// there (`input`: the process's index of the port it came on), with its send time.
    Delivery {
        input: usize,
        bytes: Vec<u8>,
        sent_ns: Option<u64>,
    },
    /// A hello from `node` (the join handshake).
    Hello(String),
    /// `node`'s hello says its recorded outputs come in record batches (sent before
    /// its [`Event::Hello`]; the recorder's subscription only).
    Batching(String),
    /// A record batch of `node` (`msgs::RecordBatch`), the envelope's bytes.
    Records {
        node: String,
        bytes: Vec<u8>,
    },
    Control(Vec<u8>),
    Status(Vec<u8>),
    /// A liveliness token appeared or went away.
    Alive {
        name: String,
        present: bool,
    },
    /// Something the main thread must look at happened in a data callback (a
    /// participant finished or failed). Sent once per such change, never per message.
    Wake,
}

/// Decodes a data key `asesim/{run}/data/{node}/{port}/{stage}` (or a hello,
/// `.../data/{node}/_hello`) into (node, port).
fn data_key(run: &str, k: &str) -> Option<(String, String)> {
    let rest = k
        .strip_prefix("asesim/")?
        .strip_prefix(run)?
        .strip_prefix("/data/")?;
    let (n, p) = rest.split_once('/')?;
    let p = p.split_once('/').map_or(p, |(port, _stage)| port);
    Some((n.to_owned(), p.to_owned()))
}

fn last_chunk(k: &str) -> String {
    k.rsplit('/').next().unwrap_or_default().to_owned()
}

/// One participant's heartbeat: its phase and error behind a lock (they change a few
/// times a run), its position and times in atomics (they change at every stage and
/// must cost the hot path nothing).
#[derive(Debug)]
pub struct Identity {
    pub name: String,
    phase: Mutex<(NodePhase, Option<String>)>,
    step: AtomicU64,
    stage: AtomicU8,
    compute_ns: AtomicU64,
    wait_ns: AtomicU64,
    /// When the current computation began ([`clock_ns`] + 1), 0 when not computing.
    busy_since: AtomicU64,
    /// The inputs of the current stage not yet received (bit i: input i).
    missing: AtomicU64,
    /// Each input as `sender/port`, for [`WaitState::missing`].
    inputs: OnceLock<Vec<String>>,
    /// The outputs published at the current stage (bit j: output j), and their names.
    sent: AtomicU64,
    outputs: OnceLock<Vec<String>>,
    /// The coordinator's hang timeout, ns (in its [`WaitState`]; 0 for a node).
    hang_timeout_ns: AtomicU64,
    publisher: SealedPublisher,
    run_id: String,
}

/// Nanoseconds on this process's monotonic clock (from its first use).
pub fn clock_ns() -> u64 {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    EPOCH.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

impl Identity {
    /// Updates the position and times (relaxed stores: the heartbeat reads them later).
    pub fn set_position(&self, step: u64, stage: u8) {
        self.step.store(step, Ordering::Relaxed);
        self.stage.store(stage, Ordering::Relaxed);
    }

    pub fn set_times(&self, compute_ns: u64, wait_ns: u64) {
        self.compute_ns.store(compute_ns, Ordering::Relaxed);
        self.wait_ns.store(wait_ns, Ordering::Relaxed);
    }

    /// Marks the start (`true`) or the end of a computation: a heartbeat then says
    /// how long it has run. Two relaxed stores per callback.
    pub fn set_busy(&self, busy: bool) {
        let v = if busy { clock_ns() + 1 } else { 0 };
        self.busy_since.store(v, Ordering::Relaxed);
    }

    /// Whether a computation is under way.
    pub fn busy(&self) -> bool {
        self.busy_since.load(Ordering::Relaxed) != 0
    }

    /// The inputs of the current stage not yet received, as a mask
    /// (`Participant::missing_mask`).
    pub fn set_missing(&self, mask: u64) {
        self.missing.store(mask, Ordering::Relaxed);
    }

    /// Names the inputs (`sender/port` each, in input order) and the output ports,
    /// once.
    pub fn set_port_labels(&self, inputs: Vec<String>, outputs: Vec<String>) {
        let _ = self.inputs.set(inputs);
        let _ = self.outputs.set(outputs);
    }

    /// The outputs published at the current stage, as a mask
    /// (`Participant::published_mask`).
    pub fn set_sent(&self, mask: u64) {
        self.sent.store(mask, Ordering::Relaxed);
    }

    /// The hang timeout announced in this participant's [`WaitState`] (the
    /// coordinator's).
    pub fn set_hang_timeout(&self, t: Duration) {
        self.hang_timeout_ns
            .store(t.as_nanos() as u64, Ordering::Relaxed);
    }

    /// What it holds and waits for now.
    pub fn wait_state(&self) -> WaitState {
        let since = self.busy_since.load(Ordering::Relaxed);
        let named = |labels: &OnceLock<Vec<String>>, mask: u64| {
            labels.get().map_or_else(Vec::new, |l| {
                l.iter()
                    .enumerate()
                    .filter(|(i, _)| *i < 64 && mask & (1u64 << i) != 0)
                    .map(|(_, n)| n.clone())
                    .collect()
            })
        };
        let missing = named(&self.inputs, self.missing.load(Ordering::Relaxed));
        let sent = named(&self.outputs, self.sent.load(Ordering::Relaxed));
        WaitState {
            node: self.name.clone(),
            step: self.step.load(Ordering::Relaxed),
            stage: self.stage.load(Ordering::Relaxed),
            computing_ns: if since == 0 {
                0
            } else {
                clock_ns().saturating_sub(since - 1).max(1)
            },
            missing,
            sent,
            hang_timeout_ns: self.hang_timeout_ns.load(Ordering::Relaxed),
        }
    }

    pub fn set_phase(&self, phase: NodePhase, error: Option<String>) {
        if let Ok(mut p) = self.phase.lock() {
            *p = (phase, error);
        }
    }

    pub fn status(&self) -> Status {
        let (phase, error) = self
            .phase
            .lock()
            .map(|p| p.clone())
            .unwrap_or_else(|p| p.into_inner().clone());
        Status {
            node: self.name.clone(),
            phase,
            step: self.step.load(Ordering::Relaxed),
            stage: self.stage.load(Ordering::Relaxed),
            compute_ns: self.compute_ns.load(Ordering::Relaxed),
            wait_ns: self.wait_ns.load(Ordering::Relaxed),
            error,
        }
    }

    /// Publishes the status now.
    pub fn publish(&self) -> Result<()> {
        let s = self.status();
        self.publisher
            .put(&encode(&Envelope::new(
                &self.run_id,
                s.step,
                0,
                Payload::Status(s),
            )))
            .map_err(|e| anyhow!("{}: publish status: {e}", self.name))
    }

    /// Publishes a payload other than a heartbeat on this participant's status key
    /// (its [`msgs::HopFigures`]).
    pub fn publish_payload(&self, p: Payload) -> Result<()> {
        let step = self.step.load(Ordering::Relaxed);
        self.publisher
            .put(&encode(&Envelope::new(&self.run_id, step, 0, p)))
            .map_err(|e| anyhow!("{}: publish on the status key: {e}", self.name))
    }
}

/// One process's place in a run: its session, its event channel, its heartbeat, and
/// the participants it speaks for (one, or several co-located nodes).
pub struct Endpoint {
    pub session: Session,
    pub run_id: String,
    pub name: String,
    pub rx: Receiver<Event>,
    tx: Sender<Event>,
    /// The run key: seals what this process publishes, verifies what it receives.
    pub wire: Arc<Wire>,
    identities: Vec<Arc<Identity>>,
    stop: Arc<AtomicBool>,
    heartbeat: Option<JoinHandle<()>>,
    keep: Vec<Box<dyn std::any::Any + Send>>,
    /// The recorder's subscriptions to each node's data keys, dropped (undeclared)
    /// when the node says it sends record batches.
    recorded: BTreeMap<String, Vec<Box<dyn std::any::Any + Send>>>,
    /// Whether the process was asked to stop by a signal.
    pub signalled: Arc<AtomicBool>,
}

impl std::fmt::Debug for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Endpoint")
            .field("run_id", &self.run_id)
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Endpoint {
    /// Opens a session for participant `name` of run `run_id`.
    pub fn open(z: &ZenohArgs, run_id: &str, name: &str) -> Result<Self> {
        let wire = Arc::new(Wire::new(run_key(z.key_file.as_deref())?, name));
        let session = z.open()?;
        let (tx, rx) = channel();
        let signalled = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&signalled))
                .with_context(|| format!("cannot install the handler of signal {sig}"))?;
        }
        let mut ep = Self {
            session,
            run_id: run_id.to_owned(),
            name: name.to_owned(),
            rx,
            tx,
            wire,
            identities: Vec::new(),
            stop: Arc::new(AtomicBool::new(false)),
            heartbeat: None,
            keep: Vec::new(),
            recorded: BTreeMap::new(),
            signalled,
        };
        ep.add_identity(name)?;
        Ok(ep)
    }

    /// Speaks for one more participant `name` in this process (a co-located node):
    /// its own heartbeat and status key. Returns its index.
    pub fn add_identity(&mut self, name: &str) -> Result<usize> {
        let publisher = self.publisher(&key(&self.run_id, Topic::Status { node: name }))?;
        self.identities.push(Arc::new(Identity {
            name: name.to_owned(),
            phase: Mutex::new((NodePhase::Joining, None)),
            step: AtomicU64::new(0),
            stage: AtomicU8::new(0),
            compute_ns: AtomicU64::new(0),
            wait_ns: AtomicU64::new(0),
            busy_since: AtomicU64::new(0),
            missing: AtomicU64::new(0),
            inputs: OnceLock::new(),
            sent: AtomicU64::new(0),
            outputs: OnceLock::new(),
            hang_timeout_ns: AtomicU64::new(0),
            publisher,
            run_id: self.run_id.clone(),
        }));
        Ok(self.identities.len() - 1)
    }

    /// The participant this process speaks for at index `i` (0: the first).
    pub fn identity(&self, i: usize) -> Option<&Arc<Identity>> {
        self.identities.get(i)
    }

    pub fn identities(&self) -> &[Arc<Identity>] {
        &self.identities
    }

    /// A sender into this process's event channel (for data callbacks to wake the
    /// main thread).
    pub fn sender(&self) -> Sender<Event> {
        self.tx.clone()
    }

    fn zerr(&self, what: &str, e: zenoh::Error) -> anyhow::Error {
        anyhow!("{}: {what}: {e}", self.name)
    }

    /// Keeps a declared entity (subscriber, token) alive as long as the endpoint.
    pub fn keep(&mut self, v: Box<dyn std::any::Any + Send>) {
        self.keep.push(v);
    }

    /// Subscribes to the data keys the recorder records, `(node, port)` each: stage 1
    /// (`all_stages`: every stage), through the event channel; and every hello. One
    /// subscriber per concrete key: zenoh then keeps each key's routes instead of
    /// matching it against every subscription for each message.
    pub fn subscribe_recorded_data(
        &mut self,
        channels: &[(String, String)],
        all_stages: bool,
    ) -> Result<()> {
        let stages: &[u8] = if all_stages { &[1, 2, 3, 4] } else { &[1] };
        for (node, port) in channels {
            for &stage in stages {
                let k = key(&self.run_id, Topic::Data { node, port, stage });
                let sub = self.subscribe_data(&k)?;
                self.recorded.entry(node.clone()).or_default().push(sub);
            }
        }
        let hellos = self.subscribe_data(&key(&self.run_id, Topic::AllHellos))?;
        self.keep.push(hellos);
        self.subscribe_records()
    }

    /// Undeclares the recorder's subscriptions to `node`'s data keys (it sends record
    /// batches): zenoh then no longer sends this process its outputs.
    pub fn unsubscribe_recorded(&mut self, node: &str) {
        self.recorded.remove(node);
    }

    /// Declares a subscriber on `k` whose samples are verified (the run key's seal,
    /// the replay check) before `on` gets each envelope with its sample; what fails is
    /// dropped (counted and logged by [`Wire::open`]). Every data subscriber is one.
    fn sealed_subscriber(
        &self,
        k: &str,
        on: impl Fn(&[u8], &zenoh::sample::Sample) + Send + Sync + 'static,
    ) -> Result<Box<dyn std::any::Any + Send>> {
        let wire = Arc::clone(&self.wire);
        let sub = self
            .session
            .declare_subscriber(k.to_owned())
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                if let Some(env) = wire.open(s.key_expr().as_str(), &bytes) {
                    on(env, &s);
                }
            })
            .wait()
            .map_err(|e| self.zerr(&format!("subscribe to {k}"), e))?;
        Ok(Box::new(sub))
    }

    /// Subscribes to every node's record batches, through the event channel.
    fn subscribe_records(&mut self) -> Result<()> {
        let tx = self.tx.clone();
        let prefix = format!("asesim/{}/rec/", self.run_id);
        let sub =
            self.sealed_subscriber(&key(&self.run_id, Topic::AllRecords), move |env, s| {
                if let Some(node) = s.key_expr().as_str().strip_prefix(&prefix) {
                    let _ = tx.send(Event::Records {
                        node: node.to_owned(),
                        bytes: env.to_vec(),
                    });
                }
            })?;
        self.keep.push(sub);
        Ok(())
    }

    fn subscribe_data(&mut self, k: &str) -> Result<Box<dyn std::any::Any + Send>> {
        let tx = self.tx.clone();
        let run = self.run_id.clone();
        self.sealed_subscriber(k, move |env, s| {
            let Some((node, port)) = data_key(&run, s.key_expr().as_str()) else {
                return;
            };
            let ev = if port == HELLO_PORT {
                // A hello that says its sender batches what it records; any other
                // hello (a Status, from a node that does not) is only heard.
                if let Ok(Stamped {
                    payload: Payload::Join(j),
                    ..
                }) = msgs::decode_stamped(env, &run)
                {
                    if j.record_batches && j.node == node {
                        let _ = tx.send(Event::Batching(node.clone()));
                    }
                }
                Event::Hello(node)
            } else {
                Event::Data {
                    node,
                    port,
                    bytes: env.to_vec(),
                }
            };
            let _ = tx.send(ev);
        })
    }

    /// Subscribes to the hellos of `node`.
    pub fn subscribe_hello(&mut self, node: &str) -> Result<()> {
        let tx = self.tx.clone();
        let name = node.to_owned();
        let sub =
            self.sealed_subscriber(&key(&self.run_id, Topic::Hello { node }), move |_, _| {
                let _ = tx.send(Event::Hello(name.clone()));
            })?;
        self.keep.push(sub);
        Ok(())
    }

    /// Subscribes to key `k` with `callback` run in zenoh's receive task (the hot path
    /// of a node: no hand-off to another thread), given each verified envelope and the
    /// sample (for its attachment).
    pub fn subscribe_callback(
        &mut self,
        k: &str,
        callback: impl Fn(&[u8], &zenoh::sample::Sample) + Send + Sync + 'static,
    ) -> Result<()> {
        let sub = self.sealed_subscriber(k, callback)?;
        self.keep.push(sub);
        Ok(())
    }

    /// Subscribes to the coordinator's commands.
    pub fn subscribe_control(&mut self) -> Result<()> {
        let tx = self.tx.clone();
        let sub = self.sealed_subscriber(&key(&self.run_id, Topic::Control), move |env, _| {
            let _ = tx.send(Event::Control(env.to_vec()));
        })?;
        self.keep.push(sub);
        Ok(())
    }

    /// Subscribes to every participant's heartbeat (the coordinator).
    pub fn subscribe_status(&mut self) -> Result<()> {
        let tx = self.tx.clone();
        let sub = self.sealed_subscriber(&key(&self.run_id, Topic::AllStatus), move |env, _| {
            let _ = tx.send(Event::Status(env.to_vec()));
        })?;
        self.keep.push(sub);
        Ok(())
    }

    /// Watches liveliness tokens: of one participant (`Some(name)`) or all.
    pub fn watch_alive(&mut self, name: Option<&str>) -> Result<()> {
        let tx = self.tx.clone();
        let k = match name {
            Some(node) => key(&self.run_id, Topic::Alive { node }),
            None => key(&self.run_id, Topic::AllAlive),
        };
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(&k)
            .history(true)
            .callback(move |s| {
                let _ = tx.send(Event::Alive {
                    name: last_chunk(s.key_expr().as_str()),
                    present: s.kind() == SampleKind::Put,
                });
            })
            .wait()
            .map_err(|e| self.zerr(&format!("watch liveliness {k}"), e))?;
        self.keep.push(Box::new(sub));
        Ok(())
    }

    /// Declares the liveliness token of every participant this process speaks for
    /// (after its subscribers, so that whoever sees it present can reach it).
    pub fn declare_alive(&mut self) -> Result<()> {
        let names: Vec<String> = self.identities.iter().map(|i| i.name.clone()).collect();
        for name in names {
            let k = key(&self.run_id, Topic::Alive { node: &name });
            let tok = self
                .session
                .liveliness()
                .declare_token(&k)
                .wait()
                .map_err(|e| self.zerr("declare liveliness", e))?;
            self.keep.push(Box::new(tok));
        }
        Ok(())
    }

    /// A publisher that never drops (lockstep messages must all arrive). Not `express`:
    /// with zenoh on one thread ([`configure_runtime`]) the transmit task runs when the
    /// callback that published returns and takes every message of that callback for a
    /// peer in one write, at once (zenoh batches only under back-pressure, so no message
    /// waits for company); an express message would take a batch of its own, and a
    /// callback that published more than the queue's two batches to one peer would wait
    /// for a transmit task that cannot run until it returns.
    ///
    /// The key is declared to zenoh first (`declare_keyexpr`): the wire then carries a
    /// numeric id, and both ends keep the key's routes in their tables instead of
    /// matching it against every subscription for each message (measured: that
    /// matching was the largest zenoh cost of the F-16 run's profile).
    ///
    /// Its messages are sealed with the run key ([`SealedPublisher`]).
    pub fn publisher(&self, k: &str) -> Result<SealedPublisher> {
        let ke = self
            .session
            .declare_keyexpr(k.to_owned())
            .wait()
            .map_err(|e| self.zerr(&format!("declare key {k}"), e))?;
        let p = self
            .session
            .declare_publisher(ke)
            .congestion_control(CongestionControl::Block)
            .express(false)
            .wait()
            .map_err(|e| self.zerr(&format!("declare publisher {k}"), e))?;
        Ok(SealedPublisher::new(p, k, Arc::clone(&self.wire)))
    }

    /// Starts the heartbeat thread: the [`Status`] of every participant of this
    /// process every [`HEARTBEAT`], each followed by its [`WaitState`] (what it holds
    /// and waits for: the coordinator's progress watch), from a thread of its own. A
    /// stopped process (SIGSTOP, a debugger) falls silent; so does a node process whose
    /// zenoh thread computes (its transmit task shares that thread). It reads the
    /// participants' atomics: the per-step path never waits for it.
    pub fn start_heartbeat(&mut self) -> Result<()> {
        let ids = self.identities.clone();
        let stop = Arc::clone(&self.stop);
        self.heartbeat = Some(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                for id in &ids {
                    let _ = id.publish();
                    let _ = id.publish_payload(Payload::WaitState(id.wait_state()));
                }
                // Parked, not asleep: `close` unparks it, so a process leaves at once
                // instead of up to a heartbeat later (its liveliness token, which the
                // coordinator waits to see go, stays until then).
                let next = Instant::now() + HEARTBEAT;
                while !stop.load(Ordering::Relaxed) {
                    let left = next.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    std::thread::park_timeout(left);
                }
            }
        }));
        Ok(())
    }

    /// Updates the first participant's heartbeat content.
    pub fn set_status(&self, f: impl FnOnce(&mut Status)) {
        if let Some(id) = self.identities.first() {
            let mut s = id.status();
            f(&mut s);
            id.set_position(s.step, s.stage);
            id.set_times(s.compute_ns, s.wait_ns);
            id.set_phase(s.phase, s.error);
        }
    }

    /// The first participant's status.
    pub fn status(&self) -> Status {
        match self.identities.first() {
            Some(id) => id.status(),
            None => Status {
                node: self.name.clone(),
                phase: NodePhase::Joining,
                step: 0,
                stage: 0,
                compute_ns: 0,
                wait_ns: 0,
                error: None,
            },
        }
    }

    /// Publishes the status of every participant at once (a phase change should not
    /// wait for the next heartbeat).
    pub fn publish_status_now(&self) -> Result<()> {
        for id in &self.identities {
            id.publish()?;
        }
        Ok(())
    }

    /// Receives the next event, or `None` after `timeout`.
    pub fn next(&self, timeout: Duration) -> Result<Option<Event>> {
        match self.rx.recv_timeout(timeout) {
            Ok(e) => Ok(Some(e)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => bail!("{}: event channel closed", self.name),
        }
    }

    /// Stops the heartbeat (before the process exits), and reports the messages
    /// dropped for failing the seal.
    pub fn close(&mut self) {
        let n = self.wire.rejected();
        if n > 0 && !self.stop.load(Ordering::Relaxed) {
            eprintln!(
                "asesim {}: dropped {n} messages that were not of this run (their seal failed or they replayed one)",
                self.name
            );
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.heartbeat.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

impl Drop for Endpoint {
    fn drop(&mut self) {
        self.close();
    }
}

/// Decodes a control-plane envelope of this run.
pub fn decode_for_run(run: &str, bytes: &[u8], what: &str) -> Result<Envelope> {
    let env = decode(bytes).map_err(|e| anyhow!("{what}: {e}"))?;
    if env.run_id != run {
        bail!(
            "{what}: message of run '{}' on run '{run}'s key",
            env.run_id
        );
    }
    Ok(env)
}

/// Decodes a coordinator command.
pub fn decode_control(run: &str, bytes: &[u8]) -> Result<Control> {
    match decode_for_run(run, bytes, "coordinator command")?.payload {
        Payload::Control(c) => Ok(c),
        other => bail!("coordinator command: got a {} payload", other.kind().name()),
    }
}

/// The hello handshake: publishes hellos until this participant has heard a hello from
/// each of `from` (proof that their messages reach it), handling other events with
/// `other`. Hellos keep going while waiting for the start, since a later joiner needs
/// to hear ours.
pub struct Hello {
    /// One hello key per participant this process speaks for.
    publishers: Vec<SealedPublisher>,
    pub expected: BTreeSet<String>,
    pub heard: BTreeSet<String>,
    next: Instant,
    /// The wait before the next hello: [`HELLO_FIRST`], doubling up to [`HELLO_PERIOD`].
    period: Duration,
    /// Said in each hello ([`Join::record_batches`]).
    record_batches: bool,
}

impl std::fmt::Debug for Hello {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hello")
            .field("expected", &self.expected)
            .field("heard", &self.heard)
            .finish_non_exhaustive()
    }
}

/// How often hellos are repeated while joining, at most.
pub const HELLO_PERIOD: Duration = Duration::from_millis(50);

/// The wait after the first hello, doubled after each until [`HELLO_PERIOD`]: a hello
/// sent before the links to its readers are up is lost, and the processes of a run
/// mesh within tens of milliseconds of their start, so early repeats find the links as
/// soon as they are there (2, 4, 8, 16, 32, then every 50 ms) instead of up to 50 ms
/// later.
pub const HELLO_FIRST: Duration = Duration::from_millis(2);

impl Hello {
    /// Hellos that do not announce record batches (the coordinator, the recorder).
    pub fn new(ep: &Endpoint, expected: BTreeSet<String>) -> Result<Self> {
        Self::announcing(ep, expected, false)
    }

    /// Hellos that say (`record_batches`) whether this process's participants send
    /// their recorded outputs in record batches.
    pub fn announcing(
        ep: &Endpoint,
        expected: BTreeSet<String>,
        record_batches: bool,
    ) -> Result<Self> {
        let publishers = ep
            .identities
            .iter()
            .map(|id| ep.publisher(&key(&ep.run_id, Topic::Hello { node: &id.name })))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            publishers,
            expected,
            heard: BTreeSet::new(),
            next: Instant::now(),
            period: HELLO_FIRST,
            record_batches,
        })
    }

    /// Sends a hello if one is due.
    pub fn tick(&mut self, ep: &Endpoint) -> Result<()> {
        if Instant::now() >= self.next {
            for (p, id) in self.publishers.iter().zip(&ep.identities) {
                let join = Join {
                    node: id.name.clone(),
                    record_batches: self.record_batches,
                };
                p.put(&encode(&Envelope::new(
                    &ep.run_id,
                    0,
                    0,
                    Payload::Join(join),
                )))
                .map_err(|e| anyhow!("{}: publish hello: {e}", id.name))?;
            }
            self.next = Instant::now() + self.period;
            self.period = (self.period * 2).min(HELLO_PERIOD);
        }
        Ok(())
    }

    /// How long until the next hello is due (zero if it is): the longest a joining
    /// process may wait for events before calling [`Hello::tick`] again.
    pub fn due_in(&self) -> Duration {
        self.next.saturating_duration_since(Instant::now())
    }

    /// Notes a hello from `node`.
    pub fn heard_from(&mut self, node: &str) {
        if self.expected.contains(node) {
            self.heard.insert(node.to_owned());
        }
    }

    pub fn complete(&self) -> bool {
        self.heard.len() == self.expected.len()
    }
}

/// The key suffix of hello messages.
pub const HELLO_PORT: &str = "_hello";
