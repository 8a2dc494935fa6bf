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
    let mut worst: f64 = 0.0;
    for (k, c) in sink.out.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let da = -1.2 * (1.0 - (b * (-a * t).exp() - a * (-b * t).exp()) / (b - a));
        assert!(
            (c.aileron_rad - da.to_radians()).abs() < 2e-9,
            "t {t}: {} vs {}",
            c.aileron_rad,
            da.to_radians()
        );
        worst = worst.max((c.aileron_rad - da.to_radians()).abs());
        assert!(c.elevator_rad.abs() < 1e-12 && c.rudder_rad.abs() < 1e-12);
        assert_eq!(c.throttle, 0.5);
    }
    eprintln!("open-loop aileron: max error {worst:e} rad (tolerance 2e-9)");
}

#[test]
fn every_fcs_config_loads() {
    // Every diagram file under configs/aircraft/*/fcs and configs/fcs (the library
    // files load as includes of a file that uses them).
    let mut n = 0;
    for dir in [
        root().join("configs/aircraft/f16/fcs"),
        root().join("configs/fcs"),
    ] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                fcs::FcsModule::load(&p, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
    }
    assert!(n >= 6);
}

#[test]
fn any_message_kind_in_and_out() {
    // One diagram builds a Gust (a kind with an array field, through the generic
    // output path), another reads its element [2] (through the field walker) into a lag
    // 1/(0.1 s + 1): w(t) = 3 (1 - exp(-t/0.1)). RK4 bound at h = 10 ms over 100
    // steps: 100 * 0.1^5/120 = 8.3e-6 times 3: tolerance 2.5e-5.
    let dir = std::env::temp_dir().join(format!("fcs-any-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("src.toml"),
        r#"
        [[output]]
        port = "gust"
        kind = "Gust"
        fields = { "wind_ned_m_s[0]" = "zero", "wind_ned_m_s[1]" = "zero", "wind_ned_m_s[2]" = "w" }
        [[block]]
        name = "zero"
        type = "constant"
        value = 0.0
        [[block]]
        name = "w"
        type = "constant"
        value = 3.0
        "#,
    )
    .unwrap();
    std::fs::write(
        dir.join("dst.toml"),
        r#"
        [[input]]
        port = "gust"
        kind = "Gust"
        fields = { "wind_ned_m_s[2]" = "w_down" }
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["f"]
        [[block]]
        name = "f"
        type = "lag"
        input = "w_down"
        tau_s = 0.1
        "#,
    )
    .unwrap();
    let scen = dir.join("s.toml");
    std::fs::write(
        &scen,
        r#"
        [run]
        name = "any"
        dt_s = 0.01
        t_end_s = 1.0
        [[node]]
        name = "src"
        discipline = "fcs"
        module = "diagram"
        [node.params]
        diagram = "src.toml"
        [[node]]
        name = "dst"
        discipline = "fcs"
        module = "diagram"
        inputs = { gust = "src/gust" }
        [node.params]
        diagram = "dst.toml"
        "#,
    )
    .unwrap();
    let s = Scenario::load(&scen, &[fcs::DISCIPLINE]).unwrap_or_else(|e| panic!("{e}"));
    struct Keep(Vec<f64>);
    impl Sink for Keep {
        fn message(
            &mut self,
            node: usize,
            _: usize,
            _: u64,
            stage: u8,
            p: &Payload,
        ) -> Result<(), String> {
            if let (1, 1, Payload::FcsSignals(v)) = (node, stage, p) {
                self.0.push(v.values[0]);
            }
            Ok(())
        }
    }
    let mut k = Keep(Vec::new());
    InProcess::new(&s).unwrap().run(&mut k).unwrap();
    assert_eq!(k.0.len(), 101);
    for (i, v) in k.0.iter().enumerate() {
        let t = i as f64 * 0.01;
        assert!(
            (v - 3.0 * (1.0 - (-t / 0.1).exp())).abs() < 2.5e-5,
            "t {t}: {v}"
        );
    }
}
