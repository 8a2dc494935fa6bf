//! The physics of the sensor blocks (`specific_force`, `flow_angle`, `pitot_static`,
//! `air_data_computer`): what an accelerometer, a vane and a pitot-static system at a body
//! location read, before their dynamics (lags are ordinary blocks after them; the
//! library's `*_at` subsystems put them together).
//!
//! Frames: body axes (x forward, y right, z down) about the c.g.; load factors as in
//! `msgs::flight` (specific force / 9.80665, `n_z` positive up).
//!
//! - Accelerometer at `r` (from the c.g.): the specific force there is
//!   `f_r = f_cg + omega' x r + omega x (omega x r) + a_el`, where
//!   `f_cg = (v' + omega x v) - g_body` is the c.g.'s (the rigid node's `n_x, n_y, n_z`
//!   times g0) and `a_el` the elastic acceleration of the point (the elastic node's
//!   `sensor_accelerations`, structural frame x aft, y right, z up, turned to body axes).
//! - Vane at `r`: the local air velocity `v_air + omega x r`, with
//!   `v_air = V (cos a cos b, sin b, sin a cos b)`; `alpha = atan2(w, u)`,
//!   `beta = asin(v / |v|)` of it.
//! - Pitot-static: static pressure of the atmosphere model at the altitude, total
//!   pressure of an isentropic stagnation below Mach 1 and behind a normal shock above
//!   (Rayleigh's pitot formula), NACA Report 1135 (Ames Research Staff, 1953), Eqs. 44
//!   and 100, gamma = 1.4; the air-data computer inverts them for Mach and calibrated
//!   airspeed (the same formulas with sea-level standard pressure and speed of sound).

/// Standard gravity, m/s^2 (load factors are specific force over it).
pub const G0_M_S2: f64 = 9.80665;
/// Sea-level standard pressure, Pa, and speed of sound, m/s (U.S. Standard Atmosphere
/// 1976): the calibration of a calibrated airspeed.
pub const P0_PA: f64 = 101_325.0;
pub const A0_M_S: f64 = 340.294;
const GAMMA: f64 = 1.4;

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The load factors `(n_x, n_y, n_z)` (g, `n_z` up) at `r_m` from the c.g. (body axes)
/// from those at the c.g., the body rates `omega`, their rates `omega_dot` and the
/// elastic acceleration of the point in the structural frame (x aft, y right, z up).
pub fn load_factors_at(
    n_cg: [f64; 3],
    omega_rad_s: [f64; 3],
    omega_dot_rad_s2: [f64; 3],
    r_m: [f64; 3],
    elastic_structural_m_s2: [f64; 3],
) -> [f64; 3] {
    let f_cg = [n_cg[0] * G0_M_S2, n_cg[1] * G0_M_S2, -n_cg[2] * G0_M_S2];
    let a1 = cross(omega_dot_rad_s2, r_m);
    let a2 = cross(omega_rad_s, cross(omega_rad_s, r_m));
    let e = elastic_structural_m_s2;
    let el = [-e[0], e[1], -e[2]];
    let f: [f64; 3] = std::array::from_fn(|k| f_cg[k] + a1[k] + a2[k] + el[k]);
    [f[0] / G0_M_S2, f[1] / G0_M_S2, -f[2] / G0_M_S2]
}

/// The local (alpha, beta), rad, at `r_m` from the c.g. for airspeed `v_m_s`, the c.g.'s
/// air-relative `alpha`, `beta` and the body rates.
pub fn flow_angles_at(
    v_m_s: f64,
    alpha_rad: f64,
    beta_rad: f64,
    omega_rad_s: [f64; 3],
    r_m: [f64; 3],
) -> (f64, f64) {
    let (sa, ca) = alpha_rad.sin_cos();
    let (sb, cb) = beta_rad.sin_cos();
    let w = cross(omega_rad_s, r_m);
    let v = [
        v_m_s * ca * cb + w[0],
        v_m_s * sb + w[1],
        v_m_s * sa * cb + w[2],
    ];
    let vt = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if vt > 0.0 {
        (v[2].atan2(v[0]), (v[1] / vt).clamp(-1.0, 1.0).asin())
    } else {
        (0.0, 0.0)
    }
}

/// Total over static pressure that a pitot tube reads at Mach `m` (NACA 1135 Eq. 44
/// below Mach 1; Eq. 100, Rayleigh's pitot formula, behind the normal shock above).
pub fn total_over_static(m: f64) -> f64 {
    let g = GAMMA;
    let m2 = m * m;
    if m <= 1.0 {
        (1.0 + 0.5 * (g - 1.0) * m2).powf(g / (g - 1.0))
    } else {
        ((g + 1.0) * (g + 1.0) * m2 / (4.0 * g * m2 - 2.0 * (g - 1.0))).powf(g / (g - 1.0))
            * (1.0 - g + 2.0 * g * m2)
            / (g + 1.0)
    }
}

/// The Mach number whose [`total_over_static`] is `ratio` (>= 1): the subsonic closed
/// form, or Newton on Rayleigh's formula (monotone above Mach 1) to round-off.
pub fn mach_of_total_over_static(ratio: f64) -> f64 {
    // At or below 1 the air is at rest relative to the probe; a NaN stays NaN (the
    // step boundary reports it, naming the block's node).
    if ratio.is_nan() {
        return f64::NAN;
    }
    if ratio <= 1.0 {
        return 0.0;
    }
    let g = GAMMA;
    let sonic = total_over_static(1.0);
    if ratio <= sonic {
        return ((2.0 / (g - 1.0)) * (ratio.powf((g - 1.0) / g) - 1.0)).sqrt();
    }
    // Rayleigh: f(M) = total_over_static(M) - ratio, increasing for M > 1; start from
    // the asymptote f ~ 1.2 M^2 * const (ratio grows like M^2).
    let mut m = (ratio / sonic).sqrt().max(1.0);
    for _ in 0..60 {
        let h = 1e-7 * m;
        let f = total_over_static(m) - ratio;
        let d = (total_over_static(m + h) - total_over_static(m - h)) / (2.0 * h);
        let next = (m - f / d).max(1.0);
        if (next - m).abs() <= 1e-15 * m {
            return next;
        }
        m = next;
    }
    m
}

/// Calibrated airspeed, m/s, of an impact pressure `qc_pa` (the airspeed at sea level
/// in the standard atmosphere that gives the same impact pressure).
pub fn calibrated_airspeed(qc_pa: f64) -> f64 {
    A0_M_S * mach_of_total_over_static(qc_pa / P0_PA + 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constant-rate roll, p = 2 rad/s, no angular acceleration, at the c.g. 1 g up:
    /// an accelerometer on the wing at y = 3 m reads the centripetal -p^2 y = -12 m/s^2
    /// along y (toward the axis), i.e. n_y = -12/g0; one 2 m above the c.g. (z = -2)
    /// reads -p^2 z along z: f_z = +8 m/s^2 (down), n_z = 1 - 8/g0. By hand; exact.
    #[test]
    fn constant_rate_roll_by_hand() {
        let n = load_factors_at(
            [0.0, 0.0, 1.0],
            [2.0, 0.0, 0.0],
            [0.0; 3],
            [0.0, 3.0, 0.0],
            [0.0; 3],
        );
        assert!((n[1] - (-12.0 / G0_M_S2)).abs() < 1e-15 && (n[2] - 1.0).abs() < 1e-15);
        let n = load_factors_at(
            [0.0, 0.0, 1.0],
            [2.0, 0.0, 0.0],
            [0.0; 3],
            [0.0, 0.0, -2.0],
            [0.0; 3],
        );
        assert!((n[2] - (1.0 - 8.0 / G0_M_S2)).abs() < 1e-15 && n[1].abs() < 1e-15);
    }

    /// Pitch acceleration q' = 1.5 rad/s^2 at x = 4 m forward: the nose accelerates up
    /// by x q' = 6 m/s^2 (n_z + 6/g0: the old x q_dot term); with p = 0.5, q = 0.2,
    /// r = 0.1 rad/s the omega x (omega x r) of r = (4, 0, 0) is
    /// (omega.r) omega - |omega|^2 r = 2 (0.5, 0.2, 0.1) - 0.3 (4, 0, 0) = (-0.2, 0.4, 0.2)
    /// m/s^2 by hand; an elastic 0.5 m/s^2 up (structural z) adds 0.5/g0 to n_z.
    #[test]
    fn lever_arm_terms_by_hand() {
        let r = [4.0, 0.0, 0.0];
        let n = load_factors_at([0.0, 0.0, 1.0], [0.0; 3], [0.0, 1.5, 0.0], r, [0.0; 3]);
        assert!((n[2] - (1.0 + 6.0 / G0_M_S2)).abs() < 1e-15);
        let n = load_factors_at(
            [0.1, 0.0, 1.0],
            [0.5, 0.2, 0.1],
            [0.0; 3],
            r,
            [0.0, 0.0, 0.5],
        );
        let want = [
            0.1 - 0.2 / G0_M_S2,
            0.4 / G0_M_S2,
            1.0 - 0.2 / G0_M_S2 + 0.5 / G0_M_S2,
        ];
        for k in 0..3 {
            assert!(
                (n[k] - want[k]).abs() < 1e-15,
                "{k}: {} vs {}",
                n[k],
                want[k]
            );
        }
    }

    /// Vanes: V = 100 m/s, alpha = 0.1 rad; pitch rate 0.5 rad/s at x = 6 m: w_local =
    /// 100 sin(0.1) - 3, u = 100 cos(0.1): alpha = atan2 of them (by hand). Yaw rate
    /// 0.2 rad/s at x = 5 m: v_local = +1 m/s, beta = asin(1/|v|).
    #[test]
    fn vanes_by_hand() {
        let (a, b) = flow_angles_at(100.0, 0.1, 0.0, [0.0, 0.5, 0.0], [6.0, 0.0, 0.0]);
        let want = (100.0 * 0.1f64.sin() - 3.0).atan2(100.0 * 0.1f64.cos());
        assert!((a - want).abs() < 1e-15 && b.abs() < 1e-15);
        let (_, b) = flow_angles_at(100.0, 0.0, 0.0, [0.0, 0.0, 0.2], [5.0, 0.0, 0.0]);
        assert!((b - (1.0 / (100.0f64 * 100.0 + 1.0).sqrt()).asin()).abs() < 1e-15);
    }

    /// NACA Report 1135: the sonic ratio p_t/p = 1.2^3.5 = 1.8929 (Table I, M = 1:
    /// p/p_t = 0.52828); behind a normal shock at M = 2, p_t2/p_1 = 5.6404 (Table II:
    /// p_t2/p_t1 = 0.72087 times p_t1/p_1 = 7.8244); Rayleigh's pitot formula in the
    /// flight-test form 166.9216 M^7/(7 M^2 - 1)^2.5 (the same equation, gamma = 1.4).
    /// Tolerance: the tables' 4-5 printed digits.
    #[test]
    fn pitot_ratios_match_naca_1135() {
        assert!((1.0 / total_over_static(1.0) - 0.52828).abs() < 5e-6);
        assert!((total_over_static(2.0) - 0.72087 * 7.8244).abs() < 5e-4);
        for m in [1.2f64, 1.5, 2.0, 3.0] {
            let r: f64 = 166.9216 * m.powi(7) / (7.0 * m * m - 1.0).powf(2.5);
            assert!((total_over_static(m) / r - 1.0).abs() < 1e-6, "{m}");
        }
        // Continuous at Mach 1 (the two formulas meet), and inverted to round-off.
        let below = total_over_static(1.0);
        let above = total_over_static(1.0 + 1e-12);
        assert!((above - below).abs() < 1e-9);
        for m in [0.0, 0.3, 0.9, 1.0, 1.4, 2.5] {
            let back = mach_of_total_over_static(total_over_static(m));
            assert!((back - m).abs() < 1e-12, "{m}: {back}");
        }
        assert!(mach_of_total_over_static(f64::NAN).is_nan());
    }

    /// Calibrated airspeed: at sea level it is the true airspeed (definition); 100 m/s
    /// CAS by hand, qc = p0 ((1 + 0.2 (100/a0)^2)^3.5 - 1) = 6258.38 Pa.
    #[test]
    fn calibrated_airspeed_by_hand() {
        let m = 100.0 / A0_M_S;
        let qc = P0_PA * ((1.0 + 0.2 * m * m).powf(3.5) - 1.0);
        assert!((qc - 6258.38).abs() < 0.01, "{qc}");
        assert!((calibrated_airspeed(qc) - 100.0).abs() < 1e-9);
        let qc2 = P0_PA * (total_over_static(1.6) - 1.0);
        assert!((calibrated_airspeed(qc2) - 1.6 * A0_M_S).abs() < 1e-9);
    }
}
