//! Replaying a recording's aerodynamic inputs into a fresh aerodynamics node
//! reproduces the recorded loads byte for byte (the acceptance test).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn messages(path: &Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let rec = mcaptools::Recording::open(path).unwrap();
    let ch = rec.channel(topic).unwrap();
    rec.messages_of(ch)
        .map(|m| (m.log_time_ns, m.data.clone()))
        .collect()
}

const D: [lockstep::Discipline; 3] = [rigid::DISCIPLINE, aero::DISCIPLINE, replay::DISCIPLINE];

#[test]
fn replayed_state_reproduces_the_aero_loads_exactly() {
    let dir = std::env::temp_dir().join(format!("replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // 1. The F-16 in level flight for 1 s, every RK4 stage recorded.
    let path = root().join("configs/scenarios/f16_level.toml");
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = 1.0;
    f.record.stages = true;
    let s = Scenario::from_file(&path, text.clone(), f.clone(), &D).unwrap();
    let original = dir.join("original.mcap");
    let mut r = recorder::Recorder::create(&original, &s, &Default::default()).unwrap();
    InProcess::new(&s).unwrap().run(&mut r).unwrap();
    r.finish(recorder::Ending::Complete).unwrap();
    // 2. The same scenario with the rigid body (and the engine) replaced by a replay
    //    of /rigid/state: the aero node sees the recorded states at every stage.
    let mut g = f.clone();
    g.node.retain(|n| n.name != "engine");
    let rigid = g.node.iter_mut().find(|n| n.name == "rigid").unwrap();
    rigid.discipline = "replay".into();
    rigid.module = "channels".into();
    rigid.inputs.clear();
    rigid.params = toml::toml! {
        file = "PLACEHOLDER"
        outputs = { state = "/rigid/state" }
    };
    rigid
        .params
        .insert("file".into(), original.display().to_string().into());
    let s2 = Scenario::from_file(&path, text, g, &D).unwrap();
    let replayed = dir.join("replayed.mcap");
    let mut r = recorder::Recorder::create(&replayed, &s2, &Default::default()).unwrap();
    InProcess::new(&s2).unwrap().run(&mut r).unwrap();
    r.finish(recorder::Ending::Complete).unwrap();
    // Byte for byte: same stamps, same JSON (floats written to round-trip).
    let a = messages(&original, "/aero/loads");
    let b = messages(&replayed, "/aero/loads");
    // Four stages of steps 0..=99, and the last step (100) at its boundary only.
    assert_eq!(a.len(), 4 * 100 + 1);
    assert_eq!(a, b);
    // And the replayed state is the recorded one.
    assert_eq!(
        messages(&original, "/rigid/state"),
        messages(&replayed, "/rigid/state")
    );
}

#[test]
fn a_missing_channel_or_file_is_named() {
    let cfg = |file: &str, topic: &str| {
        let text = format!(
            "name = \"rigid\"\ndiscipline = \"replay\"\nmodule = \"channels\"\n[params]\nfile = \"{file}\"\noutputs = {{ state = \"{topic}\" }}\n"
        );
        toml::from_str::<lockstep::NodeConfig>(&text).unwrap()
    };
    let err = |file: &str, topic: &str| match (replay::DISCIPLINE.build)(
        &cfg(file, topic),
        Path::new("/tmp"),
    ) {
        Ok(_) => panic!("{file} {topic} accepted"),
        Err(e) => e.to_string(),
    };
    let e = err("nope.mcap", "/rigid/state");
    assert!(e.contains("params.file: /tmp/nope.mcap"), "{e}");
}
