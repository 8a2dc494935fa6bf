//! Strip aerodynamics of the wings of a flying aircraft: the `wing` module of the
//! aerodynamics node.
//!
//! Each strip's angle of attack is made of the rigid aircraft's motion at the strip (the
//! angle of attack of the c.g. about a reference, roll rate times span, pitch rate times
//! the arm, yaw rate in the local airspeed), the elastic twist and plunge rate of the
//! elastic node's `StripMotion`, and the control-surface deflections; the loads are the
//! thin-airfoil loads of [`crate::theory`] (quasi-steady Theodorsen, or unsteady with
//! R.T. Jones's indicial lag states, integrated in the lockstep's RK4 stages).
//!
//! Two outputs:
//! - `loads` (`StripLoads`) go to the elastic node, which projects them on its modes
//!   (G = Phi^T P, the paper's Eq. 26): they carry the whole local angle of attack, so
//!   the flaperons and the rigid roll rate excite the modes.
//! - `increment` (`AeroLoads`) goes to the rigid body as an increment of its force and
//!   moment about the c.g. (body axes). With `increment = "elastic"` (the default) it is
//!   the part of the strip loads that the rigid aircraft's tables do not hold: the loads
//!   of the elastic motion alone (their own lag states, since the model is linear) plus
//!   the tip stores' own normal force, so that a rigid-only run and an elastic run share
//!   one aerodynamic model (the tables) and differ only by the structure's effect. With
//!   `increment = "total"` it is the whole strip load (an aircraft whose wing
//!   aerodynamics are the strips alone).
//!
//! Assumptions (stated because they matter): incompressible thin-airfoil sections with a
//! given lift-curve slope (use a 3-D corrected slope for a low-aspect-ratio wing); the
//! loads are of the angle of attack about `alpha_ref_rad`, the 1-g flight shape being the
//! reference (jig) shape, so a trimmed aircraft starts undeformed; the rigid body's pitch
//! rate enters as the strips' pitch rate (Theodorsen's theta-dot terms) and its angle of
//! attack as their pitch angle; the apparent-mass terms of the rigid body's accelerations
//! are left out (they are of the order of the wing's air mass against the aircraft's);
//! the increment leaves out the elastic apparent mass (it reaches the structure exactly,
//! through the `StripLoads` coefficients); flap loads are quasi-steady thin-airfoil
//! (Anderson, Fundamentals of Aerodynamics, sec. 4.11), their circulatory lift lagged with
//! the rest in the Jones model; the geometry is that of the undeformed wing (mean axes).
//!
//! ```toml
//! [[node]]
//! name = "wing"
//! discipline = "aero"
//! module = "wing"
//! inputs = { state = "rigid/state", controls = "fcs/surfaces", motion = "modes/strips" }
//! [node.params]
//! model = "jones"                         # or "quasi_steady"
//! lift_curve_slope_per_rad = 3.36         # 3-D slope of an aspect-ratio-3 wing
//! beam_file = "../beams/f16_wing_tip_missile.toml"   # the elastic node's strips
//! cg_structural_m = [8.143, 0.0, 0.0]     # the c.g. in the structural frame (x aft, y right, z up)
//! alpha_ref_rad = 0.035
//! [[node.params.surface]]
//! name = "flaperon"
//! control = "aileron"
//! y_inner_m = 1.372
//! y_outer_m = 3.05
//! hinge_chord_fraction = 0.81
//! right_per_rad = 1.0                     # trailing edge down per rad of aileron
//! left_per_rad = -1.0
//! [node.params.tip_store]
//! y_m = 4.788
//! normal_force_slope_per_rad = 10.0
//! reference_area_m2 = 0.0127
//! arm_ahead_m = 0.70
//! ```

use crate::theory::{self, AeroModel, Motion, Section};
use crate::{positive, two_pi};
use atmos::Atmosphere;
use lockstep::scenario::params;
use lockstep::{Ctx, InputSpec, Inputs, Module, ModuleError, NodeConfig, OutputSpec};
use msgs::{
    AeroLoads, ControlInputs, Payload, PayloadKind, RigidBodyState, StripLoads, StripMotion,
};
use serde::Deserialize;
use std::cell::RefCell;
use std::f64::consts::PI;
use std::path::Path;

fn yes() -> bool {
    true
}
fn one() -> f64 {
    1.0
}

/// What the `increment` output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Increment {
    /// The loads of the elastic motion and of the stores (the tables hold the rest).
    #[default]
    Elastic,
    /// The whole strip loads.
    Total,
}

/// Which field of `ControlInputs` drives a surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    Aileron,
    Elevator,
    Rudder,
}

impl Control {
    fn of(self, c: &ControlInputs) -> f64 {
        match self {
            Control::Aileron => c.aileron_rad,
            Control::Elevator => c.elevator_rad,
            Control::Rudder => c.rudder_rad,
        }
    }
}

/// A trailing-edge control surface over a span range, on both wings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Surface {
    pub name: String,
    pub control: Control,
    /// Span range of the right wing's surface, m (the left one is its mirror image).
    pub y_inner_m: f64,
    pub y_outer_m: f64,
    /// Hinge line aft of the leading edge, fraction of the local chord.
    pub hinge_chord_fraction: f64,
    /// Deflection, trailing edge down, of the right / left surface per rad of the control.
    #[serde(default = "one")]
    pub right_per_rad: f64,
    #[serde(default = "one")]
    pub left_per_rad: f64,
}

/// A store's own aerodynamic normal force (quasi-steady), on both wing tips.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WingStore {
    /// Span station of the store, m (it acts on the strip nearest to it on each side).
    pub y_m: f64,
    pub normal_force_slope_per_rad: f64,
    pub reference_area_m2: f64,
    /// Its centre of pressure ahead of the strip's reference axis, m.
    #[serde(default)]
    pub arm_ahead_m: f64,
}

/// `[node.params]` of a `wing` node.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WingParams {
    pub model: AeroModel,
    #[serde(default = "two_pi")]
    pub lift_curve_slope_per_rad: f64,
    /// The strips of the elastic node's beam file or modal file (one of the two; relative
    /// to the scenario's folder).
    pub beam_file: Option<String>,
    pub modal_file: Option<String>,
    /// The aircraft's c.g. in the structural frame (x aft, y right, z up), m.
    pub cg_structural_m: [f64; 3],
    #[serde(default)]
    pub atmosphere: Atmosphere,
    /// Angle of attack of the reference (1-g) shape, rad.
    #[serde(default)]
    pub alpha_ref_rad: f64,
    /// Take the elastic node's strip motion on input `motion` (false: a rigid wing).
    #[serde(default = "yes")]
    pub elastic: bool,
    #[serde(default)]
    pub increment: Increment,
    #[serde(default, rename = "surface")]
    pub surfaces: Vec<Surface>,
    pub tip_store: Option<WingStore>,
}

/// One strip of the aircraft's wing.
#[derive(Debug, Clone, PartialEq)]
struct WingStrip {
    section: Section,
    /// Reference-axis point relative to the c.g., body axes (x fwd, y right, z down), m.
    r_body_m: [f64; 3],
    /// Effective pitch angle (thin-airfoil circulatory lift) per rad of each control.
    flap_alpha_per_control: [f64; 3],
    /// Quarter-chord moment coefficient per rad of each control (nose up).
    flap_cm_per_control: [f64; 3],
    store: bool,
}

/// What one strip sees at a stage.
#[derive(Debug, Clone, Copy)]
struct StripInput {
    /// Local airspeed, m/s.
    u_m_s: f64,
    /// The rigid body's motion and the controls, as strip motion.
    rigid: Motion,
    elastic: Motion,
    /// Quarter-chord moment coefficient of the flaps (per unit dynamic pressure and c^2).
    flap_cm: f64,
    /// The flaps' effective angle of attack (included in `rigid.theta_rad`), rad.
    flap_alpha_rad: f64,
}

/// How far beyond the outermost strip a tip store may lie, as a fraction of the
/// strips' outer edge |y|.
pub const STORE_BEYOND_TIP: f64 = 0.1;

/// The `wing` module.
#[derive(Debug, Clone)]
pub struct Wing {
    model: AeroModel,
    atmosphere: Atmosphere,
    alpha_ref: f64,
    elastic: bool,
    increment: Increment,
    strips: Vec<WingStrip>,
    store: Option<WingStore>,
    work: RefCell<WingWork>,
}

/// Buffers reused from one evaluation to the next (a module is evaluated by one thread
/// at a time), and the increment of the last evaluation of the loads with the bits of
/// everything that evaluation read: both outputs come from one evaluation of the
/// strips, and the second output is that evaluation's only when it is at the same
/// inputs and states, bit for bit.
#[derive(Debug, Clone, Default)]
struct WingWork {
    motions: Vec<StripInput>,
    /// The loads of an increment evaluated on its own.
    loads: Option<StripLoads>,
    key: Vec<u64>,
    probe: Vec<u64>,
    increment: Option<AeroLoads>,
}

/// The bits of everything [`Wing::evaluate`] reads: the fields of the state and of the
/// controls it uses, the strip motion and the lag states.
fn key_into(
    key: &mut Vec<u64>,
    s: &RigidBodyState,
    c: &ControlInputs,
    m: Option<&StripMotion>,
    x: &[f64],
) {
    key.clear();
    key.extend(
        [
            s.h_m,
            s.v_m_s,
            s.alpha_rad,
            s.beta_rad,
            s.p_rad_s,
            s.q_rad_s,
            s.r_rad_s,
            c.aileron_rad,
            c.elevator_rad,
            c.rudder_rad,
        ]
        .map(f64::to_bits),
    );
    match m {
        Some(m) => {
            for v in [
                &m.plunge_m,
                &m.plunge_rate_m_s,
                &m.twist_rad,
                &m.twist_rate_rad_s,
            ] {
                key.push(v.len() as u64);
                key.extend(v.iter().map(|v| v.to_bits()));
            }
        }
        None => key.push(u64::MAX),
    }
    key.extend(x.iter().map(|v| v.to_bits()));
}

fn empty_loads() -> StripLoads {
    StripLoads {
        lift_n: Vec::new(),
        moment_n_m: Vec::new(),
        lift_per_plunge_accel_kg: Vec::new(),
        lift_per_twist_accel_kg_m: Vec::new(),
        moment_per_plunge_accel_kg_m: Vec::new(),
        moment_per_twist_accel_kg_m2: Vec::new(),
    }
}

fn finite(name: &str, v: f64) -> Result<(), ModuleError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ModuleError::new(format!(
            "params.{name} must be finite, got {v}"
        )))
    }
}

/// Thin-airfoil flap: lift of a deflection `delta` equals that of an angle
/// `(pi - th + sin th)/pi * delta`, and c_m,c/4 = -sin th (1 - cos th)/2 * delta, with
/// cos th = 1 - 2 x_h/c for a hinge x_h/c aft of the leading edge.
/// Anderson, Fundamentals of Aerodynamics, sec. 4.11 (eqs. for a plain flap).
pub fn flap_effectiveness(hinge_chord_fraction: f64) -> (f64, f64) {
    let th = (1.0 - 2.0 * hinge_chord_fraction).acos();
    (
        (PI - th + th.sin()) / PI,
        -0.5 * th.sin() * (1.0 - th.cos()),
    )
}

/// Span overlap of [a, b] and [c, d].
fn overlap(a: f64, b: f64, c: f64, d: f64) -> f64 {
    (b.min(d) - a.max(c)).max(0.0)
}

impl Wing {
    pub fn from_node(node: &NodeConfig, dir: &Path) -> Result<Self, ModuleError> {
        Self::new(params(node)?, dir)
    }

    pub fn new(p: WingParams, dir: &Path) -> Result<Self, ModuleError> {
        if p.model == AeroModel::Steady {
            return Err(ModuleError::new(
                "params.model = \"steady\" keeps no rates (no roll damping): use \"quasi_steady\" or \"jones\" for a flying aircraft",
            ));
        }
        positive("lift_curve_slope_per_rad", p.lift_curve_slope_per_rad)?;
        finite("alpha_ref_rad", p.alpha_ref_rad)?;
        for (k, v) in p.cg_structural_m.iter().enumerate() {
            finite(&format!("cg_structural_m[{k}]"), *v)?;
        }
        let strips = match (&p.beam_file, &p.modal_file) {
            (Some(f), None) => elastic::BeamModel::load(&dir.join(f))
                .map_err(|e| ModuleError::new(format!("params.beam_file: {e}")))?
                .strip_list(),
            (None, Some(f)) => {
                elastic::ModalData::load(&dir.join(f))
                    .map_err(|e| ModuleError::new(format!("params.modal_file: {e}")))?
                    .strips
            }
            _ => return Err(ModuleError::new(
                "params: give exactly one of beam_file and modal_file (the elastic node's strips)",
            )),
        };
        if strips.is_empty() {
            return Err(ModuleError::new(
                "params: the beam or modal file has no strips",
            ));
        }
        for (k, s) in p.surfaces.iter().enumerate() {
            let n = format!("surface[{k}] ('{}')", s.name);
            if !(s.hinge_chord_fraction.is_finite()
                && s.hinge_chord_fraction > 0.0
                && s.hinge_chord_fraction < 1.0)
            {
                return Err(ModuleError::new(format!(
                    "params.{n}.hinge_chord_fraction must lie in (0, 1), got {}",
                    s.hinge_chord_fraction
                )));
            }
            if !(s.y_inner_m.is_finite()
                && s.y_outer_m.is_finite()
                && s.y_inner_m >= 0.0
                && s.y_outer_m > s.y_inner_m)
            {
                return Err(ModuleError::new(format!(
                    "params.{n}: need 0 <= y_inner_m < y_outer_m (right wing), got {} .. {}",
                    s.y_inner_m, s.y_outer_m
                )));
            }
            finite(&format!("{n}.right_per_rad"), s.right_per_rad)?;
            finite(&format!("{n}.left_per_rad"), s.left_per_rad)?;
        }
        let cg = p.cg_structural_m;
        let mut out = Vec::with_capacity(strips.len());
        for (i, s) in strips.iter().enumerate() {
            let (b, a) = (s.semichord_m(), s.a());
            if !(b.is_finite() && b > 0.0 && s.width_m > 0.0 && (-1.0..=1.0).contains(&a)) {
                return Err(ModuleError::new(format!(
                    "strip {i} ('{}'): needs a chord, a leading edge and a width (chord {} m, width {} m, a = {a})",
                    s.name, s.chord_m, s.width_m
                )));
            }
            let y = s.span_station_m;
            let (lo, hi) = (y.abs() - 0.5 * s.width_m, y.abs() + 0.5 * s.width_m);
            let mut fa = [0.0; 3];
            let mut fm = [0.0; 3];
            for sf in &p.surfaces {
                let share = overlap(lo, hi, sf.y_inner_m, sf.y_outer_m) / s.width_m;
                let side = if y >= 0.0 {
                    sf.right_per_rad
                } else {
                    sf.left_per_rad
                };
                let (ea, cm) = flap_effectiveness(sf.hinge_chord_fraction);
                fa[sf.control as usize] += share * side * ea;
                fm[sf.control as usize] += share * side * cm;
            }
            out.push(WingStrip {
                section: Section {
                    b_m: b,
                    a,
                    width_m: s.width_m,
                    cla_per_rad: p.lift_curve_slope_per_rad,
                },
                r_body_m: [-(s.reference_axis_x_m - cg[0]), y - cg[1], -(s.z_m - cg[2])],
                flap_alpha_per_control: fa,
                flap_cm_per_control: fm,
                store: false,
            });
        }
        if let Some(st) = &p.tip_store {
            positive("tip_store.reference_area_m2", st.reference_area_m2)?;
            finite(
                "tip_store.normal_force_slope_per_rad",
                st.normal_force_slope_per_rad,
            )?;
            finite("tip_store.arm_ahead_m", st.arm_ahead_m)?;
            finite("tip_store.y_m", st.y_m)?;
            for side in [1.0, -1.0] {
                let target = side * st.y_m.abs();
                let nearest = strips
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.span_station_m * side > 0.0)
                    .min_by(|(_, a), (_, b)| {
                        (a.span_station_m - target)
                            .abs()
                            .total_cmp(&(b.span_station_m - target).abs())
                    })
                    .map(|(i, _)| i);
                if let Some(i) = nearest {
                    // A tip store sits on the wing or just outboard of its tip (on a
                    // launcher: 0.216 m beyond the F-16's last strip, 5 % of its
                    // semi-span); farther out is a mistake, not a store at the tip.
                    let (inner, outer) = strips
                        .iter()
                        .filter(|s| s.span_station_m * side > 0.0)
                        .fold((f64::INFINITY, 0.0f64), |(a, b), s| {
                            let y = s.span_station_m.abs();
                            (a.min(y - 0.5 * s.width_m), b.max(y + 0.5 * s.width_m))
                        });
                    let y = st.y_m.abs();
                    if y < inner * (1.0 - 1e-9) || y > outer * (1.0 + STORE_BEYOND_TIP) {
                        return Err(ModuleError::new(format!(
                            "params.tip_store.y_m: {} m is outside the span: the strips cover |y| = {inner} .. {outer} m, and a tip store may lie at most {} % of that beyond the tip",
                            st.y_m,
                            STORE_BEYOND_TIP * 100.0
                        )));
                    }
                    out[i].store = true;
                }
            }
        }
        Ok(Self {
            model: p.model,
            atmosphere: p.atmosphere,
            alpha_ref: p.alpha_ref_rad,
            elastic: p.elastic,
            increment: p.increment,
            strips: out,
            store: p.tip_store,
            work: RefCell::new(WingWork::default()),
        })
    }

    pub fn strip_count(&self) -> usize {
        self.strips.len()
    }

    /// Lag state sets: one for the total motion, one more for the elastic motion alone
    /// when the increment is the elastic part.
    fn lag_sets(&self) -> usize {
        if self.elastic && self.increment == Increment::Elastic {
            2
        } else {
            1
        }
    }

    /// What each strip sees: local airspeed, rigid and control motion, elastic motion.
    fn motions(
        &self,
        s: &RigidBodyState,
        c: &ControlInputs,
        m: Option<&StripMotion>,
        out: &mut Vec<StripInput>,
    ) -> Result<(), ModuleError> {
        let n = self.strips.len();
        if let Some(m) = m {
            crate::check_motion(m, n, "the wing")?;
        }
        let order = [Control::Aileron, Control::Elevator, Control::Rudder];
        out.clear();
        out.extend(self.strips.iter().enumerate().map(|(i, w)| {
            let [x, y, z] = w.r_body_m;
            // Relative airspeed at the strip: u + q z - r y of the body's motion.
            let u = s.v_m_s + s.q_rad_s * z - s.r_rad_s * y;
            let mut flap = 0.0;
            let mut cm = 0.0;
            for (k, control) in order.iter().enumerate() {
                let d = control.of(c);
                flap += w.flap_alpha_per_control[k] * d;
                cm += w.flap_cm_per_control[k] * d;
            }
            let rigid = Motion {
                h_m: 0.0,
                // The strip's upward velocity from the body's rates: -(p y - q x).
                h_rate_m_s: -(s.p_rad_s * y - s.q_rad_s * x),
                theta_rad: s.alpha_rad - self.alpha_ref + flap,
                theta_rate_rad_s: s.q_rad_s,
            };
            let el = m
                .map(|m| Motion {
                    h_m: m.plunge_m[i],
                    h_rate_m_s: m.plunge_rate_m_s[i],
                    theta_rad: m.twist_rad[i],
                    theta_rate_rad_s: m.twist_rate_rad_s[i],
                })
                .unwrap_or_default();
            StripInput {
                u_m_s: u.max(0.0),
                rigid,
                elastic: el,
                flap_cm: cm,
                flap_alpha_rad: flap,
            }
        }));
        Ok(())
    }

    fn inputs_of<'a>(
        &self,
        u: &'a Inputs<'_>,
    ) -> Result<
        (
            &'a RigidBodyState,
            &'a ControlInputs,
            Option<&'a StripMotion>,
        ),
        ModuleError,
    > {
        let s = u.get_as::<RigidBodyState>(0)?;
        let c = u.get_as::<ControlInputs>(1)?;
        let m = if self.elastic {
            Some(u.get_as::<StripMotion>(2)?)
        } else {
            None
        };
        Ok((s, c, m))
    }

    /// The strip loads (to the elastic node) and the increment (to the rigid body).
    pub fn evaluate(
        &self,
        s: &RigidBodyState,
        c: &ControlInputs,
        m: Option<&StripMotion>,
        x: &[f64],
    ) -> Result<(StripLoads, AeroLoads), ModuleError> {
        let mut loads = empty_loads();
        let inc = self.evaluate_into(s, c, m, x, &mut Vec::new(), &mut loads)?;
        Ok((loads, inc))
    }

    /// [`Wing::evaluate`] into `out` (its vectors reused), with the strips' motions in
    /// `ms` (left for the lag rates).
    fn evaluate_into(
        &self,
        s: &RigidBodyState,
        c: &ControlInputs,
        m: Option<&StripMotion>,
        x: &[f64],
        ms: &mut Vec<StripInput>,
        out: &mut StripLoads,
    ) -> Result<AeroLoads, ModuleError> {
        let n = self.strips.len();
        let nl = self.model.lag_states();
        if x.len() != nl * n * self.lag_sets() {
            return Err(ModuleError::new(format!(
                "{} lag states given, {} expected",
                x.len(),
                nl * n * self.lag_sets()
            )));
        }
        let air = self.atmosphere.at(s.h_m);
        let rho = air.density_kg_m3;
        self.motions(s, c, m, ms)?;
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
        let mut force = [0.0; 3];
        let mut moment = [0.0; 3];
        for (i, (w, m)) in self.strips.iter().zip(ms.iter()).enumerate() {
            let (ui, rigid, el, cm) = (&m.u_m_s, &m.rigid, &m.elastic, &m.flap_cm);
            let total = add(rigid, el);
            let zt = &x[nl * i..nl * (i + 1)];
            let l = theory::loads(self.model, &w.section, rho, *ui, &total, zt);
            let chord = 2.0 * w.section.b_m;
            let q = 0.5 * rho * ui * ui;
            let flap_m = q * chord * chord * cm * w.section.width_m;
            let (mut lift, mut mom) = (l.lift_n, l.moment_n_m + flap_m);
            let mut inc = match self.increment {
                Increment::Total => (lift, mom),
                Increment::Elastic if self.elastic => {
                    let ze = &x[nl * (n + i)..nl * (n + i + 1)];
                    let le = theory::loads(self.model, &w.section, rho, *ui, el, ze);
                    (le.lift_n, le.moment_n_m)
                }
                Increment::Elastic => (0.0, 0.0),
            };
            if let (true, Some(st)) = (w.store, &self.store) {
                let (nf, nm) = theory::store_loads(
                    rho,
                    *ui,
                    st.normal_force_slope_per_rad,
                    st.reference_area_m2,
                    st.arm_ahead_m,
                    // The store's own angle of attack: the flaps' effective angle is the
                    // wing section's, not the store's.
                    &Motion {
                        theta_rad: total.theta_rad - m.flap_alpha_rad,
                        ..total
                    },
                );
                lift += nf;
                mom += nm;
                inc.0 += nf;
                inc.1 += nm;
            }
            out.lift_n.push(lift);
            out.moment_n_m.push(mom);
            out.lift_per_plunge_accel_kg.push(l.lift_per_h_accel_kg);
            out.lift_per_twist_accel_kg_m
                .push(l.lift_per_theta_accel_kg_m);
            out.moment_per_plunge_accel_kg_m
                .push(l.moment_per_h_accel_kg_m);
            out.moment_per_twist_accel_kg_m2
                .push(l.moment_per_theta_accel_kg_m2);
            // Lift up is -z in body axes; the strip's moment (nose up) is about body +y.
            let f = [0.0, 0.0, -inc.0];
            let r = w.r_body_m;
            force[2] += f[2];
            moment[0] += r[1] * f[2] - r[2] * f[1];
            moment[1] += r[2] * f[0] - r[0] * f[2] + inc.1;
            moment[2] += r[0] * f[1] - r[1] * f[0];
        }
        let increment = AeroLoads {
            force_body_n: force,
            moment_body_n_m: moment,
            force_per_alpha_dot_n_s: [0.0; 3],
            moment_per_alpha_dot_n_m_s: [0.0; 3],
            wind_body_m_s: [0.0; 3],
            airspeed_m_s: s.v_m_s,
            alpha_air_rad: s.alpha_rad,
            beta_air_rad: s.beta_rad,
            mach: s.v_m_s / air.speed_of_sound_m_s,
            qbar_pa: 0.5 * rho * s.v_m_s * s.v_m_s,
        };
        Ok(increment)
    }

    /// The lag states' derivatives from the strips' motions `ms`.
    fn lag_rates(&self, ms: &[StripInput], x: &[f64], dx: &mut [f64]) {
        let nl = self.model.lag_states();
        if nl == 0 {
            return;
        }
        let n = self.strips.len();
        for (i, (w, si)) in self.strips.iter().zip(ms).enumerate() {
            let (ui, el) = (si.u_m_s, &si.elastic);
            let total = add(&si.rigid, el);
            let r = nl * i..nl * (i + 1);
            theory::lag_rates(
                self.model,
                &w.section,
                ui,
                &total,
                &x[r.clone()],
                &mut dx[r],
            );
            if self.lag_sets() == 2 {
                let r = nl * (n + i)..nl * (n + i + 1);
                theory::lag_rates(self.model, &w.section, ui, el, &x[r.clone()], &mut dx[r]);
            }
        }
    }

    /// Runs `f` with the module's buffers (or fresh ones, should they be in use).
    fn with_work<R>(&self, f: impl FnOnce(&mut WingWork) -> R) -> R {
        match self.work.try_borrow_mut() {
            Ok(mut w) => f(&mut w),
            Err(_) => f(&mut WingWork::default()),
        }
    }

    /// Output `port` into `out`: the loads (port 0, and the increment kept with the
    /// bits it came from) or the increment (port 1: the kept one when the inputs and
    /// the states are those it came from, else evaluated again).
    fn output_in(
        &self,
        w: &mut WingWork,
        port: usize,
        x: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
    ) -> Result<(), ModuleError> {
        let (s, c, m) = self.inputs_of(u)?;
        if port == 0 {
            w.increment = None;
            if !matches!(out, Payload::StripLoads(_)) {
                *out = empty_loads().into();
            }
            let Payload::StripLoads(loads) = out else {
                return Err(ModuleError::new("the loads' buffer is not StripLoads"));
            };
            let inc = self.evaluate_into(s, c, m, x, &mut w.motions, loads)?;
            key_into(&mut w.key, s, c, m, x);
            w.increment = Some(inc);
            return Ok(());
        }
        key_into(&mut w.probe, s, c, m, x);
        let inc = match w.increment {
            Some(inc) if w.probe == w.key => inc,
            _ => {
                w.increment = None;
                let loads = w.loads.get_or_insert_with(empty_loads);
                let inc = self.evaluate_into(s, c, m, x, &mut w.motions, loads)?;
                std::mem::swap(&mut w.key, &mut w.probe);
                w.increment = Some(inc);
                inc
            }
        };
        *out = inc.into();
        Ok(())
    }
}

fn add(a: &Motion, b: &Motion) -> Motion {
    Motion {
        h_m: a.h_m + b.h_m,
        h_rate_m_s: a.h_rate_m_s + b.h_rate_m_s,
        theta_rad: a.theta_rad + b.theta_rad,
        theta_rate_rad_s: a.theta_rate_rad_s + b.theta_rate_rad_s,
    }
}

impl Module for Wing {
    fn inputs(&self) -> Vec<InputSpec> {
        let mut v = vec![
            InputSpec::new("state", PayloadKind::RigidBodyState),
            InputSpec::new("controls", PayloadKind::ControlInputs),
        ];
        if self.elastic {
            v.push(InputSpec::new("motion", PayloadKind::StripMotion));
        }
        v
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        let ft: &[usize] = if self.elastic { &[0, 1, 2] } else { &[0, 1] };
        vec![
            OutputSpec::new("loads", PayloadKind::StripLoads, ft),
            OutputSpec::new("increment", PayloadKind::AeroLoads, ft),
        ]
    }
    fn state_names(&self) -> Vec<String> {
        let nl = self.model.lag_states();
        let n = self.strips.len();
        (0..self.lag_sets())
            .flat_map(|set| {
                let tag = if set == 0 { "" } else { "_elastic" };
                (0..n).flat_map(move |i| {
                    (0..nl).map(move |j| format!("strip{i}{tag}_lag{}_m", j + 1))
                })
            })
            .collect()
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0; self.model.lag_states() * self.strips.len() * self.lag_sets()]
    }
    fn output(
        &self,
        port: usize,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let mut y = Payload::Force1D(msgs::Force1D { force_n: 0.0 });
        self.output_into(port, ctx, x, z, u, &mut y)?;
        Ok(y)
    }
    fn output_into(
        &self,
        port: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
    ) -> Result<(), ModuleError> {
        self.with_work(|w| self.output_in(w, port, x, u, out))
    }
    /// The loads with the lag rates: one evaluation of the strips' motions for both.
    fn output_and_derivatives_into(
        &self,
        port: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
        dx: &mut [f64],
    ) -> Result<bool, ModuleError> {
        self.with_work(|w| {
            self.output_in(w, port, x, u, out)?;
            if port != 0 {
                return Ok(false);
            }
            self.lag_rates(&w.motions, x, dx);
            Ok(true)
        })
    }
    fn derivatives(
        &self,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        if self.model.lag_states() == 0 {
            return Ok(());
        }
        let (s, c, m) = self.inputs_of(u)?;
        self.with_work(|w| {
            self.motions(s, c, m, &mut w.motions)?;
            self.lag_rates(&w.motions, x, dx);
            Ok(())
        })
    }
}
