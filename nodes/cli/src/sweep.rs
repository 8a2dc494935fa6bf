//! `asesim sweep`: a parameter sweep in parallel with the in-process runner, damping
//! identified at each point, the boundary by bisection, CSV and a plot with the
//! linearized eigenvalues overlaid. The analysis is in crate `stability`.

use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The parameter and its range: `NODE.params.FIELD=from..to[:n]` or `run.dt_s=...`.
    #[arg(long, value_name = "PATH=from..to[:n]")]
    pub vary: String,
    /// Channels to identify from (`/node/port:field` or `/node/port`); default all.
    #[arg(long, value_name = "/node/port[:field]")]
    pub channel: Vec<String>,
    /// Time window of the identification, s.
    #[arg(long, value_name = "t0..t1")]
    pub window: Option<String>,
    /// Relative width to which the boundary is bisected.
    #[arg(long, default_value_t = 1e-3)]
    pub tol: f64,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output prefix: writes PREFIX.csv, PREFIX_eigen.csv and PREFIX.svg (or --plot).
    #[arg(long, default_value = "recordings/sweep")]
    pub out: PathBuf,
    /// The figure (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

pub fn run(a: &SweepArgs) -> Result<()> {
    let vary: stability::sweep::Vary = a.vary.parse()?;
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
    if let Some(t) = a.threads {
        opts.threads = t.max(1);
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
    let sw = stability::sweep::sweep(&a.scenario, &vary, asesim_nodes::DISCIPLINES, &opts);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = ticker.join();
    bar.finish_and_clear();
    let sw = sw?;
    print!("{}", sw.summary());
    if let Some(dir) = a.out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)?;
        }
    }
    let csv = a.out.with_extension("csv");
    std::fs::write(&csv, sw.csv())?;
    let mut eig = a.out.clone().into_os_string();
    eig.push("_eigen.csv");
    let eig = PathBuf::from(eig);
    std::fs::write(&eig, sw.eigen_csv())?;
    let fig = a
        .plot
        .clone()
        .unwrap_or_else(|| a.out.with_extension("svg"));
    let title = format!("{}: {}", a.scenario.display(), vary.path);
    stability::plot::plot(&sw, &title, &fig)?;
    println!(
        "wrote {}, {}, {} ({} threads, {:.1} s)",
        csv.display(),
        eig.display(),
        fig.display(),
        opts.threads,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
