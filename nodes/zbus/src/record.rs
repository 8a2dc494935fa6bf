//! The recorder over zenoh: every data key of a run into one MCAP file, finalized on
//! every way the run ends.

use crate::session::{
    decode_control, decode_for_run, Endpoint, Event, Hello, ZenohArgs, COORDINATOR, RECORDER,
};
use anyhow::{anyhow, bail, Result};
use lockstep::Scenario;
use msgs::{Control, HopFigures, NodePhase};
use recorder::{Ending, Recorder, RunMeta};
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Records run `run_id` of `scenario` into `out`. On success every step is in the
/// file; on any failure the file is still finalized with what arrived, and the error
/// says why the run ended.
pub fn run_recorder(
    scenario: &Scenario,
    run_id: &str,
    out: &Path,
    meta: &RunMeta,
    foxglove: bool,
    z: &ZenohArgs,
) -> Result<()> {
    run_recorder_with(scenario, run_id, out, meta, foxglove, z, None)
}

/// As [`run_recorder`], also serving the run live to Foxglove (`--live`, see
/// [`recorder::live`]): with [`recorder::live::LiveOptions::wait_for_viewer`] the
/// recorder joins the run (so the run starts) once a viewer has subscribed.
pub fn run_recorder_with(
    scenario: &Scenario,
    run_id: &str,
    out: &Path,
    meta: &RunMeta,
    foxglove: bool,
    z: &ZenohArgs,
    live: Option<&recorder::live::LiveOptions>,
) -> Result<()> {
    let fox = recorder::foxglove::FoxgloveOptions::default();
    let mut rec = Recorder::create_with_live(out, scenario, meta, foxglove.then_some(&fox), live)?;
    if let Some(v) = rec.live() {
        eprintln!("{}", recorder::live::announce(v));
        if v.wait {
            eprintln!("live view: waiting for a viewer to subscribe before joining the run");
            rec.wait_for_viewer(&|| false);
        }
    }
    let mut ep = Endpoint::open(z, run_id, RECORDER)?;
    // Stage 1 only (the step boundaries it records) unless the scenario records every
    // stage: zenoh then never delivers it stages 2-4.
    let channels: Vec<(String, String)> = scenario
        .nodes
        .iter()
        .flat_map(|n| {
            n.outputs
                .iter()
                .map(|o| (n.config.name.clone(), o.name.clone()))
        })
        .collect();
    ep.subscribe_recorded_data(&channels, scenario.file.record.stages)?;
    ep.subscribe_control()?;
    // Every participant's token: the coordinator's (the run is over when it goes) and
    // the nodes' (a node lost mid-run goes into the log).
    ep.watch_alive(None)?;
    let mut watch = crate::watch::CoordinatorWatch::subscribe(&mut ep)?;
    let nodes: BTreeSet<String> = scenario
        .nodes
        .iter()
        .map(|n| n.config.name.clone())
        .collect();
    let mut hello = Hello::new(&ep, nodes)?;
    ep.declare_alive()?;
    ep.start_heartbeat()?;

    let mut counts = HopFigures {
        node: RECORDER.to_owned(),
        deliveries: 0,
        unused_deliveries: 0,
        publications: 0,
        running_ns: 0,
        compute_ns: 0,
        publish_ns: 0,
        transit_ns: 0,
        timed_deliveries: 0,
    };
    let result = serve(
        &mut ep,
        &mut rec,
        &mut hello,
        run_id,
        scenario,
        &mut counts,
        &mut watch,
    );
    let ending = match &result {
        Ok(()) => Ending::Complete,
        Err(e) => Ending::Aborted(format!("{e:#}")),
    };
    let fin = rec.finish(ending);
    if let Some(v) = rec.live() {
        eprintln!("{}", v.summary());
    }
    let diverged = rec.diverged().map(|v| v.text.clone());
    ep.set_status(|s| {
        s.step = rec.complete_steps();
        match (&result, &fin) {
            (Ok(()), Ok(())) => {
                s.phase = NodePhase::Done;
                // Done before the last step: the run diverged; the coordinator ends it
                // and says why (this text).
                s.error = diverged.clone();
            }
            (Err(e), _) => {
                s.phase = NodePhase::Failed;
                s.error = Some(format!("{e:#}"));
            }
            (_, Err(e)) => {
                s.phase = NodePhase::Failed;
                s.error = Some(e.to_string());
            }
        }
    });
    if let Some(id) = ep.identity(0) {
        let _ = id.publish_payload(msgs::Payload::HopFigures(counts));
    }
    let _ = ep.publish_status_now();
    if result.is_ok() && fin.is_ok() {
        // Done: stay until the coordinator ends the run, so it hears we are done.
        wait_for_end(&mut ep);
    } else {
        std::thread::sleep(Duration::from_millis(100));
    }
    ep.close();
    if result.is_err() {
        // No graceful close after a failure (see `run_nodes`): it could wait out TCP's
        // 10 s linger on a link to a stopped process.
        std::mem::forget(ep);
    }
    fin?;
    result
}

fn wait_for_end(ep: &mut Endpoint) {
    let run = ep.run_id.clone();
    for _ in 0..100 {
        let _ = ep.publish_status_now();
        match ep.next(Duration::from_millis(50)) {
            Ok(Some(Event::Control(b))) => {
                if matches!(
                    decode_control(&run, &b),
                    Ok(Control::End | Control::Abort { .. })
                ) {
                    return;
                }
            }
            Ok(Some(Event::Alive {
                name,
                present: false,
            })) if name == COORDINATOR => return,
            Err(_) => return,
            _ => {}
        }
        if ep.signalled.load(Ordering::Relaxed) {
            return;
        }
    }
}

/// The recording is complete: the run's figures and the leave events.
fn finish(rec: &mut Recorder, scenario: &Scenario, counts: &mut HopFigures, t0: Option<Instant>) {
    if let Some(t0) = t0 {
        counts.running_ns = t0.elapsed().as_nanos() as u64;
    }
    rec.log_leaves(scenario);
}

/// Records every item of `node`'s record batch (envelope bytes `bytes`), each checked
/// as the same message on its data key would be.
fn record_batch(rec: &mut Recorder, run: &str, node: &str, bytes: &[u8]) -> Result<()> {
    let what = format!("record batch of {node}");
    let env = decode_for_run(run, bytes, &what)?;
    let msgs::Payload::RecordBatch(batch) = env.payload else {
        bail!(
            "{what}: a {} payload, not a RecordBatch",
            env.payload.kind().name()
        );
    };
    for (port, item) in batch.decoded(run) {
        let Some(ch) = rec.channel(node, port) else {
            bail!("{what}: no recorded output '{port}' of node '{node}'");
        };
        let m = item.map_err(|e| anyhow!("{what}: its message of {node}/{port}: {e}"))?;
        rec.record(ch, m.step, m.stage, &m.payload)?;
    }
    Ok(())
}

fn serve(
    ep: &mut Endpoint,
    rec: &mut Recorder,
    hello: &mut Hello,
    run: &str,
    scenario: &Scenario,
    counts: &mut HopFigures,
    watch: &mut crate::watch::CoordinatorWatch,
) -> Result<()> {
    let mut started = false;
    let mut abort: Option<(String, Instant)> = None;
    let mut t_start: Option<Instant> = None;
    let mut coordinator_seen = false;
    // The nodes whose hello says they send record batches.
    let mut batching: BTreeSet<String> = BTreeSet::new();
    loop {
        if ep.signalled.load(Ordering::Relaxed) {
            bail!("recorder stopped by a signal");
        }
        // Its callbacks run on zenoh's own threads: its work never delays them.
        watch.check(false)?;
        // Aborted: what the nodes sent before they stopped may still be on its way
        // (the abort came by another link); take it in for a moment, then stop.
        if let Some((reason, t)) = &abort {
            if t.elapsed() > Duration::from_millis(150) {
                bail!("run aborted: {reason}");
            }
        }
        if !started {
            hello.tick(ep)?;
            if hello.complete() && ep.status().phase == NodePhase::Joining {
                // Logged now, before the coordinator can hear that we are ready: no
                // step can have been computed yet, so the events go out with step 0
                // on every run (at Start, some of step 0 may already be recorded).
                rec.log_joins(scenario);
                ep.set_status(|s| s.phase = NodePhase::Ready);
                ep.publish_status_now()?;
            }
        }
        let mut ev = ep.next(Duration::from_millis(20))?;
        while let Some(e) = ev {
            match e {
                Event::Hello(node) => hello.heard_from(&node),
                Event::Batching(node) => {
                    // Its hello says it sends record batches: zenoh need no longer send
                    // us its data keys (what comes before the undeclaration is ignored).
                    if scenario.node(&node).is_some() && batching.insert(node.clone()) {
                        ep.unsubscribe_recorded(&node);
                    }
                }
                Event::Data { node, port, bytes } => {
                    if batching.contains(&node) {
                        counts.unused_deliveries += 1;
                    } else if let Some(ch) = rec.channel(&node, &port) {
                        let t = Instant::now();
                        let env =
                            decode_for_run(run, &bytes, &format!("message on {node}/{port}"))?;
                        if env.stage == 1 || scenario.file.record.stages {
                            counts.deliveries += 1;
                        } else {
                            counts.unused_deliveries += 1;
                        }
                        rec.record(ch, env.step, env.stage, &env.payload)?;
                        counts.compute_ns += t.elapsed().as_nanos() as u64;
                        if rec.is_complete() {
                            finish(rec, scenario, counts, t_start);
                            return Ok(());
                        }
                    }
                }
                Event::Records { node, bytes } => {
                    if !batching.contains(&node) {
                        bail!(
                            "record batch of '{node}', which did not say in its hello that it \
                             sends them (its data keys are recorded)"
                        );
                    }
                    let t = Instant::now();
                    counts.deliveries += 1;
                    record_batch(rec, run, &node, &bytes)?;
                    counts.compute_ns += t.elapsed().as_nanos() as u64;
                    if rec.is_complete() {
                        finish(rec, scenario, counts, t_start);
                        return Ok(());
                    }
                }
                Event::Control(bytes) => match decode_control(run, &bytes)? {
                    Control::Start { .. } => {
                        if !started && hello.complete() {
                            started = true;
                            t_start = Some(Instant::now());
                            ep.set_status(|s| s.phase = NodePhase::Running);
                            ep.publish_status_now()?;
                        }
                    }
                    Control::Abort { reason } => {
                        abort.get_or_insert((reason, Instant::now()));
                    }
                    Control::End => {
                        bail!("the coordinator ended the run before the recording was complete")
                    }
                    Control::Grant { .. } => {}
                },
                Event::Alive { name, present } if name == COORDINATOR => {
                    if present {
                        coordinator_seen = true;
                    } else if coordinator_seen {
                        bail!("the coordinator went away");
                    }
                }
                Event::Alive { name, present } => {
                    // A node lost mid-run (the coordinator aborts the run for it).
                    // When is a matter of wall time: the event carries the last
                    // complete step, and such a run's file is not reproducible anyway.
                    if !present && started && scenario.node(&name).is_some() {
                        rec.log_event(
                            4,
                            format!(
                                "node '{name}' lost (its liveliness token dropped) after step {} was recorded",
                                rec.complete_steps().saturating_sub(1)
                            ),
                        );
                    }
                }
                Event::Status(_) | Event::Wake | Event::Delivery { .. } => {}
            }
            ev = ep.rx.try_recv().ok();
        }
        ep.set_status(|s| s.step = rec.complete_steps());
    }
}
