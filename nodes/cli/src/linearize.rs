//! `asesim linearize`: the whole coupled scenario linearized by numerical Jacobian
//! through its modules; eigenvalues with frequency, damping and participating states.
//! With `--break NODE.INPUT:FIELD` the loop is cut at that wire and the open-loop
//! frequency response there is printed: crossovers, gain and phase margins (crate
//! `stability`, module `openloop`).

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct LinearizeArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Where: `trim` (the initial state, which must be an equilibrium), `t=0` (the
    /// initial state, whatever it is; the default) or `t=T` (the state reached at T s
    /// by an in-process run, discrete states held there).
    #[arg(long, default_value = "t=0")]
    pub at: String,
    /// How many participating states to show per eigenvalue.
    #[arg(long, default_value_t = 3)]
    pub participants: usize,
    /// Largest |dx/dt| of a state that acts on others accepted as a trim by `--at trim`.
    #[arg(long, default_value_t = 1e-6)]
    pub trim_tol: f64,
    /// Break the loop at this signal: one numeric field of a node's input,
    /// `NODE.INPUT:FIELD` (e.g. `body.controls:aileron_rad`; the field may be left out
    /// when the payload has one), and print the open-loop response L = -(C (sI-A)^-1 B + D)
    /// there (negative-feedback convention, return difference 1 + L).
    #[arg(long = "break", value_name = "NODE.INPUT[:FIELD]")]
    pub break_at: Option<String>,
    /// Lowest frequency of the response table, Hz.
    #[arg(long, default_value_t = 0.01)]
    pub f0: f64,
    /// Highest frequency of the response table, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub f1: f64,
    /// Points of the response table (log-spaced; crossovers are searched finer).
    #[arg(long, default_value_t = 41)]
    pub n: usize,
    /// With --break: the Bode plot (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// With --break: the response as CSV (freq_hz, re, im, mag, mag_db, phase_deg).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

pub fn run(a: &LinearizeArgs) -> Result<()> {
    let s = lockstep::Scenario::load(&a.scenario, asesim_nodes::DISCIPLINES)?;
    let (trim, t) = match a.at.as_str() {
        "trim" => (true, s.run().t0_s),
        other => match other.strip_prefix("t=") {
            Some(t) => (
                false,
                t.trim()
                    .parse::<f64>()
                    .with_context(|| format!("--at '{other}': expected trim or t=SECONDS"))?,
            ),
            None => bail!("--at '{other}': expected trim or t=SECONDS"),
        },
    };
    let run = s.run();
    if !(t >= run.t0_s && t <= run.t_end_s) {
        bail!(
            "--at t={t}: outside the scenario's run ({} .. {} s)",
            run.t0_s,
            run.t_end_s
        );
    }
    let step = ((t - run.t0_s) / run.dt_s).round() as u64;
    let (sys, t_s) = lockstep::linear::System::at_step(&s, step)?;
    if let Some(signal) = &a.break_at {
        return open_loop(a, &sys, t_s, signal);
    }
    if a.plot.is_some() || a.csv.is_some() {
        bail!("--plot and --csv draw the open-loop response: give --break SIGNAL");
    }
    let lin = stability::linearize::linearize(&sys, t_s)?;
    let (res, at) = lin.trim_residual();
    let name = at.map(|i| lin.state_names[i].clone()).unwrap_or_default();
    if res > a.trim_tol {
        let msg = format!(
            "the linearization point is not a trim: d({name})/dt = {:.6e} (largest residual of a state that acts on the others; tolerance {})",
            lin.residual[at.unwrap_or(0)],
            a.trim_tol
        );
        if trim {
            bail!("{msg}");
        }
        eprintln!("asesim: note: {msg}; the eigenvalues are those of the local linearization");
    }
    println!("{} at t = {t_s} s", a.scenario.display());
    print!("{}", lin.table(a.participants));
    Ok(())
}

fn open_loop(
    a: &LinearizeArgs,
    sys: &lockstep::linear::System,
    t_s: f64,
    signal: &str,
) -> Result<()> {
    let cut = sys.cut(signal)?;
    let grid = stability::openloop::FreqGrid {
        f0_hz: a.f0,
        f1_hz: a.f1,
        n: a.n,
    };
    let ol = stability::openloop::open_loop(sys, t_s, &cut, &grid)?;
    println!("{} at t = {t_s} s", a.scenario.display());
    print!("{}", ol.table());
    if let Some(csv) = &a.csv {
        if let Some(dir) = csv.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(csv, ol.csv()).with_context(|| format!("cannot write {}", csv.display()))?;
        println!("wrote {}", csv.display());
    }
    if let Some(fig) = &a.plot {
        let title = format!("{}: open loop at {}", a.scenario.display(), ol.signal);
        stability::plot::bode(&ol, &title, fig)?;
        println!("wrote {}", fig.display());
    }
    Ok(())
}
