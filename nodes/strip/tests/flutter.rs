//! Clamped-wing flutter and divergence from the real modules: the elastic node's modal
//! module and this crate's strip module, run in-process through the lockstep from the
//! scenarios under configs/scenarios/, with the damping identified from the recorded
//! response (ident) and the flutter speed found by bisection over speed. Each result is
//! checked against the eigenvalues of the same model (strip::linear, assembled from the
//! same scenario's modules) and against reference/aeroelastic/.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario, Sink};
use msgs::{Payload, PayloadType, StripMotion};
use std::path::{Path, PathBuf};
use strip::linear::System;

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/scenarios")
        .join(name)
}

/// Loads a scenario with the strip node's speed (and optionally model) and the elastic
/// node's damping overridden.
fn load(name: &str, speed_m_s: f64, model: Option<&str>, damping_ratio: Option<f64>) -> Scenario {
    let path = scenario_path(name);
    let (mut file, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    for n in &mut file.node {
        if n.module == "strip" {
            n.params
                .insert("speed_m_s".into(), toml::Value::Float(speed_m_s));
            if let Some(m) = model {
                n.params
                    .insert("model".into(), toml::Value::String(m.into()));
            }
        }
        if n.discipline == "elastic" {
            if let Some(z) = damping_ratio {
                n.params
                    .insert("damping_ratio".into(), toml::Value::Float(z));
            }
        }
    }
    Scenario::from_file(&path, text, file, &[strip::DISCIPLINE, elastic::DISCIPLINE]).unwrap()
}

/// The linear system of the scenario's own modules.
fn linear_of(s: &Scenario) -> System {
    strip::linear_system(s, "wing", "aero").unwrap()
}

/// Records the twist of one strip at every step boundary (stage 1).
struct Twist {
    node: usize,
    port: usize,
    strip: usize,
    samples: Vec<f64>,
}

impl Sink for Twist {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        _: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if node == self.node && port == self.port && stage == 1 {
            let m = StripMotion::from_payload(p).ok_or("not StripMotion")?;
            self.samples.push(m.twist_rad[self.strip]);
        }
        Ok(())
    }
}

/// Runs the scenario in-process; the twist history of strip `strip` of node "wing".
fn twist_history(s: &Scenario, strip: usize) -> Vec<f64> {
    let node = s
        .nodes
        .iter()
        .position(|n| n.config.name == "wing")
        .unwrap();
    let port = s.nodes[node]
        .outputs
        .iter()
        .position(|o| o.name == "strips")
        .unwrap();
    let mut sink = Twist {
        node,
        port,
        strip,
        samples: Vec::new(),
    };
    InProcess::new(s).unwrap().run(&mut sink).unwrap();
    assert_eq!(sink.samples.len() as u64, s.last_step + 1);
    sink.samples
}

/// The modes identified from every `decimate`-th sample (noise-free signal: a low
/// singular-value threshold), keeping those above 1e-3 of the largest amplitude.
fn modes(samples: &[f64], dt_s: f64, decimate: usize) -> Vec<ident::Mode> {
    let y: Vec<f64> = samples.iter().step_by(decimate).copied().collect();
    let opts = ident::Options {
        order: ident::Order::Auto {
            rel_threshold: 1e-8,
        },
        max_order: 12,
        ..ident::Options::default()
    };
    let m = ident::identify(&y, dt_s * decimate as f64, &opts).unwrap();
    let amax = m.iter().map(|m| m.amplitude).fold(0.0, f64::max);
    m.into_iter()
        .filter(|m| m.amplitude > 1e-3 * amax)
        .collect()
}

/// The least damped oscillatory mode identified from a run at `speed`.
fn least_damped(name: &str, speed: f64, strip: usize, decimate: usize) -> ident::Mode {
    least_damped_with(name, speed, None, strip, decimate)
}

fn least_damped_with(
    name: &str,
    speed: f64,
    model: Option<&str>,
    strip: usize,
    decimate: usize,
) -> ident::Mode {
    let s = load(name, speed, model, None);
    let dt = s.run().dt_s;
    ident::least_damped(&modes(&twist_history(&s, strip), dt, decimate), 1e-3).unwrap()
}

/// Bisection over speed on the sign of `unstable`, from a bracket, to a relative width.
fn bisect(mut lo: f64, mut hi: f64, rel: f64, unstable: &dyn Fn(f64) -> bool) -> f64 {
    assert!(!unstable(lo), "not stable at {lo}");
    assert!(unstable(hi), "not unstable at {hi}");
    while hi - lo > rel * hi {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

const TS: &str = "typical_section_flutter.toml";

#[test]
fn typical_section_identified_damping_matches_eigenvalues() {
    // typical_section.toml [[results.jones_state_space_modes]] at V = 2.0: the flutter
    // branch s = -0.066052 + 0.70299 i (zeta 0.093546). README: an identified frequency
    // within 0.5 %, damping within 3 % relative.
    let m = least_damped(TS, 2.0, 0, 5);
    let f_ref = 0.70299 / (2.0 * std::f64::consts::PI);
    eprintln!("V = 2: identified {m:?}");
    assert!((m.damped_freq_hz - f_ref).abs() < 5e-3 * f_ref, "{m:?}");
    assert!(
        (m.damping_ratio - 0.093546).abs() < 0.03 * 0.093546,
        "{m:?}"
    );
}

#[test]
fn typical_section_flutter_by_time_domain_bisection() {
    // Eigenvalues of the same model (assembled from this scenario's modules) against the
    // reference's Jones state-space V_F = 2.17036189 (README: 1e-6 with an exact
    // eigen-solver; the modal file's 16-digit data keep it there).
    let lin = linear_of(&load(TS, 2.0, None, None));
    let fe = lin.flutter(1.0, 3.0, 40).unwrap().unwrap();
    eprintln!("eigenvalue flutter: {fe:?}");
    assert!(
        (fe.speed_m_s - 2.17036189).abs() < 1e-6 * 2.17036189,
        "{fe:?}"
    );
    assert!(
        (fe.omega_rad_s - 0.644333595).abs() < 1e-6 * 0.644333595,
        "{fe:?}"
    );

    // Time domain: the speed where the identified damping crosses zero. Issue 5 /
    // README: within 0.5 % of the eigenvalue flutter speed and within 1 % of the exact
    // Theodorsen 2.18391496.
    let vf = bisect(2.0, 2.4, 2e-4, &|v| {
        least_damped(TS, v, 0, 5).damping_ratio < 0.0
    });
    eprintln!(
        "time-domain V_F = {vf}: {:.2e} from eigenvalues, {:.2e} from Theodorsen",
        (vf - fe.speed_m_s) / fe.speed_m_s,
        (vf - 2.18391496) / 2.18391496
    );
    assert!((vf - fe.speed_m_s).abs() < 5e-3 * fe.speed_m_s);
    assert!((vf - 2.18391496).abs() < 1e-2 * 2.18391496);
}

#[test]
fn typical_section_quasi_steady_flutter_by_time_domain_bisection() {
    // Quasi-steady (C = 1, apparent mass kept): typical_section.toml
    // [results.flutter.quasi_steady] V_F = 0.937649312 from the eigenvalues (1e-6 with an
    // exact solver); the time-domain bisection within 0.5 % (README).
    let lin = linear_of(&load(TS, 0.5, Some("quasi_steady"), None));
    let fe = lin.flutter(0.1, 2.0, 38).unwrap().unwrap();
    assert!((fe.speed_m_s - 0.937649312).abs() < 1e-6 * 0.9376, "{fe:?}");
    let vf = bisect(0.8, 1.1, 2e-4, &|v| {
        least_damped_with(TS, v, Some("quasi_steady"), 0, 5).damping_ratio < 0.0
    });
    eprintln!(
        "quasi-steady time-domain V_F = {vf}: {:.2e}",
        (vf - fe.speed_m_s) / fe.speed_m_s
    );
    assert!((vf - fe.speed_m_s).abs() < 5e-3 * fe.speed_m_s);
}

#[test]
fn typical_section_divergence_with_steady_aerodynamics() {
    // Steady aerodynamics flutter at V = 1.8425, below divergence; structural damping
    // (which moves flutter but not the static divergence, a zero eigenvalue of the
    // stiffness) keeps the oscillatory modes stable up past V_D. Check that on the
    // eigenvalues first, then find V_D from the growth of the real (non-oscillatory)
    // pole identified in the time domain. Reference: V_D = sqrt(8) = 2.82842712;
    // issue 5: within 0.5 %.
    let zeta = 0.6;
    let lin = linear_of(&load(TS, 2.0, Some("steady"), Some(zeta)));
    assert!(
        lin.flutter(0.1, 3.2, 31).unwrap().is_none(),
        "damping does not suppress steady flutter"
    );
    let de = lin.divergence(0.1, 3.2, 31).unwrap().unwrap();
    assert!((de.speed_m_s - 2.82842712).abs() < 1e-6 * 2.83, "{de:?}");

    let growth = |v: f64| {
        let s = load(TS, v, Some("steady"), Some(zeta));
        let dt = s.run().dt_s;
        let m = modes(&twist_history(&s, 0), dt, 5);
        m.iter()
            .filter(|m| m.damped_freq_hz == 0.0)
            .map(|m| m.growth_rate_1_s)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let vd = bisect(2.6, 3.0, 2e-4, &|v| growth(v) > 0.0);
    eprintln!(
        "time-domain V_D = {vd}: {:.2e}",
        (vd - 2.82842712) / 2.82842712
    );
    assert!((vd - 2.82842712).abs() < 5e-3 * 2.82842712);
}

const GOLAND: &str = "goland_flutter.toml";

#[test]
fn goland_flutter_eigenvalues_of_the_beam_modes() {
    // The elastic node's beam modes (1-4) with the strip node's 20 strips and Jones
    // aerodynamics, eigenvalues: goland_wing.toml [flutter.computed.strip_jones_rho_1p225]
    // U_F = 137.38 m/s, omega_F = 69.355 rad/s; README (strip theory, same inputs, at
    // least 2+2 modes): U_F 1e-3, omega_F 2e-3. And the published 137.2 m/s: 0.5 %.
    let lin = linear_of(&load(GOLAND, 130.0, None, None));
    let f = lin.flutter(100.0, 200.0, 20).unwrap().unwrap();
    eprintln!(
        "Goland eigenvalues: {f:?}: U_F {:.2e}, omega_F {:.2e}",
        (f.speed_m_s - 137.38) / 137.38,
        (f.omega_rad_s - 69.355) / 69.355
    );
    assert!((f.speed_m_s - 137.38).abs() < 1e-3 * 137.38, "{f:?}");
    assert!((f.omega_rad_s - 69.355).abs() < 2e-3 * 69.355, "{f:?}");
    assert!((f.speed_m_s - 137.2).abs() < 5e-3 * 137.2, "{f:?}");

    // The same modes and strips with exact Theodorsen loads (determinant method):
    // [flutter.computed.strip_theodorsen_rho_1p225] 136.998 m/s, 70.027 rad/s (1e-3,
    // 2e-3), and the published 137.2 m/s, 70.7 rad/s (README: 0.5 %, 1.5 %).
    let t = lin.flutter_theodorsen(f).unwrap();
    eprintln!(
        "Goland Theodorsen: {t:?}: U_F {:.2e}, omega_F {:.2e}; vs published {:.2e}, {:.2e}",
        (t.speed_m_s - 136.997544) / 136.997544,
        (t.omega_rad_s - 70.0266662) / 70.0266662,
        (t.speed_m_s - 137.2) / 137.2,
        (t.omega_rad_s - 70.7) / 70.7
    );
    assert!((t.speed_m_s - 136.997544).abs() < 1e-3 * 137.0, "{t:?}");
    assert!((t.omega_rad_s - 70.0266662).abs() < 2e-3 * 70.03, "{t:?}");
    assert!((t.speed_m_s - 137.2).abs() < 5e-3 * 137.2, "{t:?}");
    assert!((t.omega_rad_s - 70.7).abs() < 1.5e-2 * 70.7, "{t:?}");
}

#[test]
fn goland_flutter_by_time_domain_bisection() {
    // The time-domain flutter speed of the Goland scenario (tip twist, strip 19) against
    // the eigenvalues of the same model: README, time-domain bisection 0.5 %; the
    // identified flutter frequency against the eigenvalue one, 0.5 %.
    let lin = linear_of(&load(GOLAND, 130.0, None, None));
    let fe = lin.flutter(100.0, 200.0, 20).unwrap().unwrap();
    let uf = bisect(130.0, 145.0, 5e-4, &|u| {
        least_damped(GOLAND, u, 19, 2).damping_ratio < 0.0
    });
    let m = least_damped(GOLAND, uf, 19, 2);
    let w = 2.0 * std::f64::consts::PI * m.damped_freq_hz;
    eprintln!(
        "Goland time-domain U_F = {uf} ({:.2e}), omega {w} ({:.2e})",
        (uf - fe.speed_m_s) / fe.speed_m_s,
        (w - fe.omega_rad_s) / fe.omega_rad_s
    );
    assert!((uf - fe.speed_m_s).abs() < 5e-3 * fe.speed_m_s);
    assert!((w - fe.omega_rad_s).abs() < 5e-3 * fe.omega_rad_s);
}

const STORE: &str = "goland_tip_store_flutter.toml";

#[test]
fn goland_tip_store_flutter_by_time_domain_bisection() {
    // The tip missile's mass (beam modes) and normal force (strip node): no published
    // value for these made-up store data, so the time-domain flutter speed is checked
    // against the eigenvalues of the same model, README: time-domain bisection 0.5 %.
    let s = load(STORE, 120.0, None, None);
    let lin = linear_of(&s);
    assert_eq!(lin.stores.len(), 1);
    let fe = lin.flutter(60.0, 250.0, 38).unwrap().unwrap();
    eprintln!("Goland with tip store, eigenvalues: {fe:?}");
    let (lo, hi) = (0.95 * fe.speed_m_s, 1.05 * fe.speed_m_s);
    let uf = bisect(lo, hi, 5e-4, &|u| {
        least_damped(STORE, u, 19, 8).damping_ratio < 0.0
    });
    eprintln!(
        "time-domain U_F = {uf} ({:.2e})",
        (uf - fe.speed_m_s) / fe.speed_m_s
    );
    assert!((uf - fe.speed_m_s).abs() < 5e-3 * fe.speed_m_s);
}

#[test]
fn strip_count_mismatch_is_reported_with_node_and_step() {
    // Bad input: the strip node configured with 19 strips against the elastic node's 20
    // (goland_flutter.toml with [uniform] count = 19): the run stops at step 0 with an
    // error naming the node and both counts.
    let path = scenario_path(GOLAND);
    let (mut file, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    let aero = file.node.iter_mut().find(|n| n.module == "strip").unwrap();
    aero.params.remove("modal_file");
    let uniform: toml::Table =
        toml::from_str("span_m = 6.096\ncount = 19\nsemichord_m = 0.9144\na = -0.34\n").unwrap();
    aero.params
        .insert("uniform".into(), toml::Value::Table(uniform));
    let s =
        Scenario::from_file(&path, text, file, &[strip::DISCIPLINE, elastic::DISCIPLINE]).unwrap();
    let e = InProcess::new(&s)
        .unwrap()
        .run(&mut lockstep::NullSink)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("aero")
            && e.contains("step 0")
            && e.contains("has 20 strips, this module has 19"),
        "{e}"
    );
}
