//! A uniform straight cantilever wing (bending coupled with torsion through the c.g.
//! offset) by the assumed-modes (Ritz) method, with strip aerodynamics at Gauss-Legendre
//! stations: the reference linear model for the Goland wing.
//!
//! Assumed modes: the clamped-free beam's bending modes
//! `phi_i = cosh(beta_i y/L) - cos(beta_i y/L) - sigma_i (sinh - sin)` and the
//! clamped-free shaft's torsion modes `psi_k = sin((2k - 1) pi y / (2L))`. With `w` up
//! and the c.g. `x_cg` aft of the elastic axis, the section's c.g. moves by `w - x_cg
//! theta`, so the kinetic energy couples bending and torsion with `-S = -m x_cg`.
//!
//! ```
//! use strip::cantilever::UniformWing;
//! use strip::AeroModel;
//! let sys = UniformWing::goland().ritz(2, 2, 24, AeroModel::Jones, 1.225);
//! let f = sys.flutter(100.0, 200.0, 20).unwrap().unwrap();
//! // goland_wing.toml [flutter.computed.strip_jones_rho_1p225] ritz_2b_2t: 137.38 m/s.
//! assert!((f.speed_m_s - 137.38).abs() < 1e-3 * 137.38);
//! ```

use crate::linear::{StripShape, Structure, System};
use crate::theory::{AeroModel, Section};
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// Roots of cos(beta) cosh(beta) = -1 (clamped-free beam), to 10 digits
/// (Blevins, Formulas for Natural Frequency and Mode Shape, table 8-1).
pub const CANTILEVER_BETA: [f64; 5] = [
    1.875_104_069,
    4.694_091_133,
    7.854_757_438,
    10.995_540_73,
    14.137_168_47,
];

/// A uniform cantilever wing, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformWing {
    pub span_m: f64,
    pub semichord_m: f64,
    /// Elastic axis aft of mid-chord, semichords.
    pub a: f64,
    pub mass_kg_m: f64,
    /// Mass moment of inertia per unit span about the elastic axis, kg m.
    pub inertia_ea_kg_m: f64,
    /// Distance of the c.g. aft of the elastic axis, m.
    pub cg_aft_of_ea_m: f64,
    pub ei_n_m2: f64,
    pub gj_n_m2: f64,
}

impl UniformWing {
    /// The Goland wing (Goland 1945; Bisplinghoff, Ashley & Halfman sec. 9.3), from its
    /// imperial data converted here, once: 1 slug = 14.5939029 kg, 1 ft = 0.3048 m,
    /// 1 lbf = 4.4482216152605 N (`goland_wing.toml` `[structure]`).
    pub fn goland() -> Self {
        const SLUG_KG: f64 = 14.593_902_9;
        const FT_M: f64 = 0.3048;
        const LBF_N: f64 = 4.448_221_615_260_5;
        Self {
            span_m: 20.0 * FT_M,
            semichord_m: 3.0 * FT_M,
            a: -0.34,
            mass_kg_m: 0.746 * SLUG_KG / FT_M,
            inertia_ea_kg_m: 1.943 * SLUG_KG * FT_M,
            cg_aft_of_ea_m: 0.6 * FT_M,
            ei_n_m2: 23.65e6 * LBF_N * FT_M * FT_M,
            gj_n_m2: 2.39e6 * LBF_N * FT_M * FT_M,
        }
    }

    /// Bending mode `i` (0-based) and its second derivative at `y`, in the classical
    /// normalization (|phi(L)| = 2, mean square over the span = 1).
    pub fn bending(&self, i: usize, y_m: f64) -> (f64, f64) {
        let l = self.span_m;
        let b = CANTILEVER_BETA[i];
        let s = (b.cosh() + b.cos()) / (b.sinh() + b.sin());
        let x = b * y_m / l;
        let phi = x.cosh() - x.cos() - s * (x.sinh() - x.sin());
        let d2 = (b / l).powi(2) * (x.cosh() + x.cos() - s * (x.sinh() + x.sin()));
        (phi, d2)
    }

    /// Torsion mode `k` (0-based) and its first derivative at `y`.
    pub fn torsion(&self, k: usize, y_m: f64) -> (f64, f64) {
        let c = (2 * k + 1) as f64 * PI / (2.0 * self.span_m);
        ((c * y_m).sin(), c * (c * y_m).cos())
    }

    /// The Ritz structure with `nb` bending (at most 5) and `nt` torsion modes:
    /// q = [bending amplitudes, torsion amplitudes], integrals by 48-point Gauss-Legendre
    /// quadrature (exact to rounding for these smooth integrands).
    pub fn structure(&self, nb: usize, nt: usize) -> Structure {
        let n = nb + nt;
        let (x, w) = gauss_legendre(48);
        let l = self.span_m;
        let mut mass = DMatrix::zeros(n, n);
        let mut stiff = DMatrix::zeros(n, n);
        for (xi, wi) in x.iter().zip(&w) {
            let y = 0.5 * l * (xi + 1.0);
            let dy = 0.5 * l * wi;
            let (h, h2, t, t1) = self.shapes(nb, nt, y);
            for i in 0..n {
                for j in 0..n {
                    mass[(i, j)] += dy
                        * (self.mass_kg_m * h[i] * h[j]
                            - self.mass_kg_m * self.cg_aft_of_ea_m * (h[i] * t[j] + t[i] * h[j])
                            + self.inertia_ea_kg_m * t[i] * t[j]);
                    stiff[(i, j)] +=
                        dy * (self.ei_n_m2 * h2[i] * h2[j] + self.gj_n_m2 * t1[i] * t1[j]);
                }
            }
        }
        Structure {
            mass,
            damping: DMatrix::zeros(n, n),
            stiffness: stiff,
        }
    }

    /// Plunge, its curvature, twist and its slope of every assumed mode at `y`.
    fn shapes(&self, nb: usize, nt: usize, y: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = nb + nt;
        let (mut h, mut h2, mut t, mut t1) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for i in 0..nb {
            (h[i], h2[i]) = self.bending(i, y);
        }
        for k in 0..nt {
            (t[nb + k], t1[nb + k]) = self.torsion(k, y);
        }
        (h, h2, t, t1)
    }

    /// The strips at `n_strips` Gauss-Legendre stations over the span (width = weight),
    /// so that strip theory's span integral is integrated to high order. Returns the
    /// stations and the strip shapes of the Ritz modes.
    pub fn strips(&self, nb: usize, nt: usize, n_strips: usize) -> (Vec<f64>, Vec<StripShape>) {
        let (x, w) = gauss_legendre(n_strips);
        let l = self.span_m;
        let mut ys = Vec::new();
        let mut out = Vec::new();
        for (xi, wi) in x.iter().zip(&w) {
            let y = 0.5 * l * (xi + 1.0);
            let (h, _, t, _) = self.shapes(nb, nt, y);
            ys.push(y);
            out.push(StripShape {
                section: Section {
                    b_m: self.semichord_m,
                    a: self.a,
                    width_m: 0.5 * l * wi,
                    cla_per_rad: 2.0 * PI,
                },
                plunge: h,
                twist: t,
            });
        }
        (ys, out)
    }

    /// The aeroelastic system with `nb` + `nt` assumed modes and `n_strips` strips.
    pub fn ritz(
        &self,
        nb: usize,
        nt: usize,
        n_strips: usize,
        model: AeroModel,
        rho_kg_m3: f64,
    ) -> System {
        System {
            structure: self.structure(nb, nt),
            strips: self.strips(nb, nt, n_strips).1,
            model,
            rho_kg_m3,
            stores: Vec::new(),
        }
    }
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre polynomial from
/// the Chebyshev guess; Abramowitz & Stegun 25.4.29).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // P_n(z) and its derivative by the three-term recurrence.
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            // Now p1 = P_n(z), p0 = P_{n-1}(z).
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        // An n-point rule is exact for degree 2n - 1: int_{-1}^{1} x^6 = 2/7.
        let (x, w) = gauss_legendre(4);
        let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(6)).sum();
        assert!((s - 2.0 / 7.0).abs() < 1e-14);
        assert!((w.iter().sum::<f64>() - 2.0).abs() < 1e-14);
    }

    /// Natural frequencies of the structure alone, sorted, rad/s.
    fn frequencies(s: &Structure) -> Vec<f64> {
        let minv = s.mass.clone().try_inverse().unwrap();
        let mut w: Vec<f64> = (minv * &s.stiffness)
            .complex_eigenvalues()
            .iter()
            .map(|e| e.re.sqrt())
            .collect();
        w.sort_by(f64::total_cmp);
        w
    }

    #[test]
    fn goland_ritz_frequencies() {
        // goland_wing.toml [natural_frequencies.computed_ritz], 5 significant digits:
        // 2e-4 relative (README).
        let g = UniformWing::goland();
        for (nb, reference) in [
            (1, vec![48.164, 95.801]),
            (2, vec![48.156, 95.718, 244.08, 355.29]),
            (3, vec![48.155, 95.718, 243.78, 347.75]),
        ] {
            let w = frequencies(&g.structure(nb, nb));
            for (a, b) in w.iter().zip(&reference) {
                assert!(
                    (a - b).abs() < 2e-4 * b,
                    "{nb}+{nb}: {w:?} vs {reference:?}"
                );
            }
        }
        // Uncoupled first bending, closed form 1.87510^2 sqrt(EI/(m L^4)) = 49.492 rad/s.
        let b1 = CANTILEVER_BETA[0].powi(2) * (g.ei_n_m2 / (g.mass_kg_m * g.span_m.powi(4))).sqrt();
        assert!((b1 - 49.492).abs() < 2e-4 * 49.492);
    }

    #[test]
    fn goland_jones_flutter() {
        // goland_wing.toml [flutter.computed.strip_jones_rho_1p225] and _rho_1p02,
        // Ritz 1+1, 2+2 and 4+4: U_F 1e-3, omega_F 2e-3 (README: same inputs, strip
        // theory). 32 Gauss strips integrate the span to far below that.
        let g = UniformWing::goland();
        let cases = [
            (1.225, 1, 137.25, 69.307),
            (1.225, 2, 137.38, 69.354),
            (1.225, 4, 137.38, 69.355),
            (1.02, 1, 146.83, 68.966),
            (1.02, 2, 146.93, 69.014),
            (1.02, 4, 146.93, 69.015),
        ];
        for (rho, n, uf, wf) in cases {
            let f = g
                .ritz(n, n, 32, AeroModel::Jones, rho)
                .flutter(100.0, 200.0, 20)
                .unwrap()
                .unwrap();
            eprintln!(
                "rho {rho}, {n}+{n}: U_F {:.3} ({:.1e}), omega_F {:.3} ({:.1e})",
                f.speed_m_s,
                (f.speed_m_s - uf) / uf,
                f.omega_rad_s,
                (f.omega_rad_s - wf) / wf
            );
            assert!(
                (f.speed_m_s - uf).abs() < 1e-3 * uf,
                "rho {rho} {n}+{n}: {f:?}"
            );
            assert!(
                (f.omega_rad_s - wf).abs() < 2e-3 * wf,
                "rho {rho} {n}+{n}: {f:?}"
            );
            if rho == 1.225 && n >= 2 {
                // Against the published 137.2 m/s (goland_wing.toml [flutter.published],
                // README: U_F 0.5 %). The published 70.7 rad/s is not checked here: the
                // README's 1.5 % holds for exact Theodorsen (70.03 rad/s); the Jones fit
                // moves the frequency a further 1 % down (69.35 rad/s, -1.9 %).
                assert!((f.speed_m_s - 137.2).abs() < 5e-3 * 137.2, "{f:?}");
            }
        }
    }

    #[test]
    fn goland_theodorsen_flutter() {
        // goland_wing.toml [flutter.computed.strip_theodorsen_rho_1p225] (ritz_4b_4t
        // 137.0 m/s, 70.027 rad/s; exact 136.997544, 70.0266662) and _rho_1p02 (146.75,
        // 69.701): README same-inputs tolerance U_F 1e-3, omega_F 2e-3. Against the
        // published 137.2 m/s and 70.7 rad/s: U_F 0.5 %, omega_F 1.5 %.
        let g = UniformWing::goland();
        for (rho, uf, wf) in [
            (1.225, 136.997544, 70.0266662),
            (1.02, 146.747893, 69.70083),
        ] {
            let sys = g.ritz(4, 4, 32, AeroModel::Jones, rho);
            let guess = sys.flutter(100.0, 200.0, 20).unwrap().unwrap();
            let f = sys.flutter_theodorsen(guess).unwrap();
            eprintln!(
                "Theodorsen rho {rho}: U_F {:.4} ({:.1e}), omega_F {:.4} ({:.1e})",
                f.speed_m_s,
                (f.speed_m_s - uf) / uf,
                f.omega_rad_s,
                (f.omega_rad_s - wf) / wf
            );
            assert!((f.speed_m_s - uf).abs() < 1e-3 * uf, "{f:?}");
            assert!((f.omega_rad_s - wf).abs() < 2e-3 * wf, "{f:?}");
            if rho == 1.225 {
                assert!((f.speed_m_s - 137.2).abs() < 5e-3 * 137.2, "{f:?}");
                assert!((f.omega_rad_s - 70.7).abs() < 1.5e-2 * 70.7, "{f:?}");
            }
        }
    }

    #[test]
    fn goland_jones_modes_below_flutter() {
        // goland_wing.toml [modes_below_flutter.strip_jones_state_space], Ritz 4+4,
        // rho 1.225, 5 significant digits: 2e-4 relative on Re(s) and Im(s).
        let sys = UniformWing::goland().ritz(4, 4, 32, AeroModel::Jones, 1.225);
        let cases = [
            (60.0, (-4.1145, 47.556), (-3.7667, 90.059)),
            (100.0, (-8.6, 51.512), (-5.963, 82.477)),
            (120.0, (-13.32, 56.15), (-5.4643, 75.19)),
            (130.0, (-18.549, 58.757), (-2.6788, 71.058)),
        ];
        for (u, bend, tors) in cases {
            let e = sys.oscillatory(u).unwrap();
            for (re, im) in [bend, tors] {
                let s = e
                    .iter()
                    .min_by(|a, b| (a.im - im).abs().total_cmp(&(b.im - im).abs()))
                    .unwrap();
                assert!(
                    (s.re - re).abs() < 2e-4 * re.abs(),
                    "U {u}: {s} vs ({re}, {im})"
                );
                assert!((s.im - im).abs() < 2e-4 * im, "U {u}: {s} vs ({re}, {im})");
            }
        }
    }
}
