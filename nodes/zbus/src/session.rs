//! Opening a zenoh session from the command-line options, and the pieces every
//! participant process shares: the event channel, the heartbeat thread, the hello
//! handshake and the coordinator's liveliness.

use anyhow::{anyhow, bail, Context, Result};
use msgs::{decode, encode, key, Control, Envelope, NodePhase, Payload, Status, Topic};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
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

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", items.join(","))
}

/// What arrives at a participant.
#[derive(Debug)]
pub enum Event {
    /// A message on a data key: the node and port it came from, and its bytes.
    Data {
        node: String,
        port: String,
        bytes: Vec<u8>,
    },
    Control(Vec<u8>),
    Status(Vec<u8>),
    /// A liveliness token appeared or went away.
    Alive {
        name: String,
        present: bool,
    },
}

/// Decodes a data key `asesim/{run}/data/{node}/{port}` into (node, port).
fn data_key(run: &str, k: &str) -> Option<(String, String)> {
    let rest = k
        .strip_prefix("asesim/")?
        .strip_prefix(run)?
        .strip_prefix("/data/")?;
    let (n, p) = rest.split_once('/')?;
    Some((n.to_owned(), p.to_owned()))
}

fn last_chunk(k: &str) -> String {
    k.rsplit('/').next().unwrap_or_default().to_owned()
}

/// One process's place in a run: its session, its event channel, its heartbeat.
pub struct Endpoint {
    pub session: Session,
    pub run_id: String,
    pub name: String,
    pub rx: Receiver<Event>,
    tx: Sender<Event>,
    status: Arc<Mutex<Status>>,
    stop: Arc<AtomicBool>,
    heartbeat: Option<JoinHandle<()>>,
    keep: Vec<Box<dyn std::any::Any + Send>>,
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
        let session = z.open()?;
        let (tx, rx) = channel();
        let signalled = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&signalled))
                .with_context(|| format!("cannot install the handler of signal {sig}"))?;
        }
        Ok(Self {
            session,
            run_id: run_id.to_owned(),
            name: name.to_owned(),
            rx,
            tx,
            status: Arc::new(Mutex::new(Status {
                node: name.to_owned(),
                phase: NodePhase::Joining,
                step: 0,
                stage: 0,
                compute_ns: 0,
                wait_ns: 0,
                error: None,
            })),
            stop: Arc::new(AtomicBool::new(false)),
            heartbeat: None,
            keep: Vec::new(),
            signalled,
        })
    }

    fn zerr(&self, what: &str, e: zenoh::Error) -> anyhow::Error {
        anyhow!("{}: {what}: {e}", self.name)
    }

    /// Subscribes to the data keys of `node` (all its ports and its hello).
    pub fn subscribe_node(&mut self, node: &str) -> Result<()> {
        self.subscribe_data(&key(&self.run_id, Topic::NodeData { node }))
    }

    /// Subscribes to every data key of the run.
    pub fn subscribe_all_data(&mut self) -> Result<()> {
        self.subscribe_data(&key(&self.run_id, Topic::AllData))
    }

    fn subscribe_data(&mut self, k: &str) -> Result<()> {
        let tx = self.tx.clone();
        let run = self.run_id.clone();
        let sub = self
            .session
            .declare_subscriber(k)
            .callback(move |s| {
                if let Some((node, port)) = data_key(&run, s.key_expr().as_str()) {
                    let _ = tx.send(Event::Data {
                        node,
                        port,
                        bytes: s.payload().to_bytes().into_owned(),
                    });
                }
            })
            .wait()
            .map_err(|e| self.zerr(&format!("subscribe to {k}"), e))?;
        self.keep.push(Box::new(sub));
        Ok(())
    }

    /// Subscribes to the coordinator's commands.
    pub fn subscribe_control(&mut self) -> Result<()> {
        let tx = self.tx.clone();
        let k = key(&self.run_id, Topic::Control);
        let sub = self
            .session
            .declare_subscriber(&k)
            .callback(move |s| {
                let _ = tx.send(Event::Control(s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| self.zerr(&format!("subscribe to {k}"), e))?;
        self.keep.push(Box::new(sub));
        Ok(())
    }

    /// Subscribes to every participant's heartbeat (the coordinator).
    pub fn subscribe_status(&mut self) -> Result<()> {
        let tx = self.tx.clone();
        let k = key(&self.run_id, Topic::AllStatus);
        let sub = self
            .session
            .declare_subscriber(&k)
            .callback(move |s| {
                let _ = tx.send(Event::Status(s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| self.zerr(&format!("subscribe to {k}"), e))?;
        self.keep.push(Box::new(sub));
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

    /// Declares this participant's liveliness token (after its subscribers, so that
    /// whoever sees it present can reach it).
    pub fn declare_alive(&mut self) -> Result<()> {
        let k = key(&self.run_id, Topic::Alive { node: &self.name });
        let tok = self
            .session
            .liveliness()
            .declare_token(&k)
            .wait()
            .map_err(|e| self.zerr("declare liveliness", e))?;
        self.keep.push(Box::new(tok));
        Ok(())
    }

    /// A publisher that never drops (lockstep messages must all arrive) and is not
    /// batched (a lockstep run is a chain of waits: latency is everything).
    pub fn publisher(&self, k: &str) -> Result<zenoh::pubsub::Publisher<'static>> {
        self.session
            .declare_publisher(k.to_owned())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| self.zerr(&format!("declare publisher {k}"), e))
    }

    /// Starts the heartbeat thread: this participant's [`Status`] every
    /// [`HEARTBEAT`], from a thread of its own so that a long computation is not taken
    /// for a hang, while a stopped process (SIGSTOP, a debugger) falls silent.
    pub fn start_heartbeat(&mut self) -> Result<()> {
        let p = self.publisher(&key(&self.run_id, Topic::Status { node: &self.name }))?;
        let status = Arc::clone(&self.status);
        let stop = Arc::clone(&self.stop);
        let run = self.run_id.clone();
        self.heartbeat = Some(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let s = match status.lock() {
                    Ok(s) => s.clone(),
                    Err(_) => break,
                };
                let _ = p
                    .put(encode(&Envelope::new(&run, s.step, 0, Payload::Status(s))))
                    .wait();
                std::thread::sleep(HEARTBEAT);
            }
        }));
        Ok(())
    }

    /// Updates the heartbeat's content.
    pub fn set_status(&self, f: impl FnOnce(&mut Status)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
    }

    pub fn status(&self) -> Status {
        self.status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_else(|p| p.into_inner().clone())
    }

    /// Publishes the current status at once (a phase change should not wait for the
    /// next heartbeat).
    pub fn publish_status_now(&self) -> Result<()> {
        let s = self.status();
        let k = key(&self.run_id, Topic::Status { node: &self.name });
        self.session
            .put(
                k,
                encode(&Envelope::new(&self.run_id, s.step, 0, Payload::Status(s))),
            )
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| self.zerr("publish status", e))
    }

    /// Receives the next event, or `None` after `timeout`.
    pub fn next(&self, timeout: Duration) -> Result<Option<Event>> {
        match self.rx.recv_timeout(timeout) {
            Ok(e) => Ok(Some(e)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => bail!("{}: event channel closed", self.name),
        }
    }

    /// Stops the heartbeat (before the process exits).
    pub fn close(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.heartbeat.take() {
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
    publisher: zenoh::pubsub::Publisher<'static>,
    pub expected: BTreeSet<String>,
    pub heard: BTreeSet<String>,
    next: Instant,
}

impl std::fmt::Debug for Hello {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hello")
            .field("expected", &self.expected)
            .field("heard", &self.heard)
            .finish_non_exhaustive()
    }
}

/// How often hellos are repeated while joining.
pub const HELLO_PERIOD: Duration = Duration::from_millis(50);

impl Hello {
    pub fn new(ep: &Endpoint, expected: BTreeSet<String>) -> Result<Self> {
        Ok(Self {
            publisher: ep.publisher(&key(&ep.run_id, Topic::Hello { node: &ep.name }))?,
            expected,
            heard: BTreeSet::new(),
            next: Instant::now(),
        })
    }

    /// Sends a hello if one is due.
    pub fn tick(&mut self, ep: &Endpoint) -> Result<()> {
        if Instant::now() >= self.next {
            let s = ep.status();
            self.publisher
                .put(encode(&Envelope::new(&ep.run_id, 0, 0, Payload::Status(s))))
                .wait()
                .map_err(|e| anyhow!("{}: publish hello: {e}", ep.name))?;
            self.next = Instant::now() + HELLO_PERIOD;
        }
        Ok(())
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
