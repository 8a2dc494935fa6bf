//! Theodorsen's function and the harmonic strip loads with it, for the classical
//! frequency-domain flutter solution (determinant method) that the time-domain Jones
//! model is compared with.
//!
//! `C(k) = H1(k) / (H1(k) + i H0(k))`, H_n = J_n - i Y_n (Hankel functions of the second
//! kind), k = omega b / U. The Bessel functions come from their integral representations
//! (Abramowitz & Stegun 9.1.21 and 9.1.22 / Watson), integrated by Gauss-Legendre
//! quadrature: the integrands are analytic, so the quadrature converges geometrically.

use crate::cantilever::gauss_legendre;
use crate::theory::Section;
use nalgebra::Complex;
use std::f64::consts::PI;

type C64 = Complex<f64>;

/// Gauss-Legendre sum of `f` over [lo, hi] in `panels` panels of `n` points.
fn integrate(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64, panels: usize, x: &[f64], w: &[f64]) -> f64 {
    let h = (hi - lo) / panels as f64;
    let mut s = 0.0;
    for p in 0..panels {
        let a = lo + p as f64 * h;
        for (xi, wi) in x.iter().zip(w) {
            s += 0.5 * h * wi * f(a + 0.5 * h * (xi + 1.0));
        }
    }
    s
}

/// Bessel functions of the first and second kind J_n(x), Y_n(x), n = 0 or 1, x > 0:
///
/// ```text
/// J_n(x) = (1/pi) int_0^pi cos(n t - x sin t) dt
/// Y_n(x) = (1/pi) int_0^pi sin(x sin t - n t) dt
///          - (1/pi) int_0^inf (e^{n t} + (-1)^n e^{-n t}) e^{-x sinh t} dt
/// ```
pub fn bessel_jy(n: u32, x: f64) -> (f64, f64) {
    let (gx, gw) = gauss_legendre(32);
    let nf = f64::from(n);
    let j = integrate(&|t| (nf * t - x * t.sin()).cos(), 0.0, PI, 4, &gx, &gw) / PI;
    let y1 = integrate(&|t| (x * t.sin() - nf * t).sin(), 0.0, PI, 4, &gx, &gw) / PI;
    // e^{-x sinh t} is below 1e-30 of its peak once x sinh t > 70 + n t.
    let t_end = (80.0 / x).asinh() + 2.0;
    let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
    let y2 = integrate(
        &|t| ((nf * t).exp() + sign * (-nf * t).exp()) * (-x * t.sinh()).exp(),
        0.0,
        t_end,
        24,
        &gx,
        &gw,
    ) / PI;
    (j, y1 - y2)
}

/// Theodorsen's function C(k) = F + i G, k > 0.
pub fn theodorsen(k: f64) -> C64 {
    let (j0, y0) = bessel_jy(0, k);
    let (j1, y1) = bessel_jy(1, k);
    let h0 = C64::new(j0, -y0);
    let h1 = C64::new(j1, -y1);
    h1 / (h1 + C64::i() * h0)
}

/// Complex amplitudes of lift (up) and moment (nose up, about the reference axis) on a
/// strip in harmonic motion `h e^{i omega t}`, `theta e^{i omega t}` (h up), with
/// Theodorsen's C(k) (whole strip width; see [`crate::theory`] for the time-domain form).
pub fn harmonic_loads(
    s: &Section,
    rho_kg_m3: f64,
    u_m_s: f64,
    omega_rad_s: f64,
    h: C64,
    theta: C64,
) -> (C64, C64) {
    let (b, a, u, w) = (s.b_m, s.a, u_m_s, omega_rad_s);
    let iw = C64::new(0.0, w);
    let c = theodorsen(w * b / u);
    let down = -iw * h + theta * u + iw * theta * (b * (0.5 - a));
    let lc = c * down * (s.cla_per_rad * rho_kg_m3 * u * b);
    let am = PI * rho_kg_m3 * b * b;
    let lift = (h * (w * w) + iw * theta * u + theta * (b * a * w * w)) * am + lc;
    let moment = (h * (b * a * w * w) - iw * theta * (u * b * (0.5 - a))
        + theta * (b * b * (0.125 + a * a) * w * w))
        * am
        + lc * (b * (0.5 + a));
    (lift * s.width_m, moment * s.width_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bessel_values() {
        // Abramowitz & Stegun table 9.1 (10 digits): J0(1) = 0.7651976866,
        // J1(1) = 0.4400505857, Y0(1) = 0.0882569642, Y1(1) = -0.7812128213;
        // Y0(0.1) = -1.534238651, Y1(0.1) = -6.458951095. Tolerance 1e-9.
        let (j0, y0) = bessel_jy(0, 1.0);
        let (j1, y1) = bessel_jy(1, 1.0);
        for (v, r) in [
            (j0, 0.7651976866),
            (j1, 0.4400505857),
            (y0, 0.0882569642),
            (y1, -0.7812128213),
        ] {
            assert!((v - r).abs() < 1e-9, "{v} vs {r}");
        }
        let (_, y0) = bessel_jy(0, 0.1);
        let (_, y1) = bessel_jy(1, 0.1);
        assert!((y0 - -1.534238651).abs() < 1e-8, "{y0}");
        assert!((y1 - -6.458951095).abs() < 1e-8, "{y1}");
    }

    #[test]
    fn theodorsen_matches_reference() {
        // typical_section.toml [functions.theodorsen_C] F, G (exact), 5 significant
        // digits: 2e-4 relative (README).
        for (k, f, g) in [
            (0.05, 0.90901, -0.13064),
            (0.1, 0.83192, -0.1723),
            (0.2, 0.72758, -0.18862),
            (0.3, 0.66497, -0.17932),
            (0.5, 0.59794, -0.15071),
            (1.0, 0.53943, -0.10027),
        ] {
            let c = theodorsen(k);
            assert!((c.re - f).abs() < 2e-4 * f, "F({k}) = {}", c.re);
            assert!((c.im - g).abs() < 2e-4 * g.abs(), "G({k}) = {}", c.im);
        }
    }
}
