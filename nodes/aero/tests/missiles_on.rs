//! The paper's missiles-on check case (configs/scenarios/f16_missiles_on*.toml): the
//! roll-only F-16 with 5 or 10 antisymmetric modes, Jones strip aerodynamics and the roll
//! law. The time-domain answer (frequency and damping identified from the recorded roll
//! rate) against the eigenvalues of the same coupled model (issue 6, item 4).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::linear::System;
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{Discipline, InProcess, Scenario, Sink};
use msgs::{Payload, PayloadType, RigidBodyState};
use std::path::{Path, PathBuf};

const ALL: &[Discipline] = &[
    rigid::DISCIPLINE,
    aero::DISCIPLINE,
    elastic::DISCIPLINE,
    fcs::DISCIPLINE,
];

fn path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/scenarios")
        .join(name)
}

/// The scenario with the roll law's loop gain scaled and the run length set.
fn load(name: &str, kp_scale: f64, t_end_s: f64) -> Scenario {
    let p = path(name);
    let (mut f, text): (ScenarioFile, String) = load_toml(&p).unwrap();
    f.run.t_end_s = t_end_s;
    for n in &mut f.node {
        if n.name == "fcs" {
            let mut set = toml::Table::new();
            set.insert("kp_scale".into(), toml::Value::Float(kp_scale));
            n.params.insert("set".into(), toml::Value::Table(set));
        }
    }
    Scenario::from_file(&p, text, f, ALL).unwrap()
}

struct Roll {
    node: usize,
    p: Vec<f64>,
}

impl Sink for Roll {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        _: u64,
        stage: u8,
        payload: &Payload,
    ) -> Result<(), String> {
        if node == self.node && port == 0 && stage == 1 {
            self.p
                .push(RigidBodyState::from_payload(payload).unwrap().p_rad_s);
        }
        Ok(())
    }
}

fn roll_rate(s: &Scenario) -> Vec<f64> {
    let node = s
        .nodes
        .iter()
        .position(|n| n.config.name == "rigid")
        .unwrap();
    let mut sink = Roll {
        node,
        p: Vec::new(),
    };
    InProcess::new(s).unwrap().run(&mut sink).unwrap();
    sink.p
}

/// The least-damped oscillatory roll-loop eigenvalue (below 20 Hz, where the roll loop
/// lives) and the mode identified from the roll rate (after the first 0.5 s, when the
/// command step's fast transients have died out) closest to it.
fn both(name: &str, kp_scale: f64) -> (stability::linearize::Eigen, ident::Mode) {
    let s = load(name, kp_scale, 3.0);
    let lin = stability::linearize::linearize(&System::new(&s).unwrap(), 0.0).unwrap();
    let e = lin
        .eigen
        .iter()
        .filter(|e| e.is_oscillatory() && e.freq_hz < 20.0)
        .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
        .unwrap()
        .clone();
    let p = roll_rate(&s);
    let modes = ident::identify(&p[500..], s.file.run.dt_s, &ident::Options::default()).unwrap();
    let m = ident::closest_mode(&modes, e.freq_hz, 0.01).unwrap();
    (e, m)
}

/// Issue 6, item 4: identified frequency within 0.5 % and damping within 0.005 of the
/// linearized eigenvalue of the same model. At kp_scale = 2.6 the first elastic mode is
/// well past its boundary (measured: 6.25 Hz, zeta -0.026), the mode the run shows growing.
fn check(name: &str) -> stability::linearize::Eigen {
    let (e, m) = both(name, 2.6);
    let df = (m.freq_hz - e.freq_hz) / e.freq_hz;
    let dz = m.damping_ratio - e.damping_ratio;
    println!(
        "{name}: linear {:.4} Hz zeta {:.4}; identified {:.4} Hz zeta {:.4}",
        e.freq_hz, e.damping_ratio, m.freq_hz, m.damping_ratio
    );
    assert!(
        df.abs() < 0.005,
        "{name}: frequency {:.4} vs {:.4} Hz",
        m.freq_hz,
        e.freq_hz
    );
    assert!(
        dz.abs() < 0.005,
        "{name}: damping {:.4} vs {:.4}",
        m.damping_ratio,
        e.damping_ratio
    );
    e
}

#[test]
fn five_modes_time_domain_agrees_with_the_eigenvalues() {
    check("f16_missiles_on.toml");
}

#[test]
fn ten_modes_time_domain_agrees_and_differs_little_from_five() {
    // The paper: going from 5 to 10 modes changed little. The 10-mode set adds modes
    // above 85 Hz (reference/f16/fcs_and_modes.md 6.4), far above the 20 rad/s flaperon
    // actuator: the roll-loop mode may move by under 0.5 % in frequency and 0.002 in
    // damping (a quarter of the difference a strip-chart reading resolves).
    let e10 = check("f16_missiles_on_10_modes.toml");
    let (e5, _) = both("f16_missiles_on.toml", 2.6);
    let df = (e10.freq_hz - e5.freq_hz) / e5.freq_hz;
    let dz = e10.damping_ratio - e5.damping_ratio;
    println!(
        "5 -> 10 modes: {:+.4} % in frequency, {:+.5} in damping",
        100.0 * df,
        dz
    );
    assert!(df.abs() < 0.005 && dz.abs() < 0.002, "{df} {dz}");
}

#[test]
fn flaperon_strips_roll_the_way_the_tables_do() {
    // The Stevens & Lewis tables (reference/f16/tables.toml): positive aileron gives a
    // negative rolling moment. The scenario's flaperon strips must agree in sign, or the
    // modes would be driven against the rigid roll they go with. Their size is strip
    // theory's (no 3-D tip loss or aileron-gap losses), so only the sign is checked, and
    // the ratio is printed.
    let s = load("f16_missiles_on.toml", 1.0, 0.1);
    let dir = s.path.parent().unwrap().to_path_buf();
    let node = s.node("wing").unwrap();
    let mut params = node.config.params.clone();
    params.insert("elastic".into(), toml::Value::Boolean(false));
    params.insert("increment".into(), toml::Value::String("total".into()));
    params.insert("model".into(), toml::Value::String("quasi_steady".into()));
    let w =
        strip::aircraft::Wing::new(toml::Value::Table(params).try_into().unwrap(), &dir).unwrap();
    let st = RigidBodyState {
        v_m_s: 315.8,
        alpha_rad: 0.03,
        beta_rad: 0.0,
        velocity_body_m_s: [315.8, 0.0, 9.47],
        p_rad_s: 0.0,
        q_rad_s: 0.0,
        r_rad_s: 0.0,
        phi_rad: 0.0,
        theta_rad: 0.03,
        psi_rad: 0.0,
        body_from_ned: rigid::quat_from_euler(0.0, 0.03, 0.0),
        position_ned_m: [0.0, 0.0, -4572.0],
        h_m: 4572.0,
        gravity_m_s2: 9.80665,
        quaternion_norm: 1.0,
    };
    let c = |da: f64| msgs::ControlInputs {
        elevator_rad: 0.0,
        aileron_rad: da,
        rudder_rad: 0.0,
        throttle: 0.0,
    };
    let (_, strips) = w.evaluate(&st, &c(0.01), None, &[]).unwrap();
    let (_, none) = w.evaluate(&st, &c(0.0), None, &[]).unwrap();
    let l_strip = strips.moment_body_n_m[0] - none.moment_body_n_m[0];
    let mp = rigid::MassProperties::load(&dir.join("../aircraft/f16/mass.toml")).unwrap();
    let model = aero::AeroModel::load(&dir.join("../aircraft/f16/aero.toml"), mp.cg_m).unwrap();
    let air = atmos::Atmosphere::Us76.at(4572.0);
    let l_table = model.loads(&st, &c(0.01), [0.0; 3], &air).moment_body_n_m[0]
        - model.loads(&st, &c(0.0), [0.0; 3], &air).moment_body_n_m[0];
    println!(
        "rolling moment per 0.01 rad aileron: strips {l_strip:.0} N m, tables {l_table:.0} N m"
    );
    assert!(l_table < 0.0 && l_strip < 0.0, "{l_strip} {l_table}");
}

#[test]
fn complete_model_time_domain_agrees_with_the_eigenvalues() {
    // configs/scenarios/f16_complete.toml (6-DOF, 10 modes of both sets, Jones strips,
    // full FCS) as shipped: the least-damped oscillatory eigenvalue of the whole
    // linearized model (the first antisymmetric mode, about 6.3 Hz, zeta 0.012) against
    // the mode identified from the roll rate after the stick pulse (from 0.6 s): issue 6
    // item 4, frequency within 0.5 %, damping within 0.005.
    const ALL6: &[Discipline] = &[
        rigid::DISCIPLINE,
        aero::DISCIPLINE,
        elastic::DISCIPLINE,
        fcs::DISCIPLINE,
        signals::DISCIPLINE,
    ];
    let s = Scenario::load(&path("f16_complete.toml"), ALL6).unwrap();
    let lin = stability::linearize::linearize(&System::new(&s).unwrap(), 0.0).unwrap();
    let e = lin
        .eigen
        .iter()
        .filter(|e| e.is_oscillatory() && e.freq_hz < 20.0)
        .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
        .unwrap();
    let p = roll_rate(&s);
    let modes = ident::identify(&p[600..], s.file.run.dt_s, &ident::Options::default()).unwrap();
    let m = ident::closest_mode(&modes, e.freq_hz, 0.001).unwrap();
    println!(
        "complete model: linear {:.4} Hz zeta {:.4}; identified {:.4} Hz zeta {:.4}",
        e.freq_hz, e.damping_ratio, m.freq_hz, m.damping_ratio
    );
    assert!(
        ((m.freq_hz - e.freq_hz) / e.freq_hz).abs() < 0.005,
        "{m:?} vs {e:?}"
    );
    assert!(
        (m.damping_ratio - e.damping_ratio).abs() < 0.005,
        "{m:?} vs {e:?}"
    );
}
