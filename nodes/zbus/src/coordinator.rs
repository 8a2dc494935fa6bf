//! The coordinator: waits for every participant, starts the run, paces it, watches for
//! death and hangs, and ends it. It does not sit in the data exchange.

use crate::session::{decode_for_run, Endpoint, Event, ZenohArgs, COORDINATOR, RECORDER};
use crate::watch::{diagnose_silence, diagnose_stall, Heard};
use anyhow::{anyhow, Result};
use lockstep::Scenario;
use msgs::{
    encode, key, Control, Envelope, HopFigures, NodePhase, Payload, Status, Topic, WaitState,
};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The process a node runs in: its group's nodes joined by `+`, or its own name.
pub fn process_label(groups: &[Vec<String>], node: &str) -> String {
    groups
        .iter()
        .find(|g| g.iter().any(|n| n == node))
        .map_or_else(|| node.to_owned(), |g| g.join("+"))
}

/// A `--colocate` value (`a,b,c`) as node names, blanks dropped.
pub fn split_nodes(group: &str) -> Vec<String> {
    group
        .split(',')
        .map(str::trim)
        .filter(|n| !n.is_empty())
        .map(str::to_owned)
        .collect()
}

/// The processes of a run with `groups` co-located, in scenario order, once each.
pub fn processes_of(s: &Scenario, groups: &[Vec<String>]) -> Vec<String> {
    let mut procs: Vec<String> = Vec::new();
    for n in &s.nodes {
        let p = process_label(groups, &n.config.name);
        if !procs.contains(&p) {
            procs.push(p);
        }
    }
    procs
}

/// What the summary of a grouped run says about its processes: the wires that cross
/// them and the critical path that remains.
pub fn describe_processes(s: &Scenario, groups: &[Vec<String>]) -> String {
    let cp = s.critical_path(&|n| process_label(groups, n));
    let procs = processes_of(s, groups);
    let wires: Vec<String> = cp
        .crossing
        .iter()
        .map(|(src, dst)| format!("{src} -> {dst}"))
        .collect();
    format!(
        "processes: {} ({}); wires across processes: {}; critical path {} hops/stage, {} per step{}\n",
        procs.len(),
        procs.join(", "),
        if wires.is_empty() { "none".to_owned() } else { wires.join(", ") },
        cp.hops_per_stage,
        4 * cp.hops_per_stage,
        if cp.hops_per_stage > 0 {
            format!(" ({})", cp.chain.join(" -> "))
        } else {
            String::new()
        }
    )
}

/// How the coordinator runs a scenario.
#[derive(Debug, Clone)]
pub struct CoordinatorOptions {
    /// `Some(x)`: pace at x times real time; `None`: as fast as possible.
    pub realtime: Option<f64>,
    /// How long to wait for every participant to join before giving up.
    pub join_timeout: Duration,
    /// A participant whose heartbeat is silent this long is taken as hung.
    pub hang_timeout: Duration,
    /// Whether a recorder takes part (and must be waited for).
    pub recorder: bool,
    /// Nodes that run together in one process (for the summary's critical path).
    pub colocate: Vec<Vec<String>>,
}

impl Default for CoordinatorOptions {
    fn default() -> Self {
        Self {
            realtime: None,
            join_timeout: Duration::from_secs(60),
            hang_timeout: Duration::from_millis(1500),
            recorder: true,
            colocate: Vec::new(),
        }
    }
}

/// One participant's figures at the end of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NodeFigures {
    pub name: String,
    pub compute: Duration,
    pub wait: Duration,
}

/// What a completed run did (`asesim-clock --summary-json` writes it as JSON).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSummary {
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall: Duration,
    pub nodes: Vec<NodeFigures>,
    pub hops_per_stage: usize,
    /// Each process's figures (`HopFigures`), where it sent them: the recorder's and
    /// one per node process (a co-located group's under its nodes joined by `+`).
    pub processes: Vec<HopFigures>,
    /// The processes, the wires that cross them and the critical path
    /// ([`describe_processes`]); empty for an in-process run.
    pub layout: String,
}

impl RunSummary {
    /// Simulated seconds per wall-clock second.
    pub fn realtime_multiple(&self) -> f64 {
        self.sim_time_s / self.wall.as_secs_f64().max(1e-12)
    }

    /// The summary table launch.sh prints.
    pub fn render(&self) -> String {
        let mut s = format!(
            "steps {}  simulated {:.3} s  wall {:.3} s  {:.2}x real time  ({:.1} us/step, critical path {} hops/step)\n",
            self.steps,
            self.sim_time_s,
            self.wall.as_secs_f64(),
            self.realtime_multiple(),
            self.wall.as_secs_f64() * 1e6 / self.steps.max(1) as f64,
            4 * self.hops_per_stage
        );
        s.push_str(&self.layout);
        if self.nodes.is_empty() {
            return s;
        }
        s.push_str(&format!(
            "{:<16} {:>10} {:>10}\n",
            "node", "computing", "waiting"
        ));
        let wall = self.wall.as_secs_f64().max(1e-12);
        for n in &self.nodes {
            s.push_str(&format!(
                "{:<16} {:>9.1}% {:>9.1}%\n",
                n.name,
                100.0 * n.compute.as_secs_f64() / wall,
                100.0 * n.wait.as_secs_f64() / wall
            ));
        }
        s
    }
}

struct Seen {
    status: Option<Status>,
    /// The figures of the process this participant is the first node of.
    hop: Option<HopFigures>,
    /// What it holds and waits for (its last [`WaitState`]).
    wait: Option<WaitState>,
    last_heard: Option<Instant>,
    alive: bool,
    /// Its liveliness token was there and went away.
    dropped: bool,
}

/// Runs the coordinator of `scenario` as run `run_id`.
pub fn run_coordinator(
    scenario: &Scenario,
    run_id: &str,
    z: &ZenohArgs,
    opts: &CoordinatorOptions,
) -> Result<RunSummary> {
    let mut ep = Endpoint::open(z, run_id, COORDINATOR)?;
    ep.subscribe_status()?;
    ep.watch_alive(None)?;
    let ctl = ep.publisher(&key(run_id, Topic::Control))?;
    ep.declare_alive()?;
    // The coordinator's own heartbeat, with its hang timeout: nodes and the recorder
    // give up on a coordinator silent that long (stopped, or gone with its link kept).
    if let Some(id) = ep.identity(0) {
        id.set_hang_timeout(opts.hang_timeout);
    }
    ep.start_heartbeat()?;
    let mut names: Vec<String> = scenario
        .nodes
        .iter()
        .map(|n| n.config.name.clone())
        .collect();
    if opts.recorder {
        names.push(RECORDER.to_owned());
    }
    let mut seen: BTreeMap<String, Seen> = names
        .iter()
        .map(|n| {
            (
                n.clone(),
                Seen {
                    status: None,
                    hop: None,
                    wait: None,
                    last_heard: None,
                    alive: false,
                    dropped: false,
                },
            )
        })
        .collect();
    let send = |c: Control| -> Result<()> {
        ctl.put(&encode(&Envelope::new(run_id, 0, 0, Payload::Control(c))))
            .map_err(|e| anyhow!("coordinator: publish command: {e}"))
    };
    let mut result = coordinate(&mut ep, scenario, opts, &mut seen, &send);
    match &result {
        Ok(_) => {
            // End, repeated every 20 ms until every participant has gone (its liveliness
            // token dropped), for at most 3 sends as before: a run no longer waits out
            // the 60 ms of three blind sends when all leave at the first.
            let t_end = Instant::now();
            let mut sent = 0;
            loop {
                if t_end.elapsed() >= Duration::from_millis(20 * sent) {
                    if sent == 3 {
                        break;
                    }
                    send(Control::End)?;
                    sent += 1;
                }
                let _ = pump(&mut ep, &mut seen, Duration::from_millis(5));
                if seen.values().all(|s| !s.alive) {
                    break;
                }
            }
        }
        Err(e) => {
            let reason = format!("{e:#}");
            // Said at once; the error returned below adds where the run stopped and
            // what the file holds, once the others have stopped.
            eprintln!("asesim clock: aborting the run: {reason}");
            for _ in 0..3 {
                let _ = send(Control::Abort {
                    reason: reason.clone(),
                });
                std::thread::sleep(Duration::from_millis(20));
            }
            // Let the nodes stop (each sends its final status as it does) and the
            // recorder finalize its file before we go; not for one that does not
            // answer (dead, stopped or hung: it will not).
            let live: Vec<String> = seen
                .iter()
                .filter(|(_, s)| answers(s))
                .map(|(n, _)| n.clone())
                .collect();
            let deadline = Instant::now() + Duration::from_secs(3);
            while Instant::now() < deadline {
                let _ = pump(&mut ep, &mut seen, Duration::from_millis(20));
                let settled = live.iter().filter_map(|n| seen.get(n)).all(|s| {
                    !answers(s)
                        || s.status.as_ref().is_some_and(|st| {
                            matches!(st.phase, NodePhase::Done | NodePhase::Failed)
                        })
                });
                if settled {
                    break;
                }
            }
            // The report against the file: where the run stopped, what the file has.
            let at = stopped_at(&seen, &live).map_or_else(String::new, |(step, stage)| {
                format!("run stopped at step {step} stage {stage}: ")
            });
            let kept = seen
                .get(RECORDER)
                .and_then(|s| s.status.as_ref())
                .filter(|st| matches!(st.phase, NodePhase::Done | NodePhase::Failed))
                .map_or_else(String::new, |st| {
                    format!("; the recording holds {} complete steps", st.step)
                });
            result = Err(anyhow!("{at}{reason}{kept}"));
        }
    }
    ep.close();
    if result.is_err() {
        // No graceful close after a failure (see `run_nodes`): it could wait out TCP's
        // 10 s linger on a link to a stopped process.
        std::mem::forget(ep);
    }
    result
}

fn pump(ep: &mut Endpoint, seen: &mut BTreeMap<String, Seen>, timeout: Duration) -> Result<()> {
    let run = ep.run_id.clone();
    let mut ev = ep.next(timeout)?;
    while let Some(e) = ev {
        match e {
            Event::Status(bytes) => {
                // A malformed heartbeat is a stranger's or a broken node's: ignore it
                // rather than let it stop the run; hangs are caught by silence.
                match decode_for_run(&run, &bytes, "heartbeat").map(|e| e.payload) {
                    Ok(Payload::Status(st)) => {
                        if let Some(s) = seen.get_mut(&st.node) {
                            s.last_heard = Some(Instant::now());
                            s.status = Some(st);
                        }
                    }
                    Ok(Payload::WaitState(w)) => {
                        if let Some(s) = seen.get_mut(&w.node) {
                            s.wait = Some(w);
                        }
                    }
                    Ok(Payload::HopFigures(f)) => {
                        let first = f.node.split('+').next().unwrap_or_default().to_owned();
                        if let Some(s) = seen.get_mut(&first) {
                            s.hop = Some(f);
                        }
                    }
                    _ => {}
                }
            }
            Event::Alive { name, present } => {
                if let Some(s) = seen.get_mut(&name) {
                    s.dropped |= s.alive && !present;
                    s.alive = present;
                    if present {
                        s.last_heard.get_or_insert_with(Instant::now);
                    }
                }
            }
            Event::Data { .. }
            | Event::Delivery { .. }
            | Event::Control(_)
            | Event::Hello(_)
            | Event::Batching(_)
            | Event::Records { .. }
            | Event::Wake => {}
        }
        ev = ep.rx.try_recv().ok();
    }
    Ok(())
}

/// Each node's computing and waiting time, from its last heartbeat.
fn figures(seen: &BTreeMap<String, Seen>) -> Vec<NodeFigures> {
    seen.iter()
        .filter(|(n, _)| !n.starts_with('_'))
        .map(|(n, s)| {
            let st = s.status.as_ref();
            NodeFigures {
                name: n.clone(),
                compute: Duration::from_nanos(st.map_or(0, |x| x.compute_ns)),
                wait: Duration::from_nanos(st.map_or(0, |x| x.wait_ns)),
            }
        })
        .collect()
}

fn hops(scenario: &Scenario, opts: &CoordinatorOptions) -> usize {
    scenario
        .critical_path(&|n| process_label(&opts.colocate, n))
        .hops_per_stage
}

/// The processes' figures, in participant order.
fn processes(seen: &BTreeMap<String, Seen>) -> Vec<HopFigures> {
    seen.values().filter_map(|s| s.hop.clone()).collect()
}

fn phase(s: &Seen) -> Option<NodePhase> {
    s.status.as_ref().map(|st| st.phase)
}

/// Whether participant `s` answers: its token is there and its heartbeat is fresh
/// (three periods).
fn answers(s: &Seen) -> bool {
    s.alive
        && s.last_heard
            .is_some_and(|h| h.elapsed() <= 3 * crate::session::HEARTBEAT)
}

/// The step and stage the run stopped at, once the nodes `live` (those that answered
/// at the abort) have stopped: the earliest of their final positions (each sends its
/// status as it stops; the dead or hung node sent nothing past it). Every step
/// before it is complete.
fn stopped_at(seen: &BTreeMap<String, Seen>, live: &[String]) -> Option<(u64, u8)> {
    live.iter()
        .filter(|n| !n.starts_with('_'))
        .filter_map(|n| seen.get(n)?.status.as_ref().map(|st| (st.step, st.stage)))
        .min()
}

/// The error for participant `n`, whose heartbeat stopped: where the run stands and
/// what the others say about it.
fn silent(
    scenario: &Scenario,
    seen: &BTreeMap<String, Seen>,
    n: &str,
    now: Instant,
) -> anyhow::Error {
    let quiet = seen
        .get(n)
        .and_then(|s| s.last_heard)
        .map_or(0.0, |h| now.duration_since(h).as_secs_f64());
    let heard: Vec<Heard<'_>> = seen
        .iter()
        .filter(|(m, _)| !m.starts_with('_'))
        .map(|(m, s)| Heard {
            name: m,
            wait: s.wait.as_ref(),
            done: phase(s) == Some(NodePhase::Done),
        })
        .collect();
    let info = scenario.node(n);
    let inputs: Vec<(String, String)> = info.map_or_else(Vec::new, |i| {
        i.sources
            .iter()
            .map(|s| (s.node.clone(), s.port.clone()))
            .collect()
    });
    let outputs: Vec<(String, Vec<usize>)> = info.map_or_else(Vec::new, |i| {
        i.outputs
            .iter()
            .map(|o| (o.name.clone(), o.feedthrough.clone()))
            .collect()
    });
    anyhow!(
        "node '{n}' stopped answering: no heartbeat for {quiet:.1} s{}",
        diagnose_silence(n, &inputs, &outputs, &heard)
    )
}

fn coordinate(
    ep: &mut Endpoint,
    scenario: &Scenario,
    opts: &CoordinatorOptions,
    seen: &mut BTreeMap<String, Seen>,
    send: &dyn Fn(Control) -> Result<()>,
) -> Result<RunSummary> {
    let last_step = scenario.last_step;
    let dt = scenario.run().dt_s;
    // Join: every participant present and hearing every node it reads from.
    let t_join = Instant::now();
    loop {
        if ep.signalled.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(anyhow!(
                "coordinator stopped by a signal while nodes were joining"
            ));
        }
        pump(ep, seen, Duration::from_millis(20))?;
        if let Some((n, s)) = seen
            .iter()
            .find(|(_, s)| phase(s) == Some(NodePhase::Failed))
        {
            return Err(anyhow!(
                "node '{n}' failed while joining: {}",
                s.status
                    .as_ref()
                    .and_then(|x| x.error.clone())
                    .unwrap_or_default()
            ));
        }
        // One that was there and went (its token dropped, or silent for the hang
        // timeout) will not come back: waiting for the join timeout would only hide it.
        // A heartbeat may arrive before the token it follows (they travel apart): a
        // token not seen yet is not a dropped one.
        let now = Instant::now();
        if let Some((n, s)) = seen.iter().find(|(_, s)| {
            s.dropped
                || s.last_heard
                    .is_some_and(|h| now.duration_since(h) > opts.hang_timeout)
        }) {
            return Err(anyhow!(
                "node '{n}' {} while nodes were joining",
                if s.dropped {
                    "died"
                } else {
                    "stopped answering"
                }
            ));
        }
        if seen
            .values()
            .all(|s| s.alive && phase(s) == Some(NodePhase::Ready))
        {
            break;
        }
        if t_join.elapsed() > opts.join_timeout {
            let missing: Vec<String> = seen
                .iter()
                .filter(|(_, s)| !(s.alive && phase(s) == Some(NodePhase::Ready)))
                .map(|(n, s)| match phase(s) {
                    None => format!("{n} (never seen)"),
                    Some(p) => format!("{n} ({p:?}: not yet hearing every node it reads from)"),
                })
                .collect();
            return Err(anyhow!(
                "not every node joined within {:.0} s: {}",
                opts.join_timeout.as_secs_f64(),
                missing.join(", ")
            ));
        }
    }

    // Start, repeated until every participant says it runs.
    let t0 = Instant::now();
    // With [run.stop_on_divergence] the recorder watches for divergence: no node may
    // run further than `lookahead` steps past what the recorder has recorded (its
    // heartbeat's step), so that a stop comes soon after the step it is decided at.
    let stop = scenario
        .run()
        .stop_on_divergence
        .as_ref()
        .filter(|_| opts.recorder);
    // Every run: no node may run further than `lookahead` steps past what the recorder
    // holds (or, without one, past the slowest node), so that a node without inputs (a
    // pilot, a gust source) cannot compute the whole run ahead into its readers' early
    // inputs and the recorder's pending steps (`recorder::MAX_PENDING_SLOTS`, which it
    // refuses beyond). Half of that bound, in steps of the slots it records.
    let slots_per_step = if scenario.file.record.stages { 4 } else { 1 };
    let runahead = (recorder::MAX_PENDING_SLOTS / 2 / slots_per_step) as u64;
    let lookahead = stop.map_or(runahead, |d| {
        ((d.window_s / dt).round() as u64).clamp(200, runahead)
    });
    let with_recorder = opts.recorder;
    let recorded = |seen: &BTreeMap<String, Seen>| -> u64 {
        if with_recorder {
            seen.get(RECORDER)
                .and_then(|s| s.status.as_ref())
                .map_or(0, |st| st.step)
        } else {
            seen.iter()
                .filter(|(n, _)| !n.starts_with('_'))
                .map(|(_, s)| s.status.as_ref().map_or(0, |st| st.step))
                .min()
                .unwrap_or(0)
        }
    };
    let granted = |now: Instant, recorded: u64| -> u64 {
        let paced = match opts.realtime {
            None => last_step,
            Some(x) => {
                let k = (now.duration_since(t0).as_secs_f64() * x / dt).floor();
                (k as u64).min(last_step)
            }
        };
        paced.min(recorded.saturating_add(lookahead))
    };
    let mut last_grant = granted(Instant::now(), recorded(seen));
    send(Control::Start {
        last_step,
        granted_step: last_grant,
    })?;
    let mut last_start = Instant::now();
    let mut all_running = false;
    let mut last_fp = Vec::new();
    let mut last_progress = Instant::now();
    let progress = crate::progress::RunProgress::new(last_step, dt);
    loop {
        let slowest = seen
            .iter()
            .filter(|(n, _)| !n.starts_with('_'))
            .map(|(_, s)| s.status.as_ref().map_or(0, |st| st.step))
            .min()
            .unwrap_or(0);
        progress.set(slowest);
        pump(
            ep,
            seen,
            Duration::from_millis(if opts.realtime.is_some() { 2 } else { 20 }),
        )?;
        let now = Instant::now();
        if ep.signalled.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(anyhow!("run stopped by a signal (Ctrl-C)"));
        }
        if !all_running {
            all_running = seen
                .values()
                .all(|s| matches!(phase(s), Some(NodePhase::Running | NodePhase::Done)));
            if !all_running && now.duration_since(last_start) > Duration::from_millis(100) {
                send(Control::Start {
                    last_step,
                    granted_step: last_grant,
                })?;
                last_start = now;
            }
        }
        let g = granted(now, recorded(seen));
        if g > last_grant {
            send(Control::Grant { up_to_step: g })?;
            last_grant = g;
        }
        // The recorder done before the last step: it found the run diverging and has
        // closed its file there; end the run (cleanly: the nodes of such a scenario
        // accept an early end).
        if stop.is_some() {
            if let Some(st) = seen.get(RECORDER).and_then(|s| s.status.as_ref()) {
                if st.phase == NodePhase::Done && st.step <= last_step {
                    progress.finish();
                    eprintln!(
                        "asesim clock: run stopped early after {} recorded steps: {}",
                        st.step,
                        st.error.clone().unwrap_or_else(|| "diverged".into())
                    );
                    let steps = st.step.saturating_sub(1);
                    return Ok(RunSummary {
                        steps,
                        sim_time_s: steps as f64 * dt,
                        wall: t0.elapsed(),
                        nodes: figures(seen),
                        hops_per_stage: hops(scenario, opts),
                        processes: processes(seen),
                        layout: describe_processes(scenario, &opts.colocate),
                    });
                }
            }
        }
        let mut died = None;
        for (n, s) in seen.iter() {
            let st = s.status.as_ref();
            if let Some(st) = st.filter(|st| st.phase == NodePhase::Failed) {
                return Err(anyhow!(
                    "node '{n}' failed at step {}: {}",
                    st.step,
                    st.error.clone().unwrap_or_default()
                ));
            }
            let done = st.is_some_and(|st| st.phase == NodePhase::Done);
            if !s.alive && !done {
                died = Some(n.clone());
                break;
            }
            if let Some(h) = s.last_heard {
                if now.duration_since(h) > opts.hang_timeout && !done {
                    return Err(silent(scenario, seen, n, now));
                }
            }
        }
        if let Some(n) = died {
            return Err(anyhow!(
                "node '{n}' died (its liveliness token was dropped: the process exited or its link is gone)"
            ));
        }
        // Progress: a change of any participant's step, stage or phase. The run is
        // stalled when none came for the hang timeout while some unfinished node may
        // go on (the grant allows it); every heartbeat fresh (a silent one is caught
        // above) means a node computes for ever or a message never came.
        let fp: Vec<(u64, u8, Option<NodePhase>)> = seen
            .values()
            .map(|s| {
                s.status
                    .as_ref()
                    .map_or((0, 0, None), |st| (st.step, st.stage, Some(st.phase)))
            })
            .collect();
        if fp != last_fp {
            last_fp = fp;
            last_progress = now;
        } else if all_running && now.duration_since(last_progress) > opts.hang_timeout {
            let may_go_on = seen
                .iter()
                .filter(|(n, _)| !n.starts_with('_'))
                .any(|(_, s)| {
                    s.status
                        .as_ref()
                        .is_some_and(|st| st.phase != NodePhase::Done && st.step <= last_grant)
                });
            if may_go_on {
                let stalled = now.duration_since(last_progress).as_secs_f64();
                // A node silent for 3 heartbeats is the one (its zenoh thread computes
                // or its process is stopped); its silence would be caught soon anyway.
                let quiet = seen.iter().find(|(_, s)| {
                    s.last_heard
                        .is_some_and(|h| now.duration_since(h) > 3 * crate::session::HEARTBEAT)
                        && phase(s) != Some(NodePhase::Done)
                });
                if let Some((n, _)) = quiet {
                    return Err(silent(scenario, seen, n, now));
                }
                let heard: Vec<Heard<'_>> = seen
                    .iter()
                    .filter(|(n, _)| !n.starts_with('_'))
                    .map(|(n, s)| Heard {
                        name: n,
                        wait: s.wait.as_ref(),
                        done: phase(s) == Some(NodePhase::Done),
                    })
                    .collect();
                return Err(anyhow!("{}", diagnose_stall(&heard, stalled)));
            }
        }
        if seen.values().all(|s| phase(s) == Some(NodePhase::Done)) {
            progress.finish();
            let wall = t0.elapsed();
            return Ok(RunSummary {
                steps: last_step,
                sim_time_s: last_step as f64 * dt,
                wall,
                nodes: figures(seen),
                hops_per_stage: hops(scenario, opts),
                processes: processes(seen),
                layout: describe_processes(scenario, &opts.colocate),
            });
        }
    }
}
