//! A discipline node over zenoh: one module of a scenario under the staged protocol.

use crate::session::{
    decode_control, decode_for_run, Endpoint, Event, Hello, ZenohArgs, COORDINATOR, HELLO_PORT,
};
use anyhow::{anyhow, bail, Result};
use lockstep::{Participant, Progress, Scenario};
use msgs::{encode, key, Control, Envelope, NodePhase, Topic};
use std::collections::{BTreeSet, HashMap};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Runs node `node` of `scenario` in run `run_id` until the coordinator ends the run.
/// Returns an error (and the process should exit non-zero) if the run was aborted, the
/// coordinator went away, or this node failed; the error names what happened.
pub fn run_node(scenario: &Scenario, node: &str, run_id: &str, z: &ZenohArgs) -> Result<()> {
    let Some(info) = scenario.node(node) else {
        let names: Vec<_> = scenario
            .nodes
            .iter()
            .map(|n| n.config.name.as_str())
            .collect();
        bail!(
            "{}: the scenario has no node '{node}' (its nodes: {})",
            scenario.path.display(),
            names.join(", ")
        );
    };
    let module = scenario.build_module(node)?;
    let run = scenario.run();
    let mut part = Participant::new(node, module, run.t0_s, run.dt_s, scenario.last_step)?;

    let mut ep = Endpoint::open(z, run_id, node)?;
    let providers: BTreeSet<String> = info.sources.iter().map(|s| s.node.clone()).collect();
    let mut routes: HashMap<(String, String), Vec<usize>> = HashMap::new();
    for (i, s) in info.sources.iter().enumerate() {
        routes
            .entry((s.node.clone(), s.port.clone()))
            .or_default()
            .push(i);
    }
    for p in &providers {
        ep.subscribe_node(p)?;
    }
    ep.subscribe_control()?;
    ep.watch_alive(Some(COORDINATOR))?;
    let publishers = info
        .outputs
        .iter()
        .map(|o| {
            ep.publisher(&key(
                run_id,
                Topic::Data {
                    node,
                    port: &o.name,
                },
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut hello = Hello::new(&ep, providers)?;
    ep.declare_alive()?;
    ep.start_heartbeat()?;

    // With [run.stop_on_divergence] the coordinator may end the run before the last
    // step (the recorder found it diverging): that end is a clean one.
    let may_end_early = run.stop_on_divergence.is_some();
    let result = serve(
        &mut ep,
        &mut part,
        &mut hello,
        &routes,
        &publishers,
        may_end_early,
    );
    if let Err(e) = &result {
        let msg = format!("{e:#}");
        ep.set_status(|s| {
            s.phase = NodePhase::Failed;
            s.error = Some(msg);
        });
        let _ = ep.publish_status_now();
        // Give the failure report a moment to leave before the session closes.
        std::thread::sleep(Duration::from_millis(100));
    }
    ep.close();
    result
}

fn serve(
    ep: &mut Endpoint,
    part: &mut Participant,
    hello: &mut Hello,
    routes: &HashMap<(String, String), Vec<usize>>,
    publishers: &[zenoh::pubsub::Publisher<'static>],
    may_end_early: bool,
) -> Result<()> {
    let run = ep.run_id.clone();
    let mut started = false;
    let mut finished = false;
    let mut compute = Duration::ZERO;
    let mut wait = Duration::ZERO;
    let mut coordinator_seen = false;
    let mut out = Vec::new();
    loop {
        if ep.signalled.load(Ordering::Relaxed) {
            bail!("stopped by a signal");
        }
        if !started {
            hello.tick(ep)?;
            if hello.complete() && ep.status().phase == NodePhase::Joining {
                ep.set_status(|s| s.phase = NodePhase::Ready);
                ep.publish_status_now()?;
            }
        } else if !finished {
            let t = Instant::now();
            let progress = part.advance(&mut out)?;
            for o in out.drain(..) {
                let bytes = encode(&Envelope::new(&run, o.step, o.stage, o.payload));
                publishers[o.port]
                    .put(bytes)
                    .wait()
                    .map_err(|e| anyhow!("publish output {}: {e}", part.outputs()[o.port].name))?;
            }
            compute += t.elapsed();
            let (step, stage) = part.position();
            ep.set_status(|s| {
                s.step = step;
                s.stage = stage;
                s.compute_ns = compute.as_nanos() as u64;
                s.wait_ns = wait.as_nanos() as u64;
            });
            if progress == Progress::Finished {
                finished = true;
                ep.set_status(|s| s.phase = NodePhase::Done);
                ep.publish_status_now()?;
            }
        }
        // Block for the next event, then take whatever else has arrived.
        let t = Instant::now();
        let timeout = if started && !finished {
            Duration::from_millis(100)
        } else {
            Duration::from_millis(20)
        };
        let first = ep.next(timeout)?;
        if started && !finished {
            wait += t.elapsed();
        }
        let mut ev = first;
        while let Some(e) = ev {
            match e {
                Event::Data { node, port, bytes } => {
                    if port == HELLO_PORT {
                        hello.heard_from(&node);
                    } else if let Some(ports) = routes.get(&(node.clone(), port.clone())) {
                        let env =
                            decode_for_run(&run, &bytes, &format!("message on {node}/{port}"))?;
                        if let Some((&last, rest)) = ports.split_last() {
                            for &i in rest {
                                part.deliver(i, env.step, env.stage, env.payload.clone())?;
                            }
                            part.deliver(last, env.step, env.stage, env.payload)?;
                        }
                    }
                }
                Event::Control(bytes) => match decode_control(&run, &bytes)? {
                    Control::Start { granted_step, .. } => {
                        if !started && hello.complete() {
                            started = true;
                            part.grant(granted_step);
                            ep.set_status(|s| s.phase = NodePhase::Running);
                            ep.publish_status_now()?;
                        }
                    }
                    Control::Grant { up_to_step } => part.grant(up_to_step),
                    Control::Abort { reason } => bail!("run aborted by the coordinator: {reason}"),
                    Control::End => {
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
                Event::Status(_) => {}
            }
            ev = ep.rx.try_recv().ok();
        }
    }
}
