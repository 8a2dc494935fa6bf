//! Rough throughput of the F-16 model: whole-model derivative evaluations per second,
//! and in-process lockstep steps per second of configs/scenarios/f16_level.toml.
//! `cargo run --release -p aero --example bench_f16`

use aero::{Aircraft, ModelOptions};
use lockstep::{InProcess, NullSink, Scenario};
use msgs::ControlInputs;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ac = Aircraft::load_dir(&root.join("configs/aircraft/f16"), ModelOptions::default())?;
    let x = rigid::state_from_flight(&rigid::FlightState {
        v_m_s: 150.0,
        alpha_rad: 0.06,
        theta_rad: 0.06,
        h_m: 3000.0,
        ..Default::default()
    });
    let u = ControlInputs {
        elevator_rad: -0.01,
        aileron_rad: 0.0,
        rudder_rad: 0.0,
        throttle: 0.17,
    };
    let only_run = std::env::args().any(|a| a == "--run-only");
    let n = if only_run { 0 } else { 2_000_000 };
    let t0 = Instant::now();
    let mut acc = 0.0;
    for i in 0..n {
        let mut y = x;
        y[4] = 1e-9 * i as f64;
        acc += ac.evaluate(&y, 10.0, &u, [0.0; 3])?.rigid.dx[0];
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "whole-model derivative: {:.0} evaluations/s ({:.1} ns each; {acc:e})",
        n as f64 / dt,
        dt / n as f64 * 1e9
    );

    let s = Scenario::load(
        &root.join("configs/scenarios/f16_level.toml"),
        &[rigid::DISCIPLINE, aero::DISCIPLINE],
    )?;
    let t0 = Instant::now();
    InProcess::new(&s)?.run(&mut NullSink)?;
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "in-process f16_level: {} steps in {dt:.3} s = {:.0} steps/s",
        s.last_step,
        s.last_step as f64 / dt
    );
    Ok(())
}
