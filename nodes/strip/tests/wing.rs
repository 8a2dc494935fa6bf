//! The `wing` module (strip aerodynamics of a flying aircraft) against textbook strip
//! theory and thin-airfoil theory.
#![allow(clippy::unwrap_used, clippy::panic)]

use msgs::{ControlInputs, RigidBodyState, StripMotion};
use std::path::{Path, PathBuf};
use strip::aircraft::{flap_effectiveness, Wing, WingParams};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios")
}

fn wing(extra: &str) -> Wing {
    let text = format!(
        "beam_file = \"../beams/f16_wing_tip_missile.toml\"\ncg_structural_m = [8.143, 0.0, 0.0]\nlift_curve_slope_per_rad = 6.283185307179586\n{extra}"
    );
    let p: WingParams = toml::from_str(&text).unwrap();
    Wing::new(p, &dir()).unwrap()
}

fn state(v: f64, p: f64) -> RigidBodyState {
    RigidBodyState {
        v_m_s: v,
        alpha_rad: 0.0,
        beta_rad: 0.0,
        velocity_body_m_s: [v, 0.0, 0.0],
        p_rad_s: p,
        q_rad_s: 0.0,
        r_rad_s: 0.0,
        phi_rad: 0.0,
        theta_rad: 0.0,
        psi_rad: 0.0,
        body_from_ned: [1.0, 0.0, 0.0, 0.0],
        position_ned_m: [0.0; 3],
        h_m: 0.0,
        gravity_m_s2: 9.80665,
        quaternion_norm: 1.0,
    }
}

fn controls(aileron_rad: f64) -> ControlInputs {
    ControlInputs {
        elevator_rad: 0.0,
        aileron_rad,
        rudder_rad: 0.0,
        throttle: 0.0,
    }
}

/// US76 sea-level density.
const RHO0: f64 = 1.225;

#[test]
fn roll_damping_is_strip_theorys() {
    // Source: strip theory of roll damping (Etkin & Reid, Dynamics of Flight, sec. 5.8):
    // L = -2 int_{y1}^{y2} q c(y) a (p y / V) y dy over the two exposed panels, with the
    // F-16-class panel c(y) = 3.814 - 0.8391 (y - 1.372), y from 1.372 to 4.572 m
    // (reference/f16/fcs_and_modes.md 6.3), a = 2 pi. The module sums 16 strips per
    // side (midpoint rule): relative error h^2/24 f''/f < 5e-4 for h = 0.2 m; tolerance 1e-3.
    let w = wing("model = \"quasi_steady\"\nelastic = false\nincrement = \"total\"\n");
    let (v, p) = (100.0, 0.2);
    let (_, inc) = w.evaluate(&state(v, p), &controls(0.0), None, &[]).unwrap();
    let (y1, y2) = (1.372f64, 4.572f64);
    // int c y^2 dy with c = c0 - k (y - y1) = (c0 + k y1) - k y.
    let (c0, k) = (3.814, 0.8391);
    let i = (c0 + k * y1) * (y2.powi(3) - y1.powi(3)) / 3.0 - k * (y2.powi(4) - y1.powi(4)) / 4.0;
    let q = 0.5 * RHO0 * v * v;
    let want = -2.0 * q * 2.0 * std::f64::consts::PI * (p / v) * i;
    let got = inc.moment_body_n_m[0];
    assert!(((got - want) / want).abs() < 1e-3, "{got} vs {want}");
    // Antisymmetric: no net lift, no pitching moment.
    assert!(inc.force_body_n[2].abs() < 1e-9 * want.abs());
    assert!(inc.moment_body_n_m[1].abs() < 1e-9 * want.abs());
}

#[test]
fn flap_effectiveness_is_thin_airfoil_theorys() {
    // Source: thin-airfoil theory of a plain flap (Abbott & von Doenhoff, Theory of Wing
    // Sections, sec. 8.4; Anderson, Fundamentals of Aerodynamics, 4.11): with
    // cos th = 1 - 2 x_h/c, tau = 1 - (th - sin th)/pi and c_m,c/4 = -sin th (1 - cos th)/2
    // per rad; a 25 % chord flap: tau = 0.609, c_m = -0.650 (3 digits as printed).
    let (tau, cm) = flap_effectiveness(0.75);
    assert!((tau - 0.609).abs() < 5e-4, "{tau}");
    assert!((cm + 0.650).abs() < 5e-4, "{cm}");
    // A full-chord "flap" is the whole airfoil turning: tau = 1, and no moment change
    // about the quarter chord.
    let (tau, cm) = flap_effectiveness(1e-12);
    assert!((tau - 1.0).abs() < 1e-5 && cm.abs() < 1e-5, "{tau} {cm}");
}

#[test]
fn elastic_increment_is_the_loads_of_the_elastic_motion_alone() {
    // The model is linear: total loads = loads of the rigid motion and controls + loads
    // of the elastic motion. With increment = "elastic" the rigid body gets exactly the
    // second part (quasi-steady, exact to round-off), and nothing when the structure is
    // undeformed and at rest.
    let surf = "[[surface]]\nname = \"flaperon\"\ncontrol = \"aileron\"\ny_inner_m = 1.372\ny_outer_m = 3.05\nhinge_chord_fraction = 0.81\nright_per_rad = -1.0\nleft_per_rad = 1.0\n";
    let el = wing(&format!("model = \"quasi_steady\"\n{surf}"));
    let total = wing(&format!(
        "model = \"quasi_steady\"\nincrement = \"total\"\n{surf}"
    ));
    let rigid = wing(&format!(
        "model = \"quasi_steady\"\nincrement = \"total\"\nelastic = false\n{surf}"
    ));
    let n = el.strip_count();
    let zero = StripMotion {
        plunge_m: vec![0.0; n],
        plunge_rate_m_s: vec![0.0; n],
        twist_rad: vec![0.0; n],
        twist_rate_rad_s: vec![0.0; n],
    };
    let bent = StripMotion {
        plunge_m: (0..n).map(|i| 0.01 * i as f64).collect(),
        plunge_rate_m_s: (0..n).map(|i| 0.3 * (i as f64).sin()).collect(),
        twist_rad: (0..n).map(|i| 0.002 * (i as f64).cos()).collect(),
        twist_rate_rad_s: (0..n).map(|i| 0.05 * (0.5 * i as f64).sin()).collect(),
    };
    let (s, c) = (state(200.0, 0.3), controls(0.05));
    let (_, i0) = el.evaluate(&s, &c, Some(&zero), &[]).unwrap();
    assert_eq!(i0.moment_body_n_m, [0.0; 3]);
    let (_, ie) = el.evaluate(&s, &c, Some(&bent), &[]).unwrap();
    let (_, it) = total.evaluate(&s, &c, Some(&bent), &[]).unwrap();
    let (_, ir) = rigid.evaluate(&s, &c, None, &[]).unwrap();
    for k in 0..3 {
        let scale = it.moment_body_n_m[k].abs().max(1.0);
        let d = it.moment_body_n_m[k] - ir.moment_body_n_m[k] - ie.moment_body_n_m[k];
        assert!(d.abs() < 1e-9 * scale, "moment {k}: {d}");
    }
    // The flaperons roll the aircraft: here positive aileron puts the right trailing edge
    // up and the left one down, so the right wing drops: a positive rolling moment.
    let (_, ia) = rigid
        .evaluate(&state(200.0, 0.0), &controls(0.05), None, &[])
        .unwrap();
    assert!(ia.moment_body_n_m[0] > 0.0, "{:?}", ia.moment_body_n_m);
}

#[test]
fn a_steady_model_or_a_bad_surface_is_refused() {
    let e = Wing::new(
        toml::from_str(
            "model = \"steady\"\nbeam_file = \"x\"\ncg_structural_m = [0.0, 0.0, 0.0]\n",
        )
        .unwrap(),
        &dir(),
    )
    .unwrap_err();
    assert!(e.0.contains("params.model"), "{e}");
    let p: WingParams = toml::from_str(
        "model = \"jones\"\nbeam_file = \"../beams/f16_wing_tip_missile.toml\"\ncg_structural_m = [8.0, 0.0, 0.0]\n[[surface]]\nname = \"flap\"\ncontrol = \"aileron\"\ny_inner_m = 2.0\ny_outer_m = 3.0\nhinge_chord_fraction = 1.5\n",
    )
    .unwrap();
    let e = Wing::new(p, &dir()).unwrap_err();
    assert!(
        e.0.contains("surface[0] ('flap').hinge_chord_fraction"),
        "{e}"
    );
    let p: WingParams =
        toml::from_str("model = \"jones\"\nbeam_file = \"../beams/missing.toml\"\ncg_structural_m = [8.0, 0.0, 0.0]\n").unwrap();
    let e = Wing::new(p, &dir()).unwrap_err();
    assert!(
        e.0.contains("params.beam_file") && e.0.contains("missing.toml"),
        "{e}"
    );
    assert!(toml::from_str::<WingParams>(
        "model = \"jones\"\ncg_structural_m = [0.0, 0.0, 0.0]\nspan = 3\n"
    )
    .is_err());
}

#[test]
fn a_flap_under_the_store_does_not_change_the_stores_normal_force() {
    // The store's angle of attack is the body's, not the flapped section's: a surface
    // spanning the tip strip changes the strip's lift by thin-airfoil theory, while the
    // store's N = q S CN_alpha alpha stays (quasi-steady, exact).
    let store = "[tip_store]\ny_m = 4.788\nnormal_force_slope_per_rad = 10.0\nreference_area_m2 = 0.0127\narm_ahead_m = 0.7\n";
    let flap = "[[surface]]\nname = \"tip flap\"\ncontrol = \"aileron\"\ny_inner_m = 4.3\ny_outer_m = 4.572\nhinge_chord_fraction = 0.75\n";
    let base = "model = \"quasi_steady\"\nelastic = false\nincrement = \"total\"\n";
    let with_store = wing(&format!("{base}{flap}{store}"));
    let no_store = wing(&format!("{base}{flap}"));
    let s = state(200.0, 0.0);
    let lift = |w: &Wing, da: f64| w.evaluate(&s, &controls(da), None, &[]).unwrap().0.lift_n;
    let tip = 15; // the right tip strip (16 per side)
    for da in [0.0, 0.1] {
        let store_n = lift(&with_store, da)[tip] - lift(&no_store, da)[tip];
        assert!(
            store_n.abs() < 1e-9,
            "da = {da}: store normal force {store_n} N at alpha 0"
        );
    }
    assert!((lift(&no_store, 0.1)[tip] - lift(&no_store, 0.0)[tip]).abs() > 1.0);
}
