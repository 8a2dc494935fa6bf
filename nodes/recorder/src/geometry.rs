//! The drawn aircraft of the Foxglove scene, taken from the configuration files the
//! scenario's nodes read, so that the picture has the dimensions of the model.
//!
//! Where each part comes from (first that applies):
//!
//! | part | source |
//! |---|---|
//! | wing | the strips of the elastic node's modal file (`modal_file`: its `[[strip]]` tables) or beam file (`beam_file`: its `[strips]` layout over the `[[segment]]`s' `chord_m` and `leading_edge_x_m`), one panel per strip; else the aerodynamics node's `aero_file` `[reference]` span and mean chord as a rectangle (span x MAC), its leading edge placed from the `mass_file` c.g. (which is given from the MAC leading edge) |
//! | fuselage, tails | `[visual.fuselage]`, `[visual.horizontal_tail]`, `[visual.vertical_tail]`; else, if the scenario has a rigid body, F-16 proportions scaled by the wing span b and mean chord c (length 1.64 b, diameter 0.13 b, tail span 0.61 b and chord 0.52 c, fin height 0.28 b and chord 0.72 c, placed from the wing's area-weighted chord centre); else none (a wing on its own) |
//! | tip stores | `[visual.tip_store]`; else a beam `[[lumped]]` mass at the tip named like `missile` or `store`, or the strip node's `[tip_store]` (diameter from its `reference_area_m2`), drawn 2.87 m long (AIM-9) |
//! | control surfaces | ailerons: `[visual.aileron]`, else a node's `[[surface]]` with `control = "aileron"` (its `y_inner_m`..`y_outer_m`, aft of `hinge_chord_fraction`), else the outer 0.4 of each half-span, 0.25 of the chord (drawn only when the run has a `ControlInputs` channel or a surface is configured); all-moving horizontal tail; rudder 0.3 of the fin chord |
//!
//! Frames: everything is in the aircraft's `body` frame (x forward, y right, z down, at
//! the c.g.). The structural frame of the modal and beam files (x aft, y right, z up)
//! maps to it as `x_b = ox - x_s`, `y_b = oy + y_s`, `z_b = oz - z_s`, with
//! `(ox, oy, oz)` = `[visual] structure_origin_m`, else from a node's
//! `cg_structural_m` (the c.g. in the structural frame), else the c.g. A half-wing
//! (all strips at y >= 0) is mirrored to the left when the scenario is a whole aircraft
//! (it has a rigid body) or the beam's root is on the centerline; the left half of an
//! antisymmetric beam set (`beam_set = "antisymmetric"`) moves opposite to the right.
//!
//! The `[visual]` table of a scenario (all optional, unknown fields rejected):
//!
//! ```toml
//! [visual]
//! deform_scale = 10.0                  # elastic motion drawn this many times its size
//! structure_origin_m = [0.0, 0.0, 0.0] # body position of the structural frame's origin
//! fuselage = { nose_x_m = 7.0, length_m = 15.0, diameter_m = 1.2 }
//! horizontal_tail = { x_m = -6.0, span_m = 5.6, chord_m = 1.8 }
//! vertical_tail = { x_m = -5.7, height_m = 2.6, chord_m = 2.5 }
//! tip_store = { length_m = 2.87, diameter_m = 0.127 }
//! aileron = { span_fraction = 0.4, chord_fraction = 0.25 }   # or y_inner_m, y_outer_m
//! ```

use lockstep::{ConfigError, Scenario};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One spanwise wing panel (one aerodynamic strip), body axes, m.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// y of the panel's centre.
    pub y_m: f64,
    pub width_m: f64,
    pub chord_m: f64,
    /// x of the leading edge (forward positive).
    pub leading_edge_x_m: f64,
    /// x of the reference (elastic) axis, about which the panel twists.
    pub reference_x_m: f64,
    /// z (down positive).
    pub z_m: f64,
}

/// A body of revolution along body x.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fuselage {
    /// x of the nose, m.
    pub nose_x_m: f64,
    pub length_m: f64,
    pub diameter_m: f64,
}

/// The horizontal tail (all-moving): its centre x, span and chord, m.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizontalTail {
    pub x_m: f64,
    pub span_m: f64,
    pub chord_m: f64,
}

/// The fin: its centre x, height above the fuselage and chord, m.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerticalTail {
    pub x_m: f64,
    pub height_m: f64,
    pub chord_m: f64,
}

/// A store on each wing tip (a missile), m.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipStore {
    pub length_m: f64,
    pub diameter_m: f64,
}

/// Where the ailerons are, as fractions of the half-span (outboard) and of the chord.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aileron {
    pub span_fraction: f64,
    pub chord_fraction: f64,
    /// Its spanwise extent (body y of the right one), m, instead of `span_fraction`.
    #[serde(default)]
    pub y_inner_m: Option<f64>,
    #[serde(default)]
    pub y_outer_m: Option<f64>,
}

impl Default for Aileron {
    fn default() -> Self {
        Self {
            span_fraction: 0.4,
            chord_fraction: 0.25,
            y_inner_m: None,
            y_outer_m: None,
        }
    }
}

/// The `[visual]` table of a scenario.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Visual {
    pub deform_scale: Option<f64>,
    pub structure_origin_m: Option<[f64; 3]>,
    pub fuselage: Option<Fuselage>,
    pub horizontal_tail: Option<HorizontalTail>,
    pub vertical_tail: Option<VerticalTail>,
    pub tip_store: Option<TipStore>,
    pub aileron: Option<Aileron>,
}

/// The aircraft as drawn, body axes, m.
#[derive(Debug, Clone, PartialEq)]
pub struct AircraftGeometry {
    /// Which files the geometry came from (written into the scene's metadata).
    pub source: String,
    /// The wing panels as configured (for a half-wing: the right half).
    pub panels: Vec<Panel>,
    /// Whether the panels are drawn mirrored on the left too.
    pub mirror: bool,
    /// Whether the mirrored half moves opposite to the configured one.
    pub antisymmetric: bool,
    pub fuselage: Option<Fuselage>,
    pub horizontal_tail: Option<HorizontalTail>,
    pub vertical_tail: Option<VerticalTail>,
    pub tip_store: Option<TipStore>,
    pub aileron: Aileron,
    /// Elastic motion is drawn this many times its size (`[visual] deform_scale`;
    /// `None`: the recorder's option, 10 by default).
    pub deform_scale: Option<f64>,
}

/// F-16 span and mean chord (Stevens & Lewis: 30 ft, 11.32 ft), for a scenario whose
/// configuration holds no wing geometry at all.
const FALLBACK_SPAN_M: f64 = 30.0 * FT;
const FALLBACK_CHORD_M: f64 = 11.32 * FT;
/// The international foot, m.
const FT: f64 = 0.3048;
/// AIM-9 length, m (a tip store whose length no file gives).
const STORE_LENGTH_M: f64 = 2.87;

impl AircraftGeometry {
    /// Span tip to tip as drawn, m.
    pub fn span_m(&self) -> f64 {
        let lo = self
            .panels
            .iter()
            .map(|p| p.y_m - 0.5 * p.width_m)
            .fold(f64::INFINITY, f64::min);
        let hi = self
            .panels
            .iter()
            .map(|p| p.y_m + 0.5 * p.width_m)
            .fold(f64::NEG_INFINITY, f64::max);
        if self.panels.is_empty() {
            0.0
        } else if self.mirror {
            2.0 * hi.max(-lo)
        } else {
            hi - lo
        }
    }

    /// The outermost panel (largest |y|).
    pub fn tip_panel(&self) -> Option<&Panel> {
        self.panels.iter().max_by(|a, b| {
            (a.y_m.abs() + 0.5 * a.width_m).total_cmp(&(b.y_m.abs() + 0.5 * b.width_m))
        })
    }

    /// The geometry of `scenario`'s aircraft from its nodes' configuration files and
    /// its `[visual]` table (see the module docs). Errors name the file and field.
    pub fn from_scenario(scenario: &Scenario) -> Result<Self, ConfigError> {
        Self::from_file(&scenario.path, &scenario.file)
    }

    /// As [`AircraftGeometry::from_scenario`], from a recording's `asesim` metadata
    /// (`scenario_path`, `scenario`: the text), for deriving the Foxglove channels
    /// afterwards; the configuration files must still be where the scenario says.
    pub fn from_recorded(scenario_path: &Path, scenario_text: &str) -> Result<Self, ConfigError> {
        let file: lockstep::scenario::ScenarioFile =
            lockstep::scenario::parse_toml(scenario_path, scenario_text)?;
        Self::from_file(scenario_path, &file)
    }

    /// As [`AircraftGeometry::from_scenario`], from the parsed scenario file at `spath`.
    pub fn from_file(
        spath: &Path,
        file: &lockstep::scenario::ScenarioFile,
    ) -> Result<Self, ConfigError> {
        let spath = spath.to_owned();
        let dir = spath.parent().map(Path::to_owned).unwrap_or_default();
        let visual: Visual = match &file.visual {
            None => Visual::default(),
            Some(t) => serde_path_to_error::deserialize(toml::Value::Table(t.clone())).map_err(
                |e: serde_path_to_error::Error<toml::de::Error>| {
                    let field = format!("visual.{}", e.path());
                    ConfigError::new(&spath, field, e.into_inner().message().to_owned())
                },
            )?,
        };
        // The structural frame's origin in body axes: given, or from a node's c.g. in
        // the structural frame (`cg_structural_m`, as the strip aerodynamics of a whole
        // aircraft takes it), else at the c.g.
        let cg_structural = file.node.iter().find_map(|n| {
            let v = n.params.get("cg_structural_m")?.as_array()?;
            let x: Vec<f64> = v.iter().filter_map(toml::Value::as_float).collect();
            (x.len() == 3).then(|| [x[0], -x[1], x[2]])
        });
        let origin = visual
            .structure_origin_m
            .or(cg_structural)
            .unwrap_or([0.0; 3]);
        // Control surfaces a node describes (`[[surface]]` with control = "aileron",
        // its span and hinge line), as the strip aerodynamics applies them.
        let configured_aileron = file.node.iter().find_map(|n| {
            let list = n.params.get("surface")?.as_array()?;
            let a = list
                .iter()
                .find(|t| t.get("control").and_then(|c| c.as_str()) == Some("aileron"))?;
            let (yi, yo, hinge) = (
                get_f64(a, "y_inner_m")?,
                get_f64(a, "y_outer_m")?,
                get_f64(a, "hinge_chord_fraction")?,
            );
            Some(Aileron {
                span_fraction: 0.0,
                chord_fraction: 1.0 - hinge,
                y_inner_m: Some(origin[1] + yi),
                y_outer_m: Some(origin[1] + yo),
            })
        });
        let has_rigid = file.node.iter().any(|n| n.discipline == "rigid");
        let str_param = |n: &lockstep::NodeConfig, k: &str| -> Option<PathBuf> {
            n.params
                .get(k)
                .and_then(|v| v.as_str())
                .map(|p| dir.join(p))
        };
        let mut sources = Vec::new();
        let mut panels = Vec::new();
        let mut mirror = true;
        let mut antisymmetric = false;
        let mut store_from_config: Option<TipStore> = None;
        // The elastic node's strips.
        for n in &file.node {
            if n.discipline != "elastic" || !panels.is_empty() {
                continue;
            }
            let to_body = |s: &elastic::Strip| Panel {
                y_m: origin[1] + s.span_station_m,
                width_m: s.width_m,
                chord_m: s.chord_m,
                leading_edge_x_m: origin[0] - s.leading_edge_x_m,
                reference_x_m: origin[0] - s.reference_axis_x_m,
                z_m: origin[2] - s.z_m,
            };
            if let Some(f) = str_param(n, "modal_file") {
                let text = read(&f)?;
                let data = elastic::ModalData::parse(&f, &text)?;
                panels = data.strips.iter().map(to_body).collect();
                sources.push(f.display().to_string());
                mirror = has_rigid;
            } else if let Some(f) = str_param(n, "beam_file") {
                let text = read(&f)?;
                let beam = elastic::BeamModel::parse(&f, &text)?;
                // The beam's own strip list (for a mirrored centerline beam the left half's
                // mirror images follow the right half): the strips the elastic and
                // aerodynamics nodes use, each drawn as a panel of its own.
                panels = beam
                    .strip_list()
                    .iter()
                    .filter(|s| s.chord_m.is_finite() && s.leading_edge_x_m.is_finite())
                    .map(to_body)
                    .collect();
                sources.push(f.display().to_string());
                mirror = (has_rigid || beam.root == elastic::Root::Centerline)
                    && !(beam.mirror && beam.root == elastic::Root::Centerline);
                antisymmetric =
                    n.params.get("beam_set").and_then(|v| v.as_str()) == Some("antisymmetric");
                let tip = beam
                    .segments
                    .iter()
                    .map(|s| s.y_end_m)
                    .fold(f64::NEG_INFINITY, f64::max);
                if beam.lumped.iter().any(|l| {
                    let name = l.name.to_lowercase();
                    (name.contains("missile") || name.contains("store"))
                        && (l.y_m - tip).abs() < 1e-9
                }) {
                    store_from_config = Some(TipStore {
                        length_m: STORE_LENGTH_M,
                        diameter_m: 0.127,
                    });
                }
            }
            // A half-wing drawn mirrored must not be mirrored over itself.
            if panels.iter().any(|p| p.y_m - origin[1] < 0.0) {
                mirror = false;
            }
        }
        // The aerodynamics node's reference wing.
        if panels.is_empty() {
            let aero = file
                .node
                .iter()
                .find_map(|n| str_param(n, "aero_file").map(|f| (n, f)));
            let (span, chord, le_x) = match aero {
                Some((n, f)) => {
                    let (span, chord) = reference_wing(&f)?;
                    sources.push(f.display().to_string());
                    // The c.g. is given from the MAC leading edge (the datum), x forward.
                    let le_x = match str_param(n, "mass_file") {
                        Some(m) => {
                            let cg = mass_cg_x(&m)?;
                            sources.push(m.display().to_string());
                            -cg
                        }
                        None => 0.25 * chord,
                    };
                    (span, chord, le_x)
                }
                None => (FALLBACK_SPAN_M, FALLBACK_CHORD_M, 0.25 * FALLBACK_CHORD_M),
            };
            panels.push(Panel {
                y_m: 0.25 * span,
                width_m: 0.5 * span,
                chord_m: chord,
                leading_edge_x_m: le_x,
                reference_x_m: le_x - 0.25 * chord,
                z_m: 0.0,
            });
            mirror = true;
        }
        for n in &file.node {
            if let Some(a) = n
                .params
                .get("tip_store")
                .and_then(|t| t.get("reference_area_m2"))
                .and_then(toml::Value::as_float)
            {
                store_from_config = Some(TipStore {
                    length_m: STORE_LENGTH_M,
                    diameter_m: (4.0 * a / std::f64::consts::PI).sqrt(),
                });
            }
        }
        let mut g = Self {
            source: sources.join(", "),
            panels,
            mirror,
            antisymmetric,
            fuselage: visual.fuselage,
            horizontal_tail: visual.horizontal_tail,
            vertical_tail: visual.vertical_tail,
            tip_store: visual.tip_store.or(store_from_config),
            aileron: visual.aileron.or(configured_aileron).unwrap_or_default(),
            deform_scale: visual.deform_scale,
        };
        if has_rigid {
            g.complete_aircraft();
        }
        for (name, v) in [
            ("visual.deform_scale", g.deform_scale.unwrap_or(0.0)),
            ("visual.aileron.span_fraction", g.aileron.span_fraction),
            ("visual.aileron.chord_fraction", g.aileron.chord_fraction),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(ConfigError::new(
                    &spath,
                    name,
                    format!("must be a finite number >= 0, got {v}"),
                ));
            }
        }
        Ok(g)
    }

    /// The F-16's reference wing (Stevens & Lewis: span 30 ft, mean chord 11.32 ft, the
    /// c.g. at 0.35 of it) with F-16 proportions: what is drawn when no scenario is
    /// at hand (`asesim foxglove` on a recording).
    pub fn fallback() -> Self {
        let (b, c) = (FALLBACK_SPAN_M, FALLBACK_CHORD_M);
        let mut g = Self {
            source: "F-16 reference wing (no scenario at hand)".into(),
            panels: vec![Panel {
                y_m: 0.25 * b,
                width_m: 0.5 * b,
                chord_m: c,
                leading_edge_x_m: 0.35 * c,
                reference_x_m: 0.1 * c,
                z_m: 0.0,
            }],
            mirror: true,
            antisymmetric: false,
            fuselage: None,
            horizontal_tail: None,
            vertical_tail: None,
            tip_store: None,
            aileron: Aileron::default(),
            deform_scale: None,
        };
        g.complete_aircraft();
        g
    }

    /// Fills in a fuselage and tails not given, in F-16 proportions.
    fn complete_aircraft(&mut self) {
        let g = self;
        {
            // F-16 proportions (15.0 m long, 1.2 m across, tail 5.6 m x 1.8 m, fin
            // 2.6 m x 2.5 m on a 9.144 m span) scaled by this wing's span.
            let b = g.span_m();
            // Mean chord (area / span) and the area-weighted chord centre.
            let area: f64 = g.panels.iter().map(|p| p.chord_m * p.width_m).sum();
            let width: f64 = g.panels.iter().map(|p| p.width_m).sum();
            let (c, wing_x) = if area > 0.0 && width > 0.0 {
                let x: f64 = g
                    .panels
                    .iter()
                    .map(|p| (p.leading_edge_x_m - 0.5 * p.chord_m) * p.chord_m * p.width_m)
                    .sum();
                (area / width, x / area)
            } else {
                (0.38 * b, 0.0)
            };
            let length = 1.64 * b;
            g.fuselage.get_or_insert(Fuselage {
                nose_x_m: wing_x + 0.55 * length,
                length_m: length,
                diameter_m: 0.13 * b,
            });
            g.horizontal_tail.get_or_insert(HorizontalTail {
                x_m: wing_x - 0.37 * length,
                span_m: 0.61 * b,
                chord_m: 0.52 * c,
            });
            g.vertical_tail.get_or_insert(VerticalTail {
                x_m: wing_x - 0.35 * length,
                height_m: 0.28 * b,
                chord_m: 0.72 * c,
            });
        }
    }
}

fn read(f: &Path) -> Result<String, ConfigError> {
    lockstep::files::read_to_string(f)
        .map_err(|e| ConfigError::new(f, "", format!("cannot read: {e}")))
}

fn get_f64(t: &toml::Value, k: &str) -> Option<f64> {
    t.get(k)
        .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
}

/// Span and mean chord of an aero file's `[reference]`, m (feet converted when the
/// file says `units = "us_customary"`).
fn reference_wing(f: &Path) -> Result<(f64, f64), ConfigError> {
    let v: toml::Value = lockstep::scenario::parse_toml(f, &read(f)?)?;
    let scale = match v.get("units").and_then(|u| u.as_str()) {
        Some("us_customary") => FT,
        _ => 1.0,
    };
    let r = v.get("reference").ok_or_else(|| {
        ConfigError::new(
            f,
            "reference",
            "missing: the drawing needs the span and chord",
        )
    })?;
    let need = |k: &str| {
        get_f64(r, k)
            .filter(|x| x.is_finite() && *x > 0.0)
            .ok_or_else(|| {
                ConfigError::new(f, format!("reference.{k}"), "expected a positive number")
            })
    };
    Ok((need("span")? * scale, need("chord")? * scale))
}

/// The c.g.'s body x in a mass file, m.
fn mass_cg_x(f: &Path) -> Result<f64, ConfigError> {
    let v: toml::Value = lockstep::scenario::parse_toml(f, &read(f)?)?;
    let scale = match v.get("units").and_then(|u| u.as_str()) {
        Some("us_customary") => FT,
        _ => 1.0,
    };
    Ok(v.get("cg")
        .and_then(|c| c.get(0))
        .and_then(|x| x.as_float())
        .unwrap_or(0.0)
        * scale)
}
