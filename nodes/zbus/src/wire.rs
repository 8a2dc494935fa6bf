//! Sealed messages on zenoh: every publication carries the run key's MAC and a
//! sequence number (layout in the msgs `auth` docs), every reception is verified before
//! it is decoded. A message that fails is a stranger's (or a replay): it is dropped,
//! counted and logged, and never stops the run; a member's bad message still does, since
//! it passes the seal and fails in the decoder as before.

use anyhow::{anyhow, Result};
use msgs::{RunKey, KEY_ENV};
use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use zenoh::pubsub::Publisher;
use zenoh::Wait;

/// How many rejected messages a process reports one by one before it only counts them
/// (a flood from a stranger must not flood the log).
const LOGGED_REJECTIONS: u64 = 5;

/// The run key of a process, with the state that verifying needs: the last sequence
/// number accepted on each key.
#[derive(Debug)]
pub struct Wire {
    key: RunKey,
    who: String,
    last_seq: Mutex<HashMap<Box<str>, u64>>,
    rejected: AtomicU64,
}

impl Wire {
    pub fn new(key: RunKey, who: &str) -> Self {
        Self {
            key,
            who: who.to_owned(),
            last_seq: Mutex::new(HashMap::new()),
            rejected: AtomicU64::new(0),
        }
    }

    /// The envelope of a sealed message on `key_expr`, or `None` (counted and logged)
    /// if it fails its tag or replays a sequence number already seen on that key.
    pub fn open<'a>(&self, key_expr: &str, bytes: &'a [u8]) -> Option<&'a [u8]> {
        let why = match self.key.open(key_expr, bytes) {
            Ok((body, seq)) => match self.last_seq.lock() {
                Ok(mut last) => match last.get_mut(key_expr) {
                    Some(l) if seq <= *l => format!("replays sequence number {seq} (last {l})"),
                    Some(l) => {
                        *l = seq;
                        return Some(body);
                    }
                    None => {
                        last.insert(key_expr.into(), seq);
                        return Some(body);
                    }
                },
                Err(_) => "the replay table is poisoned".to_owned(),
            },
            Err(e) => e.to_string(),
        };
        let n = self.rejected.fetch_add(1, Ordering::Relaxed) + 1;
        if n <= LOGGED_REJECTIONS {
            // The version field is a hint for a member of another build (no seal).
            let version = bytes.get(0..2).map_or(String::new(), |v| {
                format!(", first bytes {:02x}{:02x}", v[0], v[1])
            });
            eprintln!(
                "asesim {}: dropped a message on {key_expr} ({} bytes{version}) that is not of this run: {why}{}",
                self.who,
                bytes.len(),
                if n == LOGGED_REJECTIONS {
                    " (further ones are only counted)"
                } else {
                    ""
                }
            );
        }
        None
    }

    /// Messages dropped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    /// Seals `msg` (an envelope) for `key_expr` with sequence number `seq`.
    pub fn seal(&self, key_expr: &str, seq: u64, msg: &mut Vec<u8>) {
        self.key.seal(key_expr, seq, msg);
    }
}

/// The run key this process was given: `--key-file FILE` (64 hex digits) or else the
/// environment variable `ASESIM_RUN_KEY`.
pub fn run_key(key_file: Option<&Path>) -> Result<RunKey> {
    if let Some(p) = key_file {
        let text = std::fs::read_to_string(p)
            .map_err(|e| anyhow!("{}: cannot read the run key: {e}", p.display()))?;
        return RunKey::from_hex(&text).map_err(|e| anyhow!("{}: {e}", p.display()));
    }
    match std::env::var(KEY_ENV) {
        Ok(text) => RunKey::from_hex(&text).map_err(|e| anyhow!("{KEY_ENV}: {e}")),
        Err(_) => Err(anyhow!(
            "no run key: every process of a run must hold the run's key, given by \
             --key-file FILE or in {KEY_ENV} (64 hex digits); `asesim run` and \
             `asesim deploy` hand one to the processes they start, `asesim keygen FILE` \
             makes one for processes started by hand"
        )),
    }
}

/// A publisher whose messages are sealed. Sealing and putting happen under one lock so
/// that a key's sequence numbers reach the wire in order even when two threads publish
/// on it (a heartbeat and a phase change).
pub struct SealedPublisher {
    inner: Publisher<'static>,
    key_expr: String,
    wire: Arc<Wire>,
    /// The last sequence number used, and the buffer the message is built in.
    state: Mutex<(u64, Vec<u8>)>,
}

impl std::fmt::Debug for SealedPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SealedPublisher")
            .field("key_expr", &self.key_expr)
            .finish_non_exhaustive()
    }
}

impl SealedPublisher {
    pub fn new(inner: Publisher<'static>, key_expr: &str, wire: Arc<Wire>) -> Self {
        Self {
            inner,
            key_expr: key_expr.to_owned(),
            wire,
            state: Mutex::new((0, Vec::new())),
        }
    }

    /// Publishes the envelope that `fill` writes into a cleared buffer, sealed, with
    /// an optional attachment (not sealed: it carries only measurements).
    pub fn put_with(
        &self,
        fill: impl FnOnce(&mut Vec<u8>),
        attachment: Option<Vec<u8>>,
    ) -> Result<()> {
        let mut st = self
            .state
            .lock()
            .map_err(|_| anyhow!("publisher of {} poisoned", self.key_expr))?;
        let (seq, buf) = &mut *st;
        buf.clear();
        fill(buf);
        *seq += 1;
        self.wire.seal(&self.key_expr, *seq, buf);
        // zenoh takes the bytes by value: one allocation per publication.
        let put = self.inner.put(buf.as_slice());
        let put = match attachment {
            Some(a) => put.attachment(a),
            None => put,
        };
        put.wait().map_err(|e| anyhow!("{e}"))
    }

    /// Publishes an encoded envelope, sealed.
    pub fn put(&self, envelope: &[u8]) -> Result<()> {
        self.put_with(|b| b.extend_from_slice(envelope), None)
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }
}
