//! Liveness watches: a node's (and the recorder's) watch on the coordinator's
//! heartbeat, and the coordinator's diagnosis of a run that stopped moving.

use crate::session::{clock_ns, decode_for_run, Endpoint, COORDINATOR};
use anyhow::{bail, Result};
use msgs::{key, Payload, Topic, WaitState};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How long a node waits on a silent coordinator before its first [`WaitState`] has
/// said the coordinator's own hang timeout: the default one.
pub const DEFAULT_HANG_TIMEOUT: Duration = Duration::from_millis(1500);

/// A participant's watch on the coordinator's heartbeat (every 100 ms from a thread of
/// its own): silence for the coordinator's hang timeout means the coordinator is gone
/// (killed with its link kept by zenoh, stopped, or cut off) and the participant gives
/// up. Time this process spends computing does not count: while its one zenoh thread
/// computes, nothing it receives is read.
#[derive(Debug)]
pub struct CoordinatorWatch {
    /// [`clock_ns`] + 1 of the last coordinator heartbeat; 0: none yet.
    last: Arc<AtomicU64>,
    timeout_ns: Arc<AtomicU64>,
    /// The last time [`CoordinatorWatch::check`] found the process computing.
    busy_at: u64,
}

impl CoordinatorWatch {
    /// Subscribes to the coordinator's heartbeat key.
    pub fn subscribe(ep: &mut Endpoint) -> Result<Self> {
        let last = Arc::new(AtomicU64::new(0));
        let timeout_ns = Arc::new(AtomicU64::new(DEFAULT_HANG_TIMEOUT.as_nanos() as u64));
        let k = key(&ep.run_id, Topic::Status { node: COORDINATOR });
        let run = ep.run_id.clone();
        let (l, t) = (Arc::clone(&last), Arc::clone(&timeout_ns));
        ep.subscribe_callback(&k, move |bytes, _| {
            match decode_for_run(&run, bytes, "coordinator heartbeat").map(|e| e.payload) {
                Ok(Payload::Status(_)) => l.store(clock_ns() + 1, Ordering::Relaxed),
                Ok(Payload::WaitState(w)) if w.hang_timeout_ns > 0 => {
                    // At least 0.5 s: a shorter silence is scheduling noise.
                    t.store(w.hang_timeout_ns.max(500_000_000), Ordering::Relaxed);
                    l.store(clock_ns() + 1, Ordering::Relaxed);
                }
                _ => {}
            }
        })?;
        Ok(Self {
            last,
            timeout_ns,
            busy_at: 0,
        })
    }

    /// An error if the coordinator's heartbeat, once heard, has been silent for its hang
    /// timeout while this process was not `busy` computing.
    pub fn check(&mut self, busy: bool) -> Result<()> {
        let now = clock_ns();
        if busy {
            self.busy_at = now;
        }
        let last = self.last.load(Ordering::Relaxed);
        if last == 0 {
            return Ok(());
        }
        let since = (last - 1).max(self.busy_at);
        let silent = now.saturating_sub(since);
        let timeout = self.timeout_ns.load(Ordering::Relaxed);
        if silent > timeout {
            bail!(
                "the coordinator went silent: no heartbeat for {:.1} s (hang timeout {:.1} s): it is stopped, hung or cut off",
                silent as f64 * 1e-9,
                timeout as f64 * 1e-9
            );
        }
        Ok(())
    }
}

/// One participant as the coordinator last heard it, for [`diagnose_stall`].
#[derive(Debug, Clone)]
pub struct Heard<'a> {
    pub name: &'a str,
    pub wait: Option<&'a WaitState>,
    pub done: bool,
}

/// Whether the sender `node` at `pos` has published its outputs stamped `at`: it has
/// moved past that stage (each stage's outputs go out before the next stage begins).
fn past(pos: (u64, u8), at: (u64, u8)) -> bool {
    pos > at
}

/// Why a run with fresh heartbeats made no progress for `for_s`: the node computing
/// for ever (it holds every input), else the input a node waits for that its sender
/// has already sent (a message lost), else every node's wait (a cycle of waits).
pub fn diagnose_stall(heard: &[Heard<'_>], for_s: f64) -> String {
    let pos = |n: &str| {
        heard
            .iter()
            .find(|h| h.name == n)
            .and_then(|h| h.wait.map(|w| (w.step, w.stage)))
    };
    let live: Vec<&Heard<'_>> = heard.iter().filter(|h| !h.done).collect();
    if let Some((h, w)) = live
        .iter()
        .filter_map(|h| h.wait.map(|w| (h, w)))
        .filter(|(_, w)| w.computing_ns > 0)
        .max_by_key(|(_, w)| w.computing_ns)
    {
        return format!(
            "node '{}' hung computing step {} stage {}: it holds every input of that stage and has computed for {:.1} s without finishing (the run made no progress for {for_s:.1} s)",
            h.name,
            w.step,
            w.stage,
            w.computing_ns as f64 * 1e-9
        );
    }
    for h in &live {
        let Some(w) = h.wait else { continue };
        for m in &w.missing {
            let sender = m.split('/').next().unwrap_or_default();
            if let Some(p) = pos(sender).filter(|&p| past(p, (w.step, w.stage))) {
                return format!(
                    "node '{}' waits at step {} stage {} for input {m}, which '{sender}' has sent (it is at step {} stage {}): the message never arrived (the run made no progress for {for_s:.1} s)",
                    h.name, w.step, w.stage, p.0, p.1
                );
            }
        }
    }
    let waits: Vec<String> = live
        .iter()
        .map(|h| match h.wait {
            Some(w) if !w.missing.is_empty() => format!(
                "'{}' at step {} stage {} waits for {}",
                h.name,
                w.step,
                w.stage,
                w.missing.join(", ")
            ),
            Some(w) => format!("'{}' at step {} stage {}", h.name, w.step, w.stage),
            None => format!("'{}' (no wait state heard)", h.name),
        })
        .collect();
    format!(
        "the run made no progress for {for_s:.1} s while every node answers: {}",
        waits.join("; ")
    )
}

/// The stage before `at` (none before the first, nor before stage 0: a participant's
/// position before it has computed anything).
fn prev(at: (u64, u8)) -> Option<(u64, u8)> {
    match at {
        (_, 0) | (0, 1) => None,
        (s, 1) => Some((s - 1, 4)),
        (s, k) => Some((s, k - 1)),
    }
}

/// What the others say about `silent`, a node whose heartbeat stopped (its last one
/// may be far behind: a node's zenoh thread that computes sends none). It stands
/// where the others wait for its outputs; `inputs` are its (sender, port) pairs and
/// `outputs` its (port, feedthrough inputs). If every input of that stage has been sent
/// to it, or the outputs awaited need none that has not (it would have sent them on
/// reaching the stage), it was computing (or its process was stopped); else it waited
/// for the rest.
pub fn diagnose_silence(
    silent: &str,
    inputs: &[(String, String)],
    outputs: &[(String, Vec<usize>)],
    heard: &[Heard<'_>],
) -> String {
    let wait_of = |n: &str| heard.iter().find(|h| h.name == n).and_then(|h| h.wait);
    let sent = |sender: &str, port: &str, at: (u64, u8)| {
        wait_of(sender).is_some_and(|w| {
            let p = (w.step, w.stage);
            p > at || (p == at && w.sent.iter().any(|o| o == port))
        })
    };
    let waiting_for_it: Vec<(&Heard<'_>, &WaitState, Vec<&String>)> = heard
        .iter()
        .filter(|h| !h.done && h.name != silent)
        .filter_map(|h| {
            let o = h.wait?;
            let m: Vec<&String> = o
                .missing
                .iter()
                .filter(|m| m.split('/').next() == Some(silent))
                .collect();
            (!m.is_empty()).then_some((h, o, m))
        })
        .collect();
    let own = wait_of(silent).map(|w| (w.step, w.stage));
    // The earliest stage others wait at for its outputs: it has not sent them.
    let at = waiting_for_it
        .iter()
        .map(|(_, o, _)| (o.step, o.stage))
        .min()
        .or(own);
    let Some(at) = at else {
        return String::new();
    };
    let unsent: Vec<usize> = (0..inputs.len())
        .filter(|&i| !sent(&inputs[i].0, &inputs[i].1, at))
        .collect();
    let here: Vec<String> = unsent
        .iter()
        .map(|&i| format!("{}/{}", inputs[i].0, inputs[i].1))
        .collect();
    // The outputs awaited from it whose feedthrough inputs it lacks at `at`.
    let blocked = waiting_for_it
        .iter()
        .flat_map(|(_, _, m)| m.iter())
        .any(|m| {
            let port = m.split_once('/').map_or("", |(_, p)| p);
            outputs
                .iter()
                .find(|(o, _)| o == port)
                .is_some_and(|(_, ft)| ft.iter().any(|i| unsent.contains(i)))
        });
    let state = if here.is_empty() {
        format!(
            "every input of step {} stage {} had been sent to it (computing for ever, or its process is stopped)",
            at.0, at.1
        )
    } else if let Some(before) = prev(at).filter(|_| !blocked) {
        format!(
            "every input of step {} stage {} had been sent to it and it did not send its outputs of step {} stage {} (computing step {} stage {} for ever, or its process is stopped)",
            before.0, before.1, at.0, at.1, before.0, before.1
        )
    } else {
        format!(
            "it was waiting at step {} stage {} for {}",
            at.0,
            at.1,
            here.join(", ")
        )
    };
    let waits: Vec<String> = waiting_for_it
        .iter()
        .map(|(h, o, m)| {
            format!(
                "'{}' waits for {} at step {} stage {}",
                h.name,
                m.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
                o.step,
                o.stage
            )
        })
        .collect();
    if waits.is_empty() {
        format!("; {state}")
    } else {
        format!("; {state}; {}", waits.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ws(node: &str, step: u64, stage: u8, computing_ns: u64, missing: &[&str]) -> WaitState {
        WaitState {
            node: node.into(),
            step,
            stage,
            computing_ns,
            missing: missing.iter().map(|s| s.to_string()).collect(),
            sent: Vec::new(),
            hang_timeout_ns: 0,
        }
    }

    /// A heard participant that is not done, with its wait state.
    fn running<'a>(name: &'a str, wait: &'a WaitState) -> Heard<'a> {
        Heard {
            name,
            wait: Some(wait),
            done: false,
        }
    }

    #[test]
    fn a_computing_node_is_blamed_first() {
        let a = ws("mass_a", 7, 2, 1_600_000_000, &[]);
        let c = ws("coupling", 7, 3, 0, &["mass_a/state"]);
        let h = [running("mass_a", &a), running("coupling", &c)];
        let d = diagnose_stall(&h, 1.5);
        assert!(
            d.starts_with("node 'mass_a' hung computing step 7 stage 2"),
            "{d}"
        );
    }

    #[test]
    fn a_lost_message_names_input_and_sender() {
        // coupling moved on to stage 3: its stage-2 force was sent, mass_a never got it.
        let a = ws("mass_a", 7, 2, 0, &["coupling/force_on_a"]);
        let c = ws("coupling", 7, 3, 0, &["mass_a/state"]);
        let h = [running("mass_a", &a), running("coupling", &c)];
        let d = diagnose_stall(&h, 1.5);
        assert!(
            d.contains("'mass_a' waits at step 7 stage 2 for input coupling/force_on_a, which 'coupling' has sent"),
            "{d}"
        );
    }

    #[test]
    fn a_node_silent_before_its_first_stage_names_no_stage_before_it() {
        // The only heartbeats of aero and rigid (one process) came before they computed
        // anything (step 0, stage 0); the pilot ran ahead. The stage before 0 is none
        // (it wrapped round to "every input of step 0 stage 255 had been sent").
        let a = ws("aero", 0, 0, 0, &[]);
        let r = ws("rigid", 0, 0, 0, &[]);
        let p = ws("pilot", 2049, 1, 0, &[]);
        let h = [
            running("aero", &a),
            running("rigid", &r),
            running("pilot", &p),
        ];
        let inputs = [
            ("rigid".to_owned(), "state".to_owned()),
            ("pilot".to_owned(), "commands".to_owned()),
        ];
        let outputs = [("loads".to_owned(), vec![0])];
        let d = diagnose_silence("aero", &inputs, &outputs, &h);
        assert!(!d.contains("255"), "{d}");
        assert!(
            d.contains("it was waiting at step 0 stage 0 for rigid/state"),
            "{d}"
        );
    }

    #[test]
    fn a_silent_node_holding_its_inputs_is_said_computing() {
        // mass_a's last heartbeat is old (step 127); coupling, past step 300 stage 1,
        // waits for its state of stage 2: mass_a had its force of stage 1.
        let a = ws("mass_a", 127, 4, 0, &["coupling/force_on_a"]);
        let c = ws("coupling", 300, 2, 0, &["mass_a/state"]);
        let h = [running("mass_a", &a), running("coupling", &c)];
        let inputs = [("coupling".to_owned(), "force_on_a".to_owned())];
        let outputs = [("state".to_owned(), vec![])];
        let d = diagnose_silence("mass_a", &inputs, &outputs, &h);
        assert!(d.contains("computing step 300 stage 1 for ever"), "{d}");
        assert!(
            d.contains("every input of step 300 stage 1 had been sent to it"),
            "{d}"
        );
        assert!(
            d.contains("'coupling' waits for mass_a/state at step 300 stage 2"),
            "{d}"
        );
        // A feedthrough node stopped at a stage whose inputs have all been sent.
        let mut a2 = ws("mass_a", 300, 2, 0, &[]);
        a2.sent = vec!["state".into()];
        let c2 = ws("coupling", 300, 2, 0, &[]);
        let b2 = ws("mass_b", 300, 2, 0, &["coupling/force_on_b"]);
        let h2 = [
            running("mass_a", &a2),
            running("mass_b", &b2),
            running("coupling", &c2),
        ];
        let mut b2s = b2.clone();
        b2s.sent = vec!["state".into()];
        let h3 = [h2[0].clone(), running("mass_b", &b2s), h2[2].clone()];
        let inputs = [
            ("mass_a".to_owned(), "state".to_owned()),
            ("mass_b".to_owned(), "state".to_owned()),
        ];
        let outputs = [
            ("force_on_a".to_owned(), vec![0, 1]),
            ("force_on_b".to_owned(), vec![0, 1]),
        ];
        let d3 = diagnose_silence("coupling", &inputs, &outputs, &h3);
        assert!(
            d3.contains("every input of step 300 stage 2 had been sent to it"),
            "{d3}"
        );
        // mass_b has not sent its state of that stage: coupling was waiting for it.
        let d2 = diagnose_silence("coupling", &inputs, &outputs, &h2);
        assert!(
            d2.contains("it was waiting at step 300 stage 2 for mass_b/state"),
            "{d2}"
        );
    }
}
