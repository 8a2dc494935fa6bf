//! Foxglove-native channels derived from the recorded payloads, so that a recording
//! opens in Foxglove with a 3D view and a log without plugins or converters.
//!
//! | topic                  | schema                    | what                                       |
//! |------------------------|---------------------------|--------------------------------------------|
//! | `/foxglove/transforms` | `foxglove.FrameTransform` | `world` -> `ned` (fixed), `ned` -> `body` and `world` -> `horizon` at every recorded step |
//! | `/foxglove/scene`      | `foxglove.SceneUpdate`    | the aircraft in `body`, the flight path in `ned` |
//! | `/foxglove/log`        | `foxglove.Log`            | run start, nodes joining and finishing, trim controls, non-finite values, divergence, end, errors |
//!
//! Frames: `world` is east-north-up (Foxglove's grid is z up), `ned` the simulation's
//! north-east-down frame (the rotation world -> ned is 180 deg about (1,1,0)/sqrt 2),
//! `body` the aircraft's forward-right-down axes at the c.g. The `ned` -> `body`
//! rotation is the `body_from_ned` quaternion of [`msgs::RigidBodyState`] itself: its
//! direction-cosine matrix maps NED components to body components, so as a Hamilton
//! quaternion it is the orientation of the body axes in NED, which is what
//! `FrameTransform.rotation` holds. `horizon` follows the aircraft upright: origin at
//! the c.g., z up, x along the heading (forward-left-up, no pitch or roll), the frame
//! a viewer follows so that the scene is drawn the right way up. Its heading is the
//! twist of the attitude about the vertical (swing-twist decomposition:
//! `2 atan2(q_z, q_w)` of `body_from_ned`), which is the Euler yaw in wings-level
//! flight and, unlike the Euler yaw, does not jump by 180 deg at the top of a loop.
//!
//! The aircraft is drawn from [`AircraftGeometry`]: the dimensions the scenario's
//! configuration files hold (wing strips of the elastic node's modal or beam file, or
//! the aero file's reference span and chord; see [`crate::geometry`] for every part
//! and the `[visual]` table), in the `body` frame. The control surfaces are deflected
//! by the recorded `ControlInputs`; with a recorded `StripMotion` of one value per
//! panel, each wing panel is moved by its plunge and twisted about its reference axis
//! by its twist, both times the deformation scale (`[visual] deform_scale`, else
//! [`FoxgloveOptions::deform_scale`], 10 by default; written into the entity's
//! metadata as `deform_scale`). Everything here is a function of the configuration and
//! of the recorded payloads in step order, so the derived messages are as
//! deterministic as the raw ones.
//!
//! The log's events: run start (with the nodes that joined, in scenario order, for a
//! distributed run), trim controls, non-finite values, an early stop on divergence
//! (the identified mode), and the end (complete, diverged, or aborted with the reason).
//! All are stamped in simulation time (see `docs/foxglove.md` for why no wall-clock
//! event is recorded).

use serde_json::{json, Value};

/// The official Foxglove JSON schemas (`@foxglove/schemas` 2.1.0 on npm, exported
/// verbatim), written into the recording as the channels' `jsonschema` schemas.
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("../foxglove/FrameTransform.json");
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../foxglove/SceneUpdate.json");
pub const LOG_SCHEMA: &str = include_str!("../foxglove/Log.json");

/// Topics of the derived channels.
pub const TRANSFORMS_TOPIC: &str = "/foxglove/transforms";
pub const SCENE_TOPIC: &str = "/foxglove/scene";
pub const LOG_TOPIC: &str = "/foxglove/log";

/// The frames of the transforms: east-north-up, north-east-down, the body axes, and
/// the upright frame that follows the aircraft (what a viewer should follow).
pub const FRAMES: [&str; 4] = ["world", "ned", "body", HORIZON_FRAME];
/// The upright (z up), heading-aligned frame at the c.g.: see the module docs.
pub const HORIZON_FRAME: &str = "horizon";

/// The `world` (east-north-up) -> `horizon` transform of a c.g. at `pos_ned_m` with
/// attitude `q` (`body_from_ned`, [w, x, y, z]): translation (east, north, up) and a
/// rotation about up by 90 deg - heading.
pub fn horizon_transform(pos_ned_m: [f64; 3], q: [f64; 4]) -> ([f64; 3], [f64; 4]) {
    let heading = 2.0 * q[3].atan2(q[0]);
    let a = std::f64::consts::FRAC_PI_2 - heading;
    let (s, c) = (0.5 * a).sin_cos();
    (
        [pos_ned_m[1], pos_ned_m[0], -pos_ned_m[2]],
        [c, 0.0, 0.0, s],
    )
}

pub use crate::geometry::AircraftGeometry;

/// What the derived channels draw.
#[derive(Debug, Clone, PartialEq)]
pub struct FoxgloveOptions {
    /// The aircraft drawn; `None`: taken from the scenario's configuration files
    /// ([`AircraftGeometry::from_scenario`]) by the recorder, or
    /// [`AircraftGeometry::fallback`] where there is no scenario.
    pub geometry: Option<AircraftGeometry>,
    /// Elastic displacements and twists are drawn this many times their size (unless
    /// the geometry's `[visual] deform_scale` says otherwise).
    pub deform_scale: f64,
    /// Simulated time between scene updates, s (the transforms go out every step).
    pub scene_period_s: f64,
    /// Most points kept in the flight-path line (older points thinned evenly).
    pub path_points: usize,
}

impl Default for FoxgloveOptions {
    fn default() -> Self {
        Self {
            geometry: None,
            deform_scale: 10.0,
            scene_period_s: 0.1,
            path_points: 500,
        }
    }
}

/// Which derived channel a message goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derived {
    Transform,
    Scene,
    Log,
}

/// A recorded channel as the deriver sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    pub topic: String,
    pub kind: msgs::PayloadKind,
    pub module: String,
}

/// Turns the recorded payloads of each step into Foxglove messages.
#[derive(Debug)]
pub struct Deriver {
    opt: FoxgloveOptions,
    geometry: AircraftGeometry,
    deform_scale: f64,
    /// Log events waiting for the next step or the end (see [`Deriver::event`]).
    events: Vec<(u8, String)>,
    sources: Vec<Source>,
    pose: Option<usize>,
    strips: Option<usize>,
    elastic: Option<usize>,
    controls: Option<usize>,
    scene_every: u64,
    path: Vec<[f64; 3]>,
    path_stride: u64,
    path_count: u64,
    nonfinite_reported: Vec<bool>,
    start_text: String,
    last_t_ns: u64,
    started: bool,
}

/// Foxglove's `time` from ns.
fn stamp(t_ns: u64) -> Value {
    json!({ "sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000 })
}

fn v3(x: f64, y: f64, z: f64) -> Value {
    json!({ "x": x, "y": y, "z": z })
}

fn quat(w: f64, x: f64, y: f64, z: f64) -> Value {
    json!({ "x": x, "y": y, "z": z, "w": w })
}

/// Rotation by `a` about body axis `axis` (0 x, 1 y, 2 z).
fn about(axis: usize, a: f64) -> Value {
    let (s, c) = (0.5 * a).sin_cos();
    let mut v = [0.0; 3];
    v[axis] = s;
    quat(c, v[0], v[1], v[2])
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn pose(p: [f64; 3], q: Value) -> Value {
    json!({ "position": v3(p[0], p[1], p[2]), "orientation": q })
}

fn cube(p: [f64; 3], q: Value, size: [f64; 3], c: Value) -> Value {
    json!({ "pose": pose(p, q), "size": v3(size[0], size[1], size[2]), "color": c })
}

/// A cylinder along body x (Foxglove's cylinder axis is its local z).
fn cylinder_x(p: [f64; 3], length: f64, diameter: f64, c: Value) -> Value {
    json!({
        "pose": pose(p, about(1, std::f64::consts::FRAC_PI_2)),
        "size": v3(diameter, diameter, length),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": c,
    })
}

impl Deriver {
    /// A deriver for a run whose recorded channels are `sources` (in channel order);
    /// `start_text` is the run-start log line.
    pub fn new(opt: FoxgloveOptions, sources: Vec<Source>, dt_s: f64, start_text: String) -> Self {
        use msgs::PayloadKind as K;
        let find = |k: K| sources.iter().position(|s| s.kind == k);
        let scene_every = if dt_s > 0.0 {
            ((opt.scene_period_s / dt_s).round() as u64).max(1)
        } else {
            1
        };
        let geometry = opt
            .geometry
            .clone()
            .unwrap_or_else(AircraftGeometry::fallback);
        let deform_scale = geometry.deform_scale.unwrap_or(opt.deform_scale);
        Self {
            geometry,
            deform_scale,
            events: Vec::new(),
            pose: find(K::RigidBodyState),
            strips: find(K::StripMotion),
            elastic: find(K::ElasticMotion),
            controls: find(K::ControlInputs),
            nonfinite_reported: vec![false; sources.len()],
            sources,
            opt,
            scene_every,
            path: Vec::new(),
            path_stride: 1,
            path_count: 0,
            start_text,
            last_t_ns: 0,
            started: false,
        }
    }

    /// Whether the run has anything to draw (a rigid body or elastic motion); without
    /// one only the log is derived.
    pub fn has_scene(&self) -> bool {
        self.pose.is_some() || self.strips.is_some() || self.elastic.is_some()
    }

    fn log(&self, t_ns: u64, level: u8, message: String) -> (Derived, Value) {
        (
            Derived::Log,
            json!({
                "timestamp": stamp(t_ns),
                "level": level,
                "message": message,
                "name": "asesim.recorder",
                "file": "",
                "line": 0,
            }),
        )
    }

    /// The derived messages of the step-boundary values `slot` (JSON per recorded
    /// channel, `None` where missing) of step `step` at `t_ns`.
    pub fn step(&mut self, step: u64, t_ns: u64, slot: &[Option<&[u8]>]) -> Vec<(Derived, Value)> {
        let mut out = Vec::new();
        self.last_t_ns = t_ns;
        let parse = |i: Option<usize>| -> Option<Value> {
            let data = slot.get(i?)?.as_ref()?;
            serde_json::from_slice(data).ok()
        };
        if !self.started {
            self.started = true;
            out.push(self.log(t_ns, 2, self.start_text.clone()));
            for (i, s) in self.sources.iter().enumerate() {
                if s.kind == msgs::PayloadKind::ControlInputs && s.module.contains("trim") {
                    if let Some(v) = parse(Some(i)) {
                        out.push(self.log(t_ns, 2, format!("trim controls {}: {v}", s.topic)));
                    }
                }
            }
        }
        for (level, text) in std::mem::take(&mut self.events) {
            out.push(self.log(t_ns, level, text));
        }
        for (i, data) in slot.iter().enumerate() {
            let Some(data) = data else { continue };
            if self.nonfinite_reported[i] {
                continue;
            }
            // serde_json writes a non-finite float as null.
            if data.windows(4).any(|w| w == b"null") {
                self.nonfinite_reported[i] = true;
                out.push(self.log(
                    t_ns,
                    4,
                    format!(
                        "{}: non-finite value at step {step} (t = {} s)",
                        self.sources[i].topic,
                        t_ns as f64 * 1e-9
                    ),
                ));
            }
        }
        if !self.has_scene() {
            return out;
        }
        let state = parse(self.pose);
        let num = |v: &Value, k: &str, i: usize| v[k][i].as_f64().unwrap_or(0.0);
        let (pos, q) = match &state {
            Some(s) => (
                [
                    num(s, "position_ned_m", 0),
                    num(s, "position_ned_m", 1),
                    num(s, "position_ned_m", 2),
                ],
                [
                    s["body_from_ned"][0].as_f64().unwrap_or(1.0),
                    num(s, "body_from_ned", 1),
                    num(s, "body_from_ned", 2),
                    num(s, "body_from_ned", 3),
                ],
            ),
            None => ([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
        };
        let h = std::f64::consts::FRAC_1_SQRT_2;
        out.push((
            Derived::Transform,
            json!({
                "timestamp": stamp(t_ns),
                "parent_frame_id": "world",
                "child_frame_id": "ned",
                "translation": v3(0.0, 0.0, 0.0),
                "rotation": quat(0.0, h, h, 0.0),
            }),
        ));
        out.push((
            Derived::Transform,
            json!({
                "timestamp": stamp(t_ns),
                "parent_frame_id": "ned",
                "child_frame_id": "body",
                "translation": v3(pos[0], pos[1], pos[2]),
                "rotation": quat(q[0], q[1], q[2], q[3]),
            }),
        ));
        let (t, r) = horizon_transform(pos, q);
        out.push((
            Derived::Transform,
            json!({
                "timestamp": stamp(t_ns),
                "parent_frame_id": "world",
                "child_frame_id": HORIZON_FRAME,
                "translation": v3(t[0], t[1], t[2]),
                "rotation": quat(r[0], r[1], r[2], r[3]),
            }),
        ));
        if state.is_some() {
            // Keep every path_stride-th point; when full, drop every other one and
            // double the stride, so the line covers the whole flight in bounded size.
            if self.path_count % self.path_stride == 0 {
                self.path.push(pos);
                if self.path.len() > self.opt.path_points.max(2) {
                    self.path = self.path.iter().step_by(2).copied().collect();
                    self.path_stride *= 2;
                }
            }
            self.path_count += 1;
        }
        if step % self.scene_every == 0 {
            let controls = parse(self.controls);
            let deformation = self.deformation(slot);
            out.push((
                Derived::Scene,
                self.scene(t_ns, pos, controls.as_ref(), &deformation),
            ));
        }
        out
    }

    /// Plunge (up, m) and twist (nose up, rad) of each wing panel, from the recorded
    /// `StripMotion` when it has one value per panel (else the wing is drawn rigid).
    fn deformation(&self, slot: &[Option<&[u8]>]) -> Vec<(f64, f64)> {
        let get = |i: Option<usize>| -> Option<Value> {
            serde_json::from_slice(slot.get(i?)?.as_ref()?).ok()
        };
        let Some(s) = get(self.strips) else {
            return Vec::new();
        };
        let f = |k: &str| -> Vec<f64> {
            s[k].as_array()
                .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(0.0)).collect())
                .unwrap_or_default()
        };
        let (h, t) = (f("plunge_m"), f("twist_rad"));
        if h.len() != self.geometry.panels.len() || t.len() != h.len() {
            return Vec::new();
        }
        h.into_iter().zip(t).collect()
    }

    fn scene(
        &self,
        t_ns: u64,
        pos: [f64; 3],
        controls: Option<&Value>,
        deform: &[(f64, f64)],
    ) -> Value {
        let g = &self.geometry;
        let k = self.deform_scale;
        let ctl = |k: &str| controls.and_then(|c| c[k].as_f64()).unwrap_or(0.0);
        let (elevator, aileron, rudder) =
            (ctl("elevator_rad"), ctl("aileron_rad"), ctl("rudder_rad"));
        let grey = color(0.6, 0.63, 0.68, 1.0);
        let surface = color(0.95, 0.55, 0.1, 1.0);
        let wing_c = color(0.3, 0.5, 0.85, 1.0);
        let mut cubes = Vec::new();
        let thickness = 0.02 * g.span_m().max(1.0);
        let sides: &[f64] = if g.mirror { &[1.0, -1.0] } else { &[1.0] };
        // Each panel at its recorded plunge (up = -z body) and twist (nose up = +about
        // y, about the panel's reference axis), scaled; mirrored panels move the same
        // way (opposite for an antisymmetric set).
        let semi = g
            .panels
            .iter()
            .map(|p| p.y_m.abs() + 0.5 * p.width_m)
            .fold(0.0, f64::max);
        // Whether the wing has a left half (mirrored, or panels of its own there).
        let both = g.mirror || g.panels.iter().any(|p| p.y_m < 0.0);
        let mut tip_z = [0.0, 0.0];
        for (i, p) in g.panels.iter().enumerate() {
            let (plunge, twist) = deform.get(i).copied().unwrap_or((0.0, 0.0));
            for &side in sides {
                let sign = if side < 0.0 && g.antisymmetric {
                    -1.0
                } else {
                    1.0
                };
                let a = sign * k * twist;
                let z = p.z_m - sign * k * plunge;
                let d = p.leading_edge_x_m - 0.5 * p.chord_m - p.reference_x_m;
                cubes.push(cube(
                    [p.reference_x_m + d * a.cos(), side * p.y_m, z - d * a.sin()],
                    about(1, a),
                    [p.chord_m, p.width_m, thickness],
                    wing_c.clone(),
                ));
                if (p.y_m.abs() + 0.5 * p.width_m - semi).abs() < 1e-9 {
                    tip_z[usize::from(side * p.y_m < 0.0)] = z;
                }
            }
        }
        // Ailerons on the outer span fraction of the trailing edge of the tip panel's
        // chord: positive aileron is right trailing edge down (a negative rolling
        // moment), the left one opposite.
        let (y_in, y_out) = match (g.aileron.y_inner_m, g.aileron.y_outer_m) {
            (Some(a), Some(b)) => (a, b),
            _ => ((1.0 - g.aileron.span_fraction) * semi, semi),
        };
        // The panel at the aileron's mid-span gives its chord line.
        let mid = 0.5 * (y_in + y_out);
        let at = g
            .panels
            .iter()
            .filter(|p| p.y_m >= 0.0)
            .min_by(|a, b| (a.y_m - mid).abs().total_cmp(&(b.y_m - mid).abs()));
        if let Some(tip) = at {
            let ail_len = y_out - y_in;
            let ail_chord = g.aileron.chord_fraction * tip.chord_m;
            // Drawn when something moves them (a ControlInputs channel) or a node
            // configures them; a bare wing has none.
            let configured = self.controls.is_some() || g.aileron.y_inner_m.is_some();
            if ail_len > 0.0 && ail_chord > 0.0 && configured {
                // A wing drawn panel by panel on both sides has its left aileron too.
                let sides: &[f64] = if both { &[1.0, -1.0] } else { &[1.0] };
                for &side in sides {
                    cubes.push(cube(
                        [
                            tip.leading_edge_x_m - tip.chord_m + 0.5 * ail_chord,
                            side * mid,
                            tip.z_m + thickness,
                        ],
                        about(1, side * aileron),
                        [ail_chord, ail_len, 0.5 * thickness],
                        surface.clone(),
                    ));
                }
            }
        }
        let fus_d = g.fuselage.as_ref().map_or(0.0, |f| f.diameter_m);
        // All-moving horizontal tail: trailing edge down positive = nose up about y.
        if let Some(h) = &g.horizontal_tail {
            cubes.push(cube(
                [h.x_m, 0.0, 0.0],
                about(1, elevator),
                [h.chord_m, h.span_m, 0.7 * thickness],
                surface.clone(),
            ));
        }
        // Fin above the fuselage (up = -z), rudder behind it: trailing edge left
        // positive = leading edge right = positive about z.
        if let Some(v) = &g.vertical_tail {
            let zc = -0.5 * v.height_m - 0.4 * fus_d;
            cubes.push(cube(
                [v.x_m, 0.0, zc],
                about(2, 0.0),
                [v.chord_m, 0.7 * thickness, v.height_m],
                grey.clone(),
            ));
            cubes.push(cube(
                [v.x_m - 0.65 * v.chord_m, 0.0, zc],
                about(2, rudder),
                [0.3 * v.chord_m, 0.5 * thickness, 0.8 * v.height_m],
                surface,
            ));
        }
        let mut cylinders = Vec::new();
        if let Some(f) = &g.fuselage {
            cylinders.push(cylinder_x(
                [f.nose_x_m - 0.5 * f.length_m, 0.0, 0.0],
                f.length_m,
                f.diameter_m,
                grey,
            ));
        }
        if let (Some(st), Some(tip)) = (&g.tip_store, g.tip_panel()) {
            let n = if both { 2 } else { 1 };
            for (j, side) in [1.0, -1.0].into_iter().enumerate().take(n) {
                cylinders.push(cylinder_x(
                    [
                        tip.leading_edge_x_m - 0.5 * tip.chord_m,
                        side * semi,
                        tip_z[j],
                    ],
                    st.length_m,
                    st.diameter_m,
                    color(0.9, 0.9, 0.9, 1.0),
                ));
            }
        }
        let zero = json!({ "sec": 0, "nsec": 0 });
        let aircraft = json!({
            "timestamp": stamp(t_ns),
            "frame_id": "body",
            "id": "aircraft",
            "lifetime": zero,
            "frame_locked": true,
            "metadata": [
                { "key": "deform_scale", "value": format!("{}", self.deform_scale) },
                { "key": "elastic_panels", "value": deform.len().to_string() },
                { "key": "geometry", "value": g.source.clone() },
            ],
            "arrows": [], "cubes": cubes, "spheres": [], "cylinders": cylinders,
            "lines": [], "triangles": [], "texts": [], "models": [],
        });
        let mut points: Vec<Value> = self.path.iter().map(|p| v3(p[0], p[1], p[2])).collect();
        if self.path.last() != Some(&pos) && self.pose.is_some() {
            points.push(v3(pos[0], pos[1], pos[2]));
        }
        let mut entities = vec![aircraft];
        if self.pose.is_some() {
            entities.push(json!({
                "timestamp": stamp(t_ns),
                "frame_id": "ned",
                "id": "flight_path",
                "lifetime": zero,
                "frame_locked": false,
                "metadata": [],
                "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "lines": [{
                    "type": 0,
                    "pose": pose([0.0; 3], quat(1.0, 0.0, 0.0, 0.0)),
                    "thickness": 2.0,
                    "scale_invariant": true,
                    "points": points,
                    "color": color(0.1, 0.8, 0.3, 1.0),
                    "colors": [],
                    "indices": [],
                }],
                "triangles": [], "texts": [], "models": [],
            }));
        }
        json!({ "deletions": [], "entities": entities })
    }

    /// A log event (level as foxglove.Log: 1 debug, 2 info, 3 warning, 4 error, 5
    /// fatal), written with the next step's derived messages, or at the end. Events
    /// must be raised at points that are the same on every run of one configuration
    /// (before the first step, at a step, at the end) to keep the file deterministic.
    pub fn event(&mut self, level: u8, text: String) {
        self.events.push((level, text));
    }

    /// Time of the last step seen, ns.
    pub fn last_time_ns(&self) -> u64 {
        self.last_t_ns
    }

    /// The run-end log message.
    pub fn finish(&mut self, ending: &crate::Ending, complete_steps: u64) -> Vec<(Derived, Value)> {
        let t = self.last_t_ns;
        let mut out: Vec<_> = std::mem::take(&mut self.events)
            .into_iter()
            .map(|(level, text)| self.log(t, level, text))
            .collect();
        out.push(match ending {
            crate::Ending::Complete => {
                self.log(t, 2, format!("run complete: {complete_steps} steps"))
            }
            crate::Ending::Diverged(r) => self.log(
                t,
                3,
                format!("run stopped early, diverged, after {complete_steps} complete steps: {r}"),
            ),
            crate::Ending::Aborted(r) => self.log(
                t,
                4,
                format!("run aborted after {complete_steps} complete steps: {r}"),
            ),
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::horizon_transform;

    /// body_from_ned of the 3-2-1 Euler angles (Stevens & Lewis, "Aircraft Control
    /// and Simulation", 2nd ed., eq. 1.3-33): q = q_psi * q_theta * q_phi.
    fn q_euler(psi: f64, theta: f64, phi: f64) -> [f64; 4] {
        let (sp, cp) = (0.5 * psi).sin_cos();
        let (st, ct) = (0.5 * theta).sin_cos();
        let (sf, cf) = (0.5 * phi).sin_cos();
        [
            cp * ct * cf + sp * st * sf,
            cp * ct * sf - sp * st * cf,
            cp * st * cf + sp * ct * sf,
            sp * ct * cf - cp * st * sf,
        ]
    }

    /// The horizon's x axis in world (east, north, up).
    fn x_axis(q: [f64; 4]) -> [f64; 3] {
        let a = 2.0 * q[3].atan2(q[0]);
        [a.cos(), a.sin(), 0.0]
    }

    #[test]
    fn horizon_follows_position_and_heading_only() {
        let d = |x: f64| x.to_radians();
        // Heading 30 deg (north towards east), banked 40 deg: x points at azimuth 30.
        let (t, r) = horizon_transform([100.0, -20.0, -3000.0], q_euler(d(30.0), 0.0, d(40.0)));
        assert_eq!(t, [-20.0, 100.0, 3000.0]);
        let x = x_axis(r);
        assert!((x[0] - d(30.0).sin()).abs() < 1e-12 && (x[1] - d(30.0).cos()).abs() < 1e-12);
        // Over the top of a loop (pitch 120 deg, i.e. Euler yaw 210 and roll 180): the
        // heading is still 30 deg. Tolerance: rounding of the trigonometry.
        let (_, r) = horizon_transform([0.0; 3], q_euler(d(30.0), d(120.0), 0.0));
        let x = x_axis(r);
        assert!((x[0] - d(30.0).sin()).abs() < 1e-12, "{x:?}");
        assert!((x[1] - d(30.0).cos()).abs() < 1e-12, "{x:?}");
    }
}
