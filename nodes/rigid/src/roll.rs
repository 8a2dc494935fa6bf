//! The roll-only rigid aircraft of the paper's missiles-on check case: the aircraft flies
//! straight at a fixed speed, altitude and angle of attack, and rolls about its body x
//! axis only,
//!
//! ```text
//! phi' = p,   p' = L / I_xx
//! ```
//!
//! with L the rolling moment about the c.g. of the `aero` input (the tables) plus, with
//! `increment = true`, that of the `increment` input (the elastic wing's strips).
//! Assumptions, as in the paper's roll-only case: no sideslip, yaw or pitch motion, no
//! I_xz coupling (the product of inertia would couple in yaw, which is held), gravity and
//! the flight path are not integrated (the position stays where it starts).
//!
//! ```toml
//! [[node]]
//! name = "rigid"
//! discipline = "rigid"
//! module = "roll"
//! inputs = { aero = "aero/loads", increment = "wing/increment" }
//! [node.params]
//! mass_file = "../aircraft/f16/mass.toml"
//! added_roll_inertia_kg_m2 = 5890.0   # two launchers and missiles
//! increment = true
//! v_m_s = 315.8
//! h_m = 4572.0
//! alpha_rad = 0.035
//! ```

use crate::MassProperties;
use lockstep::{Ctx, InputSpec, Inputs, Module, ModuleError, OutputSpec};
use msgs::{AeroLoads, Payload, PayloadKind, RigidBodyState};
use serde::Deserialize;
use std::path::Path;

/// `[node.params]` of a `roll` node.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollParams {
    /// Mass-properties file (for I_xx), relative to the scenario file.
    pub mass_file: String,
    /// Roll inertia added to the file's (stores), kg m^2.
    #[serde(default)]
    pub added_roll_inertia_kg_m2: f64,
    /// Take an `increment` input (AeroLoads) added to `aero`.
    #[serde(default)]
    pub increment: bool,
    pub v_m_s: f64,
    pub h_m: f64,
    /// Angle of attack, rad (also the pitch attitude: level flight).
    #[serde(default)]
    pub alpha_rad: f64,
    #[serde(default)]
    pub phi0_rad: f64,
    #[serde(default)]
    pub p0_rad_s: f64,
}

/// The roll-only module: states `phi_rad`, `p_rad_s`.
#[derive(Debug, Clone)]
pub struct RollModule {
    ixx: f64,
    increment: bool,
    v: f64,
    h: f64,
    alpha: f64,
    x0: [f64; 2],
    gravity_m_s2: f64,
}

impl RollModule {
    pub fn from_params(p: RollParams, dir: &Path) -> Result<Self, ModuleError> {
        let path = dir.join(&p.mass_file);
        let mp = MassProperties::load(&path).map_err(|e| ModuleError::new(e.to_string()))?;
        let ixx = mp.inertia_kg_m2[0][0] + p.added_roll_inertia_kg_m2;
        for (name, v) in [
            ("v_m_s", p.v_m_s),
            ("h_m", p.h_m),
            ("alpha_rad", p.alpha_rad),
            ("phi0_rad", p.phi0_rad),
            ("p0_rad_s", p.p0_rad_s),
            ("added_roll_inertia_kg_m2", p.added_roll_inertia_kg_m2),
        ] {
            if !v.is_finite() {
                return Err(ModuleError::new(format!(
                    "params.{name} must be finite, got {v}"
                )));
            }
        }
        if ixx <= 0.0 || ixx.is_nan() {
            return Err(ModuleError::new(format!(
                "the roll inertia (I_xx of {} plus params.added_roll_inertia_kg_m2) must be > 0, got {ixx}",
                path.display()
            )));
        }
        if p.v_m_s <= 0.0 {
            return Err(ModuleError::new(format!(
                "params.v_m_s must be > 0, got {}",
                p.v_m_s
            )));
        }
        Ok(Self {
            ixx,
            increment: p.increment,
            v: p.v_m_s,
            h: p.h_m,
            alpha: p.alpha_rad,
            x0: [p.phi0_rad, p.p0_rad_s],
            gravity_m_s2: crate::G_STANDARD_M_S2,
        })
    }

    /// Roll inertia used, kg m^2.
    pub fn roll_inertia_kg_m2(&self) -> f64 {
        self.ixx
    }

    fn state(&self, phi: f64, p: f64) -> RigidBodyState {
        let (sa, ca) = self.alpha.sin_cos();
        RigidBodyState {
            v_m_s: self.v,
            alpha_rad: self.alpha,
            beta_rad: 0.0,
            velocity_body_m_s: [self.v * ca, 0.0, self.v * sa],
            p_rad_s: p,
            q_rad_s: 0.0,
            r_rad_s: 0.0,
            phi_rad: phi,
            theta_rad: self.alpha,
            psi_rad: 0.0,
            body_from_ned: crate::quat_from_euler(phi, self.alpha, 0.0),
            position_ned_m: [0.0, 0.0, -self.h],
            h_m: self.h,
            gravity_m_s2: self.gravity_m_s2,
            quaternion_norm: 1.0,
        }
    }
}

impl Module for RollModule {
    fn inputs(&self) -> Vec<InputSpec> {
        let mut v = vec![InputSpec::new("aero", PayloadKind::AeroLoads)];
        if self.increment {
            v.push(InputSpec::new("increment", PayloadKind::AeroLoads));
        }
        v
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        vec![OutputSpec::new("state", PayloadKind::RigidBodyState, &[])]
    }
    fn state_names(&self) -> Vec<String> {
        vec!["phi_rad".into(), "p_rad_s".into()]
    }
    fn initial_state(&self) -> Vec<f64> {
        self.x0.to_vec()
    }
    fn output(
        &self,
        _: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        _: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        Ok(self.state(x[0], x[1]).into())
    }
    fn derivatives(
        &self,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        let mut l = u.get_as::<AeroLoads>(0)?.moment_body_n_m[0];
        if self.increment {
            l += u.get_as::<AeroLoads>(1)?.moment_body_n_m[0];
        }
        dx[0] = x[1];
        dx[1] = l / self.ixx;
        Ok(())
    }
}
