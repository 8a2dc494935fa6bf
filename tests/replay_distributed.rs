//! The replay node as a process of its own: a recording's /rigid/state, republished by
//! `asesim-replay` under the lockstep into a fresh `asesim-aero` node (both separate
//! processes of a distributed `asesim run`), gives the recorded /aero/loads byte for
//! byte (issue 7, item 4; nodes/replay/tests/replay.rs checks the same in-process).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch};
use lockstep::scenario::{load_toml, ScenarioFile};
use std::path::Path;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(180);

/// The scenario `f`, with its relative config paths made absolute (it is written into
/// a scratch folder), as TOML text.
fn write(f: &ScenarioFile, path: &Path) {
    let dir = root().join("configs/scenarios");
    let mut f = f.clone();
    for n in &mut f.node {
        for k in ["aero_file", "mass_file", "engine_file"] {
            if let Some(v) = n.params.get(k).and_then(|v| v.as_str()) {
                let abs = dir.join(v).canonicalize().unwrap();
                n.params.insert(k.into(), abs.display().to_string().into());
            }
        }
    }
    std::fs::write(path, toml::to_string(&f).unwrap()).unwrap();
}

#[test]
fn replayed_state_into_a_fresh_aero_process_gives_the_recorded_loads() {
    let d = scratch("replay-dist");
    // 1. The F-16 in level flight for 1 s, every RK4 stage recorded, distributed.
    let (mut f, _): (ScenarioFile, String) =
        load_toml(&root().join("configs/scenarios/f16_level.toml")).unwrap();
    f.run.t_end_s = 1.0;
    f.record.stages = true;
    let original_scn = d.join("original.toml");
    write(&f, &original_scn);
    let original = d.join("original.mcap");
    let r = asesim_run(&original_scn, &original, &[], TIMEOUT);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    // 2. The rigid body (and the engine) replaced by a replay node serving the
    //    recorded /rigid/state at every stage; the aero node is a fresh process.
    let mut g = f.clone();
    g.run.name = "f16_level_replayed".into();
    g.node.retain(|n| n.name != "engine");
    let rigid = g.node.iter_mut().find(|n| n.name == "rigid").unwrap();
    rigid.discipline = "replay".into();
    rigid.module = "channels".into();
    rigid.inputs.clear();
    rigid.params = toml::toml! { outputs = { state = "/rigid/state" } };
    rigid
        .params
        .insert("file".into(), original.display().to_string().into());
    let replay_scn = d.join("replayed.toml");
    write(&g, &replay_scn);
    let replayed = d.join("replayed.mcap");
    let r = asesim_run(&replay_scn, &replayed, &[], TIMEOUT);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let a = read_mcap(&original);
    let b = read_mcap(&replayed);
    // Four stages of steps 0..=99 and the last step's boundary: 401 messages, each the
    // same bytes at the same stamp.
    let (la, lb) = (&a.messages["/aero/loads"], &b.messages["/aero/loads"]);
    assert_eq!(la.len(), 4 * 100 + 1);
    assert_eq!(la.len(), lb.len());
    for (i, (x, y)) in la.iter().zip(lb).enumerate() {
        assert_eq!(x.log_time, y.log_time, "message {i}");
        assert_eq!(x.data, y.data, "/aero/loads message {i} differs");
    }
    assert_eq!(a.messages["/rigid/state"], b.messages["/rigid/state"]);
    assert_eq!(b.metadata["asesim.end"]["status"], "complete");
}
