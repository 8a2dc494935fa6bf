//! Atmosphere models, SI in and out.
//!
//! - [`Atmosphere::Us76`]: the 1976 U.S. Standard Atmosphere (NOAA/NASA/USAF, 1976),
//!   its seven layers of linear temperature in geopotential altitude from 0 to
//!   84.852 km geopotential (86 km geometric), hydrostatic pressure, ideal-gas density.
//!   Below 0 the first layer is continued (the standard tabulates down to -5 km);
//!   above 86 km the last layer's base temperature is held (outside the standard).
//! - [`Atmosphere::StevensAdc`]: the air-data function `adc` of the Stevens & Lewis
//!   F-16 model (a troposphere fit, density `rho0 (1 - 0.703e-5 h_ft)^4.14`, temperature
//!   `519 (1 - 0.703e-5 h_ft)` R below 35000 ft and 390 R above), evaluated in its own
//!   English units and converted to SI here, so that the book's numbers come out exactly.
//!   Valid below about 142000 ft (where its density fit reaches zero).
//!
//! ```
//! use atmos::Atmosphere;
//! let air = Atmosphere::Us76.at(0.0);
//! assert!((air.density_kg_m3 - 1.225).abs() < 1e-4);
//! let book = Atmosphere::StevensAdc.at(10000.0 * 0.3048);
//! assert!((book.density_kg_m3 / atmos::SLUG_FT3_TO_KG_M3 - 1.757796e-3).abs() < 1e-9);
//! ```

use serde::{Deserialize, Serialize};

/// ft -> m (exact, international foot).
pub const FT_TO_M: f64 = 0.3048;
/// slug/ft^3 -> kg/m^3 (slug = lbf s^2/ft; lbf = 4.4482216152605 N exactly).
pub const SLUG_FT3_TO_KG_M3: f64 = 4.448_221_615_260_5 / FT_TO_M / (FT_TO_M * FT_TO_M * FT_TO_M);
/// lbf/ft^2 -> Pa.
pub const PSF_TO_PA: f64 = 4.448_221_615_260_5 / (FT_TO_M * FT_TO_M);
/// Rankine -> kelvin.
pub const RANKINE_TO_K: f64 = 5.0 / 9.0;

/// The state of the air at one altitude, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub density_kg_m3: f64,
    pub speed_of_sound_m_s: f64,
}

/// Which atmosphere model (config: `"us76"` or `"stevens_adc"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Atmosphere {
    #[default]
    Us76,
    StevensAdc,
}

impl Atmosphere {
    /// The air at geometric altitude `h_m` above sea level.
    pub fn at(self, h_m: f64) -> Air {
        match self {
            Atmosphere::Us76 => us76(h_m),
            Atmosphere::StevensAdc => stevens_adc(h_m),
        }
    }
}

/// US76 constants (U.S. Standard Atmosphere 1976, Part 1).
pub mod us76_constants {
    pub const G0_M_S2: f64 = 9.80665;
    /// Earth radius for geopotential altitude, m.
    pub const R0_M: f64 = 6_356_766.0;
    pub const R_STAR_J_KMOL_K: f64 = 8314.32;
    pub const M0_KG_KMOL: f64 = 28.9644;
    pub const GAMMA: f64 = 1.4;
    pub const P0_PA: f64 = 101_325.0;
    /// Layer bases: geopotential altitude m, temperature K, lapse rate K/m.
    pub const LAYERS: [(f64, f64, f64); 7] = [
        (0.0, 288.15, -0.0065),
        (11_000.0, 216.65, 0.0),
        (20_000.0, 216.65, 0.001),
        (32_000.0, 228.65, 0.0028),
        (47_000.0, 270.65, 0.0),
        (51_000.0, 270.65, -0.0028),
        (71_000.0, 214.65, -0.002),
    ];
    /// Top of the defined layers, geopotential m.
    pub const TOP_M: f64 = 84_852.0;
}

/// Geopotential altitude (m') from geometric altitude (m), US76 Eq. 18.
pub fn geopotential_m(z_m: f64) -> f64 {
    use us76_constants::R0_M;
    R0_M * z_m / (R0_M + z_m)
}

/// US76 at geometric altitude `z_m`.
pub fn us76(z_m: f64) -> Air {
    us76_geopotential(geopotential_m(z_m))
}

/// US76 at geopotential altitude `h_m`.
pub fn us76_geopotential(h_m: f64) -> Air {
    use us76_constants::*;
    let r = R_STAR_J_KMOL_K / M0_KG_KMOL;
    let k = G0_M_S2 / r;
    let h = h_m.min(TOP_M);
    // Walk the layers up, carrying the base pressure (the standard's recursion).
    let mut p_base = P0_PA;
    let mut i = 0;
    while i + 1 < LAYERS.len() && h >= LAYERS[i + 1].0 {
        let (hb, tb, lb) = LAYERS[i];
        p_base = layer_pressure(p_base, tb, lb, LAYERS[i + 1].0 - hb, k);
        i += 1;
    }
    let (hb, tb, lb) = LAYERS[i];
    let (t, p) = if h_m > TOP_M {
        // Above the standard: isothermal at the top temperature.
        let t_top = tb + lb * (TOP_M - hb);
        let p_top = layer_pressure(p_base, tb, lb, TOP_M - hb, k);
        (t_top, p_top * (-k * (h_m - TOP_M) / t_top).exp())
    } else {
        (
            tb + lb * (h - hb),
            layer_pressure(p_base, tb, lb, h - hb, k),
        )
    };
    Air {
        temperature_k: t,
        pressure_pa: p,
        density_kg_m3: p / (r * t),
        speed_of_sound_m_s: (GAMMA * r * t).sqrt(),
    }
}

fn layer_pressure(p_base: f64, t_base: f64, lapse: f64, dh: f64, k: f64) -> f64 {
    if lapse == 0.0 {
        p_base * (-k * dh / t_base).exp()
    } else {
        p_base * (t_base / (t_base + lapse * dh)).powf(k / lapse)
    }
}

/// The Stevens & Lewis `adc` atmosphere at geometric altitude `h_m` (see crate docs).
pub fn stevens_adc(h_m: f64) -> Air {
    // The model is defined in English units: evaluate it there, convert once.
    const RHO0_SLUG_FT3: f64 = 2.377e-3;
    let h_ft = h_m / FT_TO_M;
    let tfac = 1.0 - 0.703e-5 * h_ft;
    let t_r = if h_ft >= 35000.0 { 390.0 } else { 519.0 * tfac };
    let rho = RHO0_SLUG_FT3 * tfac.powf(4.14);
    let a_ft_s = (1.4 * 1716.3 * t_r).sqrt();
    let p_psf = 1715.0 * rho * t_r;
    Air {
        temperature_k: t_r * RANKINE_TO_K,
        pressure_pa: p_psf * PSF_TO_PA,
        density_kg_m3: rho * SLUG_FT3_TO_KG_M3,
        speed_of_sound_m_s: a_ft_s * FT_TO_M,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// U.S. Standard Atmosphere 1976, values at the layer bases (geopotential
    /// altitude) as tabulated (e.g. www.av8n.com/physics/altimetry.htm, which
    /// reproduces the standard's Table I/4): (H m, T K, p Pa, rho kg/m^3).
    /// Tolerance: one unit of the last printed digit (6 digits for p, 6 for rho where
    /// printed, 5 for T), i.e. relative 1e-5 for p, and the printed absolute for rho.
    #[test]
    fn us76_matches_published_layer_values() {
        let rows: [(f64, f64, f64, f64, f64); 6] = [
            (0.0, 288.15, 101_325.0, 1.224999, 1e-6),
            (11_000.0, 216.65, 22_632.1, 0.363918, 1e-6),
            (20_000.0, 216.65, 5_474.89, 0.088035, 1e-6),
            (32_000.0, 228.65, 868.019, 0.013225, 1e-6),
            (47_000.0, 270.65, 110.906, 0.001428, 1e-6),
            (51_000.0, 270.65, 66.9389, 0.000862, 1e-6),
        ];
        for (h, t, p, rho, rho_abs) in rows {
            let a = us76_geopotential(h);
            assert!(
                (a.temperature_k - t).abs() < 0.005,
                "T at {h}: {}",
                a.temperature_k
            );
            assert!(
                rel(a.pressure_pa, p) < 1e-5,
                "p at {h}: {} vs {p}",
                a.pressure_pa
            );
            assert!(
                (a.density_kg_m3 - rho).abs() <= rho_abs,
                "rho at {h}: {} vs {rho}",
                a.density_kg_m3
            );
        }
    }

    /// US76 sea-level speed of sound 340.294 m/s and the geometric-altitude table
    /// entry at z = 20 km: T = 216.650 K, p = 5.5293e3 Pa, rho = 8.8910e-2 kg/m^3
    /// (Table I of the standard, 5 significant digits: tolerance 1 unit of the last).
    #[test]
    fn us76_geometric_altitude_and_sound_speed() {
        assert!((us76(0.0).speed_of_sound_m_s - 340.294).abs() < 1e-3);
        let a = us76(20_000.0);
        assert!((a.temperature_k - 216.650).abs() < 1e-3);
        assert!((a.pressure_pa - 5529.3).abs() < 0.1, "{}", a.pressure_pa);
        assert!(
            (a.density_kg_m3 - 0.088910).abs() < 1e-6,
            "{}",
            a.density_kg_m3
        );
    }

    /// check_xdot.toml notes: at 10000 ft the model atmosphere gives density
    /// 1.757796e-3 slug/ft^3 and temperature 482.514 R; VT = 500 ft/s gives Mach
    /// 0.464359 (printed to 7 digits: tolerance half a unit of the last digit).
    #[test]
    fn stevens_adc_matches_reference_notes() {
        let a = stevens_adc(10_000.0 * FT_TO_M);
        assert!((a.density_kg_m3 / SLUG_FT3_TO_KG_M3 - 1.757796e-3).abs() < 0.5e-9);
        assert!((a.temperature_k / RANKINE_TO_K - 482.514).abs() < 0.5e-3);
        let mach = 500.0 * FT_TO_M / a.speed_of_sound_m_s;
        assert!((mach - 0.464359).abs() < 0.5e-6, "{mach}");
    }
}
