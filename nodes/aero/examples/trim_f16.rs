//! Prints a wings-level trim of the F-16 config (US76 atmosphere, inverse-square
//! gravity): `cargo run -p aero --example trim_f16 -- <airspeed m/s> <altitude m>`.

use aero::trim::{trim, TrimKind, TrimSpec};
use aero::{Aircraft, ModelOptions};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse::<f64>())
        .collect::<Result<_, _>>()?;
    let (v, h) = (
        a.first().copied().unwrap_or(150.0),
        a.get(1).copied().unwrap_or(3000.0),
    );
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/aircraft/f16");
    let ac = Aircraft::load_dir(&dir, ModelOptions::default())?;
    let t = trim(&ac, &TrimSpec::new(TrimKind::Level, v, h))?;
    println!(
        "v_m_s = {:?}\nh_m = {:?}\nalpha_rad = {:?}\ntheta_rad = {:?}",
        v, h, t.state.alpha_rad, t.state.theta_rad
    );
    println!(
        "elevator_rad = {:?}\nthrottle = {:?}\ninitial_power_pct = {:?}",
        t.controls.elevator_rad, t.controls.throttle, t.power_pct
    );
    println!(
        "residuals = {:?} ({} iterations)",
        t.residuals, t.iterations
    );
    Ok(())
}
