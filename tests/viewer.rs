//! What a Foxglove-compatible viewer makes of asesim's recordings.
//!
//! - Every channel schema of every shipped scenario's recording is one that the
//!   viewers' JSON-schema parser takes: the rules of `parseJsonSchema` (and of
//!   `parseChannel` for JSON channels) in the `mcap-support` package of Lichtblick
//!   (github.com/lichtblick-suite/lichtblick, packages/mcap-support/src/, file revision
//!   3845f41691c1ba03e1c01f60a5c71182e065d118; Lichtblick is the open fork of Foxglove
//!   Studio, which has the same parser), restated below. A channel the parser refuses
//!   is refused whole by the viewer, with an alert ("Unsupported type "array" for array
//!   item displacement_m" was the one seen in Lichtblick 1.19).
//! - The default run's recording (Foxglove channels on by default) validates message by
//!   message: its own channels against the schema each carries, the Foxglove channels
//!   against the official `@foxglove/schemas` (ajv, tests/foxglove/validate.mjs).
//! - Every topic a shipped layout (configs/foxglove/SCENARIO.json) names exists in that
//!   scenario's recording, and its 3D panel follows a frame the recording has; the
//!   default run's layout is what `asesim layout` makes of its recording.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, root, run_with_timeout, scratch};
use recorder::foxglove::{FoxgloveOptions, FRAMES};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The viewers' parser on one schema: `Err` with the message it throws.
fn viewer_parse(schema: &Value, type_name: &str) -> Result<(), String> {
    fields(schema, type_name, &[])
}

fn fields(schema: &Value, type_name: &str, key_path: &[String]) -> Result<(), String> {
    if schema["type"] != "object" {
        return Err(format!(
            "Expected \"type\": \"object\" for schema {type_name}, got {}",
            schema["type"]
        ));
    }
    // `Object.entries(schema.properties)`: no properties is a TypeError.
    let Some(props) = schema["properties"].as_object() else {
        return Err(format!("{type_name}: no \"properties\" object"));
    };
    for (name, f) in props {
        let path = || {
            let mut p = key_path.to_vec();
            p.push(name.clone());
            p.join(".")
        };
        if let Some(alts) = f["oneOf"].as_array() {
            if alts.iter().all(|a| a["const"].is_number()) {
                continue;
            }
            return Err(format!(
                "Unsupported type for {}: oneOf alternatives must have number values",
                path()
            ));
        }
        let nested = |s: &Value| {
            let mut k = key_path.to_vec();
            k.push(name.clone());
            fields(s, &format!("{type_name}.{name}"), &k)
        };
        match f["type"].as_str() {
            Some("boolean" | "number" | "integer") => {}
            Some("string") => match f["contentEncoding"].as_str() {
                None | Some("base64") if f.get("contentEncoding").is_none_or(Value::is_string) => {}
                _ => {
                    return Err(format!(
                        "Unsupported contentEncoding {} in {}",
                        f["contentEncoding"],
                        path()
                    ))
                }
            },
            Some("object") => nested(f)?,
            Some("array") => {
                let items = &f["items"];
                if !items.is_object() {
                    return Err(format!("{}: array without an items schema", path()));
                }
                match items["type"].as_str() {
                    Some("boolean" | "number" | "integer") => {}
                    Some("string") if items.get("contentEncoding").is_none() => {}
                    Some("object") => nested(items)?,
                    _ => {
                        return Err(format!(
                            "Unsupported type {} for array item {}",
                            items["type"],
                            path()
                        ))
                    }
                }
            }
            _ => return Err(format!("Unsupported type {} for {}", f["type"], path())),
        }
    }
    Ok(())
}

/// Every shipped scenario.
fn scenarios() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("configs/scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        // Not a hidden file: a benchmark's temporary copy (`.bench-PID-*.toml`).
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    v.sort();
    assert!(v.len() >= 20, "{v:?}");
    v
}

struct Chan {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    schema: Vec<u8>,
}

/// The channels of the recording of `scenario` with the default options (the
/// Foxglove channels on), as the recorder writes them at the start of a run: a
/// recording's channels and schemas are all written before its first step.
fn channels_of(scenario: &Path, dir: &Path) -> Vec<Chan> {
    let s = lockstep::Scenario::load(scenario, asesim_nodes::DISCIPLINES)
        .unwrap_or_else(|e| panic!("{}: {e}", scenario.display()));
    let out = dir.join(format!(
        "{}.mcap",
        scenario.file_stem().unwrap().to_string_lossy()
    ));
    let mut r = recorder::Recorder::create_with_foxglove(
        &out,
        &s,
        &recorder::RunMeta::default(),
        Some(&FoxgloveOptions::default()),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", scenario.display()));
    r.finish(recorder::Ending::Aborted("header only".into()))
        .unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut v: Vec<Chan> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().unwrap();
            Chan {
                topic: c.topic.clone(),
                schema_name: s.name.clone(),
                schema_encoding: s.encoding.clone(),
                message_encoding: c.message_encoding.clone(),
                schema: s.data.to_vec(),
            }
        })
        .collect();
    v.sort_by(|a, b| a.topic.cmp(&b.topic));
    v
}

#[test]
fn the_viewer_parser_refuses_what_the_viewers_refuse() {
    // The schema of a Vec<[f64; 3]> field as schemars writes it (and as asesim wrote
    // it before): the alert seen in Lichtblick 1.19 on /modes/sensors.
    let nested: Value = serde_json::json!({"type": "object", "properties": {
        "displacement_m": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}});
    assert_eq!(
        viewer_parse(&nested, "asesim.ElasticMotion").unwrap_err(),
        "Unsupported type \"array\" for array item displacement_m"
    );
    // A nullable field (an Option) and a reference to a definition: no "type" string.
    let nullable =
        serde_json::json!({"type": "object", "properties": {"x": {"type": ["number", "null"]}}});
    assert!(viewer_parse(&nullable, "t").is_err());
    let reference =
        serde_json::json!({"type": "object", "properties": {"x": {"$ref": "#/$defs/X"}}});
    assert!(viewer_parse(&reference, "t").is_err());
    let strings =
        serde_json::json!({"type": "object", "properties": {"k": {"oneOf": [{"const": "a"}]}}});
    assert!(viewer_parse(&strings, "t").is_err());
    // What it takes: numbers, arrays of numbers and of objects, numeric enums, base64.
    let fine = serde_json::json!({"type": "object", "properties": {
        "a": {"type": "array", "items": {"type": "object", "properties": {"x": {"type": "number"}}}},
        "e": {"oneOf": [{"const": 0, "title": "A"}, {"const": 1, "title": "B"}]},
        "d": {"type": "string", "contentEncoding": "base64"}, "b": {"type": "boolean"}}});
    viewer_parse(&fine, "t").unwrap();
}

#[test]
fn every_channel_of_every_shipped_scenario_loads_in_the_viewers() {
    let dir = scratch("viewer-schemas");
    let mut refused = Vec::new();
    let mut checked = BTreeSet::new();
    for sc in scenarios() {
        let chans = channels_of(&sc, &dir);
        let name = sc.file_name().unwrap().to_string_lossy().into_owned();
        // Foxglove by default: every recording has the log, and one with a rigid body
        // or elastic motion the frames and the aircraft too.
        assert!(
            chans.iter().any(|c| c.topic == "/foxglove/log"),
            "{name}: no /foxglove/log"
        );
        for c in &chans {
            // parseChannel: JSON messages need a jsonschema schema, a JSON object.
            if c.message_encoding != "json" || c.schema_encoding != "jsonschema" {
                refused.push(format!(
                    "{name} {}: {} with {}",
                    c.topic, c.message_encoding, c.schema_encoding
                ));
                continue;
            }
            let schema: Value = match serde_json::from_slice(&c.schema) {
                Ok(v) => v,
                Err(e) => {
                    refused.push(format!("{name} {}: schema not JSON: {e}", c.topic));
                    continue;
                }
            };
            if let Err(e) = viewer_parse(&schema, &c.schema_name) {
                refused.push(format!("{name} {} ({}): {e}", c.topic, c.schema_name));
            }
            checked.insert(c.schema_name.clone());
        }
    }
    assert!(
        refused.is_empty(),
        "refused by the viewers:\n{}",
        refused.join("\n")
    );
    // The kinds this walked include the ones that were refused, and the Foxglove ones.
    for k in [
        "asesim.ElasticMotion",
        "asesim.RigidBodyState",
        "asesim.FcsSignals",
        "foxglove.SceneUpdate",
        "foxglove.FrameTransform",
        "foxglove.Log",
    ] {
        assert!(
            checked.contains(k),
            "{k} not in any shipped scenario: {checked:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The topics a layout's panels name, and the frame its 3D panels follow.
fn layout_topics(l: &Value) -> (BTreeSet<String>, Vec<String>) {
    let mut topics = BTreeSet::new();
    let mut frames = Vec::new();
    for (id, p) in l["configById"].as_object().unwrap() {
        for path in p["paths"].as_array().into_iter().flatten() {
            let v = path["value"].as_str().unwrap();
            // A message path: /topic.field[...]; the topic ends at the first '.'.
            topics.insert(v.split('.').next().unwrap().to_owned());
        }
        if let Some(t) = p["topics"].as_object() {
            topics.extend(t.keys().cloned());
        }
        if let Some(t) = p["topicToRender"].as_str() {
            topics.insert(t.to_owned());
        }
        if id.starts_with("3D!") {
            frames.push(p["followTf"].as_str().unwrap_or("").to_owned());
        }
    }
    (topics, frames)
}

#[test]
fn every_topic_a_shipped_layout_names_exists_in_its_scenarios_recording() {
    let dir = scratch("viewer-layouts");
    let mut layouts: Vec<PathBuf> = std::fs::read_dir(root().join("configs/foxglove"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    layouts.sort();
    assert!(!layouts.is_empty());
    for l in &layouts {
        let stem = l.file_stem().unwrap().to_string_lossy().into_owned();
        let sc = root()
            .join("configs/scenarios")
            .join(format!("{stem}.toml"));
        assert!(
            sc.exists(),
            "{}: a shipped layout is named after its scenario, and {} does not exist",
            l.display(),
            sc.display()
        );
        let have: BTreeSet<String> = channels_of(&sc, &dir)
            .into_iter()
            .map(|c| c.topic)
            .collect();
        let layout: Value = serde_json::from_slice(&std::fs::read(l).unwrap()).unwrap();
        let (topics, frames) = layout_topics(&layout);
        assert!(!topics.is_empty(), "{}", l.display());
        let missing: Vec<_> = topics.difference(&have).collect();
        assert!(
            missing.is_empty(),
            "{}: topics {missing:?} are not in the recording of {} (it has {have:?})",
            l.display(),
            sc.display()
        );
        for f in frames {
            assert!(
                FRAMES.contains(&f.as_str()),
                "{}: follows frame '{f}'",
                l.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Installs the pinned npm packages of tests/foxglove once, if tests/run.sh has not.
fn install_npm() {
    let dir = root().join("tests/foxglove");
    if dir.join("node_modules/@foxglove/schemas").exists() && dir.join("node_modules/ajv").exists()
    {
        return;
    }
    let out = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund", "--prefix"])
        .arg(&dir)
        .output()
        .expect("npm (node) is needed to check the Foxglove schemas");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// One JSON line per message for validate.mjs.
fn jsonl_line(
    rec: &asesim_tests::Recording,
    topic: &str,
    i: usize,
    m: &asesim_tests::Msg,
) -> String {
    let (sn, se, me) = &rec.channels[topic];
    let line = serde_json::json!({
        "topic": topic, "index": i, "schema_name": sn, "schema_encoding": se,
        "schema_text": String::from_utf8(rec.schemas[sn].clone()).unwrap(),
        "message_encoding": me,
        "data": String::from_utf8(m.data.clone()).unwrap(),
    });
    line.to_string() + "\n"
}

#[test]
fn every_shipped_scenario_validates_and_its_layout_is_what_asesim_layout_makes() {
    let dir = scratch("viewer-runs");
    let mut lines = String::new();
    let mut expected = 0usize;
    for sc in scenarios() {
        let stem = sc.file_stem().unwrap().to_string_lossy().into_owned();
        let out = dir.join(format!("{stem}.mcap"));
        let mut c = Command::new(bin("asesim"));
        c.args(["run", "--in-process"])
            .arg(sc.strip_prefix(root()).unwrap())
            .arg("--out")
            .arg(&out)
            .current_dir(root());
        let r = run_with_timeout(c, Duration::from_secs(120));
        assert!(r.status.success(), "{stem}: {}", r.stderr);
        let rec = asesim_tests::read_mcap(&out);
        // The default run (the Foxglove channels by default) message by message; of
        // the others, the first 50 and the last message of every channel.
        for (topic, msgs) in &rec.messages {
            for (i, m) in msgs.iter().enumerate() {
                if stem == "f16_missiles_on" || i < 50 || i + 1 == msgs.len() {
                    lines.push_str(&jsonl_line(&rec, topic, i, m));
                    expected += 1;
                }
            }
        }
        if stem == "f16_missiles_on" {
            for t in ["/foxglove/transforms", "/foxglove/scene", "/foxglove/log"] {
                assert!(rec.channels.contains_key(t), "the default run has no {t}");
            }
        }
        // Its layout, made from the channels it has, is the shipped one.
        let lay = dir.join(format!("{stem}.layout.json"));
        let mut c = Command::new(bin("asesim"));
        c.arg("layout").arg(&out).arg("--out").arg(&lay);
        let r = run_with_timeout(c, Duration::from_secs(60));
        assert!(r.status.success(), "{stem}: {}", r.stderr);
        let made: Value = serde_json::from_slice(&std::fs::read(&lay).unwrap()).unwrap();
        let shipped_path = root().join(format!("configs/foxglove/{stem}.json"));
        let shipped: Value = serde_json::from_slice(
            &std::fs::read(&shipped_path)
                .unwrap_or_else(|e| panic!("{}: {e}", shipped_path.display())),
        )
        .unwrap();
        assert_eq!(
            made,
            shipped,
            "{} is not what `asesim layout` makes of the run of {stem}: regenerate it",
            shipped_path.display()
        );
        let (topics, _) = layout_topics(&shipped);
        for t in &topics {
            assert!(
                rec.channels.contains_key(t),
                "{stem}: the layout names {t}, not recorded"
            );
        }
        if stem == "f16_missiles_on" {
            // The default run's layout shows the aircraft (following the upright
            // frame), the roll rate and the log.
            let panels = shipped["configById"].as_object().unwrap();
            let three_d = &panels["3D!aircraft"];
            assert_eq!(three_d["followTf"], "horizon");
            assert_eq!(three_d["topics"]["/foxglove/scene"]["visible"], true);
            assert_eq!(panels["RosOut!log"]["topicToRender"], "/foxglove/log");
            assert!(
                panels.values().any(|p| p["paths"]
                    .as_array()
                    .is_some_and(|a| a.iter().any(|x| x["value"] == "/rigid/state.p_rad_s"))),
                "no roll-rate plot"
            );
        }
    }
    let jsonl = dir.join("all.jsonl");
    std::fs::write(&jsonl, lines).unwrap();
    install_npm();
    let v = Command::new("node")
        .arg(root().join("tests/foxglove/validate.mjs"))
        .arg(&jsonl)
        .output()
        .expect("node is needed to validate the recordings");
    let so = String::from_utf8_lossy(&v.stdout);
    assert!(
        v.status.success(),
        "{so}{}",
        String::from_utf8_lossy(&v.stderr)
    );
    assert!(so.contains(&format!("{expected} passed, 0 failed")), "{so}");
    let _ = std::fs::remove_dir_all(&dir);
}
