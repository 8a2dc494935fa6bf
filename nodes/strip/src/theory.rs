//! Thin-airfoil strip loads (incompressible), per unit span, in the sign conventions of
//! `msgs::StripMotion` / `msgs::StripLoads`: plunge h positive **up**, twist theta
//! positive nose up, lift positive up, moment about the elastic (reference) axis
//! positive nose up.
//!
//! With h_down = -h the loads are Theodorsen's (NACA Report 496, 1935; in the notation of
//! Hodges & Pierce ch. 5 and of `typical_section.toml` `[equations]`):
//!
//! ```text
//! w    = -h' + U theta + b (1/2 - a) theta'                 downwash at 3/4 chord
//! L    = pi rho b^2 (-h'' + U theta' - b a theta'') + cla rho U b C[w]
//! M_ea = pi rho b^2 (-b a h'' - U b (1/2 - a) theta' - b^2 (1/8 + a^2) theta'')
//!        + b (1/2 + a) cla rho U b C[w]
//! ```
//!
//! (cla = 2 pi for thin-airfoil theory.) `C[w]` is the circulatory lag: 1 for the
//! quasi-steady model, and R.T. Jones's approximation of Wagner's indicial function as
//! two lag states per strip for the unsteady model:
//!
//! ```text
//! z_i' = -b_i (U/b) z_i + w,   C[w] = (1 - A1 - A2) w + (U/b) (A1 b1 z1 + A2 b2 z2)
//! A1 = 0.165, b1 = 0.0455, A2 = 0.335, b2 = 0.3
//! ```
//!
//! Steady aerodynamics keep only the lift of the twist, `L = cla rho U^2 b theta`, at
//! the quarter chord (no rate, no apparent mass), as in `typical_section.toml`.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// R.T. Jones's two-term fit of Wagner's function, phi(s) = 1 - A1 e^{-b1 s} - A2 e^{-b2 s}.
pub const JONES_A: [f64; 2] = [0.165, 0.335];
pub const JONES_B: [f64; 2] = [0.0455, 0.3];

/// Which aerodynamic model a strip uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AeroModel {
    /// Lift of the twist angle only (no rates, no apparent mass).
    Steady,
    /// Theodorsen with C = 1, apparent-mass terms kept.
    QuasiSteady,
    /// Theodorsen with R.T. Jones's approximation of Wagner's function: two lag states
    /// per strip.
    Jones,
}

impl AeroModel {
    /// Lag states per strip.
    pub fn lag_states(self) -> usize {
        match self {
            AeroModel::Jones => 2,
            _ => 0,
        }
    }
}

/// The geometry and flow of one strip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// Semichord b, m.
    pub b_m: f64,
    /// Elastic (reference) axis aft of mid-chord, semichords.
    pub a: f64,
    /// Strip width along the span, m (loads are per unit span times this).
    pub width_m: f64,
    /// Lift-curve slope, 1/rad (2 pi for thin-airfoil theory).
    pub cla_per_rad: f64,
}

/// Motion of one strip at its reference axis (h up, theta nose up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    pub h_m: f64,
    pub h_rate_m_s: f64,
    pub theta_rad: f64,
    pub theta_rate_rad_s: f64,
}

/// Loads on one strip (whole width): the part known at this stage, and the
/// apparent-mass coefficients of the accelerations (total = known + coef * accel).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Loads {
    pub lift_n: f64,
    pub moment_n_m: f64,
    pub lift_per_h_accel_kg: f64,
    pub lift_per_theta_accel_kg_m: f64,
    pub moment_per_h_accel_kg_m: f64,
    pub moment_per_theta_accel_kg_m2: f64,
}

/// The air's velocity normal to the airfoil at the three-quarter chord, relative to it,
/// positive as a positive angle of attack gives it (U theta), m/s.
pub fn downwash(s: &Section, u_m_s: f64, m: &Motion) -> f64 {
    -m.h_rate_m_s + u_m_s * m.theta_rad + s.b_m * (0.5 - s.a) * m.theta_rate_rad_s
}

/// The derivatives of a strip's two Jones lag states `z` (units m: downwash integrated
/// over time). Empty for the other models.
pub fn lag_rates(model: AeroModel, s: &Section, u_m_s: f64, m: &Motion, z: &[f64], dz: &mut [f64]) {
    if model == AeroModel::Jones {
        let w = downwash(s, u_m_s, m);
        for i in 0..2 {
            dz[i] = -JONES_B[i] * u_m_s / s.b_m * z[i] + w;
        }
    }
}

/// The loads on one strip at air density `rho_kg_m3` and airspeed `u_m_s`.
/// `z` holds the strip's lag states (two for [`AeroModel::Jones`], none otherwise).
pub fn loads(
    model: AeroModel,
    s: &Section,
    rho_kg_m3: f64,
    u_m_s: f64,
    m: &Motion,
    z: &[f64],
) -> Loads {
    let (b, a, u) = (s.b_m, s.a, u_m_s);
    let w_eff = match model {
        AeroModel::Steady => u * m.theta_rad,
        AeroModel::QuasiSteady => downwash(s, u, m),
        AeroModel::Jones => {
            let w = downwash(s, u, m);
            (1.0 - JONES_A[0] - JONES_A[1]) * w
                + u / b * (JONES_A[0] * JONES_B[0] * z[0] + JONES_A[1] * JONES_B[1] * z[1])
        }
    };
    let lc = s.cla_per_rad * rho_kg_m3 * u * b * w_eff;
    let mut out = Loads {
        lift_n: lc,
        moment_n_m: b * (0.5 + a) * lc,
        ..Loads::default()
    };
    if model != AeroModel::Steady {
        // Apparent mass (noncirculatory) terms: rate parts here, acceleration parts as
        // coefficients.
        let am = PI * rho_kg_m3 * b * b;
        out.lift_n += am * u * m.theta_rate_rad_s;
        out.moment_n_m -= am * u * b * (0.5 - a) * m.theta_rate_rad_s;
        out.lift_per_h_accel_kg = -am;
        out.lift_per_theta_accel_kg_m = -am * b * a;
        out.moment_per_h_accel_kg_m = -am * b * a;
        out.moment_per_theta_accel_kg_m2 = -am * b * b * (0.125 + a * a);
    }
    let w = s.width_m;
    Loads {
        lift_n: out.lift_n * w,
        moment_n_m: out.moment_n_m * w,
        lift_per_h_accel_kg: out.lift_per_h_accel_kg * w,
        lift_per_theta_accel_kg_m: out.lift_per_theta_accel_kg_m * w,
        moment_per_h_accel_kg_m: out.moment_per_h_accel_kg_m * w,
        moment_per_theta_accel_kg_m2: out.moment_per_theta_accel_kg_m2 * w,
    }
}

/// A store's own normal force (up) and its moment (nose up) about the strip's reference
/// axis, quasi-steady: `N = 1/2 rho U^2 S CN_alpha (theta - h'/U)`, acting `arm_ahead_m`
/// ahead of the axis. Zero at U = 0.
pub fn store_loads(
    rho_kg_m3: f64,
    u_m_s: f64,
    cn_alpha_per_rad: f64,
    area_m2: f64,
    arm_ahead_m: f64,
    m: &Motion,
) -> (f64, f64) {
    if u_m_s <= 0.0 {
        return (0.0, 0.0);
    }
    let alpha = m.theta_rad - m.h_rate_m_s / u_m_s;
    let n = 0.5 * rho_kg_m3 * u_m_s * u_m_s * area_m2 * cn_alpha_per_rad * alpha;
    (n, n * arm_ahead_m)
}

/// Wagner's function as R.T. Jones approximates it, phi(s), s = U t / b.
pub fn wagner_jones(s: f64) -> f64 {
    1.0 - JONES_A[0] * (-JONES_B[0] * s).exp() - JONES_A[1] * (-JONES_B[1] * s).exp()
}

/// The Jones approximation of Theodorsen's function at reduced frequency k = omega b / U:
/// C_J(k) = 1 - A1 ik/(ik + b1) - A2 ik/(ik + b2), as (F, G).
pub fn theodorsen_jones(k: f64) -> (f64, f64) {
    let mut f = 1.0;
    let mut g = 0.0;
    for i in 0..2 {
        // ik/(ik + b) = (k^2 + i k b)/(k^2 + b^2)
        let d = k * k + JONES_B[i] * JONES_B[i];
        f -= JONES_A[i] * k * k / d;
        g -= JONES_A[i] * k * JONES_B[i] / d;
    }
    (f, g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jones_functions_match_reference() {
        // typical_section.toml [functions.wagner_jones_phi] and [functions.theodorsen_C]
        // (F_jones, G_jones), 5 significant digits: 2e-4 relative (README).
        let phi = [
            (0.0, 0.5),
            (1.0, 0.59417),
            (2.0, 0.6655),
            (5.0, 0.79383),
            (10.0, 0.87864),
            (20.0, 0.93275),
            (50.0, 0.98304),
            (100.0, 0.99826),
        ];
        for (s, v) in phi {
            assert!((wagner_jones(s) - v).abs() / v < 2e-4, "phi({s})");
        }
        let cj = [
            (0.05, 0.90069, -0.13646),
            (0.1, 0.8298, -0.1627),
            (0.2, 0.74004, -0.19031),
            (0.3, 0.67121, -0.19196),
            (0.5, 0.59003, -0.16269),
            (1.0, 0.528, -0.099694),
        ];
        for (k, f, g) in cj {
            let (ff, gg) = theodorsen_jones(k);
            assert!((ff - f).abs() / f.abs() < 2e-4, "F({k}) = {ff}");
            assert!((gg - g).abs() / g.abs() < 2e-4, "G({k}) = {gg}");
        }
    }

    #[test]
    fn steady_state_lag_recovers_unit_circulation() {
        // A constant downwash held long: the Jones lag states settle at z_i = w b/(b_i U)
        // and C[w] -> w (phi(inf) = 1), so the lift is the quasi-steady lift (exact).
        let s = Section {
            b_m: 0.5,
            a: -0.3,
            width_m: 2.0,
            cla_per_rad: 2.0 * PI,
        };
        let m = Motion {
            theta_rad: 0.02,
            ..Motion::default()
        };
        let u = 40.0;
        let w = downwash(&s, u, &m);
        let z = [w * s.b_m / (JONES_B[0] * u), w * s.b_m / (JONES_B[1] * u)];
        let lj = loads(AeroModel::Jones, &s, 1.2, u, &m, &z);
        let lq = loads(AeroModel::QuasiSteady, &s, 1.2, u, &m, &[]);
        // Lift = q c cla alpha * width, thin-airfoil theory.
        let expect = 0.5 * 1.2 * u * u * (2.0 * s.b_m) * 2.0 * PI * 0.02 * 2.0;
        assert!((lq.lift_n - expect).abs() < 1e-9 * expect);
        assert!((lj.lift_n - expect).abs() < 1e-9 * expect);
        // The lift acts at the quarter chord, (1/2 + a) b ahead of the reference axis.
        assert!((lj.moment_n_m - expect * (0.5 + s.a) * s.b_m).abs() < 1e-9 * expect);
        let mut dz = [0.0; 2];
        lag_rates(AeroModel::Jones, &s, u, &m, &z, &mut dz);
        assert!(dz.iter().all(|d| d.abs() < 1e-12));
    }
}
