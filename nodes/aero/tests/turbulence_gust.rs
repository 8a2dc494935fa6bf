//! The whole Gust message in the aerodynamics and the rigid body (turbulence): a wind
//! along the body axes is the same wind given in NED axes, the air's rotation is taken
//! off the body rates, and the wind's rate enters the air-relative alpha-dot exactly.
#![allow(clippy::unwrap_used, clippy::panic)]

use aero::model::{AeroFile, AeroModel};
use lockstep::scenario::parse_toml;
use msgs::{ControlInputs, Gust};
use rigid::{FlightState, Gravity, Loads, MassProperties, RigidBody};
use std::path::Path;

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
[coefficients]
CZ = [{ table = "CZa" }, { gain = -3.0, vars = ["alpha_dot_hat"] }, { gain = -2.0, vars = ["q_hat"] }]
Cm = [{ gain = -8.0, vars = ["alpha_dot_hat"] }, { gain = -12.0, vars = ["q_hat"] }]
Cl = [{ gain = -0.4, vars = ["p_hat"] }]
Cn = [{ gain = -0.2, vars = ["r_hat"] }]
"#;

fn setup() -> (AeroModel, RigidBody, Vec<f64>) {
    let p = Path::new("wing.toml");
    let f: AeroFile = parse_toml(p, BASE).unwrap();
    let m = AeroModel::from_file(&f, p, [0.0; 3]).unwrap();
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
        beta_rad: 0.05,
        theta_rad: 0.3,
        phi_rad: 0.2,
        p_rad_s: 0.1,
        q_rad_s: 0.4,
        r_rad_s: -0.2,
        h_m: 500.0,
        ..Default::default()
    });
    (m, body, x.to_vec())
}

const U: ControlInputs = ControlInputs {
    elevator_rad: 0.0,
    aileron_rad: 0.0,
    rudder_rad: 0.0,
    throttle: 0.0,
};

#[test]
fn body_axes_wind_and_air_rotation_in_the_loads() {
    let (m, body, x) = setup();
    let s = body.state_output(&x);
    let air = atmos::Atmosphere::Us76.at(s.h_m);
    let wind_ned = [3.0, -2.0, -1.5];
    // A NED-only gust gives the bits of the NED-wind loads.
    let g = Gust {
        wind_ned_m_s: wind_ned,
        ..Gust::default()
    };
    assert_eq!(
        m.loads_in_gust(&s, &U, &g, &air),
        m.loads(&s, &U, wind_ned, &air)
    );
    // The same wind along the body axes: the same loads to round-off.
    let c = rigid::dcm_body_from_ned(&s.body_from_ned);
    let wb: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| c[i][j] * wind_ned[j]).sum());
    let gb = Gust {
        wind_body_m_s: wb,
        ..Gust::default()
    };
    let (a, b) = (
        m.loads_in_gust(&s, &U, &gb, &air),
        m.loads(&s, &U, wind_ned, &air),
    );
    for k in 0..3 {
        assert!(
            (a.force_body_n[k] - b.force_body_n[k]).abs()
                <= 1e-12 * b.force_body_n[k].abs().max(1.0)
        );
        assert!(
            (a.moment_body_n_m[k] - b.moment_body_n_m[k]).abs()
                <= 1e-12 * b.moment_body_n_m[k].abs().max(1.0)
        );
    }
    // The air turning with the body: the rate terms see no rotation.
    let gr = Gust {
        rotation_body_rad_s: [s.p_rad_s, s.q_rad_s, s.r_rad_s],
        ..Gust::default()
    };
    let still = msgs::RigidBodyState {
        p_rad_s: 0.0,
        q_rad_s: 0.0,
        r_rad_s: 0.0,
        ..s
    };
    assert_eq!(
        m.loads_in_gust(&s, &U, &gr, &air),
        m.loads(&still, &U, [0.0; 3], &air)
    );
}

#[test]
fn wind_rate_enters_the_air_relative_alpha_dot_exactly() {
    let (m, body, x) = setup();
    let s = body.state_output(&x);
    let air = atmos::Atmosphere::Us76.at(s.h_m);
    let g = Gust {
        wind_ned_m_s: [1.0, 0.5, -2.0],
        wind_rate_ned_m_s2: [0.3, -0.2, 4.0],
        wind_body_m_s: [0.5, -0.3, 1.0],
        wind_rate_body_m_s2: [-1.0, 0.4, 2.5],
        rotation_body_rad_s: [0.01, -0.02, 0.03],
    };
    let l = m.loads_in_gust(&s, &U, &g, &air);
    let rate = rigid::wind_rate_body(&x, &g);
    let d = body
        .derivatives_in_wind(&x, &Loads::from_messages(&l, None), rate)
        .unwrap();
    let ad = d.alpha_dot_air_rad_s;
    // Re-form the accelerations with the total load at this alpha-dot, and take the
    // kinematic alpha-dot of the air-relative velocity: d/dt(w_b) from its parts
    // (C_bn w_ned: -omega x (C_bn w_ned) + C_bn w_ned'; the body part: its own rate).
    let f: [f64; 3] =
        std::array::from_fn(|k| l.force_body_n[k] + l.force_per_alpha_dot_n_s[k] * ad);
    let d2 = body
        .derivatives(
            &x,
            &Loads {
                force_n: f,
                wind_body_m_s: l.wind_body_m_s,
                ..Default::default()
            },
        )
        .unwrap();
    let c = rigid::dcm_body_from_ned(&s.body_from_ned);
    let w = [x[3], x[4], x[5]];
    let wn: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| c[i][j] * g.wind_ned_m_s[j]).sum());
    let wn_d: [f64; 3] = std::array::from_fn(|i| {
        (0..3)
            .map(|j| c[i][j] * g.wind_rate_ned_m_s2[j])
            .sum::<f64>()
            - (w[(i + 1) % 3] * wn[(i + 2) % 3] - w[(i + 2) % 3] * wn[(i + 1) % 3])
    });
    let wb_d: [f64; 3] = std::array::from_fn(|i| wn_d[i] + g.wind_rate_body_m_s2[i]);
    let wb = l.wind_body_m_s;
    let vd = d2.velocity_body_dot_m_s2;
    let (ua, wa) = (x[0] - wb[0], x[2] - wb[2]);
    let (ua_d, wa_d) = (vd[0] - wb_d[0], vd[2] - wb_d[2]);
    let ad_kin = (ua * wa_d - wa * ua_d) / (ua * ua + wa * wa);
    assert!(((ad_kin - ad) / ad).abs() < 1e-12, "{ad_kin} vs {ad}");
    // And the rate matters: without it alpha-dot differs.
    let d0 = body
        .derivatives(&x, &Loads::from_messages(&l, None))
        .unwrap();
    assert!((d0.alpha_dot_air_rad_s - ad).abs() > 1e-2 * ad.abs());
    // Zero rate: the bits of `derivatives`.
    let dz = body
        .derivatives_in_wind(&x, &Loads::from_messages(&l, None), [0.0; 3])
        .unwrap();
    assert_eq!(dz.dx, d0.dx);
}
