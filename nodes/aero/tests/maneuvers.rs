//! The maneuver scenarios (configs/scenarios/f16_loop.toml, f16_barrel_roll.toml,
//! f16_skid_turn.toml) start from the trim their comments name: their numbers are
//! recomputed here with `aero::trim::trim_file` (what `asesim trim` prints). Their
//! flight is checked end to end in tests/maneuvers.rs.
#![allow(clippy::unwrap_used, clippy::panic)]

use aero::trim::trim_file;
use lockstep::Scenario;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn get(s: &Scenario, node: &str, path: &[&str]) -> toml::Value {
    let mut v = toml::Value::Table(s.node(node).unwrap().config.params.clone());
    for k in path {
        v = v
            .get(k)
            .unwrap_or_else(|| panic!("{node}: no {path:?}"))
            .clone();
    }
    v
}

/// A channel's key, by the channel's field name.
fn channel(s: &Scenario, field: &str, key: &str) -> f64 {
    let chans = get(s, "stick", &["channel"]);
    let c = chans
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["field"].as_str() == Some(field))
        .unwrap_or_else(|| panic!("no channel on {field}"));
    c[key].as_float().unwrap()
}

/// 1e-12 relative (or absolute near zero): the scenarios carry the trim's printed digits
/// (Rust's shortest round-trip form), so they are the same doubles up to the sums the
/// skid-turn increments were formed with.
fn close(what: &str, a: f64, b: f64) {
    assert!(
        (a - b).abs() <= 1e-12 * b.abs().max(1e-3),
        "{what}: scenario {a} vs trim {b}"
    );
}

#[test]
fn maneuvers_start_from_the_entry_trim() {
    let (_, e) = trim_file(&root().join("configs/trim/f16_maneuver_entry.toml")).unwrap();
    let (_, k) = trim_file(&root().join("configs/trim/f16_skid_turn.toml")).unwrap();
    let ds = [rigid::DISCIPLINE, aero::DISCIPLINE, signals::DISCIPLINE];
    for name in ["f16_loop", "f16_barrel_roll", "f16_skid_turn"] {
        let s =
            Scenario::load(&root().join(format!("configs/scenarios/{name}.toml")), &ds).unwrap();
        let f = |node: &str, path: &[&str]| get(&s, node, path).as_float().unwrap();
        close("v", f("rigid", &["initial", "v_m_s"]), e.state.v_m_s);
        close("h", f("rigid", &["initial", "h_m"]), e.state.h_m);
        close(
            "alpha",
            f("rigid", &["initial", "alpha_rad"]),
            e.state.alpha_rad,
        );
        close(
            "theta",
            f("rigid", &["initial", "theta_rad"]),
            e.state.theta_rad,
        );
        close("power", f("engine", &["initial_power_pct"]), e.power_pct);
        close(
            "elevator",
            f("stick", &["base", "elevator_rad"]),
            e.controls.elevator_rad,
        );
        close(
            "throttle",
            f("stick", &["base", "throttle"]),
            e.controls.throttle,
        );
        // The c.g. of the trim request, in the rigid body and in the aerodynamics.
        for node in ["rigid", "aero"] {
            let cg = get(&s, node, &["cg_m"]);
            close("cg", cg[0].as_float().unwrap(), -0.30 * 11.32 * 0.3048);
        }
    }
    // The skid turn's ramps end at the skid-turn trim.
    let s = Scenario::load(&root().join("configs/scenarios/f16_skid_turn.toml"), &ds).unwrap();
    close(
        "elevator",
        e.controls.elevator_rad + channel(&s, "elevator_rad", "amplitude"),
        k.controls.elevator_rad,
    );
    close(
        "aileron",
        channel(&s, "aileron_rad", "amplitude"),
        k.controls.aileron_rad,
    );
    close(
        "rudder",
        channel(&s, "rudder_rad", "amplitude"),
        k.controls.rudder_rad,
    );
    close(
        "throttle",
        e.controls.throttle + channel(&s, "throttle", "amplitude"),
        k.controls.throttle,
    );
}

/// A skid turn at zero turn rate is wings-level flight: the same trim to the solver's
/// tolerance (residuals below 1e-10, so the unknowns agree to about 1e-9), with zero
/// sideslip, aileron and rudder; and at 1 deg/s it needs sideslip and rudder (the
/// side force that turns the path) with the wings level.
#[test]
fn skid_turn_trim_reduces_to_level_flight() {
    use aero::trim::{trim_request, TrimKind};
    let path = root().join("configs/trim/f16_skid_turn.toml");
    let (mut req, k) = trim_file(&path).unwrap();
    let (_, level) = trim_file(&root().join("configs/trim/f16_maneuver_entry.toml")).unwrap();
    req.flight = TrimKind::SkidTurn {
        turn_rate_rad_s: 0.0,
    };
    let z = trim_request(&req, path.parent().unwrap(), "test").unwrap();
    for (what, a, b) in [
        ("alpha", z.state.alpha_rad, level.state.alpha_rad),
        (
            "elevator",
            z.controls.elevator_rad,
            level.controls.elevator_rad,
        ),
        ("throttle", z.controls.throttle, level.controls.throttle),
    ] {
        assert!((a - b).abs() < 1e-9 * b.abs(), "{what}: {a} vs {b}");
    }
    for v in [
        z.state.beta_rad,
        z.controls.aileron_rad,
        z.controls.rudder_rad,
    ] {
        assert!(v.abs() < 1e-9, "{v}");
    }
    assert_eq!(k.state.phi_rad, 0.0);
    assert!(k.state.beta_rad.abs() > 0.05 && k.controls.rudder_rad.abs() > 0.1);
}

/// Far below the stall speed there is no trim: the solver must say so rather than
/// return the root it finds on the tables' extrapolation (a negative throttle, alpha
/// of 457 deg at 20 m/s).
#[test]
fn no_trim_below_the_stall() {
    use aero::trim::{trim_request, TrimError, TrimFileError};
    let path = root().join("configs/trim/f16_maneuver_entry.toml");
    let (mut req, _) = trim_file(&path).unwrap();
    req.airspeed_m_s = 20.0;
    match trim_request(&req, path.parent().unwrap(), "test") {
        Err(TrimFileError::Trim {
            error: TrimError::Unphysical { .. } | TrimError::NotConverged { .. },
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}
