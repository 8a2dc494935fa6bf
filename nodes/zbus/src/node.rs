//! Discipline nodes over zenoh: one module of a scenario, or several co-located in one
//! process, under the staged protocol.
//!
//! The hot path is the subscriber callback. zenoh's receive task runs it for each
//! message; it decodes the envelope in place (no copy of the bytes, no allocation for
//! the envelope), hands the payload to the participants that read it, advances them as
//! far as their inputs allow and publishes what they produce, all before it returns.
//! No other thread is woken on the way from a delivery to the next publication. The
//! main thread only joins, takes the coordinator's commands and reports the end; the
//! heartbeat thread reads atomics that the callback stores.
//!
//! A callback may wait in `put` only when its link's transmit queue is full (16
//! batches of 64 KiB); the transmit task shares zenoh's one thread, so such a wait
//! would last until zenoh closes the link (5 s, and the run aborts naming the node).
//! The lockstep keeps far less than that in flight between nodes (at most a step or
//! two of one node's outputs); the recorder, which nodes never wait for, takes its
//! messages off the socket in a receive task that only queues them, and a recorder that
//! stops reading is caught by its heartbeat.
//!
//! Co-located nodes (several `--node`) exchange among themselves in memory, through
//! the same [`Participant`] state machines as the in-process runner, and publish every
//! output on zenoh as well (for the recorder and for readers elsewhere): the result is
//! the same bits whichever grouping runs it.

use crate::session::{decode_control, Endpoint, Event, Hello, Identity, ZenohArgs, COORDINATOR};
use crate::watch::CoordinatorWatch;
use crate::wire::SealedPublisher;
use anyhow::{anyhow, bail, Result};
use lockstep::{Participant, Progress, Scenario, SharedOutgoing};
use msgs::{
    decode_stamped, encode_into, key, Control, HopFigures, NodePhase, Payload, RecordBatchWriter,
    Topic,
};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::Ordering;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Options of a node process.
#[derive(Debug, Clone, Default)]
pub struct NodeOptions {
    /// Attach the send time to every data message and measure each delivery's transit
    /// (publication to delivery) from it: the per-hop breakdown of `asesim bench`. The
    /// clocks of the processes must agree (one host). Off by default: it costs an
    /// attachment per message.
    pub hop_timing: bool,
}

/// Runs node `node` of `scenario` in run `run_id` until the coordinator ends the run.
/// Returns an error (and the process should exit non-zero) if the run was aborted, the
/// coordinator went away, or this node failed; the error names what happened.
pub fn run_node(scenario: &Scenario, node: &str, run_id: &str, z: &ZenohArgs) -> Result<()> {
    run_nodes(
        scenario,
        &[node.to_owned()],
        run_id,
        z,
        &NodeOptions::default(),
    )
}

/// Runs the nodes `nodes` of `scenario` together in this process (co-located: they
/// exchange in memory, zenoh carries what crosses to other processes). Each keeps its
/// own identity on the bus: its liveliness token, heartbeat, hello and data keys.
pub fn run_nodes(
    scenario: &Scenario,
    nodes: &[String],
    run_id: &str,
    z: &ZenohArgs,
    opts: &NodeOptions,
) -> Result<()> {
    if nodes.is_empty() {
        bail!("no node to run");
    }
    let mut seen = BTreeSet::new();
    for n in nodes {
        if scenario.node(n).is_none() {
            let names: Vec<_> = scenario
                .nodes
                .iter()
                .map(|n| n.config.name.as_str())
                .collect();
            bail!(
                "{}: the scenario has no node '{n}' (its nodes: {})",
                scenario.path.display(),
                names.join(", ")
            );
        }
        if !seen.insert(n.as_str()) {
            bail!("node '{n}' is given twice");
        }
    }
    let run = scenario.run();
    let mut ep = Endpoint::open(z, run_id, &nodes[0])?;
    for n in &nodes[1..] {
        ep.add_identity(n)?;
    }
    let index: BTreeMap<&str, usize> = nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();

    let mut members = Vec::with_capacity(nodes.len());
    // (provider, port) outside this process -> the (member, input) pairs that read it.
    let mut external: BTreeMap<(String, String), Vec<(usize, usize)>> = BTreeMap::new();
    let mut internal: Vec<Vec<Vec<(usize, usize)>>> = Vec::new();
    for (mi, name) in nodes.iter().enumerate() {
        let Some(info) = scenario.node(name) else {
            bail!("node '{name}' vanished from the scenario");
        };
        internal.push(vec![Vec::new(); info.outputs.len()]);
        let module = scenario.build_module(name)?;
        let part = Participant::new(name, module, run.t0_s, run.dt_s, scenario.last_step)?;
        let pubs = info
            .outputs
            .iter()
            .map(|o| {
                let k = |stage| {
                    key(
                        run_id,
                        Topic::Data {
                            node: name,
                            port: &o.name,
                            stage,
                        },
                    )
                };
                Ok([
                    ep.publisher(&k(1))?,
                    ep.publisher(&k(2))?,
                    ep.publisher(&k(3))?,
                    ep.publisher(&k(4))?,
                ])
            })
            .collect::<Result<Vec<_>>>()?;
        let Some(ident) = ep.identity(mi).cloned() else {
            bail!("node '{name}': no identity");
        };
        let records = ep.publisher(&key(run_id, Topic::Records { node: name }))?;
        ident.set_port_labels(
            info.sources
                .iter()
                .map(|s| format!("{}/{}", s.node, s.port))
                .collect(),
            info.outputs.iter().map(|o| o.name.clone()).collect(),
        );
        let read_elsewhere = info
            .outputs
            .iter()
            .map(|o| {
                scenario.nodes.iter().any(|r| {
                    !index.contains_key(r.config.name.as_str())
                        && r.sources
                            .iter()
                            .any(|s| s.node == *name && s.port == o.name)
                })
            })
            .collect();
        members.push(Member {
            part,
            pubs,
            internal: Vec::new(),
            ident,
            finished: false,
            reported: false,
            records,
            batch: RecordBatchWriter::new(),
            read_elsewhere,
        });
    }
    for (mi, name) in nodes.iter().enumerate() {
        let Some(info) = scenario.node(name) else {
            continue;
        };
        for (ii, s) in info.sources.iter().enumerate() {
            match index.get(s.node.as_str()) {
                Some(&src) => {
                    let Some(oi) = scenario
                        .node(&s.node)
                        .and_then(|n| n.outputs.iter().position(|o| o.name == s.port))
                    else {
                        bail!("node '{name}' reads {s}, which is no output");
                    };
                    internal[src][oi].push((mi, ii));
                }
                None => external
                    .entry((s.node.clone(), s.port.clone()))
                    .or_default()
                    .push((mi, ii)),
            }
        }
    }
    for (m, r) in members.iter_mut().zip(internal) {
        m.internal = r;
    }
    let providers: BTreeSet<String> = external.keys().map(|(n, _)| n.clone()).collect();
    let batch_steps = record_batch_steps()?;
    let label = nodes.join("+");
    let core = Arc::new(Mutex::new(Core {
        run: run_id.to_owned(),
        label: label.clone(),
        members,
        started: false,
        failure: None,
        wake: ep.sender(),
        out: Vec::new(),
        hop_timing: opts.hop_timing,
        drop: test_drop()?,
        fig: Figures::default(),
        t_start: None,
        t_end: None,
        record_stages: scenario.file.record.stages,
        batch_steps,
        batch_buf: Vec::new(),
        scratch: Vec::new(),
    }));

    for p in &providers {
        ep.subscribe_hello(p)?;
    }
    // A process whose inputs do not depend on its outputs may compute up to the grant
    // (thousands of steps) on one message. In zenoh's callback that would deadlock:
    // zenoh has one thread here, its transmit task cannot run while the callback
    // waits for room in the queue to a peer, and the main thread would wait for the
    // lock the callback holds. Such a process takes its messages on the main thread,
    // where a full queue only makes it wait; a process inside a loop advances about a
    // stage per message and keeps the callback's path (no thread hand-off per hop).
    let on_main_thread = !scenario.feeds_back(nodes);
    let mut routes: Vec<(Vec<(usize, usize)>, String)> = Vec::new();
    for ((node, port), route) in external {
        let what = format!("message on {node}/{port}");
        let callback: Arc<DataCallback> = if on_main_thread {
            let input = routes.len();
            routes.push((route, what));
            let tx = ep.sender();
            Arc::new(move |bytes: &[u8], s: &zenoh::sample::Sample| {
                let _ = tx.send(Event::Delivery {
                    input,
                    bytes: bytes.to_vec(),
                    sent_ns: sent_ns(s),
                });
            })
        } else {
            let core = Arc::clone(&core);
            Arc::new(move |bytes: &[u8], s: &zenoh::sample::Sample| {
                if let Ok(mut c) = core.lock() {
                    c.on_data(&route, bytes, sent_ns(s), &what);
                }
            })
        };
        // One subscriber per stage key rather than one on `.../{port}/*`: zenoh keeps
        // the routes of a key it has a resource for, and matches a key it has none
        // for against every subscription for each message (the largest zenoh cost in
        // the profile of a 7-node run before this).
        for stage in 1..=4u8 {
            let k = key(
                run_id,
                Topic::Data {
                    node: &node,
                    port: &port,
                    stage,
                },
            );
            let cb = Arc::clone(&callback);
            ep.subscribe_callback(&k, move |b, s| cb(b, s))?;
        }
    }
    ep.subscribe_control()?;
    ep.watch_alive(Some(COORDINATOR))?;
    let mut watch = CoordinatorWatch::subscribe(&mut ep)?;
    let mut hello = Hello::announcing(&ep, providers, batch_steps > 0)?;
    ep.declare_alive()?;
    ep.start_heartbeat()?;

    // With [run.stop_on_divergence] the coordinator may end the run before the last
    // step (the recorder found it diverging): that end is a clean one.
    let may_end_early = run.stop_on_divergence.is_some();
    let result = serve(
        &mut ep,
        &core,
        &routes,
        &mut hello,
        may_end_early,
        &mut watch,
    );
    if let Err(e) = &result {
        let msg = format!("{e:#}");
        // No computing past this point (the callbacks stop at a failure), so that the
        // position this report carries is where the node stopped.
        if let Ok(mut c) = core.lock() {
            c.failure.get_or_insert_with(|| msg.clone());
            // What it has computed is sound: the recorder keeps its complete steps.
            for i in 0..c.members.len() {
                let _ = c.flush_records(i);
            }
        }
        for id in ep.identities() {
            id.set_phase(NodePhase::Failed, Some(msg.clone()));
        }
        let _ = ep.publish_status_now();
        // Give the failure report a moment to leave before the session closes.
        std::thread::sleep(Duration::from_millis(100));
        ep.close();
        // No graceful close of the session after a failure: it would wait for every
        // link to drain, up to TCP's 10 s linger on a link to a stopped peer (SIGSTOP
        // of a node this one sends to). The process exits next; the kernel closes.
        std::mem::forget(ep);
        return result;
    }
    ep.close();
    result
}

/// One co-located participant.
struct Member {
    part: Participant,
    /// pubs[output][stage - 1]: the stage is the last chunk of the key.
    pubs: Vec<[SealedPublisher; 4]>,
    /// internal[output] = the (member, input) pairs in this process that read it.
    internal: Vec<Vec<(usize, usize)>>,
    ident: Arc<Identity>,
    finished: bool,
    /// Its figures and `Done` have been published.
    reported: bool,
    /// Its record batches' publisher (`asesim/{run}/rec/{node}`) and the batch being
    /// filled.
    records: SealedPublisher,
    batch: RecordBatchWriter,
    /// read_elsewhere[output]: a node of another process reads it (else only this
    /// process's members and the recorder's batches take it: no put on zenoh).
    read_elsewhere: Vec<bool>,
}

/// The process's counts, for [`HopFigures`].
#[derive(Debug, Default, Clone)]
struct Figures {
    deliveries: u64,
    publications: u64,
    compute: Duration,
    publish: Duration,
    transit_ns: u64,
    timed: u64,
}

/// What the data callbacks and the main thread share, behind one lock.
struct Core {
    run: String,
    label: String,
    members: Vec<Member>,
    started: bool,
    failure: Option<String>,
    wake: Sender<Event>,
    /// Scratch: a participant's outgoing messages.
    out: Vec<SharedOutgoing>,
    hop_timing: bool,
    /// A test aid ([`test_drop`]): the one publication to leave out.
    drop: Option<(String, String, u64, u8)>,
    fig: Figures,
    t_start: Option<Instant>,
    t_end: Option<Instant>,
    /// The recorder records every stage (`[record] stages`), not stage 1 alone.
    record_stages: bool,
    /// A record batch is sent when it holds this many steps (or [`BATCH_BYTES`]).
    batch_steps: u64,
    /// Scratch: a record batch's envelope.
    batch_buf: Vec<u8>,
    /// Scratch: the envelope of an output that goes into the record batch only.
    scratch: Vec<u8>,
}

/// A record batch is sent before it would pass this many bytes: well inside one of
/// zenoh's 64 KiB batches, so that it is never fragmented.
const BATCH_BYTES: usize = 48 * 1024;

/// Steps per record batch unless `ASESIM_RECORD_BATCH_STEPS` says otherwise
/// (BENCHMARKS.md "Record batches": the recorder's share of a distributed step falls
/// from about a third to a few percent at 8).
pub const RECORD_BATCH_STEPS: u64 = 8;

/// `ASESIM_RECORD_BATCH_STEPS` (0..=64), else [`RECORD_BATCH_STEPS`]: how many steps of
/// recorded outputs a node sends the recorder at once. More steps, fewer messages; a
/// node killed loses the steps of its unsent batch (the recording ends before them).
/// 0: no batches, the recorder takes the node's data keys (as a node that does not
/// know batches is recorded): the same file, for measuring the difference.
fn record_batch_steps() -> Result<u64> {
    const VAR: &str = "ASESIM_RECORD_BATCH_STEPS";
    match std::env::var(VAR) {
        Err(_) => Ok(RECORD_BATCH_STEPS),
        Ok(v) => match v.parse::<u64>() {
            Ok(n) if n <= 64 => Ok(n),
            _ => bail!("{VAR}={v}: expected a whole number of steps from 0 to 64"),
        },
    }
}

/// What a data subscription calls with each message (its bytes, opened) and sample.
type DataCallback = dyn Fn(&[u8], &zenoh::sample::Sample) + Send + Sync;

/// The send time a message carries in its attachment (`--hop-timing`).
fn sent_ns(s: &zenoh::sample::Sample) -> Option<u64> {
    s.attachment().and_then(|a| {
        let b = a.to_bytes();
        <[u8; 8]>::try_from(&b[..]).ok().map(u64::from_le_bytes)
    })
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Core {
    /// A data message for the (member, input) pairs of `route`.
    fn on_data(
        &mut self,
        route: &[(usize, usize)],
        bytes: &[u8],
        sent_ns: Option<u64>,
        what: &str,
    ) {
        if self.failure.is_some() {
            return;
        }
        let t0 = Instant::now();
        if let Some(t) = sent_ns {
            self.fig.transit_ns += now_ns().saturating_sub(t);
            self.fig.timed += 1;
        }
        self.fig.deliveries += 1;
        let r = self.deliver(route, bytes, what).and_then(|()| {
            self.fig.compute += t0.elapsed();
            if self.started {
                self.pump()
            } else {
                Ok(())
            }
        });
        if let Err(e) = r {
            self.fail(e);
        }
    }

    fn deliver(&mut self, route: &[(usize, usize)], bytes: &[u8], what: &str) -> Result<()> {
        let m = decode_stamped(bytes, &self.run).map_err(|e| anyhow!("{what}: {e}"))?;
        // One decoded value shared by every reader in this process (no copy each).
        let payload = std::sync::Arc::new(m.payload);
        for &(mi, ii) in route {
            self.members[mi].part.deliver_shared(
                ii,
                m.step,
                m.stage,
                std::sync::Arc::clone(&payload),
            )?;
        }
        Ok(())
    }

    fn fail(&mut self, e: anyhow::Error) {
        if self.failure.is_none() {
            self.failure = Some(format!("{e:#}"));
            let _ = self.wake.send(Event::Wake);
        }
    }

    /// [`Core::advance`], marked as computing for the heartbeats (the coordinator's
    /// progress watch tells a node that computes for ever from one that waits).
    fn pump(&mut self) -> Result<()> {
        for m in &self.members {
            m.ident.set_busy(true);
        }
        let r = self.advance();
        for m in &self.members {
            m.ident.set_busy(false);
        }
        r
    }

    /// Whether output `o` of member `i` is the publication [`test_drop`] names.
    fn dropped(&self, i: usize, o: &SharedOutgoing) -> bool {
        self.drop.as_ref().is_some_and(|(node, port, step, stage)| {
            let m = &self.members[i].part;
            m.name() == node
                && m.outputs().get(o.port).is_some_and(|p| &p.name == port)
                && o.step == *step
                && o.stage == *stage
        })
    }

    /// Advances every member as far as its inputs allow, routing outputs to the
    /// members that read them and publishing each on zenoh, until none moves.
    fn advance(&mut self) -> Result<()> {
        let t = Instant::now();
        let mut publish = Duration::ZERO;
        let n = self.members.len();
        loop {
            // Co-located members stay within one step of the slowest of them, as in
            // the in-process runner: a source member would otherwise compute the whole
            // run at once into its neighbours' early-input buffers.
            if n > 1 {
                let slowest = self
                    .members
                    .iter()
                    .filter(|m| !m.finished)
                    .map(|m| m.part.position().0)
                    .min();
                if let Some(s) = slowest {
                    for m in &mut self.members {
                        m.part.cap(s.saturating_add(1));
                    }
                }
            }
            let mut moved = false;
            for i in 0..n {
                if self.members[i].finished {
                    continue;
                }
                let before = self.members[i].part.position();
                let mut out = std::mem::take(&mut self.out);
                let progress = self.members[i].part.advance_shared(&mut out);
                let progress = match progress {
                    Ok(p) => p,
                    Err(e) => {
                        self.out = out;
                        return Err(e.into());
                    }
                };
                if !out.is_empty() || self.members[i].part.position() != before {
                    moved = true;
                }
                for o in out.drain(..) {
                    if !self.dropped(i, &o) {
                        publish += self.publish(i, &o)?;
                    }
                    // Readers in this process share the output's buffer (the
                    // writer reuses it once they have let it go): no copy, no move.
                    let readers = self.members[i].internal[o.port].len();
                    for t in 0..readers {
                        let (mi, ii) = self.members[i].internal[o.port][t];
                        self.members[mi].part.deliver_shared(
                            ii,
                            o.step,
                            o.stage,
                            std::sync::Arc::clone(&o.payload),
                        )?;
                    }
                }
                self.out = out;
                let m = &mut self.members[i];
                let (step, stage) = m.part.position();
                m.ident.set_position(step, stage);
                m.ident.set_missing(m.part.missing_mask());
                m.ident.set_sent(m.part.published_mask());
                let done = progress == Progress::Finished && !m.finished;
                if done || m.part.awaits_grant() {
                    // Nothing more until the coordinator's word: what it has must not
                    // wait in the batch (the recorder, and a paced run's viewer).
                    publish += self.flush_records(i)?;
                }
                let m = &mut self.members[i];
                if done {
                    m.finished = true;
                    moved = true;
                    let _ = self.wake.send(Event::Wake);
                }
            }
            if !moved {
                break;
            }
        }
        let spent = t.elapsed();
        self.fig.publish += publish;
        self.fig.compute += spent.saturating_sub(publish);
        if self.members.iter().all(|m| m.finished) && self.t_end.is_none() {
            self.t_end = Some(Instant::now());
        }
        let compute_ns = self.fig.compute.as_nanos() as u64;
        let wait_ns = self.waiting().as_nanos() as u64;
        for m in &self.members {
            m.ident.set_times(compute_ns, wait_ns);
        }
        Ok(())
    }

    /// Encodes and publishes one output; returns the time spent in zenoh's `put`.
    fn publish(&mut self, member: usize, o: &SharedOutgoing) -> Result<Duration> {
        let t = Instant::now();
        let recorded = self.batch_steps > 0 && (o.stage == 1 || self.record_stages);
        if recorded {
            let b = &self.members[member].batch;
            let full = b
                .first_step()
                .is_some_and(|f| o.step >= f.saturating_add(self.batch_steps))
                || b.bytes() >= BATCH_BYTES;
            if full {
                self.flush_records(member)?;
            }
        }
        // Nobody outside takes this key (its readers are members here and the recorder
        // has it in the batch, or no one reads it): encoded for the batch only. A
        // recorder without batches (ASESIM_RECORD_BATCH_STEPS=0) subscribes to stage 1
        // (every stage with `[record] stages`).
        let recorder_keys = self.batch_steps == 0 && (o.stage == 1 || self.record_stages);
        if !self.members[member].read_elsewhere[o.port] && !recorder_keys {
            if recorded {
                let m = &mut self.members[member];
                let port = &m.part.outputs()[o.port].name;
                self.scratch.clear();
                encode_into(&self.run, o.step, o.stage, &o.payload, &mut self.scratch);
                m.batch.push(port, o.step, &self.scratch);
            }
            return Ok(t.elapsed());
        }
        let m = &mut self.members[member];
        let Some(p) = m
            .pubs
            .get(o.port)
            .and_then(|p| p.get(usize::from(o.stage).checked_sub(1)?))
        else {
            bail!(
                "{}: no publisher for output {} stage {}",
                m.part.name(),
                o.port,
                o.stage
            );
        };
        let run = &self.run;
        let attachment = self.hop_timing.then(|| now_ns().to_le_bytes().to_vec());
        let port = &m.part.outputs()[o.port].name;
        let batch = &mut m.batch;
        // Encoded into the publisher's own buffer, sealed, handed to zenoh; the same
        // envelope goes into the record batch.
        p.put_with(
            |buf| {
                encode_into(run, o.step, o.stage, &o.payload, buf);
                if recorded {
                    batch.push(port, o.step, buf);
                }
            },
            attachment,
        )
        .map_err(|e| anyhow!("{}: publish output {port}: {e}", m.part.name()))?;
        self.fig.publications += 1;
        Ok(t.elapsed())
    }

    /// Sends member `member`'s record batch, if it holds anything; returns the time
    /// spent in zenoh's `put`.
    fn flush_records(&mut self, member: usize) -> Result<Duration> {
        let m = &mut self.members[member];
        if m.batch.is_empty() {
            return Ok(Duration::ZERO);
        }
        let t = Instant::now();
        m.batch.encode_into(&self.run, &mut self.batch_buf);
        m.records
            .put(&self.batch_buf)
            .map_err(|e| anyhow!("{}: publish its record batch: {e}", m.part.name()))?;
        m.batch.clear();
        self.fig.publications += 1;
        Ok(t.elapsed())
    }

    /// Wall time since the start not spent computing or publishing.
    fn waiting(&self) -> Duration {
        let Some(t0) = self.t_start else {
            return Duration::ZERO;
        };
        let end = self.t_end.unwrap_or_else(Instant::now);
        end.duration_since(t0)
            .saturating_sub(self.fig.compute + self.fig.publish)
    }

    fn figures(&self) -> HopFigures {
        let running = match (self.t_start, self.t_end) {
            (Some(a), Some(b)) => b.duration_since(a),
            (Some(a), None) => a.elapsed(),
            _ => Duration::ZERO,
        };
        HopFigures {
            node: self.label.clone(),
            deliveries: self.fig.deliveries,
            unused_deliveries: 0,
            publications: self.fig.publications,
            running_ns: running.as_nanos() as u64,
            compute_ns: self.fig.compute.as_nanos() as u64,
            publish_ns: self.fig.publish.as_nanos() as u64,
            transit_ns: self.fig.transit_ns,
            timed_deliveries: self.fig.timed,
        }
    }
}

/// `ASESIM_TEST_DROP_OUTPUT=node/port@step.stage`, a test aid: this process leaves
/// out that one publication (a message lost on purpose, for the coordinator's progress
/// watch to name). Unset in every real run.
fn test_drop() -> Result<Option<(String, String, u64, u8)>> {
    const VAR: &str = "ASESIM_TEST_DROP_OUTPUT";
    let Ok(v) = std::env::var(VAR) else {
        return Ok(None);
    };
    let parsed = v.split_once('@').and_then(|(np, at)| {
        let (node, port) = np.split_once('/')?;
        let (step, stage) = at.split_once('.')?;
        Some((
            node.to_owned(),
            port.to_owned(),
            step.parse().ok()?,
            stage.parse().ok()?,
        ))
    });
    match parsed {
        Some(d) => Ok(Some(d)),
        None => bail!("{VAR}={v}: expected node/port@step.stage"),
    }
}

fn serve(
    ep: &mut Endpoint,
    core: &Mutex<Core>,
    routes: &[(Vec<(usize, usize)>, String)],
    hello: &mut Hello,
    may_end_early: bool,
    watch: &mut CoordinatorWatch,
) -> Result<()> {
    let run = ep.run_id.clone();
    let lock = || core.lock().map_err(|_| anyhow!("node state poisoned"));
    let mut started = false;
    let mut coordinator_seen = false;
    loop {
        if ep.signalled.load(Ordering::Relaxed) {
            bail!("stopped by a signal");
        }
        watch.check(ep.identities().iter().any(|i| i.busy()))?;
        if !started {
            hello.tick(ep)?;
            if hello.complete() && ep.status().phase == NodePhase::Joining {
                for id in ep.identities() {
                    id.set_phase(NodePhase::Ready, None);
                }
                ep.publish_status_now()?;
            }
        }
        // What the callbacks did: a failure, or members that finished.
        {
            let mut c = lock()?;
            if let Some(f) = c.failure.take() {
                bail!("{f}");
            }
            if c.members.iter().all(|m| m.finished) && !c.members.iter().all(|m| m.reported) {
                // The process's figures before the last `Done`: the coordinator may end
                // the run as soon as it hears it. They go on the first member's key.
                let figures = c.figures();
                c.members[0]
                    .ident
                    .publish_payload(Payload::HopFigures(figures))?;
            }
            for m in c.members.iter_mut().filter(|m| m.finished && !m.reported) {
                m.ident.set_phase(NodePhase::Done, None);
                m.ident.publish()?;
                m.reported = true;
            }
        }
        let timeout = if started {
            Duration::from_millis(100)
        } else {
            hello.due_in().min(Duration::from_millis(20))
        };
        let mut ev = ep.next(timeout)?;
        while let Some(e) = ev {
            match e {
                Event::Hello(node) => hello.heard_from(&node),
                Event::Delivery {
                    input,
                    bytes,
                    sent_ns,
                } => {
                    if let Some((route, what)) = routes.get(input) {
                        lock()?.on_data(route, &bytes, sent_ns, what);
                    }
                }
                Event::Data { .. }
                | Event::Batching(_)
                | Event::Records { .. }
                | Event::Status(_)
                | Event::Wake => {}
                Event::Control(bytes) => match decode_control(&run, &bytes)? {
                    Control::Start { granted_step, .. } => {
                        if !started && hello.complete() {
                            started = true;
                            for id in ep.identities() {
                                id.set_phase(NodePhase::Running, None);
                            }
                            ep.publish_status_now()?;
                            let mut c = lock()?;
                            c.started = true;
                            c.t_start = Some(Instant::now());
                            for m in &mut c.members {
                                m.part.grant(granted_step);
                            }
                            if let Err(e) = c.pump() {
                                c.fail(e);
                            }
                        }
                    }
                    Control::Grant { up_to_step } => {
                        let mut c = lock()?;
                        for m in &mut c.members {
                            m.part.grant(up_to_step);
                        }
                        if c.started {
                            if let Err(e) = c.pump() {
                                c.fail(e);
                            }
                        }
                    }
                    Control::Abort { reason } => bail!("run aborted by the coordinator: {reason}"),
                    Control::End => {
                        let finished = lock()?.members.iter().all(|m| m.finished);
                        if finished || may_end_early {
                            return Ok(());
                        }
                        bail!("the coordinator ended the run before this node finished");
                    }
                },
                Event::Alive { present, .. } => {
                    if present {
                        coordinator_seen = true;
                    } else if coordinator_seen {
                        bail!("the coordinator went away (its liveliness token was dropped)");
                    }
                }
            }
            ev = ep.rx.try_recv().ok();
        }
    }
}
