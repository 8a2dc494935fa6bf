//! `asesim bench`: the lockstep's speed, measured side by side in one run.
//!
//! Prints steps per second of the oscillator in-process and distributed (one process
//! per node), the raw zenoh round trip between two processes on this machine, and the
//! ratio step time / round trip, whose ideal is the protocol's critical path (4 round
//! trips per step for the oscillator). With `--pinned` everything also runs a second
//! time on one core (`taskset -c 0`), as DESIGN.md asks.
//!
//! `asesim bench --f16` measures the F-16 instead (configs/scenarios/f16_level.toml:
//! rigid body, aerodynamics, engine, controls): in-process at dt = 1/120 s and 1 ms
//! (the trimmed 20 s flight repeated until `--min-wall-s` has passed), then distributed
//! at the scenario's dt, all in one run (issue 3 item 8, BENCHMARKS.md "F-16").

use anyhow::{anyhow, bail, Context, Result};
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, NullSink, Scenario};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// The scenario to benchmark.
    #[arg(long, default_value = "configs/scenarios/oscillator.toml")]
    scenario: PathBuf,
    /// Steps of the distributed run.
    #[arg(long, default_value_t = 5000)]
    steps: u64,
    /// Steps of the in-process run.
    #[arg(long, default_value_t = 2_000_000)]
    steps_in_process: u64,
    /// Round trips to time.
    #[arg(long, default_value_t = 2000)]
    pings: usize,
    /// Also run everything pinned to one core.
    #[arg(long)]
    pinned: bool,
    /// Run the distributed case without the recorder (to see what recording costs).
    #[arg(long)]
    no_recorder: bool,
    /// Benchmark the F-16 (configs/scenarios/f16_level.toml): in-process at dt = 1/120 s
    /// and 1 ms, and distributed.
    #[arg(long)]
    f16: bool,
    /// Wall time of each in-process F-16 measurement, s.
    #[arg(long, default_value_t = 3.0)]
    min_wall_s: f64,
    /// (internal) answer pings on this endpoint.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// (internal) this is the pinned re-run.
    #[arg(long, hide = true)]
    pinned_child: bool,
}

pub fn run(a: &BenchArgs) -> Result<()> {
    if let Some(ep) = &a.pong {
        return pong(ep);
    }
    let label = if a.pinned_child {
        "pinned to one core (taskset -c 0)"
    } else {
        "left to the scheduler"
    };
    println!("== asesim bench: {} ==", label);
    let dir = std::env::temp_dir().join(format!("asesim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    if a.f16 {
        let r = f16(a, &dir);
        let _ = std::fs::remove_dir_all(&dir);
        r?;
        return pinned_rerun(a);
    }

    // In-process.
    let (s, _t1) = with_steps(&a.scenario, a.steps_in_process, "inproc")?;
    let mut ip = InProcess::new(&s)?;
    let t = Instant::now();
    ip.run(&mut NullSink)?;
    let inproc = t.elapsed();
    let inproc_sps = a.steps_in_process as f64 / inproc.as_secs_f64();
    println!(
        "in-process:   {:>12.0} steps/s  ({:.3} us/step, {} steps)",
        inproc_sps,
        1e6 / inproc_sps,
        a.steps_in_process
    );

    // Raw round trip.
    let rtt = round_trip(a.pings)?;
    println!(
        "zenoh round trip (2 processes, loopback tcp, 256 B): p50 {:.1} us  p90 {:.1} us",
        rtt.0 * 1e6,
        rtt.1 * 1e6
    );

    // Distributed.
    let (s, _t2) = with_steps(&a.scenario, a.steps, "dist")?;
    let summary = distributed(&s, &dir, !a.no_recorder)?;
    let step_s = summary.wall.as_secs_f64() / a.steps as f64;
    println!(
        "distributed:  {:>12.0} steps/s  ({:.1} us/step, {} steps, {} hops per stage, with the recorder)",
        1.0 / step_s,
        step_s * 1e6,
        a.steps,
        s.hops_per_stage
    );
    println!(
        "step time / round trip: {:.2}  (the protocol's critical path is {} round trips per step)",
        step_s / rtt.0,
        2 * s.hops_per_stage
    );
    for n in &summary.nodes {
        println!(
            "  {:<12} computing {:>5.1}%  waiting {:>5.1}%",
            n.name,
            100.0 * n.compute.as_secs_f64() / summary.wall.as_secs_f64(),
            100.0 * n.wait.as_secs_f64() / summary.wall.as_secs_f64()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);

    pinned_rerun(a)
}

/// With `--pinned`, everything once more on one core.
fn pinned_rerun(a: &BenchArgs) -> Result<()> {
    if a.pinned && !a.pinned_child {
        let exe = std::env::current_exe()?;
        let st = Command::new("taskset")
            .args(["-c", "0"])
            .arg(exe)
            .args(["bench", "--pinned-child", "--scenario"])
            .arg(&a.scenario)
            .args(["--steps", &a.steps.to_string()])
            .args(["--steps-in-process", &a.steps_in_process.to_string()])
            .args(["--pings", &a.pings.to_string()])
            .args(["--min-wall-s", &a.min_wall_s.to_string()])
            .args(if a.f16 { &["--f16"][..] } else { &[][..] })
            .status()
            .context("cannot run taskset (package util-linux)")?;
        if !st.success() {
            bail!("the pinned benchmark failed: {st}");
        }
    }
    Ok(())
}

const F16: &str = "configs/scenarios/f16_level.toml";

/// The F-16 benchmark (see the module docs).
fn f16(a: &BenchArgs, dir: &Path) -> Result<()> {
    let scenario = Path::new(F16);
    if !(a.min_wall_s.is_finite() && a.min_wall_s > 0.0) {
        bail!("--min-wall-s must be > 0, got {}", a.min_wall_s);
    }
    for (label, dt) in [("1/120 s", 1.0f64 / 120.0), ("1 ms", 1e-3)] {
        // The scenario's 20 s of trimmed flight at this step.
        let steps = (20.0 / dt).round() as u64;
        let (s, _t) = with_run(scenario, Some(dt), steps, "f16")?;
        let (mut total, mut wall) = (0u64, Duration::ZERO);
        while wall.as_secs_f64() < a.min_wall_s {
            let mut ip = InProcess::new(&s)?;
            let t = Instant::now();
            ip.run(&mut NullSink)?;
            wall += t.elapsed();
            total += steps;
        }
        let sps = total as f64 / wall.as_secs_f64();
        println!(
            "F-16 in-process, dt = {label:<8} {:>10.0} steps/s  ({:.2} us/step, {total} steps, {:.0}x real time)",
            sps,
            1e6 / sps,
            sps * dt
        );
    }
    let rtt = round_trip(a.pings)?;
    println!(
        "zenoh round trip (2 processes, loopback tcp, 256 B): p50 {:.1} us  p90 {:.1} us",
        rtt.0 * 1e6,
        rtt.1 * 1e6
    );
    let (s, _t) = with_run(scenario, None, a.steps, "f16dist")?;
    let summary = distributed(&s, dir, !a.no_recorder)?;
    let step_s = summary.wall.as_secs_f64() / a.steps as f64;
    println!(
        "F-16 distributed, dt = {} s: {:>8.0} steps/s  ({:.1} us/step, {} steps, {} nodes, {} hops per stage, {})",
        s.run().dt_s,
        1.0 / step_s,
        step_s * 1e6,
        a.steps,
        s.nodes.len(),
        s.hops_per_stage,
        if a.no_recorder { "no recorder" } else { "with the recorder" }
    );
    println!(
        "step time / round trip: {:.2}  (the protocol's critical path is {} round trips per step)",
        step_s / rtt.0,
        2 * s.hops_per_stage
    );
    for n in &summary.nodes {
        println!(
            "  {:<12} computing {:>5.1}%  waiting {:>5.1}%",
            n.name,
            100.0 * n.compute.as_secs_f64() / summary.wall.as_secs_f64(),
            100.0 * n.wait.as_secs_f64() / summary.wall.as_secs_f64()
        );
    }
    Ok(())
}

/// A copy of the scenario with `steps` steps, written beside the original (so that
/// its relative paths still resolve) as `.bench-<pid>-<tag>.toml`.
fn with_steps(scenario: &Path, steps: u64, tag: &str) -> Result<(Scenario, Temp)> {
    with_run(scenario, None, steps, tag)
}

/// [`with_steps`] with the step `dt_s` too (default: the scenario's).
fn with_run(scenario: &Path, dt_s: Option<f64>, steps: u64, tag: &str) -> Result<(Scenario, Temp)> {
    let (mut f, _): (ScenarioFile, String) = load_toml(scenario)?;
    if let Some(dt) = dt_s {
        f.run.dt_s = dt;
    }
    f.run.t_end_s = f.run.t0_s + steps as f64 * f.run.dt_s;
    f.run.name = format!("bench-{}-{tag}", std::process::id());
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

fn distributed(s: &Scenario, dir: &Path, record: bool) -> Result<zbus::RunSummary> {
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
    let mut c = Command::new(bins.join("asesim-recorder"));
    c.args([
        "--scenario",
        &scen,
        "--run-id",
        &run_id,
        "--connect",
        &hub,
        "--listen",
        "tcp/127.0.0.1:0",
    ]);
    c.arg("--out").arg(dir.join("bench.mcap"));
    kids.0
        .push(c.spawn().context("cannot start asesim-recorder")?);
    for n in &s.nodes {
        let mut c = Command::new(bins.join(n.discipline.binary));
        c.args([
            "--scenario",
            &scen,
            "--run-id",
            &run_id,
            "--connect",
            &hub,
            "--listen",
            "tcp/127.0.0.1:0",
        ]);
        c.args(["--node", &n.config.name]);
        kids.0.push(
            c.spawn()
                .with_context(|| format!("cannot start {}", n.discipline.binary))?,
        );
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

/// p50 and p90 of the round trip of a 256-byte message to a second process and back.
fn round_trip(n: usize) -> Result<(f64, f64)> {
    let port = free_port()?;
    let ep = format!("tcp/127.0.0.1:{port}");
    let z = zbus::ZenohArgs {
        listen: vec![ep.clone()],
        ..Default::default()
    };
    let session = z.open()?;
    let (tx, rx) = mpsc::channel::<()>();
    let _sub = session
        .declare_subscriber("asesim/bench/pong")
        .callback(move |_| {
            let _ = tx.send(());
        })
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let publ = session
        .declare_publisher("asesim/bench/ping")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let exe = std::env::current_exe()?;
    let _kid = Kids(vec![Command::new(exe)
        .args(["bench", "--pong", &ep])
        .spawn()?]);
    let payload = vec![0u8; 256];
    // Wait until the echo works.
    let t = Instant::now();
    loop {
        publ.put(payload.clone())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
        if t.elapsed() > Duration::from_secs(20) {
            bail!("the pong process did not answer within 20 s");
        }
    }
    while rx.try_recv().is_ok() {}
    let mut v = Vec::with_capacity(n);
    for i in 0..n + 200 {
        let t = Instant::now();
        publ.put(payload.clone())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        rx.recv_timeout(Duration::from_secs(5))
            .map_err(|_| anyhow!("a pong was lost"))?;
        if i >= 200 {
            v.push(t.elapsed().as_secs_f64());
        }
    }
    v.sort_by(f64::total_cmp);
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
    let sub = session
        .declare_subscriber("asesim/bench/ping")
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    // Ends when the parent kills it.
    while let Ok(s) = sub.recv() {
        publ.put(s.payload().clone())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}
