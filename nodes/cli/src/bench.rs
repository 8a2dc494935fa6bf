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
//! node cpus and scheduling policy, so that its zenoh threads, the ping-pong and the
//! node processes share them; the coordinator (`asesim-clock`) and the recorder go on
//! the placement's cpus for them, as `asesim run` places them. `--colocate a,b`
//! (repeatable) runs those nodes in one process.
//!
//! ```text
//! asesim bench                                         # the oscillator
//! asesim bench --scenario configs/scenarios/f16_missiles_on.toml --steps 1000
//! asesim bench --scenario configs/scenarios/f16_complete.toml --colocate rigid,aero
//! ```

// `--scale`: the scenario replicated over N node processes (declared here, not in
// main.rs, as part of the bench command).
#[path = "bench_scale.rs"]
mod bench_scale;
// `--recording`: the recording's cost in-process and that of each encoding.
#[path = "bench_record.rs"]
mod bench_record;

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
use zbus::process_label;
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
    /// comma-free: repeat the option. Default: none and auto. A placement may end in
    /// `:parts` (e.g. `none:parts`): within its cpus the node processes of each connected
    /// part of the scenario (processes that exchange, directly or not) go to one cpu,
    /// the parts dealt round the cpus (the recorder and the coordinator keep the whole
    /// set): a chain stays on one core, independent chains run in parallel (--scale).
    /// `:rec-apart`: the recorder alone on the last cpu of the set, the node processes
    /// on the others.
    #[arg(long = "cpus", value_name = "LIST|auto|none")]
    placements: Vec<String>,
    /// Nodes to run together in one process (repeatable), e.g. `--colocate rigid,aero`.
    #[arg(long, value_name = "NODE,NODE,...")]
    colocate: Vec<String>,
    /// Repeats of each distributed run (the median is reported).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Run the distributed case without the recorder (as `--recorder off`).
    #[arg(long)]
    no_recorder: bool,
    /// Distributed runs with the recorder (`on`), without (`off`) or both, side by side
    /// (`on,off`; repeatable). Default: on, or off with --no-recorder.
    #[arg(long = "recorder", value_name = "on|off", value_delimiter = ',')]
    recorders: Vec<String>,
    /// The zenoh transport between the processes of one host: `tcp` (loopback) or
    /// `unix` (unix-domain stream sockets), or several side by side (`tcp,unix`;
    /// repeatable). The round trip and every distributed run use it. Default: tcp.
    #[arg(long = "transport", value_name = "tcp|unix", value_delimiter = ',')]
    transports: Vec<String>,
    /// Replicate the scenario into independent copies under one coordinator, with this
    /// many node processes in all (a multiple of the processes of one copy, counted with
    /// --colocate): the parallel work grows, the critical path stays that of one copy.
    /// A list (`2,8,32`; repeatable) measures each in turn. See bench_scale.rs.
    #[arg(long, value_name = "N", value_delimiter = ',')]
    scale: Vec<usize>,
    /// (internal) how the child spreads the processes over its cpus: `parts` or
    /// `rec-apart`, what a placement `LIST|auto|none:parts` (or `:rec-apart`) asks for.
    #[arg(long, hide = true)]
    spread: Option<String>,
    /// Print every process's figures even for many processes (by default, above 12
    /// processes only a summary, the recorder and the busiest process are printed).
    #[arg(long)]
    per_process: bool,
    /// Also run tools/helics/helics_bench.py (HELICS 3.6.1, the same flow) for the
    /// oscillator, with the same placements.
    #[arg(long)]
    helics: bool,
    /// A zenoh JSON5 configuration for every process of the benchmark (the round trip's
    /// two ends, the coordinator, the recorder, the nodes), e.g. to try zenoh options
    /// (shared memory, batching). Repeatable: each is a case of its own, measured side
    /// by side (labelled by the file's stem after the transport).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Vec<PathBuf>,
    /// Only the round trip, against the size of zenoh's routing tables: for 0 to 800
    /// other subscriptions declared by each end (as N node processes declare theirs),
    /// with the ping's subscriber on its exact key and on a wildcard (`.../*`, as the
    /// nodes subscribe to a port's four stage keys). Shows the cost of a message whose
    /// key is not a resource in the receiver's tables (zenoh routes it by matching it
    /// against every resource, at every message).
    #[arg(long)]
    rtt_tables: bool,
    /// Only the recording's cost, in-process: the run with nothing recorded, recorded as
    /// `asesim run` records (writer thread) and with the writer in the run's thread, side
    /// by side (wall and CPU time per step), then each encoding's cost per message and
    /// bytes per simulated second (JSON as recorded, protobuf), e.g.
    /// `asesim bench --recording --scenario configs/scenarios/f16_complete.toml`.
    #[arg(long)]
    recording: bool,
    /// Only the round trip, for these payload sizes in bytes (a list: `256,65536`), on
    /// this process's cpus (run it under taskset to place it), e.g. with
    /// --zenoh-config to compare zenoh options.
    #[arg(long, value_name = "BYTES", value_delimiter = ',')]
    rtt_bytes: Vec<usize>,
    /// Only the round trip, to a pong started elsewhere (`asesim bench --pong EP` on
    /// another host or network namespace): this end connects to EP instead of listening
    /// (with --zenoh-config, e.g. `mode: "client"` for a router at EP) and prints the
    /// p50 and p90 (tools/bench_scale_netns.sh).
    #[arg(long, value_name = "EP")]
    rtt_connect: Option<String>,
    /// Write the scenarios of every --scale into this folder (kept) and print, for
    /// each, its path and its --colocate groups (`N<TAB>path<TAB>group;group;...`),
    /// instead of measuring (tools/bench_scale_netns.sh).
    #[arg(long, value_name = "DIR")]
    write_scale: Option<PathBuf>,
    /// (internal) the ping's key shape for --pong: `exact` or `wild`, and extra keys.
    #[arg(long, hide = true, default_value = "exact")]
    pong_keys: String,
    #[arg(long, hide = true, default_value_t = 0)]
    pong_extra: usize,
    /// (internal) answer pings on this endpoint.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// (internal) measure one placement and print its result as JSON.
    #[arg(long, hide = true)]
    child: Option<String>,
    /// (internal) the child's plan as JSON, made by the parent: the child, confined to
    /// the nodes' cpus, cannot make it again (its `auto` would see one cpu).
    #[arg(long, hide = true)]
    child_plan: Option<String>,
}

/// What a child measured for one placement.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CaseResult {
    placement: String,
    #[serde(default)]
    transport: String,
    #[serde(default = "yes")]
    recorder: bool,
    /// CPU time (user + system) of the node processes and the recorder, per run, s.
    #[serde(default)]
    cpu_children_s: Vec<f64>,
    /// CPU time of the coordinator's process (this child), per run, s.
    #[serde(default)]
    cpu_coordinator_s: Vec<f64>,
    rtt_p50_s: f64,
    rtt_p90_s: f64,
    step_s: Vec<f64>,
    hops_per_stage: usize,
    processes: Vec<Proc>,
    steps: u64,
}

fn yes() -> bool {
    true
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

impl BenchArgs {
    /// Whether this process plays a node on the wire: the pong, or a placement's
    /// child, whose ping end must take the same path as a node's (zenoh on one thread)
    /// for the round trip to be the wire's limit for a node; its coordinator sends only
    /// control messages.
    pub fn plays_a_node(&self) -> bool {
        self.pong.is_some() || self.child.is_some()
    }
}

pub fn run(a: &BenchArgs) -> Result<()> {
    // One run key for the whole benchmark (its coordinator runs in this process, its
    // nodes inherit the environment), unless the caller gave one.
    if std::env::var_os(msgs::KEY_ENV).is_none() {
        std::env::set_var(msgs::KEY_ENV, msgs::RunKey::generate()?.to_hex());
    }
    for f in &a.zenoh_config {
        if !f.exists() {
            bail!("--zenoh-config {}: no such file", f.display());
        }
    }
    // The configuration of every process this benchmark opens or starts (the first;
    // the child sets each case's in turn).
    set_zenoh_config(a.zenoh_config.first().cloned());
    if let Some(m) = &a.spread {
        let m = Spread::parse(m).ok_or_else(|| anyhow!("--spread {m}: parts or rec-apart"))?;
        if let Ok(mut g) = SPREAD.lock() {
            *g = Some(m);
        }
    }
    if let Some(ep) = &a.pong {
        let shape = RttShape {
            wildcard: a.pong_keys == "wild",
            extra: a.pong_extra,
            ..RttShape::default()
        };
        return pong(ep, shape);
    }
    let groups = parse_groups(&a.colocate)?;
    let transports = transports(a)?;
    if a.rtt_tables {
        return rtt_tables(a, &transports);
    }
    if let Some(ep) = &a.rtt_connect {
        let (p50, p90) = round_trip_on(
            a.pings,
            ep,
            RttShape {
                remote: true,
                ..RttShape::default()
            },
        )?;
        println!(
            "round trip to the pong at {ep}: p50 {:.1} us  p90 {:.1} us  ({} pings)",
            p50 * 1e6,
            p90 * 1e6,
            a.pings
        );
        return Ok(());
    }
    if let Some(dir) = &a.write_scale {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for &n in &a.scale {
            let r = bench_scale::replicate(&a.scenario, &groups, n, dir)?;
            let path = dir.join(format!("scale-{n}.toml"));
            std::fs::rename(&r.path, &path)
                .with_context(|| format!("cannot write {}", path.display()))?;
            println!("{n}\t{}\t{}", path.display(), r.colocate.join(";"));
        }
        return Ok(());
    }
    if !a.rtt_bytes.is_empty() {
        return rtt_sizes(a, &transports);
    }
    if a.recording {
        return bench_record::run(&a.scenario, a.steps, a.min_wall_s);
    }
    let recorders = recorders(a)?;
    if let Some(label) = &a.child {
        let cpus: Cpus = split_parts(label)
            .0
            .parse()
            .map_err(|e| anyhow!("--cpus {label}: {e}"))?;
        let plan: placement::Plan = match &a.child_plan {
            Some(j) => serde_json::from_str(j).map_err(|e| anyhow!("--child-plan {j}: {e}"))?,
            None => placement::Placement::new(&cpus, 1, "--cpus")?.plan(0),
        };
        if let Ok(mut g) = PLAN.lock() {
            *g = Some(plan);
        }
        for r in measure_case(a, label, &groups, &transports, &recorders)? {
            println!("BENCH-RESULT {}", serde_json::to_string(&r)?);
        }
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
        split_parts(p)
            .0
            .parse::<Cpus>()
            .map_err(|e| anyhow!("--cpus {p}: {e}"))?;
    }
    // The scenarios to measure: the one given, or its copies for each --scale.
    let scale_dir = std::env::temp_dir().join(format!("asesim-bench-scale-{}", std::process::id()));
    // Removed however this ends (after the variants, whose files are in it).
    let _scale_dir = TempDir(scale_dir.clone());
    let mut variants: Vec<Variant> = Vec::new();
    if a.scale.is_empty() {
        variants.push(Variant {
            scenario: a.scenario.clone(),
            colocate: a.colocate.clone(),
            groups: groups.clone(),
            scale: None,
        });
    } else {
        std::fs::create_dir_all(&scale_dir)
            .with_context(|| format!("cannot create {}", scale_dir.display()))?;
        for &n in &a.scale {
            let r = bench_scale::replicate(&a.scenario, &groups, n, &scale_dir)?;
            variants.push(Variant {
                scenario: r.path.clone(),
                colocate: r.colocate.clone(),
                groups: parse_groups(&r.colocate)?,
                scale: Some(r),
            });
        }
    }
    let mut rows: Vec<(usize, f64, CaseResult)> = Vec::new();
    for v in &variants {
        let results = bench_variant(a, v, &placements, &transports)?;
        let procs = v.scale.as_ref().map_or(0, |r| r.processes);
        let inproc = results.0;
        rows.extend(results.1.into_iter().map(|r| (procs, inproc, r)));
    }
    if !a.scale.is_empty() {
        print_scale(&rows);
    }
    drop(variants);
    Ok(())
}

/// One scenario to measure (the given one, or its copies for one `--scale`).
struct Variant {
    scenario: PathBuf,
    colocate: Vec<String>,
    groups: Vec<Vec<String>>,
    scale: Option<bench_scale::Replicated>,
}

/// The in-process time and every placement's results of one scenario, printed.
fn bench_variant(
    a: &BenchArgs,
    v: &Variant,
    placements: &[String],
    transports: &[Transport],
) -> Result<(f64, Vec<CaseResult>)> {
    let groups = &v.groups;
    let (s, _t) = with_steps(&v.scenario, a.steps, "check")?;
    let cp = s.critical_path(&|n| process_label(groups, n));
    println!();
    match &v.scale {
        None => println!(
            "== asesim bench: {} ({} nodes in {} processes, dt = {} s, {} steps) ==",
            v.scenario.display(),
            s.nodes.len(),
            count_processes(&s, groups),
            s.run().dt_s,
            a.steps
        ),
        Some(r) => println!(
            "== asesim bench --scale {}: {} copies of {} ({} nodes in {} node processes, dt = {} s, {} steps) ==",
            r.processes,
            r.copies,
            a.scenario.display(),
            s.nodes.len(),
            count_processes(&s, groups),
            s.run().dt_s,
            a.steps
        ),
    }
    println!(
        "critical path: {} one-way hops per stage, {} per step ({}); {} of the scenario's wires cross processes",
        cp.hops_per_stage,
        4 * cp.hops_per_stage,
        if cp.hops_per_stage == 0 {
            "no wire of a loop crosses processes".to_owned()
        } else {
            cp.chain.join(" -> ")
        },
        cp.crossing.len()
    );
    let old = old_deliveries_per_step(&s, false);
    let old_no_rec = old_deliveries_per_step(&s, true);
    drop(s);

    // In-process.
    let inproc = in_process(&v.scenario, a.min_wall_s)?;
    println!(
        "in-process:  {:>10.0} steps/s  {:>9.2} us/step",
        1.0 / inproc,
        inproc * 1e6
    );

    let mut results = Vec::new();
    for p in placements {
        results.extend(child_case(a, v, p, transports)?);
    }
    println!();
    println!(
        "{:<30} {:>12} {:>4} {:>10} {:>10} {:>11} {:>9} {:>9} {:>7} {:>10} {:>10}",
        "placement",
        "trans",
        "rec",
        "rtt p50",
        "rtt p90",
        "dist us/st",
        "steps/s",
        "x inproc",
        "ratio",
        "deliv/step",
        "cpu us/st"
    );
    for r in &results {
        let step = median(&r.step_s);
        let limit = 4.0 * r.hops_per_stage as f64 * r.rtt_p50_s / 2.0;
        println!(
            "{:<30} {:>12} {:>4} {:>7.1} us {:>7.1} us {:>11.1} {:>9.0} {:>9.1} {:>7.2} {:>10.1} {:>10.1}",
            r.placement,
            r.transport,
            if r.recorder { "on" } else { "off" },
            r.rtt_p50_s * 1e6,
            r.rtt_p90_s * 1e6,
            step * 1e6,
            1.0 / step,
            step / inproc,
            ratio(step, limit),
            deliveries_per_step(r),
            cpu_per_step(r) * 1e6
        );
    }
    if a.repeat > 1 {
        println!("every repeat (us/step; dist us/st is their median):");
        for r in &results {
            let v: Vec<String> = r.step_s.iter().map(|x| format!("{:.1}", x * 1e6)).collect();
            println!(
                "  {} {} rec {}: {}",
                r.placement,
                r.transport,
                if r.recorder { "on" } else { "off" },
                v.join(" ")
            );
        }
    }
    println!(
        "ratio = step time / (4 x {} hops per stage x rtt p50 / 2): 1 is the critical path at the speed of the wire",
        cp.hops_per_stage
    );
    println!(
        "cpu us/st = CPU time (user + system) of every process of the run (nodes, recorder, coordinator) per step, less that of a one-step run (start, join, end); the kernel counts in 10 ms ticks, so take it from runs of 1 s or more"
    );
    seal_cost(&results)?;
    println!(
        "deliveries per step with the earlier key layout (every port of a provider, every stage to the recorder): {old:.1} with the recorder, {old_no_rec:.1} without"
    );
    let many = results.first().map_or(0, |r| r.processes.len()) > 12 && !a.per_process;
    for r in &results {
        println!();
        println!(
            "per process, {} over {}, recorder {} (shares of each process's running time):",
            r.placement,
            r.transport,
            if r.recorder { "on" } else { "off" }
        );
        println!(
            "  {:<28} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12}",
            "process",
            "deliv/step",
            "publ/step",
            "computing",
            "publishing",
            "waiting",
            "transit mean"
        );
        let line = |name: &str, p: &Proc| {
            let run = p.running_s.max(1e-12);
            let wait = (run - p.compute_s - p.publish_s).max(0.0);
            let transit = if p.timed > 0 {
                format!("{:.1} us", p.transit_s / p.timed as f64 * 1e6)
            } else {
                "-".to_owned()
            };
            println!(
                "  {:<28} {:>10.2} {:>10.2} {:>9.1}% {:>9.1}% {:>9.1}% {:>12}",
                name,
                (p.deliveries + p.unused) as f64 / r.steps as f64,
                p.publications as f64 / r.steps as f64,
                100.0 * p.compute_s / run,
                100.0 * p.publish_s / run,
                100.0 * wait / run,
                transit
            );
        };
        if !many {
            for p in &r.processes {
                line(&p.name, p);
            }
            continue;
        }
        // Many processes: the recorder, the busiest node process and their mean.
        let nodes: Vec<&Proc> = r
            .processes
            .iter()
            .filter(|p| !p.name.starts_with('_'))
            .collect();
        for p in r.processes.iter().filter(|p| p.name.starts_with('_')) {
            line(&p.name, p);
        }
        let busy = |p: &Proc| (p.compute_s + p.publish_s) / p.running_s.max(1e-12);
        if let Some(b) = nodes.iter().max_by(|x, y| busy(x).total_cmp(&busy(y))) {
            line(&format!("busiest: {}", b.name), b);
        }
        if !nodes.is_empty() {
            let k = nodes.len() as f64;
            let mean = Proc {
                name: String::new(),
                deliveries: (nodes.iter().map(|p| p.deliveries + p.unused).sum::<u64>() as f64 / k)
                    as u64,
                unused: 0,
                publications: (nodes.iter().map(|p| p.publications).sum::<u64>() as f64 / k) as u64,
                running_s: nodes.iter().map(|p| p.running_s).sum::<f64>() / k,
                compute_s: nodes.iter().map(|p| p.compute_s).sum::<f64>() / k,
                publish_s: nodes.iter().map(|p| p.publish_s).sum::<f64>() / k,
                transit_s: nodes.iter().map(|p| p.transit_s).sum::<f64>(),
                timed: nodes.iter().map(|p| p.timed).sum(),
            };
            line(&format!("mean of {} node processes", nodes.len()), &mean);
        }
    }
    if a.helics {
        println!();
        for p in placements {
            helics(a, p, &results)?;
        }
    }
    Ok((inproc, results))
}

/// Deliveries per step of one case, every process.
fn deliveries_per_step(r: &CaseResult) -> f64 {
    let d: u64 = r.processes.iter().map(|p| p.deliveries + p.unused).sum();
    d as f64 / r.steps as f64
}

/// The cost of the run key's seal (msgs `auth`: HMAC-SHA256 per message, verified by
/// every receiver): seal and open per message size, measured here, and what it comes
/// to per step at the counts of each case (an upper bound: every message at the
/// largest size).
fn seal_cost(results: &[CaseResult]) -> Result<()> {
    let key = msgs::RunKey::generate()?;
    let k = "asesim/bench-run/data/aircraft_node/some_port/1";
    let sizes = [64usize, 256, 1024, 2048];
    let mut per = Vec::new();
    for &n in &sizes {
        let env = vec![0x5au8; n];
        let mut buf = Vec::with_capacity(n + msgs::SEAL_LEN);
        let reps = 20_000u32;
        let t = Instant::now();
        for i in 0..reps {
            buf.clear();
            buf.extend_from_slice(&env);
            key.seal(k, u64::from(i) + 1, &mut buf);
        }
        let seal = t.elapsed().as_secs_f64() / f64::from(reps);
        let t = Instant::now();
        let mut ok = 0u32;
        for _ in 0..reps {
            ok += u32::from(key.open(k, std::hint::black_box(&buf)).is_ok());
        }
        let open = t.elapsed().as_secs_f64() / f64::from(reps);
        if ok != reps {
            bail!("the seal did not verify");
        }
        per.push((n, seal, open));
    }
    let text: Vec<String> = per
        .iter()
        .map(|(n, s, o)| format!("{n} B {:.2} + {:.2} us", s * 1e6, o * 1e6))
        .collect();
    println!(
        "seal (run key, HMAC-SHA256) per message, seal + open: {}",
        text.join(", ")
    );
    let (_, s_min, o_min) = per.first().copied().unwrap_or((0, 0.0, 0.0));
    let (_, s_max, o_max) = per.last().copied().unwrap_or((0, 0.0, 0.0));
    for r in results {
        let step = median(&r.step_s).max(1e-12);
        let pubs: u64 = r.processes.iter().map(|p| p.publications).sum();
        let pubs = pubs as f64 / r.steps as f64;
        let del = deliveries_per_step(r);
        let lo = pubs * s_min + del * o_min;
        let hi = pubs * s_max + del * o_max;
        println!(
            "  {} {}: {pubs:.1} publications + {del:.1} deliveries per step -> {:.1} us/step of CPU if every message is of {} B, {:.1} us if of {} B ({:.1}-{:.1} % of the step)",
            r.placement,
            r.transport,
            lo * 1e6,
            sizes[0],
            hi * 1e6,
            sizes[sizes.len() - 1],
            100.0 * lo / step,
            100.0 * hi / step
        );
    }
    Ok(())
}

/// CPU seconds per step of every process of one case (median run).
fn cpu_per_step(r: &CaseResult) -> f64 {
    let all: Vec<f64> = r
        .cpu_children_s
        .iter()
        .zip(&r.cpu_coordinator_s)
        .map(|(a, b)| a + b)
        .collect();
    median(&all) / (r.steps.max(2) - 1) as f64
}

/// How a placement spreads the processes over its cpus, beyond `--cpus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Spread {
    /// Each connected part's node processes on one cpu, the parts dealt round.
    Parts,
    /// The recorder alone on the last cpu, the node processes on the others.
    RecorderApart,
}

impl Spread {
    fn name(self) -> &'static str {
        match self {
            Self::Parts => "parts",
            Self::RecorderApart => "rec-apart",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        match s {
            "parts" => Some(Self::Parts),
            "rec-apart" => Some(Self::RecorderApart),
            _ => None,
        }
    }
}

/// A placement's `--cpus` rule, and its `:parts` or `:rec-apart` suffix.
fn split_parts(p: &str) -> (&str, Option<Spread>) {
    match p.rsplit_once(':') {
        Some((rule, m)) => match Spread::parse(m) {
            Some(m) => (rule, Some(m)),
            None => (p, None),
        },
        None => (p, None),
    }
}

/// The placement as given (`auto`), without the cpus it resolved to.
fn placement_rule(p: &str) -> &str {
    p.split(" (").next().unwrap_or(p)
}

/// The `--scale` summary: step time against the number of node processes.
fn print_scale(rows: &[(usize, f64, CaseResult)]) {
    println!();
    println!("== scale: step time against node processes (same critical path) ==");
    println!(
        "{:>6} {:<30} {:>12} {:>4} {:>9} {:>11} {:>9} {:>7} {:>10} {:>10} {:>9}",
        "procs",
        "placement",
        "trans",
        "rec",
        "rtt p50",
        "dist us/st",
        "x first",
        "ratio",
        "deliv/step",
        "cpu us/st",
        "cpu/step"
    );
    for (n, _inproc, r) in rows {
        let step = median(&r.step_s);
        let first = rows
            .iter()
            .find(|(_, _, q)| {
                placement_rule(&q.placement) == placement_rule(&r.placement)
                    && q.transport == r.transport
                    && q.recorder == r.recorder
            })
            .map_or(step, |(_, _, q)| median(&q.step_s));
        let limit = 4.0 * r.hops_per_stage as f64 * r.rtt_p50_s / 2.0;
        let cpu = cpu_per_step(r);
        println!(
            "{:>6} {:<30} {:>12} {:>4} {:>6.1} us {:>11.1} {:>9.2} {:>7.2} {:>10.1} {:>10.1} {:>9.2}",
            n,
            r.placement,
            r.transport,
            if r.recorder { "on" } else { "off" },
            r.rtt_p50_s * 1e6,
            step * 1e6,
            step / first,
            ratio(step, limit),
            deliveries_per_step(r),
            cpu * 1e6,
            cpu / step
        );
    }
    println!("x first = step time / step time of the first --scale with the same placement, transport and recorder");
    println!("cpu/step = CPU time of every process per step / step time: the cpus the run kept busy (1 = one cpu's worth)");
}

/// Step time / the critical path at the speed of the wire; NaN (printed `NaN`) when no
/// wire of a loop crosses processes (a limit of 0: the step is then bound by computing
/// and by the wires no one waits on, compared with `x inproc`).
fn ratio(step_s: f64, limit_s: f64) -> f64 {
    if limit_s > 0.0 {
        step_s / limit_s
    } else {
        f64::NAN
    }
}

/// The `--zenoh-config` of the case being measured, for every session this process
/// opens and every process it starts (one case at a time: the measurements are
/// sequential).
static ZENOH_CONFIG: Mutex<Option<PathBuf>> = Mutex::new(None);

fn zenoh_config() -> Option<PathBuf> {
    ZENOH_CONFIG.lock().ok().and_then(|c| c.clone())
}

fn set_zenoh_config(c: Option<PathBuf>) {
    if let Ok(mut g) = ZENOH_CONFIG.lock() {
        *g = c;
    }
}

/// A case's label for a zenoh configuration: the file's stem.
fn config_label(c: Option<&Path>) -> String {
    c.and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Adds `--zenoh-config` to a command, if one is given.
fn with_zenoh_config(c: &mut Command) {
    if let Some(f) = zenoh_config() {
        c.arg("--zenoh-config").arg(f);
    }
}

/// A zenoh transport between the processes of one host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Tcp,
    Unix,
}

impl Transport {
    fn parse(s: &str) -> Result<Self> {
        match s.trim() {
            "tcp" => Ok(Self::Tcp),
            "unix" | "unixsock" | "unixsock-stream" => Ok(Self::Unix),
            other => bail!("--transport must be tcp or unix, got '{other}'"),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Tcp => "tcp",
            Self::Unix => "unix",
        }
    }

    /// An endpoint a process can listen on and others connect to: a free loopback port,
    /// or a socket `{tag}.sock` in `dir`.
    fn hub(self, dir: &Path, tag: &str) -> Result<String> {
        match self {
            Self::Tcp => Ok(format!("tcp/127.0.0.1:{}", free_port()?)),
            Self::Unix => Ok(unix_endpoint(dir, tag)),
        }
    }

    /// The endpoint a peer listens on for the others of its mesh (a port of its own
    /// chosen by the system, or a socket `{tag}.sock` in `dir`).
    fn own(self, dir: &Path, tag: &str) -> String {
        match self {
            Self::Tcp => "tcp/127.0.0.1:0".to_owned(),
            Self::Unix => unix_endpoint(dir, tag),
        }
    }
}

fn unix_endpoint(dir: &Path, tag: &str) -> String {
    format!(
        "unixsock-stream/{}",
        dir.join(format!("{tag}.sock")).display()
    )
}

fn transports(a: &BenchArgs) -> Result<Vec<Transport>> {
    if a.transports.is_empty() {
        return Ok(vec![Transport::Tcp]);
    }
    let mut v = Vec::new();
    for t in &a.transports {
        let t = Transport::parse(t)?;
        if !v.contains(&t) {
            v.push(t);
        }
    }
    Ok(v)
}

fn recorders(a: &BenchArgs) -> Result<Vec<bool>> {
    if a.recorders.is_empty() {
        return Ok(vec![!a.no_recorder]);
    }
    let mut v = Vec::new();
    for r in &a.recorders {
        let r = match r.trim() {
            "on" | "yes" => true,
            "off" | "no" => false,
            other => bail!("--recorder must be on or off, got '{other}'"),
        };
        if !v.contains(&r) {
            v.push(r);
        }
    }
    if a.no_recorder && v.contains(&true) {
        bail!("--no-recorder contradicts --recorder on");
    }
    Ok(v)
}

/// CPU time (user + system) of this process and of its waited-for children, s
/// (`/proc/self/stat`, in clock ticks of 1/100 s).
fn cpu_times() -> Result<(f64, f64)> {
    let text = std::fs::read_to_string("/proc/self/stat")?;
    // Fields after the command name (which may hold spaces), from field 3 (state).
    let rest = text
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow!("/proc/self/stat: no command name"))?;
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(4)
        .map(|x| x.parse::<f64>().unwrap_or(0.0))
        .collect();
    if f.len() < 4 {
        bail!("/proc/self/stat: too few fields");
    }
    let tick = 0.01;
    Ok(((f[0] + f[1]) * tick, (f[2] + f[3]) * tick))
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
        let names = zbus::split_nodes(g);
        if names.len() < 2 {
            bail!("--colocate {g}: name at least two nodes, comma-separated");
        }
        out.push(names);
    }
    Ok(out)
}

fn count_processes(s: &Scenario, groups: &[Vec<String>]) -> usize {
    zbus::processes_of(s, groups).len()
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

/// Runs one placement's measurements (every transport and recorder case) in a child
/// started on its cpus.
fn child_case(
    a: &BenchArgs,
    v: &Variant,
    label: &str,
    transports: &[Transport],
) -> Result<Vec<CaseResult>> {
    let (rule, spread) = split_parts(label);
    let cpus: Cpus = rule.parse().map_err(|e| anyhow!("--cpus {label}: {e}"))?;
    let scenario = Scenario::load(&v.scenario, asesim_nodes::DISCIPLINES)?;
    let plan = placement::Placement::new(&cpus, 1, "--cpus")?
        .for_scenario(&scenario, &v.groups)
        .plan(0);
    let exe = std::env::current_exe()?;
    let mut c = Command::new(exe);
    c.arg("bench")
        .arg("--child")
        .arg(label)
        .arg("--child-plan")
        .arg(serde_json::to_string(&plan)?)
        .arg("--scenario")
        .arg(&v.scenario)
        .args(["--steps", &a.steps.to_string()])
        .args(["--pings", &a.pings.to_string()])
        .args(["--repeat", &a.repeat.to_string()]);
    for g in &v.colocate {
        c.args(["--colocate", g]);
    }
    for t in transports {
        c.args(["--transport", t.name()]);
    }
    for r in recorders(a)? {
        c.args(["--recorder", if r { "on" } else { "off" }]);
    }
    for f in &a.zenoh_config {
        c.arg("--zenoh-config").arg(f);
    }
    if let Some(m) = spread {
        c.args(["--spread", m.name()]);
    }
    c.stdout(Stdio::piped());
    // The child and everything it starts share the plan's cpus (the nodes' set: the
    // auto rule puts every process of a run on one cpu). The child, and so the round
    // trip, runs under SCHED_OTHER: the wire's fastest (a woken ping preempts the pong
    // at once; under SCHED_BATCH the same round trip reads 11 -> 15 us on one cpu), so
    // the ratio is taken against the best round trip, not one slowed to match. The
    // node processes it starts get the policy `asesim run` gives them.
    let child = placement::spawn_as(
        &mut c,
        plan.nodes.as_deref(),
        Some(placement::Policy::Other),
    )?;
    let out = child
        .wait_with_output()
        .context("the benchmark's child failed")?;
    if !out.status.success() {
        bail!("the benchmark of placement {label} failed: {}", out.status);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut v = Vec::new();
    for line in text.lines().filter_map(|l| l.strip_prefix("BENCH-RESULT ")) {
        let mut r: CaseResult = serde_json::from_str(line)?;
        r.placement = format!("{label} ({})", plan.describe());
        v.push(r);
    }
    if v.is_empty() {
        bail!("the benchmark of placement {label} printed no result");
    }
    Ok(v)
}

/// Every (transport, recorder) case of one placement, in this process (the child):
/// the round trip of each transport, then the distributed runs, the cases interleaved
/// within each repeat so that a drift of the machine touches them alike.
fn measure_case(
    a: &BenchArgs,
    label: &str,
    groups: &[Vec<String>],
    transports: &[Transport],
    recorders: &[bool],
) -> Result<Vec<CaseResult>> {
    let configs: Vec<Option<PathBuf>> = if a.zenoh_config.is_empty() {
        vec![None]
    } else {
        a.zenoh_config.iter().cloned().map(Some).collect()
    };
    // The round trip of each (configuration, transport).
    let mut rtts = Vec::new();
    for c in &configs {
        set_zenoh_config(c.clone());
        for &t in transports {
            rtts.push(((c.clone(), t), round_trip(a.pings, t)?));
        }
    }
    let cases: Vec<(Transport, bool, Option<PathBuf>)> = configs
        .iter()
        .flat_map(|c| {
            transports
                .iter()
                .flat_map(move |&t| recorders.iter().map(move |&r| (t, r, c.clone())))
        })
        .collect();
    let mut step_s: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut cpu_kids: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut cpu_self: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut last: Vec<Option<(zbus::RunSummary, lockstep::CriticalPath)>> =
        (0..cases.len()).map(|_| None).collect();
    // The CPU time of a run of one step: what starting, joining and ending cost, taken
    // off the CPU time of each measured run.
    let mut cpu_base: Vec<(f64, f64)> = Vec::new();
    for (ci, (t, record, zc)) in cases.iter().enumerate() {
        let (t, record) = (*t, *record);
        set_zenoh_config(zc.clone());
        let tag = format!("b{ci}{}{}", t.name(), if record { "r" } else { "n" });
        let (s, _t) = with_steps(&a.scenario, 1, &tag)?;
        let dir = std::env::temp_dir().join(format!("asesim-bench-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let before = cpu_times()?;
        let r = distributed(&s, &dir, record, groups, t);
        let after = cpu_times()?;
        let _ = std::fs::remove_dir_all(&dir);
        r?;
        cpu_base.push((after.0 - before.0, after.1 - before.1));
    }
    for i in 0..a.repeat {
        for (k, (t, record, zc)) in cases.iter().enumerate() {
            let (t, record) = (*t, *record);
            set_zenoh_config(zc.clone());
            let tag = format!("d{i}c{k}{}{}", t.name(), if record { "r" } else { "n" });
            let (s, _t) = with_steps(&a.scenario, a.steps, &tag)?;
            let dir =
                std::env::temp_dir().join(format!("asesim-bench-{}-{tag}", std::process::id()));
            std::fs::create_dir_all(&dir)?;
            let before = cpu_times()?;
            let summary = distributed(&s, &dir, record, groups, t);
            let after = cpu_times()?;
            let _ = std::fs::remove_dir_all(&dir);
            let summary = summary?;
            step_s[k].push(summary.wall.as_secs_f64() / a.steps as f64);
            let (b_self, b_kids) = cpu_base.get(k).copied().unwrap_or_default();
            cpu_self[k].push(after.0 - before.0 - b_self);
            cpu_kids[k].push(after.1 - before.1 - b_kids);
            last[k] = Some((summary, s.critical_path(&|n| process_label(groups, n))));
        }
    }
    let s = |ns: u64| ns as f64 * 1e-9;
    let mut out = Vec::new();
    for (k, (t, record, zc)) in cases.iter().enumerate() {
        let (t, record) = (*t, *record);
        let Some((summary, cp)) = last[k].take() else {
            bail!("no run");
        };
        let (p50, p90) = rtts
            .iter()
            .find(|((c, x), _)| c == zc && *x == t)
            .map_or((f64::NAN, f64::NAN), |(_, r)| *r);
        let cl = config_label(zc.as_deref());
        out.push(CaseResult {
            placement: label.to_owned(),
            transport: if cl.is_empty() {
                t.name().to_owned()
            } else {
                format!("{}/{cl}", t.name())
            },
            recorder: record,
            cpu_children_s: std::mem::take(&mut cpu_kids[k]),
            cpu_coordinator_s: std::mem::take(&mut cpu_self[k]),
            rtt_p50_s: p50,
            rtt_p90_s: p90,
            step_s: std::mem::take(&mut step_s[k]),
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
        });
    }
    Ok(out)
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

/// A folder removed (with what it holds) when dropped.
struct TempDir(PathBuf);
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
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

/// One distributed run, its processes started as `asesim run` starts them (the
/// coordinator an `asesim-clock` of its own, which writes the summary with every
/// process's figures as JSON). Node processes run with `--hop-timing`.
fn distributed(
    s: &Scenario,
    dir: &Path,
    record: bool,
    groups: &[Vec<String>],
    transport: Transport,
) -> Result<zbus::RunSummary> {
    let bins = crate::launch::bin_dir()?;
    // --spread: where the recorder and each node process go within this process's
    // cpus (None: they inherit the whole set).
    let allowed = placement::allowed_cpus()?;
    let part = placement::connected_parts(s, groups);
    let node_cpus = |name: &str| -> Option<Vec<usize>> {
        match spread() {
            Some(Spread::Parts) => {
                let k = part.get(name)?;
                allowed.get(k % allowed.len().max(1)).map(|&c| vec![c])
            }
            Some(Spread::RecorderApart) if allowed.len() > 1 => {
                Some(allowed[..allowed.len() - 1].to_vec())
            }
            // The placement's own rule (auto deals independent parts round the cpus).
            _ => child_plan().and_then(|p| p.node_cpus(part.get(name).copied().unwrap_or(0))),
        }
    };
    let recorder_cpus: Option<Vec<usize>> = match spread() {
        Some(Spread::RecorderApart) if allowed.len() > 1 => allowed.last().map(|&c| vec![c]),
        // The placement's own cpus for the recorder (e.g. auto's spare cpu).
        _ => child_plan().and_then(|p| p.recorder),
    };
    let hub = transport.hub(dir, "clock")?;
    let run_id = s.run().name.clone();
    let scen = s.path.display().to_string();
    let mut kids = Kids(Vec::new());
    let summary_path = dir.join("summary.json");
    let mut c = Command::new(bins.join("asesim-clock"));
    c.args(["--scenario", &scen, "--run-id", &run_id, "--listen", &hub])
        .arg("--summary-json")
        .arg(&summary_path)
        .stdout(Stdio::null());
    if !record {
        c.arg("--no-recorder");
    }
    with_zenoh_config(&mut c);
    let clock_cpus = child_plan().and_then(|p| p.clock);
    kids.0.push(
        placement::spawn_as(
            &mut c,
            clock_cpus.as_deref(),
            Some(placement::Policy::Other),
        )
        .context("cannot start asesim-clock")?,
    );
    // Every peer connects to the coordinator and listens on an endpoint of its own,
    // through which gossip meshes the peers.
    let common = |c: &mut Command, own: &str| {
        c.args(["--scenario", &scen, "--run-id", &run_id])
            .args(["--connect", &hub, "--listen"])
            .arg(transport.own(dir, own));
        with_zenoh_config(c);
    };
    if record {
        let mut c = Command::new(bins.join("asesim-recorder"));
        common(&mut c, "recorder");
        c.arg("--out").arg(dir.join("bench.mcap"));
        kids.0.push(
            placement::spawn_as(
                &mut c,
                recorder_cpus.as_deref(),
                Some(placement::Policy::Other),
            )
            .context("cannot start asesim-recorder")?,
        );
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
        common(&mut c, &format!("p{}", kids.0.len()));
        c.arg("--hop-timing");
        c.args(["--node", &group.join(",")]);
        let cpu = node_cpus(name);
        // The policy `asesim run` gives a node process on these cpus.
        let policy = placement::node_policy(cpu.as_deref())?;
        kids.0.push(
            placement::spawn_as(&mut c, cpu.as_deref(), policy)
                .with_context(|| format!("cannot start {}", bin.display()))?,
        );
        started.extend(group);
    }
    // The coordinator, started first as `asesim run` starts it: a process of its own,
    // on the placement's coordinator cpus, under SCHED_OTHER.
    let status = kids.0[0]
        .wait()
        .context("cannot wait for the benchmark's coordinator")?;
    if !status.success() {
        bail!("the benchmark's coordinator (asesim-clock) failed: {status}");
    }
    let text = std::fs::read_to_string(&summary_path)
        .with_context(|| format!("cannot read {}", summary_path.display()))?;
    let summary: zbus::RunSummary = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a run summary", summary_path.display()))?;
    for c in &mut kids.0 {
        let _ = c.wait();
    }
    kids.0.clear();
    Ok(summary)
}

/// The plan of the placement being measured, set by the child from its label. The child
/// runs on the nodes' cpus, which the node processes and the ping-pong inherit; the
/// recorder and the coordinator are confined to the plan's cpus for them.
static PLAN: Mutex<Option<placement::Plan>> = Mutex::new(None);

/// The child's plan (`None` outside a child).
fn child_plan() -> Option<placement::Plan> {
    PLAN.lock().ok().and_then(|g| g.clone())
}

/// The child's `--spread`.
static SPREAD: Mutex<Option<Spread>> = Mutex::new(None);

fn spread() -> Option<Spread> {
    SPREAD.lock().ok().and_then(|g| *g)
}

fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}

/// p50 and p90 of the round trip of a 256-byte message to a second process and back
/// over `transport`,
/// with subscriber callbacks on both ends (each ping is sent from the callback that
/// received the previous pong): the same path a lockstep hop takes.
fn round_trip(n: usize, transport: Transport) -> Result<(f64, f64)> {
    round_trip_shaped(n, transport, RttShape::default())
}

fn round_trip_shaped(n: usize, transport: Transport, shape: RttShape) -> Result<(f64, f64)> {
    let dir = std::env::temp_dir().join(format!("asesim-bench-rtt-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let r = round_trip_on(n, &transport.hub(&dir, "ping")?, shape);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

/// The keys of a round trip: the subscribers on the exact keys of the pings and pongs
/// (`asesim/bench/ping/1`) or on wildcards (`asesim/bench/ping/*`), and `extra` other
/// subscriptions declared by each end, which fill both ends' routing tables.
#[derive(Debug, Clone, Copy)]
struct RttShape {
    wildcard: bool,
    extra: usize,
    /// Payload of a ping, bytes.
    bytes: usize,
    /// Connect to the endpoint (a pong started elsewhere answers) instead of listening
    /// on it and starting the pong.
    remote: bool,
}

impl Default for RttShape {
    fn default() -> Self {
        Self {
            wildcard: false,
            extra: 0,
            bytes: 256,
            remote: false,
        }
    }
}

impl RttShape {
    fn sub_key(self, what: &str) -> String {
        if self.wildcard {
            format!("asesim/bench/{what}/*")
        } else {
            format!("asesim/bench/{what}/1")
        }
    }

    fn pub_key(what: &str) -> String {
        format!("asesim/bench/{what}/1")
    }

    /// Declares the extra subscriptions (kept while the returned values live).
    fn extra_subscribers(
        self,
        session: &zenoh::Session,
        side: &str,
    ) -> Result<Vec<zenoh::pubsub::Subscriber<()>>> {
        (0..self.extra)
            .map(|i| {
                session
                    .declare_subscriber(format!("asesim/bench/extra/{side}{i}/*"))
                    .callback(|_| {})
                    .wait()
                    .map_err(|e| anyhow!("{e}"))
            })
            .collect()
    }
}

/// `--rtt-bytes`: the round trip against the payload size.
fn rtt_sizes(a: &BenchArgs, transports: &[Transport]) -> Result<()> {
    println!(
        "round trip (p50 / p90, us) against the payload, {} pings{}",
        a.pings,
        zenoh_config().map_or_else(String::new, |f| format!(", zenoh config {}", f.display()))
    );
    for &t in transports {
        for &bytes in &a.rtt_bytes {
            let r = round_trip_shaped(
                a.pings,
                t,
                RttShape {
                    bytes: bytes.max(1),
                    ..RttShape::default()
                },
            )?;
            println!(
                "{:<6} {:>9} B {:>9.1} / {:>9.1}",
                t.name(),
                bytes,
                r.0 * 1e6,
                r.1 * 1e6
            );
        }
    }
    Ok(())
}

/// `--rtt-tables`: the round trip against the size of the routing tables.
fn rtt_tables(a: &BenchArgs, transports: &[Transport]) -> Result<()> {
    println!(
        "round trip (p50 / p90, us) against other subscriptions declared by each end, {} pings",
        a.pings
    );
    println!(
        "{:<6} {:>7} {:>22} {:>22}",
        "trans", "extra", "exact subscriber key", "wildcard (.../*)"
    );
    for &t in transports {
        for extra in [0usize, 50, 200, 800] {
            let e = round_trip_shaped(
                a.pings,
                t,
                RttShape {
                    wildcard: false,
                    extra,
                    ..RttShape::default()
                },
            )?;
            let w = round_trip_shaped(
                a.pings,
                t,
                RttShape {
                    wildcard: true,
                    extra,
                    ..RttShape::default()
                },
            )?;
            println!(
                "{:<6} {:>7} {:>11.1} / {:>7.1} {:>11.1} / {:>7.1}",
                t.name(),
                extra,
                e.0 * 1e6,
                e.1 * 1e6,
                w.0 * 1e6,
                w.1 * 1e6
            );
        }
    }
    Ok(())
}

fn round_trip_on(n: usize, ep: &str, shape: RttShape) -> Result<(f64, f64)> {
    let ep = ep.to_owned();
    let z = if shape.remote {
        zbus::ZenohArgs {
            connect: vec![ep.clone()],
            zenoh_config: zenoh_config(),
            ..Default::default()
        }
    } else {
        zbus::ZenohArgs {
            listen: vec![ep.clone()],
            zenoh_config: zenoh_config(),
            ..Default::default()
        }
    };
    let session = z.open()?;
    let publ = Arc::new(
        session
            .declare_publisher(RttShape::pub_key("ping"))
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
    let payload = vec![0u8; shape.bytes.max(1)];
    let sub = {
        let (publ, times, count, armed, payload) = (
            Arc::clone(&publ),
            Arc::clone(&times),
            Arc::clone(&count),
            Arc::clone(&armed),
            payload.clone(),
        );
        session
            .declare_subscriber(shape.sub_key("pong"))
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
    let _extra = shape.extra_subscribers(&session, "ping")?;
    let exe = std::env::current_exe()?;
    let mut pong = Command::new(exe);
    pong.args(["bench", "--pong", &ep])
        .args(["--pong-keys", if shape.wildcard { "wild" } else { "exact" }])
        .args(["--pong-extra", &shape.extra.to_string()]);
    with_zenoh_config(&mut pong);
    let _kid = Kids(if shape.remote {
        Vec::new()
    } else {
        vec![pong.spawn()?]
    });
    // Wait until the echo works.
    let t = Instant::now();
    loop {
        publ.put(payload.as_slice())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
        let limit = if shape.remote { 60 } else { 20 };
        if t.elapsed() > Duration::from_secs(limit) {
            bail!("the pong process did not answer within {limit} s");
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

fn pong(ep: &str, shape: RttShape) -> Result<()> {
    let z = zbus::ZenohArgs {
        connect: vec![ep.to_owned()],
        zenoh_config: zenoh_config(),
        ..Default::default()
    };
    let session = z.open()?;
    let _extra = shape.extra_subscribers(&session, "pong")?;
    let publ = session
        .declare_publisher(RttShape::pub_key("pong"))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    // Answered in the callback itself; ends when the parent kills it.
    let _sub = session
        .declare_subscriber(shape.sub_key("ping"))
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
    let cpus: Cpus = split_parts(label)
        .0
        .parse()
        .map_err(|e| anyhow!("--cpus {label}: {e}"))?;
    let plan = placement::Placement::new(&cpus, 1, "--cpus")?.plan(0);
    let mut c = Command::new("python3");
    c.arg(&script)
        .arg("--scenario")
        .arg(&a.scenario)
        .args(["--steps", &a.steps.to_string()]);
    c.stdout(Stdio::piped());
    // HELICS's processes on the same cpus as asesim's nodes, under SCHED_OTHER: as its
    // users run it (SCHED_BATCH is asesim's choice for its own nodes).
    let out = placement::spawn_as(
        &mut c,
        plan.nodes.as_deref(),
        Some(placement::Policy::Other),
    )?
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
