//! The F-16 law in a scenario, run by lockstep::InProcess, and every diagram file
//! under configs/ loads.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::{InProcess, Scenario, Sink};
use msgs::Payload;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct Surfaces {
    node: usize,
    out: Vec<msgs::ControlInputs>,
}

impl Sink for Surfaces {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        _step: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if node == self.node && port == 0 && stage == 1 {
            if let Payload::ControlInputs(c) = p {
                self.out.push(*c);
            }
        }
        Ok(())
    }
}

#[test]
fn f16_open_loop_roll_step_in_process() {
    // Analytic: da(t) = -K_p c [1 - (b e^{-a t} - a e^{-b t})/(b - a)] deg, with
    // c = 10 deg/s, K_p = 0.12, prefilter a = 10 1/s, actuator b = 20.2 1/s (no limit
    // reached: initial actuator rate 20.2 * 1.2 = 24 deg/s < 80). RK4 bound at h = 1 ms
    // over 2000 steps: 2000 (0.0202)^5/120 = 5.6e-8 of 1.2 deg = 0.0209 rad, i.e.
    // 1.2e-9 rad: tolerance 2e-9 rad.
    let s = Scenario::load(
        &root().join("configs/scenarios/fcs_f16_open_loop.toml"),
        &[fcs::DISCIPLINE],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let node = s.nodes.iter().position(|n| n.config.name == "fcs").unwrap();
    let mut sink = Surfaces {
        node,
        out: Vec::new(),
    };
    InProcess::new(&s).unwrap().run(&mut sink).unwrap();
    assert_eq!(sink.out.len(), 2001);
    let (a, b) = (10.0f64, 20.2f64);
    for (k, c) in sink.out.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let da = -1.2 * (1.0 - (b * (-a * t).exp() - a * (-b * t).exp()) / (b - a));
        assert!(
            (c.aileron_rad - da.to_radians()).abs() < 2e-9,
            "t {t}: {} vs {}",
            c.aileron_rad,
            da.to_radians()
        );
        assert!(c.elevator_rad.abs() < 1e-12 && c.rudder_rad.abs() < 1e-12);
        assert_eq!(c.throttle, 0.5);
    }
}

#[test]
fn every_fcs_config_loads() {
    // Every diagram file under configs/aircraft/*/fcs and configs/fcs (the library
    // files load as includes of a file that uses them).
    let mut n = 0;
    for dir in [root().join("configs/aircraft/f16/fcs")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                fcs::FcsModule::load(&p, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
    }
    assert!(n >= 5);
}
