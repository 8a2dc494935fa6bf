//! Strip-theory aerodynamics of an elastic wing, as a lockstep module of the
//! aerodynamics family, and the linear (eigenvalue) models that check it.
//!
//! - [`theory`]: the loads of one thin-airfoil strip: steady, quasi-steady (Theodorsen
//!   with C = 1 and apparent mass) and unsteady with R.T. Jones's approximation of
//!   Wagner's function (two lag states per strip).
//! - [`StripAero`]: the module. Input `motion` (`msgs::StripMotion`, from the elastic
//!   node: plunge up, twist nose up and their rates at each strip's reference axis);
//!   output `loads` (`msgs::StripLoads`: lift up, moment nose up about the reference
//!   axis, and the apparent-mass coefficients of the structure's accelerations, so the
//!   elastic node resolves the loop exactly). The Jones lag states belong to this module
//!   and are integrated in the runner's RK4 stages.
//! - [`linear`]: the same strips on a modal structure as a state-space matrix, its
//!   eigenvalues, flutter and divergence speeds.
//! - [`section`]: the Hodges & Pierce typical section in that form; [`cantilever`]: a
//!   uniform cantilever wing by assumed modes (the Goland wing); [`theodorsen`]: exact
//!   C(k) and the harmonic loads for the determinant (frequency-domain) flutter solution.
//! - [`linear_system`]: the linear system of a clamped-wing scenario's own elastic and
//!   strip nodes, the eigenvalue reference of its time-domain run.
//!
//! # Scenarios and checks
//!
//! `configs/scenarios/typical_section_flutter.toml`, `goland_flutter.toml` and
//! `goland_tip_store_flutter.toml` run the elastic node's `modal` module and this
//! module in-process. `tests/flutter.rs` finds their flutter (and, with steady
//! aerodynamics, divergence) speed by bisection over `speed_m_s` on the damping that
//! `ident` identifies from the recorded twist, and compares it with the eigenvalues of
//! [`linear_system`] and with `reference/aeroelastic/`.
//!
//! # Scenario entry
//!
//! ```toml
//! [[node]]
//! name = "aero"
//! discipline = "aero"
//! module = "strip"
//! inputs = { motion = "wing/strip_motion" }
//! [node.params]
//! model = "jones"            # "steady" | "quasi_steady" | "jones"
//! rho_kg_m3 = 1.225
//! speed_m_s = 120.0
//! # the strips of the elastic node's modal file (one list for both nodes) ...
//! modal_file = "../modal/goland_wing.toml"
//! # ... or explicit strips ...
//! # [[node.params.strip]]
//! # y_m = 0.5                # span station (documentation and checks only)
//! # semichord_m = 0.9144
//! # a = -0.34                # reference (elastic) axis aft of mid-chord, semichords
//! # width_m = 1.0
//! # ... or `[node.params.uniform]` with span_m, count, semichord_m, a (strips of equal
//! # width centred on their stations, from root_y_m).
//! # A tip store's own normal force (quasi-steady, at the store), on one strip:
//! # [node.params.tip_store]
//! # strip = 19, normal_force_slope_per_rad = 3.0, reference_area_m2 = 0.02, arm_ahead_m = 0.3
//! ```
//!
//! # Example
//!
//! ```
//! use strip::{StripAero, StripParams};
//! let p: StripParams = toml::from_str(r#"
//!     model = "quasi_steady"
//!     rho_kg_m3 = 1.225
//!     speed_m_s = 50.0
//!     [[strip]]
//!     y_m = 0.0
//!     semichord_m = 0.5
//!     a = 0.0
//!     width_m = 1.0
//! "#).unwrap();
//! let m = StripAero::new(p).unwrap();
//! // Lift at 0.01 rad of twist: q c 2 pi theta (thin-airfoil theory).
//! let l = m.loads(&[0.0], &[0.0], &[0.01], &[0.0], &[]).unwrap();
//! let q = 0.5 * 1.225 * 50.0 * 50.0;
//! assert!((l.lift_n[0] - q * 1.0 * 2.0 * std::f64::consts::PI * 0.01).abs() < 1e-9);
//! ```

pub mod aircraft;
pub mod cantilever;
pub mod linear;
pub mod section;
pub mod theodorsen;
pub mod theory;

pub use theory::AeroModel;

use lockstep::scenario::params;
use lockstep::{Ctx, Discipline, InputSpec, Inputs, Module, ModuleError, NodeConfig, OutputSpec};
use msgs::{Payload, PayloadKind, StripLoads, StripMotion};
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::Path;
use theory::{Motion, Section};

/// The strip modules: `strip` (a clamped wing in a wind tunnel: fixed density and
/// airspeed) and `wing` (the wings of a flying aircraft, [`aircraft::Wing`]).
pub const MODULES: &[&str] = &["strip", "wing"];

/// The strip modules alone as a discipline named `aero`, for tools and tests that run
/// only the strips. The aerodynamics node serves them together with the table-driven
/// modules (`aero::DISCIPLINE`, binary `asesim-aero`); do not list both.
pub const DISCIPLINE: Discipline = Discipline {
    name: "aero",
    binary: "asesim-aero",
    modules: MODULES,
    build,
};

/// Builds one of [`MODULES`].
pub fn build(node: &NodeConfig, dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    match node.module.as_str() {
        "strip" => build_strip(node, dir),
        "wing" => Ok(Box::new(aircraft::Wing::from_node(node, dir)?)),
        other => Err(ModuleError::new(format!("unknown module '{other}'"))),
    }
}

/// Builds the strip module from a node's `[node.params]` ([`StripParams`]); `dir` is
/// the scenario's folder, against which `modal_file` is resolved.
pub fn build_strip(node: &NodeConfig, dir: &Path) -> Result<Box<dyn Module>, ModuleError> {
    Ok(Box::new(StripAero::with_dir(params(node)?, dir)?))
}

pub(crate) fn two_pi() -> f64 {
    2.0 * PI
}

/// Parameters of the strip module.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StripParams {
    pub model: AeroModel,
    pub rho_kg_m3: f64,
    /// Free-stream airspeed, m/s.
    pub speed_m_s: f64,
    /// Section lift-curve slope, 1/rad (2 pi, thin-airfoil theory, if not given).
    #[serde(default = "two_pi")]
    pub lift_curve_slope_per_rad: f64,
    /// The strips of a modal data file (the elastic node's format; relative to the
    /// scenario's folder), so that both nodes use one list of strips. Or:
    #[serde(default)]
    pub modal_file: Option<String>,
    /// explicit strips, in the order of the elastic node's strips, or
    #[serde(default)]
    pub strip: Vec<StripGeometry>,
    /// equal strips.
    #[serde(default)]
    pub uniform: Option<UniformStrips>,
    #[serde(default)]
    pub tip_store: Option<TipStore>,
}

/// One strip.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StripGeometry {
    /// Span station of the strip's centre, m.
    pub y_m: f64,
    pub semichord_m: f64,
    /// Reference (elastic) axis aft of mid-chord, in semichords (-1 leading edge).
    pub a: f64,
    pub width_m: f64,
}

/// The most strips a strip module may have.
pub const MAX_STRIPS: usize = 1000;

/// `count` strips of equal width over `span_m` from `root_y_m`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformStrips {
    #[serde(default)]
    pub root_y_m: f64,
    pub span_m: f64,
    pub count: usize,
    pub semichord_m: f64,
    pub a: f64,
}

/// A store's own aerodynamic normal force, quasi-steady, at its strip: N = q S CN_alpha
/// (theta - h'/U), acting `arm_ahead_m` ahead of the strip's reference axis.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipStore {
    /// Index of the strip the store is attached to.
    pub strip: usize,
    pub normal_force_slope_per_rad: f64,
    pub reference_area_m2: f64,
    #[serde(default)]
    pub arm_ahead_m: f64,
}

/// The linear system of a clamped-wing scenario's own modules: the elastic node
/// `elastic_node` (its selected modes, damping and shapes at the strips, through the
/// elastic crate's preprocessing) and the strip node `strip_node` (its strips, model,
/// flow and tip store). Its eigenvalues are the reference for a time-domain run of the
/// same scenario (`asesim` flutter and linearization tools can start here).
pub fn linear_system(
    scenario: &lockstep::Scenario,
    elastic_node: &str,
    strip_node: &str,
) -> Result<linear::System, ModuleError> {
    let dir = scenario.path.parent().unwrap_or(Path::new("."));
    let find = |name: &str, discipline: &str| {
        scenario
            .node(name)
            .filter(|n| {
                n.discipline.name == discipline
                    && (discipline != DISCIPLINE.name || n.config.module == "strip")
            })
            .ok_or_else(|| {
                ModuleError::new(format!(
                    "the scenario has no {discipline} node named '{name}'"
                ))
            })
    };
    let wing = find(elastic_node, elastic::DISCIPLINE.name)?;
    let aero = find(strip_node, DISCIPLINE.name)?;
    let e = elastic::Elastic::from_node(&wing.config, dir)?;
    let p = e.prepared();
    let a = StripAero::with_dir(params(&aero.config)?, dir)?;
    if p.strip_plunge.len() != a.sections().len() {
        return Err(ModuleError::new(format!(
            "node '{elastic_node}' has {} strips, node '{strip_node}' has {}",
            p.strip_plunge.len(),
            a.sections().len()
        )));
    }
    let sys = linear::System::from_modal(
        &p.generalized_mass_kg,
        &p.omega_rad_s,
        &p.zeta,
        &p.strip_plunge,
        &p.strip_twist,
        a.sections(),
        a.model(),
        a.rho_kg_m3(),
    );
    Ok(match a.tip_store() {
        Some(st) => sys.with_store(st),
        None => sys,
    })
}

impl TipStore {
    /// The store's normal force and moment about its strip's reference axis.
    pub fn loads(&self, rho_kg_m3: f64, u_m_s: f64, m: &Motion) -> (f64, f64) {
        theory::store_loads(
            rho_kg_m3,
            u_m_s,
            self.normal_force_slope_per_rad,
            self.reference_area_m2,
            self.arm_ahead_m,
            m,
        )
    }
}

/// The strip-theory aerodynamics module.
#[derive(Debug, Clone)]
pub struct StripAero {
    model: AeroModel,
    rho: f64,
    u: f64,
    sections: Vec<Section>,
    stations_m: Vec<f64>,
    store: Option<TipStore>,
}

pub(crate) fn positive(name: &str, v: f64) -> Result<(), ModuleError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ModuleError::new(format!(
            "params.{name} must be finite and > 0, got {v}"
        )))
    }
}

/// That every field of a strip motion has `n` entries (`who` has `n` strips).
pub(crate) fn check_motion(m: &StripMotion, n: usize, who: &str) -> Result<(), ModuleError> {
    for (name, v) in [
        ("plunge_m", &m.plunge_m),
        ("plunge_rate_m_s", &m.plunge_rate_m_s),
        ("twist_rad", &m.twist_rad),
        ("twist_rate_rad_s", &m.twist_rate_rad_s),
    ] {
        if v.len() != n {
            return Err(ModuleError::new(format!(
                "input motion.{name} has {} strips, {who} has {n}",
                v.len()
            )));
        }
    }
    Ok(())
}

impl StripAero {
    /// The module; a `modal_file` is resolved against the current folder.
    pub fn new(p: StripParams) -> Result<Self, ModuleError> {
        Self::with_dir(p, Path::new("."))
    }

    /// The module, with a `modal_file` resolved against `dir`.
    pub fn with_dir(p: StripParams, dir: &Path) -> Result<Self, ModuleError> {
        positive("rho_kg_m3", p.rho_kg_m3)?;
        if !(p.speed_m_s.is_finite() && p.speed_m_s >= 0.0) {
            return Err(ModuleError::new(format!(
                "params.speed_m_s must be finite and >= 0, got {}",
                p.speed_m_s
            )));
        }
        positive("lift_curve_slope_per_rad", p.lift_curve_slope_per_rad)?;
        let sources = usize::from(p.uniform.is_some())
            + usize::from(!p.strip.is_empty())
            + usize::from(p.modal_file.is_some());
        if sources != 1 {
            return Err(ModuleError::new(format!(
                "params: give exactly one of modal_file, [[strip]] entries and [uniform] (got {sources})"
            )));
        }
        let geoms: Vec<StripGeometry> = match (&p.uniform, &p.modal_file) {
            (None, Some(f)) => {
                let path = dir.join(f);
                let data = elastic::ModalData::load(&path)
                    .map_err(|e| ModuleError::new(format!("params.modal_file: {e}")))?;
                if data.strips.is_empty() {
                    return Err(ModuleError::new(format!(
                        "params.modal_file: {} has no [[strip]] entries",
                        path.display()
                    )));
                }
                data.strips
                    .iter()
                    .map(|s| StripGeometry {
                        y_m: s.span_station_m,
                        semichord_m: s.semichord_m(),
                        a: s.a(),
                        width_m: s.width_m,
                    })
                    .collect()
            }
            (None, None) => p.strip.clone(),
            (Some(u), _) => {
                positive("uniform.span_m", u.span_m)?;
                if u.count == 0 || u.count > MAX_STRIPS {
                    return Err(ModuleError::new(format!(
                        "params.uniform.count must be in 1..={MAX_STRIPS}, got {}",
                        u.count
                    )));
                }
                let w = u.span_m / u.count as f64;
                (0..u.count)
                    .map(|i| StripGeometry {
                        y_m: u.root_y_m + (i as f64 + 0.5) * w,
                        semichord_m: u.semichord_m,
                        a: u.a,
                        width_m: w,
                    })
                    .collect()
            }
        };
        let mut sections = Vec::with_capacity(geoms.len());
        for (i, g) in geoms.iter().enumerate() {
            positive(&format!("strip[{i}].semichord_m"), g.semichord_m)?;
            positive(&format!("strip[{i}].width_m"), g.width_m)?;
            if !(g.a.is_finite() && (-1.0..=1.0).contains(&g.a)) {
                return Err(ModuleError::new(format!(
                    "params.strip[{i}].a (reference axis aft of mid-chord, semichords) must lie in [-1, 1], got {}",
                    g.a
                )));
            }
            if !g.y_m.is_finite() {
                return Err(ModuleError::new(format!(
                    "params.strip[{i}].y_m must be finite"
                )));
            }
            sections.push(Section {
                b_m: g.semichord_m,
                a: g.a,
                width_m: g.width_m,
                cla_per_rad: p.lift_curve_slope_per_rad,
            });
        }
        if let Some(s) = &p.tip_store {
            if s.strip >= sections.len() {
                return Err(ModuleError::new(format!(
                    "params.tip_store.strip = {} but there are {} strips (indices from 0)",
                    s.strip,
                    sections.len()
                )));
            }
            positive("tip_store.reference_area_m2", s.reference_area_m2)?;
            if !(s.normal_force_slope_per_rad.is_finite() && s.arm_ahead_m.is_finite()) {
                return Err(ModuleError::new("params.tip_store: values must be finite"));
            }
        }
        Ok(Self {
            model: p.model,
            rho: p.rho_kg_m3,
            u: p.speed_m_s,
            stations_m: geoms.iter().map(|g| g.y_m).collect(),
            sections,
            store: p.tip_store,
        })
    }

    pub fn sections(&self) -> &[Section] {
        &self.sections
    }

    pub fn stations_m(&self) -> &[f64] {
        &self.stations_m
    }

    pub fn model(&self) -> AeroModel {
        self.model
    }

    pub fn rho_kg_m3(&self) -> f64 {
        self.rho
    }

    pub fn speed_m_s(&self) -> f64 {
        self.u
    }

    pub fn tip_store(&self) -> Option<TipStore> {
        self.store
    }

    /// Strip `i`'s motion (after [`check_motion`]).
    fn motion_at(m: &StripMotion, i: usize) -> Motion {
        Motion {
            h_m: m.plunge_m[i],
            h_rate_m_s: m.plunge_rate_m_s[i],
            theta_rad: m.twist_rad[i],
            theta_rate_rad_s: m.twist_rate_rad_s[i],
        }
    }

    /// The loads for a given motion and lag states (`z`: two per strip for the Jones
    /// model, in strip order; empty otherwise).
    pub fn loads(
        &self,
        plunge_m: &[f64],
        plunge_rate_m_s: &[f64],
        twist_rad: &[f64],
        twist_rate_rad_s: &[f64],
        z: &[f64],
    ) -> Result<StripLoads, ModuleError> {
        let motion = StripMotion {
            plunge_m: plunge_m.to_vec(),
            plunge_rate_m_s: plunge_rate_m_s.to_vec(),
            twist_rad: twist_rad.to_vec(),
            twist_rate_rad_s: twist_rate_rad_s.to_vec(),
        };
        self.loads_of(&motion, z)
    }

    fn loads_of(&self, motion: &StripMotion, z: &[f64]) -> Result<StripLoads, ModuleError> {
        let mut out = StripLoads {
            lift_n: Vec::new(),
            moment_n_m: Vec::new(),
            lift_per_plunge_accel_kg: Vec::new(),
            lift_per_twist_accel_kg_m: Vec::new(),
            moment_per_plunge_accel_kg_m: Vec::new(),
            moment_per_twist_accel_kg_m2: Vec::new(),
        };
        self.loads_into(motion, z, &mut out)?;
        Ok(out)
    }

    /// [`StripAero::loads_of`] into `out` (its vectors reused).
    fn loads_into(
        &self,
        motion: &StripMotion,
        z: &[f64],
        out: &mut StripLoads,
    ) -> Result<(), ModuleError> {
        let n = self.sections.len();
        check_motion(motion, n, "this module")?;
        let nl = self.model.lag_states();
        if z.len() != nl * n {
            return Err(ModuleError::new(format!(
                "{} lag states given, {} expected",
                z.len(),
                nl * n
            )));
        }
        for v in [
            &mut out.lift_n,
            &mut out.moment_n_m,
            &mut out.lift_per_plunge_accel_kg,
            &mut out.lift_per_twist_accel_kg_m,
            &mut out.moment_per_plunge_accel_kg_m,
            &mut out.moment_per_twist_accel_kg_m2,
        ] {
            v.clear();
            v.reserve(n);
        }
        for (i, s) in self.sections.iter().enumerate() {
            let m = &Self::motion_at(motion, i);
            let l = theory::loads(self.model, s, self.rho, self.u, m, &z[nl * i..nl * (i + 1)]);
            let (mut lift, mut moment) = (l.lift_n, l.moment_n_m);
            if let Some(st) = self.store.as_ref().filter(|st| st.strip == i) {
                let (nf, nm) = st.loads(self.rho, self.u, m);
                lift += nf;
                moment += nm;
            }
            out.lift_n.push(lift);
            out.moment_n_m.push(moment);
            out.lift_per_plunge_accel_kg.push(l.lift_per_h_accel_kg);
            out.lift_per_twist_accel_kg_m
                .push(l.lift_per_theta_accel_kg_m);
            out.moment_per_plunge_accel_kg_m
                .push(l.moment_per_h_accel_kg_m);
            out.moment_per_twist_accel_kg_m2
                .push(l.moment_per_theta_accel_kg_m2);
        }
        Ok(())
    }
}

impl Module for StripAero {
    fn inputs(&self) -> Vec<InputSpec> {
        vec![InputSpec::new("motion", PayloadKind::StripMotion)]
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        vec![OutputSpec::new("loads", PayloadKind::StripLoads, &[0])]
    }
    fn state_names(&self) -> Vec<String> {
        let nl = self.model.lag_states();
        (0..self.sections.len())
            .flat_map(|i| (0..nl).map(move |j| format!("strip{i}_lag{}_m", j + 1)))
            .collect()
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0; self.model.lag_states() * self.sections.len()]
    }
    fn output(
        &self,
        _: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let motion = u.get_as::<StripMotion>(0)?;
        Ok(self.loads_of(motion, x)?.into())
    }
    fn output_into(
        &self,
        _: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
    ) -> Result<(), ModuleError> {
        let motion = u.get_as::<StripMotion>(0)?;
        match out {
            Payload::StripLoads(l) => self.loads_into(motion, x, l),
            _ => {
                *out = self.loads_of(motion, x)?.into();
                Ok(())
            }
        }
    }
    fn derivatives(
        &self,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        let nl = self.model.lag_states();
        if nl == 0 {
            return Ok(());
        }
        let motion = u.get_as::<StripMotion>(0)?;
        check_motion(motion, self.sections.len(), "this module")?;
        for (i, s) in self.sections.iter().enumerate() {
            theory::lag_rates(
                self.model,
                s,
                self.u,
                &Self::motion_at(motion, i),
                &x[nl * i..nl * (i + 1)],
                &mut dx[nl * i..nl * (i + 1)],
            );
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use msgs::PayloadType;

    fn params(text: &str) -> StripParams {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn bad_params_are_named() {
        let base = "model = \"jones\"\nrho_kg_m3 = 1.2\nspeed_m_s = 10.0\n";
        let e = StripAero::new(params(base)).unwrap_err();
        assert!(e.0.contains("exactly one of"), "{e}");
        let e = StripAero::new(params(&format!(
            "{base}modal_file = \"/nonexistent/modes.toml\"\n"
        )))
        .unwrap_err();
        assert!(
            e.0.contains("params.modal_file") && e.0.contains("/nonexistent/modes.toml"),
            "{e}"
        );
        let e = StripAero::new(params(&format!(
            "{base}[[strip]]\ny_m = 0\nsemichord_m = -1\na = 0\nwidth_m = 1\n"
        )))
        .unwrap_err();
        assert!(e.0.contains("strip[0].semichord_m"), "{e}");
        let e = StripAero::new(params(&format!(
            "{base}[uniform]\nspan_m = 2\ncount = 4\nsemichord_m = 1\na = 0\n[tip_store]\nstrip = 4\nnormal_force_slope_per_rad = 1\nreference_area_m2 = 1\n"
        )))
        .unwrap_err();
        assert!(e.0.contains("tip_store.strip"), "{e}");
        assert!(toml::from_str::<StripParams>(&format!("{base}speed = 3\n")).is_err());
    }

    #[test]
    fn strips_from_the_modal_file() {
        // configs/modal/typical_section.toml: chord 2 m, leading edge at 0, elastic
        // axis at 0.8 m: b = 1 m, a = 0.8/1 - 1 = -0.2 (exact in binary to 1e-15).
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios");
        let p = params("model = \"jones\"\nrho_kg_m3 = 1.2\nspeed_m_s = 10.0\nmodal_file = \"../modal/typical_section.toml\"\n");
        let m = StripAero::with_dir(p, &dir).unwrap();
        assert_eq!(m.sections().len(), 1);
        assert!((m.sections()[0].b_m - 1.0).abs() < 1e-15);
        assert!((m.sections()[0].a - -0.2).abs() < 1e-15);
        assert!((m.sections()[0].width_m - 1.0).abs() < 1e-15);
    }

    #[test]
    fn uniform_strips_tile_the_span() {
        let m = StripAero::new(params(
            "model = \"jones\"\nrho_kg_m3 = 1.2\nspeed_m_s = 10.0\n[uniform]\nspan_m = 6.0\ncount = 3\nsemichord_m = 1\na = -0.3\n",
        ))
        .unwrap();
        assert_eq!(m.stations_m(), &[1.0, 3.0, 5.0]);
        assert_eq!(m.state_names().len(), 6);
        assert_eq!(m.state_names()[3], "strip1_lag2_m");
    }

    #[test]
    fn tip_store_adds_its_normal_force() {
        // N = q S CN_alpha alpha with alpha = theta - h'/U (quasi-steady, exact), moment
        // N * arm about the reference axis.
        let p = "model = \"steady\"\nrho_kg_m3 = 1.0\nspeed_m_s = 20.0\n[[strip]]\ny_m = 0\nsemichord_m = 0.5\na = 0\nwidth_m = 1\n";
        let clean = StripAero::new(params(p)).unwrap();
        let with = StripAero::new(params(&format!(
            "{p}[tip_store]\nstrip = 0\nnormal_force_slope_per_rad = 3.0\nreference_area_m2 = 0.1\narm_ahead_m = 0.2\n"
        )))
        .unwrap();
        let (a, b) = (
            clean.loads(&[0.0], &[1.0], &[0.05], &[0.0], &[]).unwrap(),
            with.loads(&[0.0], &[1.0], &[0.05], &[0.0], &[]).unwrap(),
        );
        let nf = 0.5 * 400.0 * 0.1 * 3.0 * (0.05 - 1.0 / 20.0);
        assert!((b.lift_n[0] - a.lift_n[0] - nf).abs() < 1e-12);
        let nf2 = 0.5 * 400.0 * 0.1 * 3.0 * 0.05;
        let c = with.loads(&[0.0], &[0.0], &[0.05], &[0.0], &[]).unwrap();
        let d = clean.loads(&[0.0], &[0.0], &[0.05], &[0.0], &[]).unwrap();
        assert!((c.lift_n[0] - d.lift_n[0] - nf2).abs() < 1e-12);
        assert!((c.moment_n_m[0] - d.moment_n_m[0] - 0.2 * nf2).abs() < 1e-12);
    }

    #[test]
    fn indicial_lift_follows_wagner_through_the_rk4_stages() {
        // A step in twist at t = 0, held: the circulatory lift of the Jones model is
        // cla rho U b (U theta) phi(s), s = U t / b, with the lag states integrated by
        // the lockstep's RK4. Reference: typical_section.toml [functions.wagner_jones_phi],
        // 5 digits: 2e-4 relative (README). ds = 0.1 semichords per step.
        use lockstep::{Participant, Progress};
        let m = StripAero::new(params(
            "model = \"jones\"\nrho_kg_m3 = 1.2\nspeed_m_s = 10.0\n[[strip]]\ny_m = 0\nsemichord_m = 1.0\na = -0.2\nwidth_m = 1\n",
        ))
        .unwrap();
        let mut p = Participant::new("aero", Box::new(m), 0.0, 0.01, 1000).unwrap();
        let motion = StripMotion {
            plunge_m: vec![0.0],
            plunge_rate_m_s: vec![0.0],
            twist_rad: vec![0.01],
            twist_rate_rad_s: vec![0.0],
        };
        let mut out = Vec::new();
        let mut lift = Vec::new();
        loop {
            let (step, stage) = p.position();
            if p.missing_inputs() == [0] {
                p.deliver(0, step, stage, motion.clone().into()).unwrap();
            }
            let done = p.advance(&mut out).unwrap() == Progress::Finished;
            for o in out.drain(..) {
                if o.stage == 1 {
                    lift.push(StripLoads::from_payload(&o.payload).unwrap().lift_n[0]);
                }
            }
            if done {
                break;
            }
        }
        assert_eq!(lift.len(), 1001);
        let steady = 2.0 * PI * 1.2 * 10.0 * 1.0 * (10.0 * 0.01);
        for (s, phi) in [
            (0.0, 0.5),
            (1.0, 0.59417),
            (2.0, 0.6655),
            (5.0, 0.79383),
            (10.0, 0.87864),
            (20.0, 0.93275),
            (50.0, 0.98304),
            (100.0, 0.99826),
        ] {
            let k = (s * 10.0f64).round() as usize;
            assert!(
                (lift[k] / steady - phi).abs() < 2e-4 * phi,
                "s = {s}: {}",
                lift[k] / steady
            );
        }
    }

    #[test]
    fn wrong_strip_count_in_motion_is_an_error() {
        let m = StripAero::new(params(
            "model = \"quasi_steady\"\nrho_kg_m3 = 1.2\nspeed_m_s = 10.0\n[uniform]\nspan_m = 6.0\ncount = 3\nsemichord_m = 1\na = -0.3\n",
        ))
        .unwrap();
        let e = m
            .loads(&[0.0; 2], &[0.0; 3], &[0.0; 3], &[0.0; 3], &[])
            .unwrap_err();
        assert!(e.0.contains("plunge_m has 2 strips"), "{e}");
    }
}
