//! The pitch-plunge typical section (Hodges & Pierce, ch. 5) as a [`crate::linear::System`],
//! in the nondimensional form of `typical_section.toml`: semichord b = 1, pitch
//! frequency omega_theta = 1 and air density 1/pi (so pi rho b^2 = 1 and the mass per
//! unit span is mu). Speeds are then V = U/(b omega_theta), eigenvalues s/omega_theta.
//!
//! Coordinates are q = [h, theta] with h positive **up** (the strip convention); the
//! reference's xi = h_down/b = -h, which flips the sign of the static unbalance term.
//!
//! ```
//! use strip::section::TypicalSection;
//! use strip::AeroModel;
//! let sys = TypicalSection::hodges_pierce().system(AeroModel::Jones);
//! let f = sys.flutter(0.5, 3.0, 50).unwrap().unwrap();
//! assert!((f.speed_m_s - 2.17036189).abs() < 1e-6 * 2.17);
//! ```

use crate::linear::{StripShape, Structure, System};
use crate::theory::{AeroModel, Section};
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// Nondimensional typical-section parameters (see `typical_section.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TypicalSection {
    /// Elastic axis aft of mid-chord, semichords.
    pub a: f64,
    /// Centre of mass aft of the elastic axis, semichords.
    pub x_theta: f64,
    /// Mass ratio m/(pi rho b^2).
    pub mu: f64,
    /// (Radius of gyration about the elastic axis / b)^2.
    pub r2: f64,
    /// omega_h / omega_theta.
    pub sigma: f64,
}

impl TypicalSection {
    /// The Hodges & Pierce parameter set: a = -1/5, x_theta = 1/10, mu = 20, r^2 = 6/25,
    /// sigma = 2/5.
    pub fn hodges_pierce() -> Self {
        Self {
            a: -0.2,
            x_theta: 0.1,
            mu: 20.0,
            r2: 0.24,
            sigma: 0.4,
        }
    }

    /// The nondimensional system (b = 1, omega_theta = 1, rho = 1/pi).
    pub fn system(&self, model: AeroModel) -> System {
        let m = self.mu;
        let s = m * self.x_theta;
        let i = m * self.r2;
        let mass = DMatrix::from_row_slice(2, 2, &[m, -s, -s, i]);
        let stiffness = DMatrix::from_row_slice(2, 2, &[m * self.sigma * self.sigma, 0.0, 0.0, i]);
        System {
            structure: Structure {
                mass,
                damping: DMatrix::zeros(2, 2),
                stiffness,
            },
            strips: vec![StripShape {
                section: Section {
                    b_m: 1.0,
                    a: self.a,
                    width_m: 1.0,
                    cla_per_rad: 2.0 * PI,
                },
                plunge: vec![1.0, 0.0],
                twist: vec![0.0, 1.0],
            }],
            model,
            rho_kg_m3: 1.0 / PI,
            stores: Vec::new(),
        }
    }

    /// The divergence speed in closed form, V_D = sqrt(mu r^2 / (1 + 2a)) (steady or
    /// unsteady aerodynamics alike), or None if the elastic axis is at or ahead of the
    /// quarter chord.
    pub fn divergence_closed_form(&self) -> Option<f64> {
        let d = 1.0 + 2.0 * self.a;
        (d > 0.0).then(|| (self.mu * self.r2 / d).sqrt())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// typical_section.toml [results.jones_state_matrix_at_V_1], state order
    /// [xi, theta, xi', theta', z1, z2] with xi = -h: A_ref = T A T, T = diag(-1,1,-1,1,1,1).
    #[test]
    fn jones_state_matrix_matches_reference() {
        let a = TypicalSection::hodges_pierce()
            .system(AeroModel::Jones)
            .state_matrix(1.0)
            .unwrap();
        let t = [-1.0, 1.0, -1.0, 1.0, 1.0, 1.0];
        let reference = [
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [
                -0.1598,
                0.049635,
                -0.056575,
                -0.074051,
                -0.00084948,
                -0.011372,
            ],
            [0.070807, -0.92834, 0.085492, -0.065879, 0.0012837, 0.017184],
            [0.0, 1.0, 1.0, 0.7, -0.0455, 0.0],
            [0.0, 1.0, 1.0, 0.7, 0.0, -0.3],
        ];
        // Five significant digits: 2e-4 relative (README), plus rounding of zeros.
        for i in 0..6 {
            for j in 0..6 {
                let mine = t[i] * a[(i, j)] * t[j];
                let r = reference[i][j];
                assert!(
                    (mine - r).abs() <= 2e-4 * r.abs() + 1e-15,
                    "A[{i}][{j}] = {mine}, reference {r}"
                );
            }
        }
    }

    #[test]
    fn jones_eigenvalues_below_flutter() {
        // typical_section.toml [[results.jones_state_space_modes]], 5 digits: 2e-4.
        let sys = TypicalSection::hodges_pierce().system(AeroModel::Jones);
        let cases = [
            (
                1.0,
                [(-0.035119, 0.40372), (-0.039229, 0.96049)],
                [-0.27505, -0.044206],
            ),
            (
                1.5,
                [(-0.070574, 0.42862), (-0.064981, 0.88149)],
                [-0.36795, -0.062871],
            ),
            (
                2.0,
                [(-0.17274, 0.52149), (-0.066052, 0.70299)],
                [-0.38565, -0.072686],
            ),
        ];
        for (v, modes, lags) in cases {
            let e = sys.oscillatory(v).unwrap();
            assert_eq!(e.len(), 2, "V = {v}: {e:?}");
            for (s, (re, im)) in e.iter().zip(modes) {
                assert!((s.re - re).abs() < 2e-4 * re.abs(), "V = {v}: {s} vs {re}");
                assert!((s.im - im).abs() < 2e-4 * im, "V = {v}: {s} vs {im}");
            }
            let mut real: Vec<f64> = sys
                .eigenvalues(v)
                .unwrap()
                .iter()
                .filter(|s| s.im == 0.0)
                .map(|s| s.re)
                .collect();
            real.sort_by(f64::total_cmp);
            assert_eq!(real.len(), 2, "V = {v}");
            for (r, l) in real.iter().zip(lags) {
                assert!(
                    (r - l).abs() < 2e-4 * l.abs(),
                    "V = {v}: lag pole {r} vs {l}"
                );
            }
        }
    }

    #[test]
    fn flutter_speeds_match_reference() {
        // typical_section.toml: *_9sig values with an exact eigen-solver, 1e-6 (README).
        let ts = TypicalSection::hodges_pierce();
        let cases = [
            (AeroModel::Jones, 2.17036189, 0.644333595),
            (AeroModel::QuasiSteady, 0.937649312, 0.941136758),
            (AeroModel::Steady, 1.84251687, 0.556786711),
        ];
        for (model, vf, wf) in cases {
            let f = ts.system(model).flutter(0.1, 3.0, 58).unwrap().unwrap();
            eprintln!(
                "{model:?}: V_F rel err {:.1e}, Omega_F rel err {:.1e}",
                (f.speed_m_s - vf) / vf,
                (f.omega_rad_s - wf) / wf
            );
            assert!(
                (f.speed_m_s - vf).abs() < 1e-6 * vf,
                "{model:?}: V_F = {}",
                f.speed_m_s
            );
            assert!(
                (f.omega_rad_s - wf).abs() < 1e-6 * wf,
                "{model:?}: Omega_F = {}",
                f.omega_rad_s
            );
        }
        // The Jones model is 0.62 % below exact Theodorsen (2.18391496): the README's
        // 0.5-3 % band for a Jones model, checked as the recorded -0.0062059 to 2e-4.
        let fj = ts
            .system(AeroModel::Jones)
            .flutter(0.1, 3.0, 58)
            .unwrap()
            .unwrap();
        let rel = (fj.speed_m_s - 2.18391496) / 2.18391496;
        assert!((rel - -0.0062059).abs() < 2e-4 * 0.0062059 + 1e-8, "{rel}");
    }

    #[test]
    fn theodorsen_flutter_matches_reference() {
        // typical_section.toml [results.flutter.theodorsen]: V_F = 2.18391496,
        // Omega_F = 0.648983537; README: Theodorsen V_F 1e-4 (determinant method).
        let sys = TypicalSection::hodges_pierce().system(AeroModel::Jones);
        let guess = sys.flutter(0.5, 3.0, 50).unwrap().unwrap();
        let f = sys.flutter_theodorsen(guess).unwrap();
        eprintln!(
            "Theodorsen: V_F rel err {:.1e}, Omega_F rel err {:.1e}",
            (f.speed_m_s - 2.18391496) / 2.18391496,
            (f.omega_rad_s - 0.648983537) / 0.648983537
        );
        assert!(
            (f.speed_m_s - 2.18391496).abs() < 1e-4 * 2.18391496,
            "{f:?}"
        );
        assert!(
            (f.omega_rad_s - 0.648983537).abs() < 1e-4 * 0.648983537,
            "{f:?}"
        );
    }

    #[test]
    fn divergence_matches_reference() {
        // typical_section.toml [results.divergence]: V_D = sqrt(8) = 2.82842712, 1e-6.
        let ts = TypicalSection::hodges_pierce();
        assert!((ts.divergence_closed_form().unwrap() - 2.82842712).abs() < 1e-8);
        for model in [AeroModel::Steady, AeroModel::QuasiSteady, AeroModel::Jones] {
            let d = ts.system(model).divergence(0.1, 4.0, 39).unwrap().unwrap();
            assert!(
                (d.speed_m_s - 2.82842712).abs() < 1e-6 * 2.83,
                "{model:?}: {}",
                d.speed_m_s
            );
        }
    }
}
