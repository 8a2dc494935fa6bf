//! The proving problem of the lockstep: a two-mass spring-damper chain,
//!
//! ```text
//! wall --k_a,c_a-- [m_a] --k,c (coupling)-- [m_b] --k_b,c_b-- wall
//! ```
//!
//! split over three modules: two state owners (`mass`, one per mass: position and
//! velocity, with its own anchor spring to the wall) and one feedthrough module
//! (`coupling`) that computes the spring-damper force between them from both masses'
//! outputs and publishes it to both. It has the exchange pattern of the aircraft (state
//! owners -> aerodynamics -> state owners) and an exact solution ([`exact`]).

use lockstep::scenario::params;
use lockstep::{Ctx, Discipline, InputSpec, Inputs, Module, ModuleError, NodeConfig, OutputSpec};
use msgs::{Force1D, MassState, Payload, PayloadKind};
use nalgebra::{Matrix4, Vector4};
use serde::Deserialize;
use std::path::Path;

/// The discipline entry for the scenario loader and the node binary.
pub const DISCIPLINE: Discipline = Discipline {
    name: "oscillator",
    binary: "asesim-oscillator",
    modules: &["mass", "coupling", "test_mass"],
    build,
};

/// Parameters of one mass (`[node.params]` of a `mass` node).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassParams {
    pub mass_kg: f64,
    /// Stiffness of the spring from this mass to the wall, N/m.
    #[serde(default)]
    pub anchor_stiffness_n_m: f64,
    /// Damping of the damper from this mass to the wall, N s/m.
    #[serde(default)]
    pub anchor_damping_n_s_m: f64,
    #[serde(default)]
    pub x0_m: f64,
    #[serde(default)]
    pub v0_m_s: f64,
}

/// Parameters of the coupling spring-damper (`[node.params]` of a `coupling` node).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingParams {
    pub stiffness_n_m: f64,
    #[serde(default)]
    pub damping_n_s_m: f64,
}

fn build(node: &NodeConfig, _dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    match node.module.as_str() {
        "mass" => Ok(Box::new(Mass::new(params(node)?)?)),
        "coupling" => Ok(Box::new(Coupling::new(params(node)?)?)),
        "test_mass" => Ok(Box::new(TestMass::new(params(node)?)?)),
        other => Err(ModuleError::new(format!("unknown module '{other}'"))),
    }
}

fn non_negative(name: &str, v: f64) -> Result<(), ModuleError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ModuleError::new(format!(
            "params.{name} must be finite and >= 0, got {v}"
        )))
    }
}

/// One mass: states position and velocity; input the coupling force; output its state.
#[derive(Debug, Clone)]
pub struct Mass {
    p: MassParams,
}

impl Mass {
    pub fn new(p: MassParams) -> Result<Self, ModuleError> {
        if !(p.mass_kg.is_finite() && p.mass_kg > 0.0) {
            return Err(ModuleError::new(format!(
                "params.mass_kg must be > 0, got {}",
                p.mass_kg
            )));
        }
        non_negative("anchor_stiffness_n_m", p.anchor_stiffness_n_m)?;
        non_negative("anchor_damping_n_s_m", p.anchor_damping_n_s_m)?;
        if !(p.x0_m.is_finite() && p.v0_m_s.is_finite()) {
            return Err(ModuleError::new("params.x0_m and v0_m_s must be finite"));
        }
        Ok(Self { p })
    }
}

impl Module for Mass {
    fn inputs(&self) -> Vec<InputSpec> {
        vec![InputSpec::new("force", PayloadKind::Force1D)]
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        vec![OutputSpec::new("state", PayloadKind::MassState, &[])]
    }
    fn state_names(&self) -> Vec<String> {
        vec!["position_m".into(), "velocity_m_s".into()]
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![self.p.x0_m, self.p.v0_m_s]
    }
    fn output(
        &self,
        _: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        _: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        Ok(MassState {
            position_m: x[0],
            velocity_m_s: x[1],
        }
        .into())
    }
    fn derivatives(
        &self,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        let f = u.get_as::<Force1D>(0)?.force_n;
        let p = &self.p;
        dx[0] = x[1];
        dx[1] = (f - p.anchor_stiffness_n_m * x[0] - p.anchor_damping_n_s_m * x[1]) / p.mass_kg;
        Ok(())
    }
}

/// The coupling spring-damper: pure feedthrough from both masses' states to the force
/// on each.
#[derive(Debug, Clone)]
pub struct Coupling {
    p: CouplingParams,
}

impl Coupling {
    pub fn new(p: CouplingParams) -> Result<Self, ModuleError> {
        non_negative("stiffness_n_m", p.stiffness_n_m)?;
        non_negative("damping_n_s_m", p.damping_n_s_m)?;
        Ok(Self { p })
    }
}

impl Module for Coupling {
    fn inputs(&self) -> Vec<InputSpec> {
        vec![
            InputSpec::new("a", PayloadKind::MassState),
            InputSpec::new("b", PayloadKind::MassState),
        ]
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        vec![
            OutputSpec::new("force_on_a", PayloadKind::Force1D, &[0, 1]),
            OutputSpec::new("force_on_b", PayloadKind::Force1D, &[0, 1]),
        ]
    }
    fn output(
        &self,
        port: usize,
        _: &Ctx,
        _: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let a = u.get_as::<MassState>(0)?;
        let b = u.get_as::<MassState>(1)?;
        // Tension of the coupling pulls a toward b.
        let f_on_a = self.p.stiffness_n_m * (b.position_m - a.position_m)
            + self.p.damping_n_s_m * (b.velocity_m_s - a.velocity_m_s);
        let force_n = if port == 0 { f_on_a } else { -f_on_a };
        Ok(Force1D { force_n }.into())
    }
}

/// Parameters of a `test_mass` node: those of a `mass`, and the fault it plays.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestMassParams {
    pub mass_kg: f64,
    #[serde(default)]
    pub anchor_stiffness_n_m: f64,
    #[serde(default)]
    pub anchor_damping_n_s_m: f64,
    #[serde(default)]
    pub x0_m: f64,
    #[serde(default)]
    pub v0_m_s: f64,
    /// At stage 1 of this step, sleep in a loop for ever (a computation that never
    /// returns).
    #[serde(default)]
    pub hang_at_step: Option<u64>,
    /// Sleep this long at stage 1 of every step (a slow node), ms.
    #[serde(default)]
    pub sleep_ms_per_step: f64,
}

/// A test aid, not a model: a [`Mass`] that hangs or is slow on purpose, so that the
/// coordinator's hang detection can be tested on real node processes
/// (tests/hangs.rs). Its numbers are those of a `mass`.
#[derive(Debug, Clone)]
pub struct TestMass {
    mass: Mass,
    hang_at_step: Option<u64>,
    sleep: std::time::Duration,
}

impl TestMass {
    pub fn new(p: TestMassParams) -> Result<Self, ModuleError> {
        non_negative("sleep_ms_per_step", p.sleep_ms_per_step)?;
        if p.sleep_ms_per_step > 60_000.0 {
            return Err(ModuleError::new(format!(
                "params.sleep_ms_per_step must be <= 60000, got {}",
                p.sleep_ms_per_step
            )));
        }
        let mass = Mass::new(MassParams {
            mass_kg: p.mass_kg,
            anchor_stiffness_n_m: p.anchor_stiffness_n_m,
            anchor_damping_n_s_m: p.anchor_damping_n_s_m,
            x0_m: p.x0_m,
            v0_m_s: p.v0_m_s,
        })?;
        Ok(Self {
            mass,
            hang_at_step: p.hang_at_step,
            sleep: std::time::Duration::from_secs_f64(p.sleep_ms_per_step * 1e-3),
        })
    }
}

impl Module for TestMass {
    fn inputs(&self) -> Vec<InputSpec> {
        self.mass.inputs()
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        self.mass.outputs()
    }
    fn state_names(&self) -> Vec<String> {
        self.mass.state_names()
    }
    fn initial_state(&self) -> Vec<f64> {
        self.mass.initial_state()
    }
    fn output(
        &self,
        port: usize,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        self.mass.output(port, ctx, x, z, u)
    }
    fn derivatives(
        &self,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        if ctx.stage == 1 {
            if self.hang_at_step == Some(ctx.step) {
                loop {
                    std::thread::sleep(std::time::Duration::from_millis(50));
                }
            }
            if !self.sleep.is_zero() {
                std::thread::sleep(self.sleep);
            }
        }
        self.mass.derivatives(ctx, x, z, u, dx)
    }
}

/// The exact solution of the chain: the state [x_a, v_a, x_b, v_b] at time `t_s` from
/// the initial state, by the matrix exponential of the 4x4 system matrix.
pub fn exact(a: &MassParams, b: &MassParams, c: &CouplingParams, t_s: f64) -> Vector4<f64> {
    let (ma, mb) = (a.mass_kg, b.mass_kg);
    let (k, d) = (c.stiffness_n_m, c.damping_n_s_m);
    #[rustfmt::skip]
    let sys = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        -(a.anchor_stiffness_n_m + k) / ma, -(a.anchor_damping_n_s_m + d) / ma, k / ma, d / ma,
        0.0, 0.0, 0.0, 1.0,
        k / mb, d / mb, -(b.anchor_stiffness_n_m + k) / mb, -(b.anchor_damping_n_s_m + d) / mb,
    );
    let x0 = Vector4::new(a.x0_m, a.v0_m_s, b.x0_m, b.v0_m_s);
    (sys * t_s).exp() * x0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrix_exponential_matches_a_single_oscillator() {
        // Decoupled, undamped: x = x0 cos(w t), w = sqrt(k/m).
        let a = MassParams {
            mass_kg: 2.0,
            anchor_stiffness_n_m: 8.0,
            anchor_damping_n_s_m: 0.0,
            x0_m: 0.3,
            v0_m_s: 0.0,
        };
        let b = MassParams { x0_m: 0.0, ..a };
        let c = CouplingParams {
            stiffness_n_m: 0.0,
            damping_n_s_m: 0.0,
        };
        let x = exact(&a, &b, &c, 1.7);
        assert!((x[0] - 0.3 * (2.0f64 * 1.7).cos()).abs() < 1e-12);
        assert!((x[1] + 0.3 * 2.0 * (2.0f64 * 1.7).sin()).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_mass() {
        let p = MassParams {
            mass_kg: -1.0,
            anchor_stiffness_n_m: 0.0,
            anchor_damping_n_s_m: 0.0,
            x0_m: 0.0,
            v0_m_s: 0.0,
        };
        assert!(Mass::new(p).unwrap_err().0.contains("mass_kg"));
    }
}
