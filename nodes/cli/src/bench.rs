//! `asesim bench`: the lockstep's speed, measured side by side in one run.
//!
//! For one scenario (default: the oscillator) it prints, in one run:
//! - the in-process speed (every module in one thread);
//! - for each placement (`--cpus`, default `none` and `auto`): the raw zenoh round trip
//!   between two processes placed the same way (256 B, subscriber callbacks on both
//!   ends: the wire's own limit), the distributed run (coordinator, recorder and node
//!   processes over zenoh on loopback), and the ratio step time / (4 x hops per stage x
//!   half the round trip), whose ideal is 1: the protocol's critical path at the speed
//!   of the wire;
//! - deliveries per step (every data message zenoh handed to a process), against what
//!   the key layout before the stage-keyed one delivered;
//! - per process, from timestamps: computing, publishing and waiting as shares of the
//!   run, and the mean transit of a message (publication to delivery).
//!
//! Each placement is measured by a child `asesim bench` started on that placement's
//! cpus, so that its zenoh threads, the ping-pong and every process of the run share
//! them. `--colocate a,b` (repeatable) runs those nodes in one process.
//!
//! ```text
//! asesim bench                                         # the oscillator
//! asesim bench --scenario configs/scenarios/f16_missiles_on.toml --steps 1000
//! asesim bench --scenario configs/scenarios/f16_complete.toml --colocate rigid,aero
//! ```

use crate::placement::{self, Cpus};
use anyhow::{anyhow, bail, Context, Result};
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, NullSink, Scenario};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// The scenario to benchmark.
    #[arg(long, default_value = "configs/scenarios/oscillator.toml")]
    scenario: PathBuf,
    /// Steps of each distributed run (the scenario's dt; its t_end is replaced).
    #[arg(long, default_value_t = 3000)]
    steps: u64,
    /// Wall time of the in-process measurement (the run repeated until it has passed), s.
    #[arg(long, default_value_t = 2.0)]
    min_wall_s: f64,
    /// Round trips to time for each placement.
    #[arg(long, default_value_t = 2000)]
    pings: usize,
    /// The placements to measure, as `--cpus` takes them (`none`, `auto`, a cpu list),
    /// comma-free: repeat the option. Default: none and auto.
    #[arg(long = "cpus", value_name = "LIST|auto|none")]
    placements: Vec<String>,
    /// Nodes to run together in one process (repeatable), e.g. `--colocate rigid,aero`.
    #[arg(long, value_name = "NODE,NODE,...")]
    colocate: Vec<String>,
    /// Repeats of each distributed run (the median is reported).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Run the distributed case without the recorder.
    #[arg(long)]
    no_recorder: bool,
    /// Also run tools/helics/helics_bench.py (HELICS 3.6.1, the same flow) for the
    /// oscillator, with the same placements.
    #[arg(long)]
    helics: bool,
    /// (internal) answer pings on this endpoint.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// (internal) measure one placement and print its result as JSON.
    #[arg(long, hide = true)]
    child: Option<String>,
}

/// What a child measured for one placement.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CaseResult {
    placement: String,
    rtt_p50_s: f64,
    rtt_p90_s: f64,
    step_s: Vec<f64>,
    hops_per_stage: usize,
    processes: Vec<Proc>,
    steps: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Proc {
    name: String,
    deliveries: u64,
    unused: u64,
    publications: u64,
    running_s: f64,
    compute_s: f64,
    publish_s: f64,
    transit_s: f64,
    timed: u64,
}

pub fn run(a: &BenchArgs) -> Result<()> {
    if let Some(ep) = &a.pong {
        return pong(ep);
    }
    let groups = parse_groups(&a.colocate)?;
    if let Some(label) = &a.child {
        let r = measure_case(a, label, &groups)?;
        println!("BENCH-RESULT {}", serde_json::to_string(&r)?);
        return Ok(());
    }
    if !(a.min_wall_s.is_finite() && a.min_wall_s > 0.0) {
        bail!("--min-wall-s must be > 0, got {}", a.min_wall_s);
    }
    if a.steps == 0 || a.pings == 0 || a.repeat == 0 {
        bail!("--steps, --pings and --repeat must be at least 1");
    }
    let placements: Vec<String> = if a.placements.is_empty() {
        vec!["none".into(), "auto".into()]
    } else {
        a.placements.clone()
    };
    for p in &placements {
        p.parse::<Cpus>()
            .map_err(|e| anyhow!("--cpus {p}: {e}"))?;
    }
    let (s, _t) = with_steps(&a.scenario, a.steps, "check")?;
    let cp = s.critical_path(&|n| process_label(&groups, n));
    println!(
        "== asesim bench: {} ({} nodes in {} processes, dt = {} s, {} steps) ==",
        a.scenario.display(),
        s.nodes.len(),
        count_processes(&s, &groups),
        s.run().dt_s,
        a.steps
    );
    println!(
        "critical path: {} one-way hops per stage, {} per step ({}); {} of the scenario's wires cross processes",
        cp.hops_per_stage,
        4 * cp.hops_per_stage,
        cp.chain.join(" -> "),
        cp.crossing.len()
    );
    drop(s);

    // In-process.
    let inproc = in_process(&a.scenario, a.min_wall_s)?;
    println!(
        "in-process:  {:>10.0} steps/s  {:>9.2} us/step",
        1.0 / inproc,
        inproc * 1e6
    );

    let mut results = Vec::new();
    for p in &placements {
        let r = child_case(a, p)?;
        results.push(r);
    }
    println!();
    println!(
        "{:<34} {:>10} {:>10} {:>11} {:>9} {:>9} {:>8} {:>11}",
        "placement",
        "rtt p50",
        "rtt p90",
        "dist us/st",
        "steps/s",
        "x inproc",
        "ratio",
        "deliv/step"
    );
    for r in &results {
        let step = median(&r.step_s);
        let limit = 4.0 * r.hops_per_stage as f64 * r.rtt_p50_s / 2.0;
        let deliveries: u64 = r.processes.iter().map(|p| p.deliveries + p.unused).sum();
        println!(
            "{:<34} {:>7.1} us {:>7.1} us {:>11.1} {:>9.0} {:>9.1} {:>8.2} {:>11.1}",
            r.placement,
            r.rtt_p50_s * 1e6,
            r.rtt_p90_s * 1e6,
            step * 1e6,
            1.0 / step,
            step / inproc,
            step / limit.max(1e-12),
            deliveries as f64 / r.steps as f64
        );
    }
    let (s, _t) = with_steps(&a.scenario, a.steps, "check2")?;
    println!(
        "ratio = step time / (4 x {} hops per stage x rtt p50 / 2): 1 is the critical path at the speed of the wire",
        cp.hops_per_stage
    );
    println!(
        "deliveries per step with the earlier key layout (every port of a provider, every stage to the recorder): {:.1}",
        old_deliveries_per_step(&s, a.no_recorder)
    );
    for r in &results {
        println!();
        println!("per process, {} (shares of each process's running time):", r.placement);
        println!(
            "  {:<28} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12}",
            "process", "deliv/step", "publ/step", "computing", "publishing", "waiting", "transit mean"
        );
        for p in &r.processes {
            let run = p.running_s.max(1e-12);
            let wait = (run - p.compute_s - p.publish_s).max(0.0);
            let transit = if p.timed > 0 {
                format!("{:.1} us", p.transit_s / p.timed as f64 * 1e6)
            } else {
                "-".to_owned()
            };
            println!(
                "  {:<28} {:>10.2} {:>10.2} {:>9.1}% {:>9.1}% {:>9.1}% {:>12}",
                p.name,
                (p.deliveries + p.unused) as f64 / r.steps as f64,
                p.publications as f64 / r.steps as f64,
                100.0 * p.compute_s / run,
                100.0 * p.publish_s / run,
                100.0 * wait / run,
                transit
            );
        }
    }
    drop(s);
    if a.helics {
        println!();
        for p in &placements {
            helics(a, p, &results)?;
        }
    }
    Ok(())
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// `--colocate` values as groups of node names.
fn parse_groups(v: &[String]) -> Result<Vec<Vec<String>>> {
    let mut out = Vec::new();
    for g in v {
        let names: Vec<String> = g
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_owned)
            .collect();
        if names.len() < 2 {
            bail!("--colocate {g}: name at least two nodes, comma-separated");
        }
        out.push(names);
    }
    Ok(out)
}

fn process_label(groups: &[Vec<String>], node: &str) -> String {
    groups
        .iter()
        .find(|g| g.iter().any(|n| n == node))
        .map_or_else(|| node.to_owned(), |g| g.join("+"))
}

fn count_processes(s: &Scenario, groups: &[Vec<String>]) -> usize {
    let mut p: Vec<String> = s
        .nodes
        .iter()
        .map(|n| process_label(groups, &n.config.name))
        .collect();
    p.sort();
    p.dedup();
    p.len()
}

/// What the subscriptions before stage-keyed data keys delivered per step: every node
/// process took every port of each provider it read, at every stage, and the recorder
/// every port at every stage.
fn old_deliveries_per_step(s: &Scenario, no_recorder: bool) -> f64 {
    let mut per_stage = 0usize;
    for n in &s.nodes {
        let mut providers: Vec<&str> = n.sources.iter().map(|x| x.node.as_str()).collect();
        providers.sort();
        providers.dedup();
        for p in providers {
            per_stage += s.node(p).map_or(0, |x| x.outputs.len());
        }
    }
    if !no_recorder {
        per_stage += s.nodes.iter().map(|n| n.outputs.len()).sum::<usize>();
    }
    4.0 * per_stage as f64
}

/// Seconds per step in-process, the run repeated until `min_wall_s` has passed.
fn in_process(scenario: &Path, min_wall_s: f64) -> Result<f64> {
    let s = Scenario::load(scenario, asesim_nodes::DISCIPLINES)?;
    let (mut steps, mut wall) = (0u64, Duration::ZERO);
    while wall.as_secs_f64() < min_wall_s {
        let mut ip = InProcess::new(&s)?;
        let t = Instant::now();
        ip.run(&mut NullSink)?;
        wall += t.elapsed();
        steps += s.last_step.max(1);
    }
    Ok(wall.as_secs_f64() / steps as f64)
}

/// Runs one placement's measurement in a child started on its cpus.
fn child_case(a: &BenchArgs, label: &str) -> Result<CaseResult> {
    let cpus: Cpus = label.parse().map_err(|e| anyhow!("--cpus {label}: {e}"))?;
    let plan = placement::Placement::new(&cpus, 1, "--cpus")?.plan(0);
    let exe = std::env::current_exe()?;
    let mut c = Command::new(exe);
    c.arg("bench")
        .arg("--child")
        .arg(label)
        .arg("--scenario")
        .arg(&a.scenario)
        .args(["--steps", &a.steps.to_string()])
        .args(["--pings", &a.pings.to_string()])
        .args(["--repeat", &a.repeat.to_string()]);
    for g in &a.colocate {
        c.args(["--colocate", g]);
    }
    if a.no_recorder {
        c.arg("--no-recorder");
    }
    c.stdout(Stdio::piped());
    // The child and everything it starts share the plan's cpus (the nodes' set: the
    // auto rule puts every process of a run on one cpu).
    let child = placement::spawn(&mut c, plan.nodes.as_deref())?;
    let out = child
        .wait_with_output()
        .context("the benchmark's child failed")?;
    if !out.status.success() {
        bail!("the benchmark of placement {label} failed: {}", out.status);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix("BENCH-RESULT "))
        .ok_or_else(|| anyhow!("the benchmark of placement {label} printed no result"))?;
    let mut r: CaseResult = serde_json::from_str(line)?;
    r.placement = format!("{label} ({})", plan.describe());
    Ok(r)
}

fn measure_case(a: &BenchArgs, label: &str, groups: &[Vec<String>]) -> Result<CaseResult> {
    let rtt = round_trip(a.pings)?;
    let mut step_s = Vec::new();
    let mut last = None;
    for i in 0..a.repeat {
        let (s, _t) = with_steps(&a.scenario, a.steps, &format!("d{i}"))?;
        let dir = std::env::temp_dir().join(format!("asesim-bench-{}-{i}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let summary = distributed(&s, &dir, !a.no_recorder, groups);
        let _ = std::fs::remove_dir_all(&dir);
        let summary = summary?;
        step_s.push(summary.wall.as_secs_f64() / a.steps as f64);
        last = Some((summary, s.critical_path(&|n| process_label(groups, n))));
    }
    let Some((summary, cp)) = last else {
        bail!("no run");
    };
    let s = |ns: u64| ns as f64 * 1e-9;
    Ok(CaseResult {
        placement: label.to_owned(),
        rtt_p50_s: rtt.0,
        rtt_p90_s: rtt.1,
        step_s,
        hops_per_stage: cp.hops_per_stage,
        steps: a.steps,
        processes: summary
            .processes
            .iter()
            .map(|f| Proc {
                name: f.node.clone(),
                deliveries: f.deliveries,
                unused: f.unused_deliveries,
                publications: f.publications,
                running_s: s(f.running_ns),
                compute_s: s(f.compute_ns),
                publish_s: s(f.publish_ns),
                transit_s: s(f.transit_ns),
                timed: f.timed_deliveries,
            })
            .collect(),
    })
}

/// A copy of the scenario with `steps` steps, written beside the original (so that
/// its relative paths still resolve) as `.bench-<pid>-<tag>.toml`.
fn with_steps(scenario: &Path, steps: u64, tag: &str) -> Result<(Scenario, Temp)> {
    let (mut f, _): (ScenarioFile, String) = load_toml(scenario)?;
    f.run.t_end_s = f.run.t0_s + steps as f64 * f.run.dt_s;
    f.run.name = format!("bench-{}-{tag}", std::process::id());
    // A benchmark runs to the end: no early stop.
    f.run.stop_on_divergence = None;
    let text = toml::to_string(&f).map_err(|e| anyhow!("cannot write the bench scenario: {e}"))?;
    let path = scenario
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!(".bench-{}-{tag}.toml", std::process::id()));
    std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    let tmp = Temp(path.clone());
    Ok((Scenario::load(&path, asesim_nodes::DISCIPLINES)?, tmp))
}

/// A file removed when dropped.
struct Temp(PathBuf);
impl Drop for Temp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

struct Kids(Vec<Child>);
impl Drop for Kids {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One distributed run with the coordinator in this process (the summary, with every
/// process's figures, comes back as a value). Node processes run with `--hop-timing`.
fn distributed(
    s: &Scenario,
    dir: &Path,
    record: bool,
    groups: &[Vec<String>],
) -> Result<zbus::RunSummary> {
    let bins = crate::launch::bin_dir()?;
    let port = free_port()?;
    let hub = format!("tcp/127.0.0.1:{port}");
    let run_id = s.run().name.clone();
    let scen = s.path.display().to_string();
    let mut kids = Kids(Vec::new());
    let z = zbus::ZenohArgs {
        listen: vec![hub.clone()],
        ..Default::default()
    };
    let common = [
        "--scenario",
        &scen,
        "--run-id",
        &run_id,
        "--connect",
        &hub,
        "--listen",
        "tcp/127.0.0.1:0",
    ];
    if record {
        let mut c = Command::new(bins.join("asesim-recorder"));
        c.args(common);
        c.arg("--out").arg(dir.join("bench.mcap"));
        kids.0
            .push(c.spawn().context("cannot start asesim-recorder")?);
    }
    let mut started: Vec<String> = Vec::new();
    for n in &s.nodes {
        let name = &n.config.name;
        if started.contains(name) {
            continue;
        }
        let group: Vec<String> = groups
            .iter()
            .find(|g| g.contains(name))
            .cloned()
            .unwrap_or_else(|| vec![name.clone()]);
        for g in &group {
            if s.node(g).is_none() {
                bail!("--colocate: the scenario has no node '{g}'");
            }
        }
        let bin = if group.len() > 1 {
            bins.join("asesim-node")
        } else {
            bins.join(n.discipline.binary)
        };
        let mut c = Command::new(&bin);
        c.args(common).arg("--hop-timing");
        c.args(["--node", &group.join(",")]);
        kids.0.push(
            c.spawn()
                .with_context(|| format!("cannot start {}", bin.display()))?,
        );
        started.extend(group);
    }
    let opts = zbus::CoordinatorOptions {
        recorder: record,
        ..Default::default()
    };
    let summary = zbus::run_coordinator(s, &run_id, &z, &opts)?;
    for c in &mut kids.0 {
        let _ = c.wait();
    }
    kids.0.clear();
    Ok(summary)
}

fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}

/// p50 and p90 of the round trip of a 256-byte message to a second process and back,
/// with subscriber callbacks on both ends (each ping is sent from the callback that
/// received the previous pong): the same path a lockstep hop takes.
fn round_trip(n: usize) -> Result<(f64, f64)> {
    let port = free_port()?;
    let ep = format!("tcp/127.0.0.1:{port}");
    let z = zbus::ZenohArgs {
        listen: vec![ep.clone()],
        ..Default::default()
    };
    let session = z.open()?;
    let publ = Arc::new(
        session
            .declare_publisher("asesim/bench/ping")
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| anyhow!("{e}"))?,
    );
    let (tx, rx) = mpsc::channel::<()>();
    let warm = 200usize;
    let times: Arc<Mutex<(Vec<f64>, Instant)>> =
        Arc::new(Mutex::new((Vec::with_capacity(n + warm), Instant::now())));
    let count = Arc::new(AtomicUsize::new(0));
    let armed = Arc::new(AtomicUsize::new(0));
    let payload = vec![0u8; 256];
    let sub = {
        let (publ, times, count, armed, payload) = (
            Arc::clone(&publ),
            Arc::clone(&times),
            Arc::clone(&count),
            Arc::clone(&armed),
            payload.clone(),
        );
        session
            .declare_subscriber("asesim/bench/pong")
            .callback(move |_| {
                if armed.load(Ordering::Relaxed) == 0 {
                    let _ = tx.send(());
                    return;
                }
                let k = count.fetch_add(1, Ordering::Relaxed);
                if let Ok(mut t) = times.lock() {
                    let dt = t.1.elapsed().as_secs_f64();
                    t.0.push(dt);
                    if k + 1 >= n + warm {
                        let _ = tx.send(());
                        return;
                    }
                    t.1 = Instant::now();
                }
                let _ = publ.put(payload.as_slice()).wait();
            })
            .wait()
            .map_err(|e| anyhow!("{e}"))?
    };
    let exe = std::env::current_exe()?;
    let _kid = Kids(vec![Command::new(exe)
        .args(["bench", "--pong", &ep])
        .spawn()?]);
    // Wait until the echo works.
    let t = Instant::now();
    loop {
        publ.put(payload.as_slice())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
        if t.elapsed() > Duration::from_secs(20) {
            bail!("the pong process did not answer within 20 s");
        }
    }
    std::thread::sleep(Duration::from_millis(50));
    while rx.try_recv().is_ok() {}
    armed.store(1, Ordering::Relaxed);
    if let Ok(mut t) = times.lock() {
        t.1 = Instant::now();
    }
    publ.put(payload.as_slice())
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    rx.recv_timeout(Duration::from_secs(60))
        .map_err(|_| anyhow!("a pong was lost"))?;
    drop(sub);
    let mut v = times
        .lock()
        .map(|t| t.0.clone())
        .map_err(|_| anyhow!("ping timings poisoned"))?;
    let v: Vec<f64> = {
        v.drain(..warm.min(v.len()));
        v.sort_by(f64::total_cmp);
        v
    };
    if v.is_empty() {
        bail!("no round trip timed");
    }
    Ok((v[v.len() / 2], v[v.len() * 9 / 10]))
}

fn pong(ep: &str) -> Result<()> {
    let z = zbus::ZenohArgs {
        connect: vec![ep.to_owned()],
        ..Default::default()
    };
    let session = z.open()?;
    let publ = session
        .declare_publisher("asesim/bench/pong")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    // Answered in the callback itself; ends when the parent kills it.
    let _sub = session
        .declare_subscriber("asesim/bench/ping")
        .callback(move |s| {
            let _ = publ.put(s.payload().clone()).wait();
        })
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    loop {
        std::thread::sleep(Duration::from_secs(3600));
    }
}

/// HELICS on the same flow and placement (tools/helics/helics_bench.py), beside the
/// distributed figure of that placement.
fn helics(a: &BenchArgs, label: &str, results: &[CaseResult]) -> Result<()> {
    let root = a
        .scenario
        .ancestors()
        .find(|p| p.join("tools/helics/helics_bench.py").exists())
        .map(Path::to_owned)
        .unwrap_or_else(|| PathBuf::from("."));
    let script = root.join("tools/helics/helics_bench.py");
    if !script.exists() {
        bail!("--helics: {} not found", script.display());
    }
    let cpus: Cpus = label.parse().map_err(|e| anyhow!("--cpus {label}: {e}"))?;
    let plan = placement::Placement::new(&cpus, 1, "--cpus")?.plan(0);
    let mut c = Command::new("python3");
    c.arg(&script)
        .arg("--scenario")
        .arg(&a.scenario)
        .args(["--steps", &a.steps.to_string()]);
    c.stdout(Stdio::piped());
    let out = placement::spawn(&mut c, plan.nodes.as_deref())?
        .wait_with_output()
        .context("cannot run the HELICS benchmark")?;
    if !out.status.success() {
        bail!(
            "the HELICS benchmark failed ({}); is helics installed (pip install helics==3.6.1)?",
            out.status
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: BTreeMap<String, serde_json::Value> = text
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| anyhow!("the HELICS benchmark printed no JSON result"))?;
    let us = v
        .get("us_per_step")
        .and_then(serde_json::Value::as_f64)
        .ok_or_else(|| anyhow!("the HELICS result has no us_per_step"))?;
    let ours = results
        .iter()
        .find(|r| r.placement.starts_with(label))
        .map(|r| median(&r.step_s) * 1e6);
    match ours {
        Some(o) => println!(
            "HELICS 3.6.1, {label}: {us:.1} us/step; asesim distributed {o:.1} us/step: asesim is {:.1}x HELICS",
            us / o
        ),
        None => println!("HELICS 3.6.1, {label}: {us:.1} us/step"),
    }
    Ok(())
}
