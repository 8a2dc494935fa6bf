//! Foxglove-native channels derived from the recorded payloads, so that a recording
//! opens in Foxglove with a 3D view and a log without plugins or converters.
//!
//! | topic                  | schema                    | what                                       |
//! |------------------------|---------------------------|--------------------------------------------|
//! | `/foxglove/transforms` | `foxglove.FrameTransform` | `world` -> `ned` (fixed) and `ned` -> `body` at every recorded step |
//! | `/foxglove/scene`      | `foxglove.SceneUpdate`    | the aircraft in `body`, the flight path in `ned` |
//! | `/foxglove/log`        | `foxglove.Log`            | run start and end, trim controls, non-finite values, errors |
//!
//! Frames: `world` is east-north-up (Foxglove's grid is z up), `ned` the simulation's
//! north-east-down frame (the rotation world -> ned is 180 deg about (1,1,0)/sqrt 2),
//! `body` the aircraft's forward-right-down axes at the c.g. The `ned` -> `body`
//! rotation is the `body_from_ned` quaternion of [`msgs::RigidBodyState`] itself: its
//! direction-cosine matrix maps NED components to body components, so as a Hamilton
//! quaternion it is the orientation of the body axes in NED, which is what
//! `FrameTransform.rotation` holds.
//!
//! The aircraft is drawn from [`AircraftGeometry`] (F-16 proportions by default) with
//! the control surfaces deflected by the recorded `ControlInputs` and, if the run has
//! elastic motion (`StripMotion`, else `ElasticMotion`), the wing cut into spanwise
//! segments moved by the recorded plunge and twist times
//! [`FoxgloveOptions::deform_scale`]. The structural points are taken as evenly spaced
//! from root to tip of the right wing and mirrored on the left (the messages carry no
//! coordinates). Everything here is a function of the recorded payloads in step
//! order, so the derived messages are as deterministic as the raw ones.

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

/// Outline dimensions of the drawn aircraft, body axes, m.
#[derive(Debug, Clone, PartialEq)]
pub struct AircraftGeometry {
    pub fuselage_length_m: f64,
    pub fuselage_diameter_m: f64,
    /// Wing span and mean chord; the wing's centre is `wing_x_m` ahead of the c.g.
    pub span_m: f64,
    pub chord_m: f64,
    pub wing_x_m: f64,
    pub tail_x_m: f64,
    pub htail_span_m: f64,
    pub htail_chord_m: f64,
    pub vtail_height_m: f64,
    pub vtail_chord_m: f64,
    /// Tip stores (missiles), one per tip; zero length for none.
    pub tip_store_length_m: f64,
    pub tip_store_diameter_m: f64,
}

impl Default for AircraftGeometry {
    /// F-16 proportions: span 30 ft (9.144 m) and mean chord 11.32 ft (3.45 m) from
    /// Stevens & Lewis; length 15.0 m; AIM-9 tip missiles (3.0 m, 0.127 m).
    fn default() -> Self {
        Self {
            fuselage_length_m: 15.0,
            fuselage_diameter_m: 1.2,
            span_m: 9.144,
            chord_m: 3.45,
            wing_x_m: -0.5,
            tail_x_m: -6.0,
            htail_span_m: 5.6,
            htail_chord_m: 1.8,
            vtail_height_m: 2.6,
            vtail_chord_m: 2.5,
            tip_store_length_m: 3.0,
            tip_store_diameter_m: 0.127,
        }
    }
}

/// What the derived channels draw.
#[derive(Debug, Clone, PartialEq)]
pub struct FoxgloveOptions {
    pub geometry: AircraftGeometry,
    /// Elastic displacements and twists are drawn this many times their size.
    pub deform_scale: f64,
    /// Simulated time between scene updates, s (the transforms go out every step).
    pub scene_period_s: f64,
    /// Most points kept in the flight-path line (older points thinned evenly).
    pub path_points: usize,
}

impl Default for FoxgloveOptions {
    fn default() -> Self {
        Self {
            geometry: AircraftGeometry::default(),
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
        Self {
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

    /// Plunge (up, m) and twist (nose up, rad) along the right wing, root to tip.
    fn deformation(&self, slot: &[Option<&[u8]>]) -> Vec<(f64, f64)> {
        let get = |i: Option<usize>| -> Option<Value> {
            serde_json::from_slice(slot.get(i?)?.as_ref()?).ok()
        };
        if let Some(s) = get(self.strips) {
            let f = |k: &str| -> Vec<f64> {
                s[k].as_array()
                    .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(0.0)).collect())
                    .unwrap_or_default()
            };
            let (h, t) = (f("plunge_m"), f("twist_rad"));
            return h
                .iter()
                .zip(t.iter().chain(std::iter::repeat(&0.0)))
                .map(|(a, b)| (*a, *b))
                .collect();
        }
        if let Some(e) = get(self.elastic) {
            let pts = |k: &str, i: usize| -> Vec<f64> {
                e[k].as_array()
                    .map(|a| a.iter().map(|p| p[i].as_f64().unwrap_or(0.0)).collect())
                    .unwrap_or_default()
            };
            let (z, ry) = (pts("displacement_m", 2), pts("rotation_rad", 1));
            return z
                .iter()
                .zip(ry.iter().chain(std::iter::repeat(&0.0)))
                .map(|(a, b)| (*a, *b))
                .collect();
        }
        Vec::new()
    }

    fn scene(
        &self,
        t_ns: u64,
        pos: [f64; 3],
        controls: Option<&Value>,
        deform: &[(f64, f64)],
    ) -> Value {
        let g = &self.opt.geometry;
        let ctl = |k: &str| controls.and_then(|c| c[k].as_f64()).unwrap_or(0.0);
        let (elevator, aileron, rudder) =
            (ctl("elevator_rad"), ctl("aileron_rad"), ctl("rudder_rad"));
        let grey = color(0.6, 0.63, 0.68, 1.0);
        let surface = color(0.95, 0.55, 0.1, 1.0);
        let wing_c = color(0.3, 0.5, 0.85, 1.0);
        let mut cubes = Vec::new();
        let semi = 0.5 * g.span_m;
        let thickness = 0.12;
        if deform.is_empty() {
            cubes.push(cube(
                [g.wing_x_m, 0.0, 0.0],
                about(0, 0.0),
                [g.chord_m, g.span_m, thickness],
                wing_c.clone(),
            ));
        } else {
            // Spanwise segments at the recorded plunge (up = -z body) and twist (nose up
            // = +about y), scaled; the left wing mirrors the right.
            let n = deform.len();
            let w = semi / n as f64;
            for (k, &(plunge, twist)) in deform.iter().enumerate() {
                let y = (k as f64 + 0.5) * w;
                let z = -self.opt.deform_scale * plunge;
                let a = self.opt.deform_scale * twist;
                for side in [1.0, -1.0] {
                    cubes.push(cube(
                        [g.wing_x_m, side * y, z],
                        about(1, a),
                        [g.chord_m, w, thickness],
                        wing_c.clone(),
                    ));
                }
            }
        }
        // Ailerons at the outer 40 % of the trailing edge: positive aileron is right
        // trailing edge down (a negative rolling moment), the left one opposite.
        let ail_len = 0.4 * semi;
        for side in [1.0, -1.0] {
            cubes.push(cube(
                [
                    g.wing_x_m - 0.6 * g.chord_m,
                    side * (semi - 0.5 * ail_len),
                    0.0,
                ],
                about(1, side * aileron),
                [0.25 * g.chord_m, ail_len, 0.06],
                surface.clone(),
            ));
        }
        // All-moving horizontal tail: trailing edge down positive = nose up about y.
        cubes.push(cube(
            [g.tail_x_m, 0.0, 0.0],
            about(1, elevator),
            [g.htail_chord_m, g.htail_span_m, 0.08],
            surface.clone(),
        ));
        // Fin above the fuselage (up = -z), rudder behind it: trailing edge left
        // positive = leading edge right = positive about z.
        cubes.push(cube(
            [
                g.tail_x_m + 0.3,
                0.0,
                -0.5 * g.vtail_height_m - 0.4 * g.fuselage_diameter_m,
            ],
            about(2, 0.0),
            [g.vtail_chord_m, 0.08, g.vtail_height_m],
            grey.clone(),
        ));
        cubes.push(cube(
            [
                g.tail_x_m - 0.6 * g.vtail_chord_m,
                0.0,
                -0.5 * g.vtail_height_m - 0.4 * g.fuselage_diameter_m,
            ],
            about(2, rudder),
            [0.3 * g.vtail_chord_m, 0.06, 0.8 * g.vtail_height_m],
            surface,
        ));
        let mut cylinders = vec![cylinder_x(
            [0.0, 0.0, 0.0],
            g.fuselage_length_m,
            g.fuselage_diameter_m,
            grey,
        )];
        if g.tip_store_length_m > 0.0 {
            let tip = deform
                .last()
                .map(|d| -self.opt.deform_scale * d.0)
                .unwrap_or(0.0);
            for side in [1.0, -1.0] {
                cylinders.push(cylinder_x(
                    [g.wing_x_m, side * semi, tip],
                    g.tip_store_length_m,
                    g.tip_store_diameter_m,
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
                { "key": "deform_scale", "value": format!("{}", self.opt.deform_scale) },
                { "key": "elastic_points", "value": deform.len().to_string() },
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

    /// Time of the last step seen, ns.
    pub fn last_time_ns(&self) -> u64 {
        self.last_t_ns
    }

    /// The run-end log message.
    pub fn finish(&mut self, ending: &crate::Ending, complete_steps: u64) -> Vec<(Derived, Value)> {
        let t = self.last_t_ns;
        match ending {
            crate::Ending::Complete => {
                vec![self.log(t, 2, format!("run complete: {complete_steps} steps"))]
            }
            crate::Ending::Aborted(r) => vec![self.log(
                t,
                4,
                format!("run aborted after {complete_steps} complete steps: {r}"),
            )],
        }
    }
}
