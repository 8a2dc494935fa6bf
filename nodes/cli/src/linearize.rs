//! `asesim linearize`: the whole coupled scenario linearized by numerical Jacobian
//! through its modules; eigenvalues with frequency, damping and participating states.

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
