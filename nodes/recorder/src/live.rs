//! The live view: a Foxglove WebSocket server (the `foxglove` crate's, protocol
//! `foxglove.websocket.v1`) that serves every channel the recorder records, as it
//! records it: the same topics, schemas and JSON bytes as the MCAP messages, stamped
//! with the same log time (simulation time in ns).
//!
//! It never slows or changes the run. The recorder's writer thread ([`crate::out`]),
//! after writing a message to the MCAP file, offers a copy of its bytes to this
//! server through a bounded queue with `try_send` ([`LIVE_QUEUE`]): when the queue is
//! full the message is dropped (and counted), never waited for. Nothing is copied for
//! a channel no viewer subscribes to. A thread of the server's own takes the messages
//! from the queue and hands them to the crate, whose per-client queue is bounded too
//! ([`CLIENT_BACKLOG`] messages, the oldest dropped when a viewer does not keep up;
//! a viewer whose control queue fills is disconnected). The file is written before the
//! copy is offered and does not depend on it: the recording is the same bytes with and
//! without a viewer (nodes/recorder/tests/live.rs).
//!
//! At the end of the recording the server keeps serving for [`LINGER`] while a viewer
//! is connected, so that the last messages queued for it reach it, then closes.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use lockstep::{InProcess, Scenario};
//! let scenario = Scenario::load("configs/scenarios/oscillator.toml".as_ref(), &[oscillator::DISCIPLINE])?;
//! let live = recorder::live::LiveOptions { addr: "127.0.0.1:8765".parse()?, wait_for_viewer: false };
//! let mut rec = recorder::Recorder::create_with_live(
//!     "recordings/osc.mcap".as_ref(), &scenario, &recorder::RunMeta::default(), None, Some(&live))?;
//! // Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765
//! rec.wait_for_viewer(&|| false); // returns at once: wait_for_viewer is false
//! InProcess::new(&scenario)?.run(&mut rec)?;
//! rec.finish(recorder::Ending::Complete)?;
//! # Ok(()) }
//! ```

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The address `--live` serves on when none is given (Foxglove's default for a
/// WebSocket connection is `ws://localhost:8765`).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages that may wait between the recorder's writer thread and the server's
/// thread; beyond that they are dropped.
pub const LIVE_QUEUE: usize = 16384;

/// Messages the server queues per viewer (the crate drops the oldest beyond it).
pub const CLIENT_BACKLOG: usize = 16384;

/// How long the server keeps serving after the recording's end while a viewer is
/// connected (so that what is queued for it reaches it).
pub const LINGER: Duration = Duration::from_secs(1);

/// How long a viewer's subscriptions must stay unchanged, after its first, before a
/// run told to wait for a viewer ([`LiveOptions::wait_for_viewer`]) starts: a viewer
/// subscribes to the channels it shows in a burst as it connects.
pub const SETTLE: Duration = Duration::from_millis(500);

/// Where the live view serves and whether the run waits for a viewer.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// The address to listen on (port 0: a free one, see [`Live::port`]).
    pub addr: SocketAddr,
    /// Whether [`crate::Recorder::wait_for_viewer`] waits (else it returns at once).
    pub wait_for_viewer: bool,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            addr: SocketAddr::from(([127, 0, 0, 1], 8765)),
            wait_for_viewer: false,
        }
    }
}

/// A channel the live view serves: topic, schema name, schema (JSON schema text).
#[derive(Debug, Clone)]
pub(crate) struct LiveChannel {
    pub topic: String,
    pub schema_name: String,
    pub schema: Vec<u8>,
}

/// Messages handed over together (one wake-up of the server's thread per batch, not
/// per message): per message its channel, log time and the end of its bytes in `data`.
#[derive(Default)]
struct Batch {
    items: Vec<(usize, u64, usize)>,
    data: Vec<u8>,
}

impl Batch {
    fn clear(&mut self) {
        self.items.clear();
        self.data.clear();
    }
}

/// A batch is handed over once it holds this many messages (and at every write of the
/// recorder's writer thread, [`Live::hand_over`]).
const BATCH_MESSAGES: usize = 256;

/// What the writer thread and the server's callbacks share.
#[derive(Default)]
struct Shared {
    /// Per channel: how many viewers subscribe to it.
    subscribers: Vec<AtomicU32>,
    /// Subscriptions made so far (never decreases): the wait for a viewer settles on it.
    subscribed: AtomicU64,
    /// Connected viewers.
    clients: AtomicUsize,
    /// Messages dropped because the queue to the server's thread was full.
    dropped: AtomicU64,
    /// Messages offered and queued.
    queued: AtomicU64,
    /// Messages handed to the server's thread and not yet given to the server.
    in_flight: AtomicUsize,
    /// The server's thread, joined by [`LiveHandle::close`] (after its linger).
    thread: std::sync::Mutex<Option<JoinHandle<()>>>,
}

struct Listener {
    shared: Arc<Shared>,
    by_id: HashMap<ChannelId, usize>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        if let Some(n) = self
            .by_id
            .get(&channel.id())
            .and_then(|&i| self.shared.subscribers.get(i))
        {
            n.fetch_add(1, Ordering::SeqCst);
        }
        self.shared.subscribed.fetch_add(1, Ordering::SeqCst);
    }
    fn on_unsubscribe(&self, _client: Client, channel: ChannelView) {
        if let Some(n) = self
            .by_id
            .get(&channel.id())
            .and_then(|&i| self.shared.subscribers.get(i))
        {
            let _ = n.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |v| v.checked_sub(1));
        }
    }
    fn on_client_connect(&self) {
        self.shared.clients.fetch_add(1, Ordering::SeqCst);
    }
    fn on_client_disconnect(&self) {
        let _ = self
            .shared
            .clients
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |v| v.checked_sub(1));
    }
}

/// The running live view: the sending end of its queue and its thread (owned by the
/// recorder's writer).
pub(crate) struct Live {
    tx: Option<mpsc::SyncSender<Batch>>,
    /// Messages offered since the last hand-over.
    pending: Batch,
    /// Batches the server's thread is done with, for reuse.
    spent: mpsc::Receiver<Batch>,
    shared: Arc<Shared>,
    addr: SocketAddr,
    wait: bool,
}

/// What the recorder's caller sees of its live view: where it listens, its viewers,
/// what it dropped ([`crate::Recorder::live`]).
#[derive(Clone)]
pub struct LiveHandle {
    shared: Arc<Shared>,
    addr: SocketAddr,
    /// [`LiveOptions::wait_for_viewer`].
    pub wait: bool,
}

impl std::fmt::Debug for LiveHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveHandle")
            .field("addr", &self.addr)
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

impl Live {
    /// Starts the server on `opt.addr` serving `channels` (on a thread of its own,
    /// with a tokio runtime of one worker); returns once it listens.
    pub(crate) fn start(opt: &LiveOptions, channels: Vec<LiveChannel>) -> Result<Self, String> {
        let shared = Arc::new(Shared {
            subscribers: channels.iter().map(|_| AtomicU32::new(0)).collect(),
            ..Shared::default()
        });
        // Bounded in messages by `in_flight` (LIVE_QUEUE); in batches, by this.
        let (tx, rx) = mpsc::sync_channel::<Batch>(LIVE_QUEUE / BATCH_MESSAGES + 1);
        let (spent_tx, spent) = mpsc::channel::<Batch>();
        let (ready_tx, ready_rx) = mpsc::channel::<Result<SocketAddr, String>>();
        let theirs = shared.clone();
        let addr = opt.addr;
        let thread = std::thread::Builder::new()
            .name("live-view".into())
            .spawn(move || serve(addr, channels, theirs, rx, spent_tx, ready_tx))
            .map_err(|e| format!("cannot start the live view's thread: {e}"))?;
        match ready_rx.recv() {
            Ok(Ok(addr)) => {
                if let Ok(mut t) = shared.thread.lock() {
                    *t = Some(thread);
                }
                Ok(Self {
                    tx: Some(tx),
                    pending: Batch::default(),
                    spent,
                    shared,
                    addr,
                    wait: opt.wait_for_viewer,
                })
            }
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                Err("the live view's thread ended before it listened".into())
            }
        }
    }

    /// The caller's view of it.
    pub(crate) fn handle(&self) -> LiveHandle {
        LiveHandle {
            shared: self.shared.clone(),
            addr: self.addr,
            wait: self.wait,
        }
    }

    /// Whether a viewer subscribes to `channel`: only then is a message of it copied.
    pub(crate) fn watched(&self, channel: usize) -> bool {
        self.shared
            .subscribers
            .get(channel)
            .is_some_and(|n| n.load(Ordering::Relaxed) > 0)
    }

    /// Offers a message to the viewers (a copy into the batch being made; nothing if
    /// no viewer subscribes to its channel). Handed over by [`Live::hand_over`].
    pub(crate) fn offer(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
        if !self.watched(channel) {
            return;
        }
        self.pending.data.extend_from_slice(data);
        self.pending
            .items
            .push((channel, log_time_ns, self.pending.data.len()));
        if self.pending.items.len() >= BATCH_MESSAGES {
            self.hand_over();
        }
    }

    /// Hands what was offered to the server's thread; never waits: if that would put
    /// more than [`LIVE_QUEUE`] messages in its queue, the batch is dropped (counted).
    pub(crate) fn hand_over(&mut self) {
        let n = self.pending.items.len();
        if n == 0 {
            return;
        }
        let Some(tx) = &self.tx else {
            self.pending.clear();
            return;
        };
        if self.shared.in_flight.load(Ordering::Acquire) + n > LIVE_QUEUE {
            self.shared.dropped.fetch_add(n as u64, Ordering::Relaxed);
            self.pending.clear();
            return;
        }
        let mut next = self.spent.try_recv().unwrap_or_default();
        next.clear();
        let full = std::mem::replace(&mut self.pending, next);
        self.shared.in_flight.fetch_add(n, Ordering::AcqRel);
        match tx.try_send(full) {
            Ok(()) => {
                self.shared.queued.fetch_add(n as u64, Ordering::Relaxed);
            }
            Err(mpsc::TrySendError::Full(_) | mpsc::TrySendError::Disconnected(_)) => {
                self.shared.in_flight.fetch_sub(n, Ordering::AcqRel);
                self.shared.dropped.fetch_add(n as u64, Ordering::Relaxed);
            }
        }
    }

    /// Ends the feed without waiting: what is offered is handed to the server's
    /// thread, which gives it to the server, keeps serving for [`LINGER`] while a
    /// viewer is connected, then closes ([`LiveHandle::close`] waits for that).
    pub(crate) fn finish(&mut self) {
        self.hand_over();
        self.tx = None;
    }
}

impl LiveHandle {
    /// Waits until the server has closed: after the recording's end (the file is
    /// complete before), it serves what is queued and lingers [`LINGER`] while a
    /// viewer is connected. The recorder calls it when dropped.
    pub fn close(&self) {
        let t = self.shared.thread.lock().ok().and_then(|mut t| t.take());
        if let Some(t) = t {
            let _ = t.join();
        }
    }

    /// The address the server listens on (with the port it got for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// Messages dropped so far because the server's thread was behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Messages handed to the server's thread so far.
    pub fn queued(&self) -> u64 {
        self.shared.queued.load(Ordering::Relaxed)
    }

    /// The line a run prints at its end: what its live view handed over and dropped.
    pub fn summary(&self) -> String {
        format!(
            "live view: {} messages handed to the server, {} dropped (the server's thread was behind)",
            self.queued(),
            self.dropped()
        )
    }

    /// Viewers connected now.
    pub fn clients(&self) -> usize {
        self.shared.clients.load(Ordering::Relaxed)
    }

    /// Waits until a viewer has subscribed and its subscriptions have stayed the same
    /// for [`SETTLE`], or `stop()` says to stop waiting. Returns whether a viewer came.
    pub fn wait_for_viewer(&self, stop: &dyn Fn() -> bool) -> bool {
        let mut last = (0, Instant::now());
        loop {
            let n = self.shared.subscribed.load(Ordering::SeqCst);
            if n != last.0 {
                last = (n, Instant::now());
            } else if n > 0 && last.1.elapsed() >= SETTLE {
                return true;
            }
            if stop() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.finish();
    }
}

/// Least wall time between two time messages: a viewer's control queue (where the
/// crate puts them) disconnects it when full, so a run far faster than real time must
/// not send one per step; at most 1000 a second, a viewer that stops reading is
/// disconnected after about [`CLIENT_BACKLOG`] ms. Messages between two time messages
/// take the earlier one's time in the viewer.
pub const TIME_EVERY: Duration = Duration::from_millis(1);

/// When to send the viewers the simulation time: before the first message of a later
/// log time, at most once per [`TIME_EVERY`] of wall time (never backwards: a viewer
/// drops what it holds when the time goes back).
#[derive(Debug, Default)]
struct Clock {
    sent: Option<(u64, Instant)>,
}

impl Clock {
    fn due(&mut self, log_time_ns: u64, now: Instant) -> bool {
        let due = match self.sent {
            None => true,
            Some((t, at)) => log_time_ns > t && now.duration_since(at) >= TIME_EVERY,
        };
        if due {
            self.sent = Some((log_time_ns, now));
        }
        due
    }
}

/// The server's thread: starts the server, reports where it listens, then hands every
/// queued message to it until the queue's sender is dropped.
fn serve(
    addr: SocketAddr,
    channels: Vec<LiveChannel>,
    shared: Arc<Shared>,
    rx: mpsc::Receiver<Batch>,
    spent: mpsc::Sender<Batch>,
    ready: mpsc::Sender<Result<SocketAddr, String>>,
) {
    let fail = |e: String| {
        let _ = ready.send(Err(e));
    };
    // SCHED_BATCH: a woken server thread does not preempt the run's threads (the
    // recorder's writer wakes it at every hand-over); it runs when they sleep or their
    // slice ends. Best effort: on failure it runs as any thread.
    let _ = sched::set_policy(sched::Policy::Batch);
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("live-view-io")
        .on_thread_start(|| {
            let _ = sched::set_policy(sched::Policy::Batch);
        })
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return fail(format!("live view: cannot start its runtime: {e}")),
    };
    // A context of the recorder's own (not the process-wide default), so that two
    // recorders of one process serve their own channels.
    let ctx = Context::new();
    let mut raw: Vec<Arc<RawChannel>> = Vec::with_capacity(channels.len());
    for c in channels {
        let built = ChannelBuilder::new(c.topic.clone())
            .message_encoding("json")
            .schema(Schema::new(c.schema_name, "jsonschema", c.schema))
            .context(&ctx)
            .build_raw();
        match built {
            Ok(ch) => raw.push(ch),
            Err(e) => return fail(format!("live view: channel {}: {e}", c.topic)),
        }
    }
    let listener = Arc::new(Listener {
        shared,
        by_id: raw.iter().enumerate().map(|(i, c)| (c.id(), i)).collect(),
    });
    let clients = listener.shared.clone();
    let started = foxglove::WebSocketServer::new()
        .name(format!("asesim {}", env!("CARGO_PKG_VERSION")))
        .bind(addr.ip().to_string(), addr.port())
        .context(&ctx)
        .listener(listener)
        .message_backlog_size(CLIENT_BACKLOG)
        // A viewer stamps each message with the server's last time (Lichtblick's
        // WebSocket player does, and uses its own wall clock without this capability:
        // live plots on viewer time, not simulation time).
        .capabilities([foxglove::websocket::Capability::Time])
        .tokio_runtime(rt.handle())
        .start_blocking();
    let server = match started {
        Ok(s) => s,
        Err(e) => return fail(format!("live view: cannot listen on {addr}: {e}")),
    };
    let local = SocketAddr::new(addr.ip(), server.port());
    if ready.send(Ok(local)).is_err() {
        return;
    }
    let mut clock = Clock::default();
    while let Ok(b) = rx.recv() {
        let mut start = 0;
        for &(channel, log_time_ns, end) in &b.items {
            if clock.due(log_time_ns, Instant::now()) {
                server.broadcast_time(log_time_ns);
            }
            if let (Some(ch), Some(data)) = (raw.get(channel), b.data.get(start..end)) {
                ch.log_with_meta(
                    data,
                    PartialMetadata {
                        log_time: Some(log_time_ns),
                    },
                );
            }
            start = end;
        }
        clients.in_flight.fetch_sub(b.items.len(), Ordering::AcqRel);
        let _ = spent.send(b);
    }
    let end = Instant::now() + LINGER;
    while clients.clients.load(Ordering::SeqCst) > 0 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    // Closes every connection; a viewer that does not read is not waited for.
    let stopping = server.stop();
    rt.block_on(async {
        let _ = tokio::time::timeout(Duration::from_millis(500), stopping.wait()).await;
    });
    rt.shutdown_timeout(Duration::from_millis(100));
}

/// Parses a `--live` address: `PORT` (on 127.0.0.1), `IP:PORT`, or `HOST:PORT` (its
/// first address).
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    let bad = |why: String| {
        format!("'{s}' is not an address to listen on ({why}): give PORT, IP:PORT or HOST:PORT, e.g. 127.0.0.1:8765")
    };
    if let Ok(port) = s.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    if let Ok(a) = s.parse::<SocketAddr>() {
        return Ok(a);
    }
    use std::net::ToSocketAddrs;
    match s.to_socket_addrs() {
        Ok(mut it) => it.next().ok_or_else(|| bad("it names no address".into())),
        Err(e) => Err(bad(e.to_string())),
    }
}

/// The line a run prints when its live view listens: the URL to open in Foxglove.
pub fn announce(h: &LiveHandle) -> String {
    let a = h.addr();
    let host = if a.ip().is_unspecified() || a.ip().is_loopback() {
        "localhost".to_owned()
    } else if a.is_ipv6() {
        format!("[{}]", a.ip())
    } else {
        a.ip().to_string()
    };
    format!(
        "live view: ws://{host}:{} (Foxglove: Open connection, Foxglove WebSocket)",
        a.port()
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    fn one_channel() -> Live {
        let opt = LiveOptions {
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
            wait_for_viewer: false,
        };
        let ch = LiveChannel {
            topic: "/a/b".into(),
            schema_name: "asesim.Test".into(),
            schema: b"{}".to_vec(),
        };
        Live::start(&opt, vec![ch]).unwrap()
    }

    /// Nothing is copied for a channel no viewer subscribes to.
    #[test]
    fn an_unwatched_channel_costs_no_copy() {
        let mut live = one_channel();
        assert_ne!(live.handle().port(), 0);
        live.offer(0, 1, b"{}");
        live.hand_over();
        assert_eq!((live.handle().queued(), live.handle().dropped()), (0, 0));
    }

    /// A full queue drops the batch and counts it, at once: the writer never waits.
    #[test]
    fn a_full_queue_drops_and_does_not_wait() {
        let mut live = one_channel();
        let shared = live.shared.clone();
        shared.subscribers[0].store(1, Ordering::SeqCst);
        // The server's thread as far behind as the queue allows.
        shared.in_flight.store(LIVE_QUEUE, Ordering::SeqCst);
        let t = Instant::now();
        for i in 0..10 * BATCH_MESSAGES {
            live.offer(0, i as u64, b"{\"x\":1}");
        }
        live.hand_over();
        assert!(t.elapsed() < Duration::from_secs(5), "the writer waited");
        assert_eq!(live.handle().dropped(), (10 * BATCH_MESSAGES) as u64);
        assert_eq!(live.handle().queued(), 0);
        // Room again: the next batch goes through.
        shared.in_flight.store(0, Ordering::SeqCst);
        live.offer(0, 1, b"{}");
        live.hand_over();
        assert_eq!(live.handle().queued(), 1);
        live.finish();
        live.handle().close();
    }

    #[test]
    fn the_time_goes_forward_at_most_once_a_millisecond() {
        let mut c = Clock::default();
        let t0 = Instant::now();
        let ms = |k: u64| t0 + Duration::from_millis(k);
        assert!(c.due(10, t0), "the first message's time is sent");
        assert!(!c.due(10, ms(5)), "the same time again");
        assert!(!c.due(20, t0), "within a millisecond of the last");
        assert!(c.due(20, ms(1)));
        assert!(!c.due(15, ms(9)), "never backwards");
        assert!(c.due(30, ms(9)));
    }

    #[test]
    fn addresses() {
        assert_eq!(parse_addr("9000").unwrap().to_string(), "127.0.0.1:9000");
        assert_eq!(
            parse_addr("0.0.0.0:8765").unwrap().to_string(),
            "0.0.0.0:8765"
        );
        assert_eq!(parse_addr("localhost:8765").unwrap().port(), 8765);
        let e = parse_addr("nowhere:port").unwrap_err();
        assert!(e.contains("'nowhere:port'"), "{e}");
    }
}
