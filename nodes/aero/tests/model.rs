//! The coefficient build-up: config errors, the exact alpha-dot loop, gusts, trim errors.
#![allow(clippy::unwrap_used, clippy::panic)]

use aero::model::{AeroFile, AeroModel};
use aero::trim::{trim, TrimError, TrimKind, TrimSpec, RESIDUALS};
use aero::{Aircraft, Engine, ModelOptions};
use lockstep::scenario::parse_toml;
use msgs::ControlInputs;
use rigid::{FlightState, Gravity, Loads, MassProperties, RigidBody};
use std::path::{Path, PathBuf};

const BASE: &str = r#"
units = "si"
[reference]
wing_area = 20.0
span = 10.0
chord = 2.0
moment_reference = [0.0, 0.0, 0.0]
[breakpoints]
alpha_deg = [-10.0, 0.0, 10.0, 20.0]
[tables.CZa]
axes = ["alpha_deg"]
extrapolate = "clamp"
values = [0.8, 0.0, -0.8, -1.4]
"#;

fn model(extra: &str) -> Result<AeroModel, lockstep::ConfigError> {
    let p = Path::new("wing.toml");
    let f: AeroFile = parse_toml(p, &format!("{BASE}{extra}"))?;
    AeroModel::from_file(&f, p, [0.0; 3])
}

/// Bad input names the file and the field (issue 3, bad-input paragraph).
#[test]
fn coefficient_terms_naming_missing_tables_or_variables_are_rejected() {
    let e = model("[coefficients]\nCZ = [{ table = \"CZb\" }]\n").unwrap_err();
    assert_eq!(e.field, "coefficients.CZ[0].table");
    assert!(
        e.to_string()
            .starts_with("wing.toml: coefficients.CZ[0].table: no table named 'CZb'"),
        "{e}"
    );
    let e =
        model("[coefficients]\nCZ = [{ table = \"CZa\" }, { gain = 1.0, vars = [\"qhat\"] }]\n")
            .unwrap_err();
    assert_eq!(e.field, "coefficients.CZ[1].vars");
    assert!(e.message.contains("unknown variable 'qhat'"), "{e}");
    let e = model("[coefficients]\nCQ = []\n").unwrap_err();
    assert_eq!(e.field, "coefficients.CQ");
    let e = model("[coefficients]\nCZ = []\nCN = []\n").unwrap_err();
    assert!(e.message.contains("same axis"), "{e}");
    let e = model("[tables.T2]\naxes = [\"alpha_deg\"]\nextrapolate = \"linear\"\nvalues = [1.0, 2.0]\n[coefficients]\nCZ = []\n").unwrap_err();
    assert_eq!(e.field, "tables.T2.values");
    assert!(e.message.contains("wrong value count"), "{e}");
    let e = model("[tables.T2]\naxes = [\"mach\"]\nbreakpoints = [[0.0, 0.5, 0.4]]\nextrapolate = \"linear\"\nvalues = [1.0, 2.0, 3.0]\n[coefficients]\nCZ = []\n").unwrap_err();
    assert_eq!(e.field, "tables.T2.breakpoints");
    assert!(e.message.contains("strictly increasing"), "{e}");
    let e = model("[tables.T2]\naxes = [\"alpha_dot_hat\"]\nbreakpoints = [[0.0, 0.5]]\nextrapolate = \"linear\"\nvalues = [1.0, 2.0]\n[coefficients]\nCZ = []\n").unwrap_err();
    assert!(
        e.message.contains("unknown variable 'alpha_dot_hat'"),
        "{e}"
    );
}

fn temp(name: &str, text: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("asesim-aero-test-{}-{name}", std::process::id()));
    std::fs::write(&p, text).unwrap();
    p
}

/// Negative mass and an indefinite inertia tensor, through the file loader: the error
/// names the file and the field.
#[test]
fn bad_mass_files_name_file_and_field() {
    let p = temp("neg.toml", "units = \"si\"\nmass = -1.0\ncg = [0.0, 0.0, 0.0]\n[inertia]\nixx = 1.0\niyy = 2.0\nizz = 2.5\n");
    let e = MassProperties::load(&p).unwrap_err();
    assert!(
        e.to_string().contains(p.to_str().unwrap()) && e.field == "mass",
        "{e}"
    );
    let p = temp("indef.toml", "units = \"si\"\nmass = 1.0\ncg = [0.0, 0.0, 0.0]\n[inertia]\nixx = 1.0\niyy = 2.0\nizz = 2.5\nixz = 3.0\n");
    let e = MassProperties::load(&p).unwrap_err();
    assert!(
        e.to_string().contains(p.to_str().unwrap()) && e.field == "inertia",
        "{e}"
    );
    let p = temp("typo.toml", "units = \"si\"\nmas = 1.0\ncg = [0.0, 0.0, 0.0]\n[inertia]\nixx = 1.0\niyy = 2.0\nizz = 2.5\n");
    let e = MassProperties::load(&p).unwrap_err();
    assert!(
        e.to_string().contains("line 2") && e.message.contains("mas"),
        "{e}"
    );
}

/// The alpha-dot loop is solved exactly: with CZ and Cm terms in alpha_dot_hat, the
/// alpha-dot the rigid body returns reproduces itself when the loads are formed with it
/// and the kinematic alpha-dot = (u w' - w u')/(u^2 + w^2) is taken of the resulting
/// accelerations (a fixed point to rounding, 1e-12 relative), and differs from the
/// alpha-dot without those terms (so the loop is not trivial).
#[test]
fn alpha_dot_loop_is_solved_exactly() {
    let m = model("[coefficients]\nCZ = [{ table = \"CZa\" }, { gain = -3.0, vars = [\"alpha_dot_hat\"] }]\nCm = [{ gain = -8.0, vars = [\"alpha_dot_hat\"] }]\n").unwrap();
    let m0 = model("[coefficients]\nCZ = [{ table = \"CZa\" }]\n").unwrap();
    let mp = MassProperties::new(
        500.0,
        [
            [800.0, 0.0, -40.0],
            [0.0, 1500.0, 0.0],
            [-40.0, 0.0, 2100.0],
        ],
        [0.0; 3],
    )
    .unwrap();
    let body = RigidBody::new(&mp, Gravity::default(), None);
    let x = rigid::state_from_flight(&FlightState {
        v_m_s: 40.0,
        alpha_rad: 0.15,
        theta_rad: 0.3,
        q_rad_s: 0.4,
        h_m: 500.0,
        ..Default::default()
    });
    let s = body.state_output(&x);
    let air = atmos::Atmosphere::Us76.at(s.h_m);
    let u = ControlInputs {
        elevator_rad: 0.0,
        aileron_rad: 0.0,
        rudder_rad: 0.0,
        throttle: 0.0,
    };
    let wind = [3.0, -2.0, -1.5];
    let l = m.loads(&s, &u, wind, &air);
    assert!(l.force_per_alpha_dot_n_s[2] < 0.0 && l.moment_per_alpha_dot_n_m_s[1] < 0.0);
    let d = body
        .derivatives(&x, &Loads::from_messages(&l, None))
        .unwrap();
    let ad = d.alpha_dot_air_rad_s;
    // Re-form the accelerations from the total load at this alpha-dot.
    let f: [f64; 3] =
        std::array::from_fn(|k| l.force_body_n[k] + l.force_per_alpha_dot_n_s[k] * ad);
    let l_total = Loads {
        force_n: f,
        wind_body_m_s: l.wind_body_m_s,
        ..Default::default()
    };
    let d2 = body.derivatives(&x, &l_total).unwrap();
    let (v, vd, wb) = (
        [x[0], x[1], x[2]],
        d2.velocity_body_dot_m_s2,
        l.wind_body_m_s,
    );
    let w = [x[3], x[4], x[5]];
    // Air-relative velocity and its rate (wind constant in NED).
    let (ua, wa) = (v[0] - wb[0], v[2] - wb[2]);
    let ua_d = vd[0] + (w[1] * wb[2] - w[2] * wb[1]);
    let wa_d = vd[2] + (w[0] * wb[1] - w[1] * wb[0]);
    let ad_kin = (ua * wa_d - wa * ua_d) / (ua * ua + wa * wa);
    assert!(((ad_kin - ad) / ad).abs() < 1e-12, "{ad_kin} vs {ad}");
    for k in 0..3 {
        assert!((d2.velocity_body_dot_m_s2[k] - d.velocity_body_dot_m_s2[k]).abs() < 1e-12);
    }
    let d0 = body
        .derivatives(
            &x,
            &Loads::from_messages(&m0.loads(&s, &u, wind, &air), None),
        )
        .unwrap();
    assert!((d0.alpha_dot_air_rad_s - ad).abs() > 1e-3 * ad.abs());
}

/// A pure updraft of 5 m/s on a body flying level at 50 m/s raises the air-relative
/// angle of attack by atan(5/50) (definition of the angle of attack).
#[test]
fn gust_changes_the_air_relative_angle_of_attack() {
    let m = model("[coefficients]\nCZ = [{ table = \"CZa\" }]\n").unwrap();
    let mp = MassProperties::new(
        500.0,
        [[800.0, 0.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, 2100.0]],
        [0.0; 3],
    )
    .unwrap();
    let body = RigidBody::new(&mp, Gravity::default(), None);
    let s = body.state_output(&rigid::state_from_flight(&FlightState {
        v_m_s: 50.0,
        h_m: 100.0,
        ..Default::default()
    }));
    let u = ControlInputs {
        elevator_rad: 0.0,
        aileron_rad: 0.0,
        rudder_rad: 0.0,
        throttle: 0.0,
    };
    let l = m.loads(&s, &u, [0.0, 0.0, -5.0], &atmos::Atmosphere::Us76.at(100.0));
    assert!((l.alpha_air_rad - (5.0f64 / 50.0).atan()).abs() < 1e-14);
}

/// check_xdot.toml notes: tgear(0.9) = 78.262 and power_dot = 5 (78.262 - 90) = -58.69
/// at power 90 %, exact arithmetic of the book's formulas (tolerance 1e-9).
#[test]
fn engine_gearing_and_lag_match_the_book() {
    assert!((Engine::commanded_power(0.9) - 78.262).abs() < 1e-9);
    assert!((Engine::power_dot(90.0, 0.9) + 58.69).abs() < 1e-9);
    // Continuity at the dry/afterburner boundary: 50 % at throttle 0.77 from both sides.
    assert!((Engine::commanded_power(0.77) - 50.0).abs() < 1e-2);
    assert!((Engine::commanded_power(0.770_000_1) - 50.0).abs() < 1e-2);
}

/// A trim that does not converge (here: two Newton iterations allowed from the default
/// start) fails with an error that names the residual, not a panic. (With linear table
/// extrapolation the F-16 data "trim" even at 20 m/s, alpha 80 deg, so an impossible
/// flight condition is not a reliable way to force the failure.)
#[test]
fn unconverged_trim_names_the_residual() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/aircraft/f16");
    let ac = Aircraft::load_dir(&dir, ModelOptions::default()).unwrap();
    let mut spec = TrimSpec::new(TrimKind::Level, 150.0, 3000.0);
    spec.max_iterations = 2;
    match trim(&ac, &spec) {
        Err(e @ TrimError::NotConverged { residual, .. }) => {
            assert!(RESIDUALS.contains(&residual));
            assert!(e.to_string().contains(residual), "{e}");
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

/// Lift and drag in stability axes resolve into body axes by the angle of attack
/// (Stevens & Lewis Eq. 2.3-2): with CL = 0.5, CD = 0.05 at alpha = 0.2 rad the body
/// force coefficients are CX = -CD cos(a) + CL sin(a), CZ = -CD sin(a) - CL cos(a).
/// Tolerance: rounding (1e-12 relative).
#[test]
fn lift_and_drag_resolve_into_body_axes() {
    let m = model("[coefficients]\nCL = [{ gain = 0.5 }]\nCD = [{ gain = 0.05 }]\n").unwrap();
    let mp = MassProperties::new(
        500.0,
        [[800.0, 0.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, 2100.0]],
        [0.0; 3],
    )
    .unwrap();
    let body = RigidBody::new(&mp, Gravity::default(), None);
    let a = 0.2f64;
    let s = body.state_output(&rigid::state_from_flight(&FlightState {
        v_m_s: 50.0,
        alpha_rad: a,
        h_m: 100.0,
        ..Default::default()
    }));
    let u = ControlInputs {
        elevator_rad: 0.0,
        aileron_rad: 0.0,
        rudder_rad: 0.0,
        throttle: 0.0,
    };
    let l = m.loads(&s, &u, [0.0; 3], &atmos::Atmosphere::Us76.at(100.0));
    let qs = l.qbar_pa * 20.0;
    let cx = -0.05 * a.cos() + 0.5 * a.sin();
    let cz = -0.05 * a.sin() - 0.5 * a.cos();
    assert!((l.force_body_n[0] / qs - cx).abs() < 1e-12 * cx.abs());
    assert!((l.force_body_n[2] / qs - cz).abs() < 1e-12 * cz.abs());
}

/// A climbing trim (gamma = 0.1 rad) and a climbing turn: at the trim the kinematic
/// climb rate is V sin(gamma) (definition of the flight-path angle; exact up to the trim
/// tolerance, checked to 1e-9 relative), and the residuals vanish.
#[test]
fn climbing_trims_have_the_requested_flight_path() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/aircraft/f16");
    let ac = Aircraft::load_dir(&dir, ModelOptions::default()).unwrap();
    for kind in [
        TrimKind::Level,
        TrimKind::Turn {
            turn_rate_rad_s: 0.1,
        },
    ] {
        let mut spec = TrimSpec::new(kind, 180.0, 2000.0);
        spec.gamma_rad = 0.1;
        let t = trim(&ac, &spec).unwrap();
        let x = rigid::state_from_flight(&t.state);
        let e = ac.evaluate(&x, t.power_pct, &t.controls, [0.0; 3]).unwrap();
        let climb = -e.rigid.dx[12];
        assert!(
            (climb / (180.0 * 0.1f64.sin()) - 1.0).abs() < 1e-9,
            "{kind:?}: climb {climb}"
        );
        assert!(t.residuals.iter().all(|r| r.abs() < 1e-10));
    }
}
