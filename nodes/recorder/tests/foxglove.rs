//! The Foxglove channels of a recording: frames, scene, log, determinism, and every
//! message checked against the official Foxglove JSON schemas.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario};
use recorder::foxglove::FoxgloveOptions;
use recorder::{Ending, Recorder, RunMeta};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("recorder-fox-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(file: &str, t_end_s: f64) -> Scenario {
    let path = root().join("configs/scenarios").join(file);
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = t_end_s;
    let d = [
        rigid::DISCIPLINE,
        aero::DISCIPLINE,
        elastic::DISCIPLINE,
        strip::DISCIPLINE,
    ];
    Scenario::from_file(&path, text, f, &d).unwrap()
}

fn record(s: &Scenario, out: &Path, foxglove: bool) {
    let opt = foxglove.then(FoxgloveOptions::default);
    let mut r = Recorder::create_with_foxglove(out, s, &RunMeta::default(), opt.as_ref()).unwrap();
    InProcess::new(s).unwrap().run(&mut r).unwrap();
    r.finish(Ending::Complete).unwrap();
}

struct Msg {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    schema_text: String,
    message_encoding: String,
    log_time: u64,
    json: serde_json::Value,
    raw: Vec<u8>,
}

fn read(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let s = m.channel.schema.clone().unwrap();
            Msg {
                topic: m.channel.topic.clone(),
                schema_name: s.name.clone(),
                schema_encoding: s.encoding.clone(),
                schema_text: String::from_utf8(s.data.to_vec()).unwrap(),
                message_encoding: m.channel.message_encoding.clone(),
                log_time: m.log_time,
                json: serde_json::from_slice(&m.data).unwrap(),
                raw: m.data.to_vec(),
            }
        })
        .collect()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap()
}

/// Rotates `p` by the quaternion {x,y,z,w} (Hamilton, active).
fn rotate(q: &serde_json::Value, p: [f64; 3]) -> [f64; 3] {
    let (w, x, y, z) = (f(&q["w"]), f(&q["x"]), f(&q["y"]), f(&q["z"]));
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2])
}

#[test]
fn f16_pose_scene_and_log() {
    let s = scenario("f16_level.toml", 2.0);
    let dir = scratch("f16");
    let out = dir.join("f16.mcap");
    record(&s, &out, true);
    let msgs = read(&out);
    let by = |t: &str| msgs.iter().filter(|m| m.topic == t).collect::<Vec<_>>();
    let steps = s.last_step as usize + 1;
    assert_eq!(steps, 201);
    // Three transforms (world -> ned, ned -> body, world -> horizon) at every
    // recorded step.
    let tf = by("/foxglove/transforms");
    assert_eq!(tf.len(), 3 * steps);
    assert!(tf.iter().all(|m| m.schema_name == "foxglove.FrameTransform"
        && m.schema_encoding == "jsonschema"
        && m.message_encoding == "json"));
    let world_ned = &tf[0].json;
    let ned_body = &tf[1].json;
    assert_eq!(world_ned["parent_frame_id"], "world");
    assert_eq!(world_ned["child_frame_id"], "ned");
    assert_eq!(ned_body["parent_frame_id"], "ned");
    assert_eq!(ned_body["child_frame_id"], "body");
    // Initial state from the scenario (the trim of f16_level.toml): h = 3000 m,
    // theta = 0.061780721743789846 rad, wings level, heading north. Tolerance 1e-9:
    // the quaternion comes from the Euler angles through trigonometry (rounding only).
    let theta = 0.061780721743789846_f64;
    assert!((f(&ned_body["translation"]["z"]) + 3000.0).abs() < 1e-9);
    let q = &ned_body["rotation"];
    assert!((f(&q["w"]) - (0.5 * theta).cos()).abs() < 1e-9, "{q}");
    assert!((f(&q["y"]) - (0.5 * theta).sin()).abs() < 1e-9, "{q}");
    // Frame convention: the nose (body +x) points north and up by theta in the
    // east-north-up world frame; the right wing (body +y) points east; body +z
    // (down) points down.
    let to_world = |p: [f64; 3]| rotate(&world_ned["rotation"], rotate(q, p));
    let nose = to_world([1.0, 0.0, 0.0]);
    for (got, want) in nose.iter().zip([0.0, theta.cos(), theta.sin()]) {
        assert!((got - want).abs() < 1e-9, "nose {nose:?}");
    }
    let wing = to_world([0.0, 1.0, 0.0]);
    assert!((wing[0] - 1.0).abs() < 1e-9, "right wing {wing:?}");
    let down = to_world([0.0, 0.0, 1.0]);
    assert!((down[2] + theta.cos()).abs() < 1e-9, "down {down:?}");
    // The translation follows the recorded state exactly (same floats).
    let state: Vec<_> = by("/rigid/state");
    let last = &state[steps - 1].json;
    let last_tf = &tf[3 * steps - 2].json;
    assert_eq!(last_tf["child_frame_id"], "body");
    assert_eq!(last_tf["translation"]["x"], last["position_ned_m"][0]);
    assert_eq!(last_tf["rotation"]["w"], last["body_from_ned"][0]);
    // The followed frame `horizon`: at the c.g. (east, north, up), z up, x along the
    // heading (north here), whatever the pitch: the scene is drawn upright.
    let hz = &tf[3 * steps - 1].json;
    assert_eq!(hz["parent_frame_id"], "world");
    assert_eq!(hz["child_frame_id"], "horizon");
    assert_eq!(hz["translation"]["x"], last["position_ned_m"][1]);
    assert_eq!(hz["translation"]["y"], last["position_ned_m"][0]);
    assert_eq!(f(&hz["translation"]["z"]), -f(&last["position_ned_m"][2]));
    let up = rotate(&hz["rotation"], [0.0, 0.0, 1.0]);
    assert!((up[2] - 1.0).abs() < 1e-12, "horizon z {up:?}");
    let fwd = rotate(&hz["rotation"], [1.0, 0.0, 0.0]);
    assert!((fwd[1] - 1.0).abs() < 1e-9, "horizon x {fwd:?}");
    // Scene every 0.1 s (10 steps) from step 0: 21 updates, with the aircraft in
    // `body` and the path so far in `ned` (its last point the current position).
    let scene = by("/foxglove/scene");
    assert_eq!(scene.len(), 21);
    let sc = &scene[20].json;
    assert_eq!(sc["entities"][0]["id"], "aircraft");
    assert_eq!(sc["entities"][0]["frame_id"], "body");
    let path = &sc["entities"][1];
    assert_eq!(path["frame_id"], "ned");
    let pts = path["lines"][0]["points"].as_array().unwrap();
    assert_eq!(pts.len(), steps);
    assert_eq!(pts.last().unwrap()["x"], last["position_ned_m"][0]);
    // Log: start, trim controls, end.
    let log = by("/foxglove/log");
    let text: Vec<&str> = log
        .iter()
        .map(|m| m.json["message"].as_str().unwrap())
        .collect();
    assert!(text[0].starts_with("run f16_level started"), "{text:?}");
    assert!(
        text.iter()
            .any(|t| t.starts_with("trim controls /controls/controls")),
        "{text:?}"
    );
    assert_eq!(*text.last().unwrap(), "run complete: 201 steps");
    assert_eq!(log.last().unwrap().log_time, 2_000_000_000);
    validate(&msgs, &dir);
}

#[test]
fn raw_channels_are_unchanged_and_the_file_is_deterministic() {
    let s = scenario("f16_level.toml", 0.5);
    let dir = scratch("det");
    let (a, b, plain) = (
        dir.join("a.mcap"),
        dir.join("b.mcap"),
        dir.join("plain.mcap"),
    );
    record(&s, &a, true);
    record(&s, &b, true);
    record(&s, &plain, false);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let raw = |p: &Path| {
        read(p)
            .into_iter()
            .filter(|m| !m.topic.starts_with("/foxglove/"))
            .map(|m| (m.topic, m.log_time, m.raw))
            .collect::<Vec<_>>()
    };
    assert_eq!(raw(&a), raw(&plain));
    assert!(read(&plain)
        .iter()
        .all(|m| !m.topic.starts_with("/foxglove/")));
}

#[test]
fn elastic_wing_is_drawn_deformed() {
    let s = scenario("goland_flutter.toml", 0.2);
    let dir = scratch("goland");
    let out = dir.join("goland.mcap");
    record(&s, &out, true);
    let msgs = read(&out);
    let strips: Vec<_> = msgs
        .iter()
        .filter(|m| m.schema_name == "asesim.StripMotion")
        .collect();
    assert!(
        !strips.is_empty(),
        "the Goland scenario records StripMotion"
    );
    let scene: Vec<_> = msgs
        .iter()
        .filter(|m| m.topic == "/foxglove/scene")
        .collect();
    let sc = scene.last().unwrap();
    let motion = strips
        .iter()
        .rev()
        .find(|m| m.log_time == sc.log_time)
        .unwrap();
    let plunge = motion.json["plunge_m"].as_array().unwrap();
    let twist = motion.json["twist_rad"].as_array().unwrap();
    let cubes = sc.json["entities"][0]["cubes"].as_array().unwrap();
    // A cantilever wing on its own (no rigid body, no controls): one panel per strip of
    // the modal file, not mirrored; no aileron, fuselage or tail.
    assert_eq!(cubes.len(), plunge.len());
    assert_eq!(plunge.len(), 20);
    // The tip panel moves by 10 x its plunge (body z down, plunge up; scale 10) and
    // turns by 10 x its twist about the elastic axis: its chord centre (0.9144 m aft
    // of the leading edge, 0.310896 m aft of the axis at 0.603504 m) drops by
    // 0.310896 sin(10 twist) when the nose goes up. Tolerance: round-off.
    let n = plunge.len();
    let tip = &cubes[n - 1];
    let (h, th) = (f(&plunge[n - 1]), f(&twist[n - 1]));
    let d = -0.9144 + 0.603504;
    let want_z = -10.0 * h - d * (10.0 * th).sin();
    let want_x = -0.603504 + d * (10.0 * th).cos();
    let p = &tip["pose"]["position"];
    assert!((f(&p["z"]) - want_z).abs() <= 1e-12, "{p} vs z {want_z}");
    assert!((f(&p["x"]) - want_x).abs() <= 1e-12, "{p} vs x {want_x}");
    let q = &tip["pose"]["orientation"];
    assert!((f(&q["y"]) - (5.0 * th).sin()).abs() <= 1e-12, "{q}");
    assert!(h != 0.0 && th != 0.0, "the wing moves in this run");
    assert_eq!(sc.json["entities"][0]["metadata"][0]["value"], "10");
    validate(&msgs, &dir);
}

/// The wing drawn from the configuration: its span and chord are the config files'.
#[test]
fn the_drawn_wing_has_the_configured_span_and_chord() {
    use recorder::geometry::AircraftGeometry;
    // Wing extent in body y and chords of the wing panels (the first `n` cubes).
    let extent = |cubes: &[serde_json::Value]| {
        let lo = cubes
            .iter()
            .map(|c| f(&c["pose"]["position"]["y"]) - 0.5 * f(&c["size"]["y"]))
            .fold(f64::INFINITY, f64::min);
        let hi = cubes
            .iter()
            .map(|c| f(&c["pose"]["position"]["y"]) + 0.5 * f(&c["size"]["y"]))
            .fold(f64::NEG_INFINITY, f64::max);
        hi - lo
    };
    // F-16 (Stevens & Lewis, aero.toml [reference]): span 30 ft = 9.144 m, mean chord
    // 11.32 ft = 3.450336 m, drawn as span x MAC; its leading edge 0.35 cbar ahead of
    // the c.g. (mass.toml cg = -0.35 cbar from the MAC leading edge). Tolerance: the
    // foot conversion's round-off.
    let s = scenario("f16_level.toml", 0.1);
    let g = AircraftGeometry::from_scenario(&s).unwrap();
    assert!((g.span_m() - 9.144).abs() < 1e-12, "{g:?}");
    assert!(g.mirror && g.fuselage.is_some() && g.horizontal_tail.is_some());
    assert!(g.tip_store.is_none(), "the F-16 configs hold no tip store");
    let dir = scratch("geom");
    let out = dir.join("f16.mcap");
    record(&s, &out, true);
    let msgs = read(&out);
    let sc = &msgs
        .iter()
        .find(|m| m.topic == "/foxglove/scene")
        .unwrap()
        .json;
    let cubes = sc["entities"][0]["cubes"].as_array().unwrap();
    let wing = &cubes[..2];
    assert!((extent(wing) - 9.144).abs() < 1e-12);
    for c in wing {
        assert!((f(&c["size"]["x"]) - 3.450336).abs() < 1e-12, "{c}");
        let le = f(&c["pose"]["position"]["x"]) + 0.5 * f(&c["size"]["x"]);
        assert!((le - 0.35 * 3.450336).abs() < 1e-12, "leading edge {le}");
    }
    // Control surfaces deflected: the all-moving tail at the trim elevator
    // (-0.011205115206262781 rad, f16_level.toml), a rotation about body y.
    let tail = &cubes[4];
    let e = -0.011205115206262781_f64;
    assert!(
        (f(&tail["pose"]["orientation"]["y"]) - (0.5 * e).sin()).abs() < 1e-15,
        "{tail}"
    );
    // Goland wing (Goland 1945: semi-span 20 ft = 6.096 m, chord 6 ft = 1.8288 m): the
    // 20 strips of the modal file, and of the beam file's [strips] layout.
    for (file, store) in [
        ("goland_flutter.toml", false),
        ("goland_tip_store_flutter.toml", true),
    ] {
        let g = AircraftGeometry::from_scenario(&scenario(file, 0.01)).unwrap();
        assert_eq!(g.panels.len(), 20, "{file}");
        assert!((g.span_m() - 6.096).abs() < 1e-12, "{file}: {}", g.span_m());
        assert!(
            g.panels.iter().all(|p| (p.chord_m - 1.8288).abs() < 1e-15),
            "{file}"
        );
        assert!(
            !g.mirror && g.fuselage.is_none(),
            "{file}: a cantilever wing alone"
        );
        // The tip store: the strip node's missile cross-section 0.0127 m^2, i.e. a
        // 0.127 m (5 in) diameter.
        assert_eq!(g.tip_store.is_some(), store, "{file}");
        if let Some(t) = &g.tip_store {
            assert!((t.diameter_m - 0.127).abs() < 2e-4, "{t:?}");
        }
    }
    validate(&msgs, &dir);
}

/// The `[visual]` table gives what no config file holds, and is checked.
#[test]
fn the_visual_table_draws_the_rest_and_rejects_unknown_fields() {
    use recorder::geometry::AircraftGeometry;
    let path = root().join("configs/scenarios/f16_level.toml");
    let (mut sf, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    sf.run.t_end_s = 0.1;
    let d = [rigid::DISCIPLINE, aero::DISCIPLINE];
    sf.visual = Some(toml::toml! {
        deform_scale = 25.0
        fuselage = { nose_x_m = 7.7, length_m = 14.8, diameter_m = 1.1 }
        tip_store = { length_m = 2.87, diameter_m = 0.127 }
    });
    let s = Scenario::from_file(&path, text.clone(), sf.clone(), &d).unwrap();
    let g = AircraftGeometry::from_scenario(&s).unwrap();
    assert_eq!(g.deform_scale, Some(25.0));
    let fus = g.fuselage.as_ref().unwrap();
    assert_eq!(
        (fus.nose_x_m, fus.length_m, fus.diameter_m),
        (7.7, 14.8, 1.1)
    );
    // The wing still comes from the aero file; tails from the F-16 proportions.
    assert!((g.span_m() - 9.144).abs() < 1e-12);
    assert!(g.horizontal_tail.is_some() && g.tip_store.is_some());
    // Drawn: the fuselage cylinder 14.8 m long centred 7.4 m behind the nose, a
    // store on each tip.
    let dir = scratch("visual");
    let out = dir.join("v.mcap");
    record(&s, &out, true);
    let msgs = read(&out);
    let sc = &msgs
        .iter()
        .find(|m| m.topic == "/foxglove/scene")
        .unwrap()
        .json;
    let cyl = sc["entities"][0]["cylinders"].as_array().unwrap();
    assert_eq!(cyl.len(), 3);
    assert_eq!(f(&cyl[0]["size"]["z"]), 14.8);
    assert!((f(&cyl[0]["pose"]["position"]["x"]) - 0.3).abs() < 1e-12);
    assert!((f(&cyl[1]["pose"]["position"]["y"]) - 4.572).abs() < 1e-12);
    assert_eq!(sc["entities"][0]["metadata"][0]["value"], "25");
    validate(&msgs, &dir);
    // An unknown field is named with the file.
    sf.visual = Some(
        toml::toml! { fuselage = { nose_x_m = 7.7, length_m = 14.8, diameter_m = 1.1, colour = "red" } },
    );
    let s = Scenario::from_file(&path, text, sf, &d).unwrap();
    let e = AircraftGeometry::from_scenario(&s).unwrap_err().to_string();
    assert!(e.contains("f16_level.toml: visual.fuselage"), "{e}");
    assert!(e.contains("unknown field `colour`"), "{e}");
}

/// Installs the pinned npm packages of tests/foxglove (package-lock.json) once, if
/// tests/run.sh has not already.
fn install_schemas() {
    static ONCE: std::sync::Mutex<bool> = std::sync::Mutex::new(false);
    let mut done = ONCE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = root().join("tests/foxglove");
    if *done
        || dir.join("node_modules/@foxglove/schemas").exists()
            && dir.join("node_modules/ajv").exists()
    {
        *done = true;
        return;
    }
    let out = std::process::Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund", "--prefix"])
        .arg(&dir)
        .output()
        .expect("npm (node) is needed to check the Foxglove schemas");
    assert!(
        out.status.success(),
        "npm ci --prefix {}: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    *done = true;
}

/// Every Foxglove message against the official schemas (`@foxglove/schemas` from npm,
/// installed by `npm ci --prefix tests/foxglove`, which tests/run.sh does), with ajv.
fn validate(msgs: &[Msg], dir: &Path) {
    let script = root().join("tests/foxglove/validate.mjs");
    install_schemas();
    let mut lines = String::new();
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for m in msgs.iter().filter(|m| m.topic.starts_with("/foxglove/")) {
        let i = count.entry(&m.topic).or_default();
        let line = serde_json::json!({
            "topic": m.topic,
            "index": *i,
            "schema_name": m.schema_name,
            "schema_encoding": m.schema_encoding,
            "schema_text": m.schema_text,
            "message_encoding": m.message_encoding,
            "data": String::from_utf8(m.raw.clone()).unwrap(),
        });
        *i += 1;
        lines.push_str(&line.to_string());
        lines.push('\n');
    }
    assert!(count.len() >= 3, "{count:?}");
    let file = dir.join("foxglove.jsonl");
    std::fs::write(&file, lines).unwrap();
    let out = std::process::Command::new("node")
        .arg(&script)
        .arg(&file)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    let n: usize = count.values().sum();
    assert!(text.contains(&format!("{n} passed, 0 failed")), "{text}");
}
