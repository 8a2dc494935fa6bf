//! configs/scenarios/f16_level.toml runs in-process from its trim and stays level.
#![allow(clippy::unwrap_used, clippy::panic)]

use aero::trim::{trim, TrimKind, TrimSpec};
use aero::{Aircraft, ModelOptions};
use lockstep::{InProcess, Scenario, Sink};
use msgs::{BodyAccelerations, Payload, RigidBodyState};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[derive(Default)]
struct Keep {
    rigid: usize,
    states: Vec<RigidBodyState>,
    accels: Vec<BodyAccelerations>,
}

impl Sink for Keep {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        _: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if node == self.rigid && stage == 1 {
            match (port, p) {
                (0, Payload::RigidBodyState(s)) => self.states.push(*s),
                (1, Payload::BodyAccelerations(a)) => self.accels.push(a.clone()),
                _ => {}
            }
        }
        Ok(())
    }
}

fn param(s: &Scenario, node: &str, path: &[&str]) -> f64 {
    let mut v = toml::Value::Table(s.node(node).unwrap().config.params.clone());
    for k in path {
        v = v.get(k).unwrap().clone();
    }
    v.as_float().unwrap()
}

/// The scenario's initial state and controls are the trim of the same model (1e-9
/// relative: the trim converges to residuals of 1e-10), and a trimmed aircraft stays in
/// steady level flight: over 20 s the trim residual (< 1e-10 m/s^2) can move it by
/// nanometres, so the altitude must stay within 1 mm and the speed within 1e-5 m/s; the
/// quaternion stays unit to 1e-12 (renormalized every step); and the specific force
/// balances gravity: in body axes pitched by theta, n_x = (g(h)/g0) sin(theta),
/// n_z = (g(h)/g0) cos(theta) (g(3 km) is 0.09 % below g0), to 1e-6.
#[test]
fn f16_level_stays_level() {
    let path = root().join("configs/scenarios/f16_level.toml");
    let s = Scenario::load(&path, &[rigid::DISCIPLINE, aero::DISCIPLINE]).unwrap();

    let ac = Aircraft::load_dir(
        &root().join("configs/aircraft/f16"),
        ModelOptions::default(),
    )
    .unwrap();
    let t = trim(&ac, &TrimSpec::new(TrimKind::Level, 150.0, 3000.0)).unwrap();
    let close = |a: f64, b: f64| ((a - b) / b).abs() < 1e-9;
    assert!(close(
        param(&s, "rigid", &["initial", "alpha_rad"]),
        t.state.alpha_rad
    ));
    assert!(close(
        param(&s, "controls", &["elevator_rad"]),
        t.controls.elevator_rad
    ));
    assert!(close(
        param(&s, "controls", &["throttle"]),
        t.controls.throttle
    ));
    assert!(close(
        param(&s, "engine", &["initial_power_pct"]),
        t.power_pct
    ));

    let mut keep = Keep {
        rigid: s
            .nodes
            .iter()
            .position(|n| n.config.name == "rigid")
            .unwrap(),
        ..Default::default()
    };
    InProcess::new(&s).unwrap().run(&mut keep).unwrap();
    assert_eq!(keep.states.len(), 2001);
    let first = keep.states[0];
    for st in &keep.states {
        assert!((st.h_m - 3000.0).abs() < 1e-3, "h {}", st.h_m);
        assert!((st.v_m_s - 150.0).abs() < 1e-5, "v {}", st.v_m_s);
        assert!((st.theta_rad - first.theta_rad).abs() < 1e-7);
        let qn: f64 = st.body_from_ned.iter().map(|q| q * q).sum();
        assert!((qn - 1.0).abs() < 1e-12);
    }
    let g_ratio = first.gravity_m_s2 / rigid::G_STANDARD_M_S2;
    for a in &keep.accels {
        assert!(
            (a.n_z - g_ratio * first.theta_rad.cos()).abs() < 1e-6,
            "n_z {}",
            a.n_z
        );
        assert!(
            (a.n_x - g_ratio * first.theta_rad.sin()).abs() < 1e-6,
            "n_x {}",
            a.n_x
        );
        assert_eq!(a.location_names, vec!["pilot".to_owned()]);
        assert!((a.n_z_at[0] - a.n_z).abs() < 1e-6);
    }
}

/// A scenario whose aircraft file is missing or broken fails at load, before any
/// step, with an error that names the scenario's node and the aircraft file.
#[test]
fn broken_aircraft_files_fail_the_scenario_load() {
    let text = std::fs::read_to_string(root().join("configs/scenarios/f16_level.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("asesim-f16-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let aero = root().join("configs/aircraft/f16/aero.toml");
    let bad_aero = dir.join("aero_bad.toml");
    // A term naming a table that does not exist.
    let a = std::fs::read_to_string(&aero)
        .unwrap()
        .replace("{ table = \"CXq\"", "{ table = \"CXqq\"");
    std::fs::write(&bad_aero, a).unwrap();
    let abs = |p: &str| {
        root()
            .join("configs/scenarios")
            .join(p)
            .display()
            .to_string()
    };
    let t = text
        .replace(
            "\"../aircraft/f16/mass.toml\"",
            &format!("{:?}", abs("../aircraft/f16/mass.toml")),
        )
        .replace(
            "\"../aircraft/f16/engine.toml\"",
            &format!("{:?}", abs("../aircraft/f16/engine.toml")),
        )
        .replace(
            "\"../aircraft/f16/aero.toml\"",
            &format!("{:?}", bad_aero.display().to_string()),
        );
    let sc = dir.join("s.toml");
    std::fs::write(&sc, t).unwrap();
    let e = Scenario::load(&sc, &[rigid::DISCIPLINE, aero::DISCIPLINE])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("node[1] ('aero')")
            && e.contains("aero_bad.toml")
            && e.contains("coefficients.CX[1].table"),
        "{e}"
    );
    assert!(e.contains("no table named 'CXqq'"), "{e}");
}
