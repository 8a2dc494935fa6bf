//! Stability assessment of asesim models, the analysis behind `asesim assess`,
//! `asesim linearize` and `asesim sweep`:
//!
//! - [`record`] reads the numeric channels of a recording (also one still being written);
//! - [`assess`] identifies the modes in them (matrix pencil / ERA of crate `ident`, with
//!   model-order selection): frequency, damping, amplitude, the channels that carry
//!   each mode, stable or not, time to double or halve;
//! - [`linearize`] linearizes the whole coupled scenario (every module, through
//!   [`lockstep::linear::System`]) by numerical Jacobian and gives its eigenvalues with
//!   the states that participate most;
//! - [`openloop`] breaks a loop at a named signal (`node.input:field`) and gives the
//!   open-loop frequency response there: crossovers, gain and phase margins, and the
//!   closed-loop poles beside them;
//! - [`sweep`] runs a scenario over a range of one parameter in parallel (in-process,
//!   or through any [`sweep::PointRunner`], e.g. distributed runs), identifies the
//!   damping at each point, finds the boundary by bisection and puts the linearized
//!   eigenvalues beside it; [`plot`] draws it (and the Bode plot of a broken loop).
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let series = stability::record::read("recordings/oscillator.mcap".as_ref())?;
//! let chans = series.select("/mass_a/state:position_m")?;
//! let a = stability::assess::assess_series(&series, &chans, &Default::default())?;
//! print!("{}", a.table());
//!
//! let s = lockstep::Scenario::load("configs/scenarios/oscillator.toml".as_ref(), &[oscillator::DISCIPLINE])?;
//! let sys = lockstep::linear::System::new(&s)?;
//! let lin = stability::linearize::linearize(&sys, 0.0)?;
//! print!("{}", lin.table(3));
//!
//! // The loop broken at a wire: open-loop response, crossovers, margins.
//! let cut = sys.cut("mass_b.force:force_n")?;
//! let ol = stability::openloop::open_loop(&sys, 0.0, &cut, &Default::default())?;
//! println!("GM {:?} dB, PM {:?} deg", ol.gain_margin_db(), ol.phase_margin_deg());
//! # Ok(()) }
//! ```

pub mod assess;
pub mod linearize;
pub mod openloop;
pub mod plot;
pub mod record;
pub mod sweep;

use std::path::PathBuf;

/// Why an assessment, linearization or sweep failed.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    #[error("{path}: {message}")]
    Recording { path: PathBuf, message: String },
    #[error("{path}: no channel '{channel}'; the recording has: {}", known.join(", "))]
    UnknownChannel {
        channel: String,
        path: PathBuf,
        known: Vec<String>,
    },
    #[error("{0}")]
    Window(String),
    #[error("identification: {0}")]
    Ident(#[from] ident::IdentError),
    #[error(transparent)]
    Config(#[from] lockstep::ConfigError),
    #[error(transparent)]
    System(#[from] lockstep::linear::SystemError),
    #[error(transparent)]
    Run(#[from] lockstep::InProcessError),
    #[error("linearization: {0}")]
    Linear(String),
    #[error("--vary {0}")]
    Vary(String),
    #[error("sweep path '{path}': {message}")]
    Path { path: String, message: String },
    #[error("sweep: {0}")]
    Sweep(String),
    #[error("{path}: plot: {message}")]
    Plot { path: PathBuf, message: String },
}
