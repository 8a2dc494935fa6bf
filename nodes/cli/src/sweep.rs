//! `asesim sweep`: a parameter sweep in parallel with the in-process runner (or, with
//! `--distributed`, each point a distributed run as `asesim run` makes it), damping
//! identified at each point, the boundary by bisection, CSV and a plot with the
//! linearized eigenvalues overlaid. The analysis is in crate `stability`.

use crate::placement::Placement;
use anyhow::{bail, Result};
use lockstep::Scenario;
use stability::record::Series;
use stability::StabilityError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Debug, Clone, clap::Args)]
#[command(after_help = SWEEP_EXAMPLES)]
pub struct SweepArgs {
    /// The scenario file.
    #[arg(required_unless_present = "collect")]
    pub scenario: Option<PathBuf>,
    /// The parameter and its range: `NODE.params.FIELD=from..to[:n]` or `run.dt_s=...`.
    #[arg(
        long,
        value_name = "PATH=from..to[:n]",
        required_unless_present = "collect"
    )]
    pub vary: Option<String>,
    /// Channels to identify from (`/node/port:field` or `/node/port`); default all.
    #[arg(long, value_name = "/node/port[:field]")]
    pub channel: Vec<String>,
    /// Time window of the identification, s.
    #[arg(long, value_name = "t0..t1")]
    pub window: Option<String>,
    /// Relative width to which the boundary is bisected.
    #[arg(long, default_value_t = 1e-3)]
    pub tol: f64,
    /// Points of each bisection round (default: the machine's cores in-process, 1 with
    /// --distributed; 8 with --emit): the boundary's bracket depends on it (each round
    /// divides it by K+1), so give it to find the same boundary on another machine.
    /// Also the default of --jobs. With --collect: the old name of --jobs.
    #[arg(long, value_name = "K")]
    pub threads: Option<usize>,
    /// Points evaluated at once: runs, linearizations and the bisection rounds' runs
    /// (default: --threads if given, else the machine's cores in-process and 1 with
    /// --distributed); with --collect, the recordings read and points linearized at
    /// once. No number depends on it: the table, CSVs, figure and boundaries of
    /// --jobs 1 and --jobs N are the same bits. A linearization run alone (the
    /// linearized boundary's bisection) evaluates its Jacobian's columns on --jobs
    /// threads.
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run every point as a distributed run (coordinator, recorder and one process
    /// per node over zenoh on loopback, as `asesim run` does), each with its own run id,
    /// and identify the damping from its recording.
    #[arg(long)]
    pub distributed: bool,
    /// With --distributed: where the processes of each point go. `auto` (default):
    /// the nodes of a point on one cpu, points running at once on distinct cpus (slot
    /// i on the (i mod n)-th allowed cpu), coordinators and recorders on the cpus no
    /// point's nodes use (or with their nodes if none is left); `none`: left to the
    /// scheduler; a cpu list (`0`, `0,1`, `0-1`): every process of every point
    /// confined to it. See docs/distributed.md, "CPU placement".
    #[arg(long, value_name = "LIST|auto|none")]
    pub cpus: Option<crate::placement::Cpus>,
    /// With --distributed: run these nodes of each point in one process (repeatable,
    /// `a,b,c` each; as `asesim run --colocate`): a point's exchanges inside a group cost
    /// no hop, so a point whose nodes all share one group runs at about its in-process
    /// speed plus the start of its processes. The recordings are the same bits.
    #[arg(long, value_name = "NODE,NODE...", requires = "distributed")]
    pub colocate: Vec<String>,
    /// With --distributed: the folder for the points' recordings (default: next to
    /// --out, in PREFIX_runs/); they are kept.
    #[arg(long, value_name = "DIR")]
    pub runs_dir: Option<PathBuf>,
    /// Output prefix: writes PREFIX.csv, PREFIX_eigen.csv and PREFIX.svg (or --plot)
    /// (default: recordings/sweep; with --collect, DIR/sweep).
    #[arg(long, value_name = "PREFIX")]
    pub out: Option<PathBuf>,
    /// The figure (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Run nothing: write every point as an independent run into DIR (its scenario,
    /// the files it reads, one command line each, a Slurm job-array script and a
    /// command list for GNU parallel, manifest.json), to be run anywhere, then
    /// `--collect DIR`. See docs/sweeps.md.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["collect", "distributed", "cpus", "runs_dir", "out", "plot"])]
    pub emit: Option<PathBuf>,
    /// Read the recordings of a sweep written by --emit: the table, CSV, plot and
    /// boundary of the in-process sweep; names every point whose recording is missing
    /// or failed and uses the rest; emits the next bisection round when the boundary
    /// needs points that were never run.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scenario", "vary", "channel", "window", "tol", "distributed", "cpus", "runs_dir"])]
    pub collect: Option<PathBuf>,
    /// With --collect: refuse (write nothing, exit non-zero) when a point is missing or
    /// failed.
    #[arg(long, requires = "collect")]
    pub strict: bool,
}

const SWEEP_EXAMPLES: &str = "\
Examples:
  asesim sweep configs/scenarios/typical_section_flutter.toml --vary aero.params.speed_m_s=1.8..2.6:5
  asesim sweep configs/scenarios/typical_section_flutter.toml --vary aero.params.speed_m_s=1.8..2.6:3 --distributed
  asesim sweep configs/scenarios/typical_section_flutter.toml --vary aero.params.speed_m_s=1.8..2.6:3 --distributed --colocate wing,aero
  # On a cluster: write the points, run them (Slurm or GNU parallel), collect.
  asesim sweep configs/scenarios/typical_section_flutter.toml --vary aero.params.speed_m_s=1.8..2.6:5 \\
      --channel '/wing/strips:twist_rad[0]' --threads 4 --emit /tmp/ts_sweep
  cd /tmp/ts_sweep && sbatch slurm_round0.sh          # or: parallel < commands_round0.txt
  asesim sweep --collect /tmp/ts_sweep                # table, CSV, plot, boundary; or the next round to run
  # ASESIM=/path/to/asesim when asesim is not on the PATH of the machines that run the points.";

pub fn run(a: &SweepArgs) -> Result<()> {
    if let Some(dir) = &a.collect {
        return crate::sweep_emit::collect(a, dir);
    }
    let (Some(scenario), Some(vary)) = (&a.scenario, &a.vary) else {
        bail!("asesim sweep needs a scenario and --vary (or --collect DIR)");
    };
    let vary: stability::sweep::Vary = vary.parse()?;
    if let Some(dir) = &a.emit {
        return crate::sweep_emit::emit(a, scenario, &vary, dir);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("recordings/sweep"));
    let mut opts = stability::sweep::SweepOptions {
        channels: a.channel.clone(),
        tol_rel: a.tol,
        ..Default::default()
    };
    opts.assess.window = a
        .window
        .as_deref()
        .map(crate::assess::parse_window)
        .transpose()?;
    if a.distributed {
        // One point at a time unless told: a distributed point already spreads over
        // the cores (its nodes, coordinator and recorder; docs/distributed.md), and its
        // lockstep is bound by the latency of its hops, which a second point's
        // processes on the same cores lengthen (BENCHMARKS.md, "Sweeps").
        opts.threads = 1;
        opts.jobs = 1;
    } else if a.cpus.is_some() {
        bail!("--cpus places the processes of a --distributed sweep; an in-process sweep runs in this process (use taskset)");
    }
    if let Some(t) = a.threads {
        opts.threads = t.max(1);
        opts.jobs = opts.threads;
    }
    if let Some(j) = a.jobs {
        opts.jobs = j.max(1);
    }
    if a.distributed {
        let dir = a.runs_dir.clone().unwrap_or_else(|| {
            let mut d = out.clone().into_os_string();
            d.push("_runs");
            PathBuf::from(d)
        });
        std::fs::create_dir_all(&dir)?;
        let placement = Placement::new(&a.cpus.clone().unwrap_or_default(), opts.jobs, "--cpus")?;
        println!("{}", placement.describe());
        let colocate = if a.colocate.is_empty() {
            Vec::new()
        } else {
            let s = Scenario::load(scenario, asesim_nodes::DISCIPLINES)
                .map_err(|e| anyhow::anyhow!("{}: {e}", scenario.display()))?;
            crate::launch::parse_colocate(&s, &a.colocate)?
        };
        opts.runner = Some(std::sync::Arc::new(DistributedRunner::new(
            dir, placement, colocate,
        )));
    }
    let t = std::time::Instant::now();
    // A progress display (hidden when stderr is not a terminal): points run so far,
    // the grid's and then the bisection's.
    let done = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    opts.done = Some(done.clone());
    let bar = indicatif::ProgressBar::new_spinner();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ticker = {
        let (bar, done, stop) = (bar.clone(), done.clone(), stop.clone());
        std::thread::spawn(move || {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let n = done.load(std::sync::atomic::Ordering::Relaxed);
                bar.set_message(format!(
                    "{n} points run, {:.1} s",
                    t.elapsed().as_secs_f64()
                ));
                bar.tick();
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        })
    };
    let sw = stability::sweep::sweep(scenario, &vary, asesim_nodes::DISCIPLINES, &opts);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = ticker.join();
    bar.finish_and_clear();
    let sw = sw?;
    print!("{}", sw.summary());
    print_mode_at_boundary(scenario, &vary, &sw, opts.jobs)?;
    let title = format!("{}: {}", scenario.display(), vary.path);
    let (csv, eig, fig) = write_outputs(&sw, &title, &out, a.plot.as_deref())?;
    println!(
        "wrote {}, {}, {} ({} job{}, {} point{} per bisection round, {:.1} s)",
        csv.display(),
        eig.display(),
        fig.display(),
        opts.jobs,
        if opts.jobs == 1 { "" } else { "s" },
        opts.threads,
        if opts.threads == 1 { "" } else { "s" },
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Writes PREFIX.csv, PREFIX_eigen.csv and the figure (`plot`, default PREFIX.svg);
/// returns their paths.
pub fn write_outputs(
    sw: &stability::sweep::Sweep,
    title: &str,
    out: &Path,
    plot: Option<&Path>,
) -> Result<(PathBuf, PathBuf, PathBuf)> {
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)?;
        }
    }
    let csv = out.with_extension("csv");
    std::fs::write(&csv, sw.csv())?;
    let mut eig = out.to_owned().into_os_string();
    eig.push("_eigen.csv");
    let eig = PathBuf::from(eig);
    std::fs::write(&eig, sw.eigen_csv())?;
    let fig = plot.map_or_else(|| out.with_extension("svg"), Path::to_owned);
    stability::plot::plot(sw, title, &fig)?;
    Ok((csv, eig, fig))
}

/// The nodes' outputs only, as the in-process capture has them (a recording may hold
/// other channels too, e.g. Foxglove's).
pub fn node_outputs_only(mut series: Series, s: &Scenario) -> Series {
    let topics: Vec<String> = s
        .channels()
        .iter()
        .map(|(n, p, _)| format!("/{n}/{p}:"))
        .collect();
    let keep: Vec<bool> = series
        .names
        .iter()
        .map(|n| topics.iter().any(|t| n.starts_with(t.as_str())))
        .collect();
    let mut k = keep.iter();
    series.names.retain(|_| *k.next().unwrap_or(&false));
    let mut k = keep.iter();
    series.data.retain(|_| *k.next().unwrap_or(&false));
    series
}

/// Prints the least damped linearized mode at the sweep's boundary (the identified one,
/// else the linearized one), if there is a boundary: the flutter frequency. Both the
/// in-process sweep and `--collect` print it.
pub fn print_mode_at_boundary(
    path: &Path,
    vary: &stability::sweep::Vary,
    sw: &stability::sweep::Sweep,
    jobs: usize,
) -> Result<()> {
    if let Some(v) = sw.boundary.as_ref().map(|b| b.value).or(sw.linear_boundary) {
        if let Some(e) = mode_at(path, vary, v, jobs)? {
            println!(
                "mode at the boundary (linearized at {} = {v:.6}): f = {:.6} Hz (damped {:.6} Hz), zeta = {:.6}",
                vary.path, e.freq_hz, e.damped_freq_hz, e.damping_ratio
            );
        }
    }
    Ok(())
}

/// The least damped oscillatory linearized eigenvalue of the scenario with the swept
/// parameter at `value`: at a stability boundary, the mode that goes unstable (its
/// frequency is the flutter frequency).
fn mode_at(
    path: &Path,
    vary: &stability::sweep::Vary,
    value: f64,
    jobs: usize,
) -> Result<Option<stability::linearize::Eigen>> {
    let base = lockstep::scenario::load_toml(path)?;
    let s =
        stability::sweep::scenario_with(path, &base, &vary.path, value, asesim_nodes::DISCIPLINES)?;
    Ok(stability::sweep::eigen(&s, jobs)?
        .into_iter()
        .filter(|e| e.is_oscillatory())
        .min_by(|x, y| x.damping_ratio.total_cmp(&y.damping_ratio)))
}

/// Runs each sweep point as a distributed run (the code of `asesim run`) and reads its
/// recording back: the point's scenario is written next to the sweep's scenario file
/// (so that the relative paths in it resolve the same) under a hidden name, removed
/// after the run.
#[derive(Debug)]
pub struct DistributedRunner {
    dir: PathBuf,
    next: AtomicUsize,
    /// Points running at once each take a free slot, and the slot its cpus.
    placement: Placement,
    /// Nodes run together in one process (`--colocate`).
    colocate: Vec<Vec<String>>,
}

impl DistributedRunner {
    pub fn new(dir: PathBuf, placement: Placement, colocate: Vec<Vec<String>>) -> Self {
        Self {
            dir,
            next: AtomicUsize::new(0),
            placement,
            colocate,
        }
    }
}

/// Removes the point's scenario file when the run is over, however it ended.
struct Remove(PathBuf);

impl Drop for Remove {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl stability::sweep::PointRunner for DistributedRunner {
    fn run(&self, s: &Scenario, _channels: &[String]) -> Result<Series, StabilityError> {
        let i = self.next.fetch_add(1, Ordering::SeqCst);
        let err = |m: String| StabilityError::Sweep(format!("distributed point {i}: {m}"));
        // Distinct run ids, so that points run at once do not hear each other.
        let mut base: String = s
            .run()
            .name
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
            .take(40)
            .collect();
        if base.is_empty() || base.starts_with('_') {
            base.insert(0, 's');
        }
        let run_id = format!("{base}-{}-p{i}", std::process::id());
        let text = toml::to_string(&s.file).map_err(|e| err(e.to_string()))?;
        let stem = s
            .path
            .file_stem()
            .and_then(|x| x.to_str())
            .unwrap_or("scenario");
        let file = s
            .path
            .with_file_name(format!(".{stem}.sweep-{run_id}.toml"));
        std::fs::write(&file, text)
            .map_err(|e| err(format!("cannot write {}: {e}", file.display())))?;
        let _remove = Remove(file.clone());
        let out = self.dir.join(format!("{run_id}.mcap"));
        // Held until the point's processes have ended: a point starting meanwhile
        // takes another slot (another cpu under `auto`).
        let slot = self.placement.take_slot();
        let l = crate::launch::Launch {
            scenario: file,
            out: out.clone(),
            realtime: None,
            run_id: Some(run_id),
            hang_timeout_s: 1.5,
            quiet: true,
            foxglove: false,
            plan: self.placement.plan(slot.index),
            placement: String::new(),
            colocate: self.colocate.clone(),
        };
        crate::launch::distributed(&l).map_err(|e| err(format!("{e:#}")))?;
        drop(slot);
        let series = stability::record::read(Path::new(&out))?;
        Ok(node_outputs_only(series, s))
    }
}
