//! The fcs library's three-axis accelerometer (`accelerometer_at`, issue 17 item 4) in a
//! real coupled maneuver: the F-16 barrel roll of configs/scenarios/f16_closed_loop_roll.toml
//! (90 deg/s roll-rate command, p, q, r and their rates all non-zero) with one more fcs
//! node that reads the rigid body's state and accelerations and computes the load
//! factors at the pilot's seat. The rigid node computes the same point's load factors
//! itself (its `locations`, `n_*_at`), by its own code: at every RK4 stage of every step
//! the two agree to rounding (1e-12 g; both are f_cg + omega' x r + omega x (omega x r),
//! summed in different orders). Adding the node leaves every other message unchanged:
//! the law's surfaces are compared bit for bit with the scenario run without it.
#![allow(clippy::unwrap_used, clippy::panic)]

use lockstep::{Discipline, InProcess, Scenario, Sink};
use msgs::{BodyAccelerations, ControlInputs, FcsSignals, Payload, PayloadType};
use std::path::PathBuf;

const DISCIPLINES: &[Discipline] = &[
    rigid::DISCIPLINE,
    aero::DISCIPLINE,
    fcs::DISCIPLINE,
    signals::DISCIPLINE,
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

#[derive(Default)]
struct Rec {
    rigid: usize,
    fcs: usize,
    sens: Option<usize>,
    at: Vec<[f64; 3]>,
    sensed: Vec<[f64; 3]>,
    surfaces: Vec<[u64; 4]>,
}

impl Sink for Rec {
    fn message(&mut self, n: usize, port: usize, _: u64, _: u8, p: &Payload) -> Result<(), String> {
        if n == self.rigid && port == 1 {
            let a = BodyAccelerations::from_payload(p).unwrap();
            self.at.push([a.n_x_at[0], a.n_y_at[0], a.n_z_at[0]]);
        }
        if Some(n) == self.sens {
            let s = FcsSignals::from_payload(p).unwrap();
            self.sensed.push([s.values[0], s.values[1], s.values[2]]);
        }
        if n == self.fcs && port == 0 {
            if let Some(c) = ControlInputs::from_payload(p) {
                self.surfaces.push(
                    [c.elevator_rad, c.aileron_rad, c.rudder_rad, c.throttle].map(f64::to_bits),
                );
            }
        }
        Ok(())
    }
}

fn run(s: &Scenario) -> Rec {
    let idx = |name: &str| s.nodes.iter().position(|n| n.config.name == name);
    let mut r = Rec {
        rigid: idx("rigid").unwrap(),
        fcs: idx("fcs").unwrap(),
        sens: idx("sens"),
        ..Default::default()
    };
    InProcess::new(s).unwrap().run(&mut r).unwrap();
    r
}

#[test]
fn accelerometer_at_the_pilot_agrees_with_the_rigid_body_in_a_barrel_roll() {
    let root = root();
    let cfg = root.join("configs");
    let dir = std::env::temp_dir().join(format!("aero-sensors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(cfg.join("scenarios/f16_closed_loop_roll.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", cfg.display()));
    assert!(base.contains("locations = [{ name = \"pilot\", position_m = [4.6, 0.0, -0.8] }]"));
    assert!(base.contains("cg_m = [-1.0351008, 0.0, 0.0]"));
    std::fs::write(dir.join("base.toml"), &base).unwrap();
    // The seat from the c.g.: datum position less the c.g.'s.
    std::fs::write(
        dir.join("sens.toml"),
        format!(
            r#"include = [{lib:?}]
[[input]]
port = "state"
kind = "RigidBodyState"
fields = {{ p_rad_s = "p", q_rad_s = "q", r_rad_s = "r" }}
[[input]]
port = "accel"
kind = "BodyAccelerations"
fields = {{ n_x = "nx", n_y = "ny", n_z = "nz", "omega_dot_body_rad_s2[0]" = "pd", "omega_dot_body_rad_s2[1]" = "qd", "omega_dot_body_rad_s2[2]" = "rd" }}
units = {{ nx = "g", ny = "g", nz = "g", pd = "rad/s^2", qd = "rad/s^2", rd = "rad/s^2" }}
[[output]]
port = "s"
kind = "FcsSignals"
signals = ["acc/fx", "acc/fy", "acc/fz", "acc.nz"]
[[block]]
name = "zero"
type = "constant"
value = 0.0
unit = "m/s^2"
[[block]]
name = "acc"
type = "accelerometer_at"
inputs = {{ nx = "nx", ny = "ny", nz = "nz", p = "p", q = "q", r = "r", p_dot = "pd", q_dot = "qd", r_dot = "rd", ax_el = "zero", ay_el = "zero", az_el = "zero" }}
params = {{ x_m = "4.6 + 1.0351008", y_m = 0.0, z_m = -0.8, n0z = 1.0 }}
"#,
            lib = cfg.join("fcs/library.toml").display().to_string()
        ),
    )
    .unwrap();
    let with = format!(
        "{base}\n[[node]]\nname = \"sens\"\ndiscipline = \"fcs\"\nmodule = \"diagram\"\ninputs = {{ state = \"rigid/state\", accel = \"rigid/accel\" }}\n[node.params]\ndiagram = \"sens.toml\"\n"
    );
    std::fs::write(dir.join("with.toml"), with).unwrap();
    let a =
        run(&Scenario::load(&dir.join("with.toml"), DISCIPLINES).unwrap_or_else(|e| panic!("{e}")));
    let b =
        run(&Scenario::load(&dir.join("base.toml"), DISCIPLINES).unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(a.at.len(), a.sensed.len());
    assert!(a.at.len() > 1000, "{}", a.at.len());
    let (mut worst, mut peak) = (0.0f64, [0.0f64; 3]);
    for (x, y) in a.at.iter().zip(&a.sensed) {
        for k in 0..3 {
            worst = worst.max((x[k] - y[k]).abs());
            peak[k] = peak[k].max((x[k] - if k == 2 { 1.0 } else { 0.0 }).abs());
        }
    }
    eprintln!("barrel roll: accelerometer_at vs rigid n_*_at: worst {worst:e} g; peak |n - n_level| {peak:?} g");
    assert!(worst < 1e-12, "{worst}");
    // The motion exercises every axis (not a trivially equal zero).
    assert!(peak.iter().all(|&p| p > 1e-3), "{peak:?}");
    // The law's commands are the same bits with the sensor node as without it.
    assert_eq!(a.surfaces, b.surfaces);
    assert_eq!(a.at.len(), b.at.len());
}
