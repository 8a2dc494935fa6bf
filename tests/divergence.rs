//! `[run.stop_on_divergence]` end to end, as real processes: the typical section above
//! its flutter speed stops early with status "diverged" and a file complete up to the
//! stop; below it the same setting runs to the end. Also the Foxglove log of a
//! distributed run (nodes joining and leaving, the instability) and its determinism.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch, Recording};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(180);

fn run(scenario: &str, out: &Path, extra: &[&str]) -> Recording {
    let r = asesim_run(
        &root().join("tests/configs").join(scenario),
        out,
        extra,
        TIMEOUT,
    );
    assert!(
        r.status.success(),
        "asesim run {scenario} {extra:?} failed: {}\n{}",
        r.stdout,
        r.stderr
    );
    read_mcap(out)
}

fn log_lines(rec: &Recording) -> Vec<(u64, u8, String)> {
    rec.messages["/foxglove/log"]
        .iter()
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            (
                m.log_time,
                v["level"].as_u64().unwrap() as u8,
                v["message"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

#[test]
fn an_unstable_run_stops_early_and_a_stable_one_runs_to_the_end() {
    let d = scratch("diverge");
    let rec = run("typical_section_diverging.toml", &d.join("div.mcap"), &[]);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "diverged", "{end:?}");
    // The flutter mode grows at about 0.10 1/s: a 30 s window has grown e^3 = 20 > 4
    // at the first check with a whole window, t = 30 s (step 600 of 3000), so the
    // stop falls exactly there.
    assert_eq!(end["diverged_step"], "600", "{end:?}");
    assert_eq!(end["complete_steps"], "601", "{end:?}");
    assert!(end["diverged_damping_ratio"].parse::<f64>().unwrap() < 0.0);
    assert!(end["reason"].contains("diverges at t = 30 s"), "{end:?}");
    // Steps recorded == steps completed: every channel holds steps 0..=600 and no more.
    // (The recorded outputs; the Foxglove channels, on by default, hold fewer.)
    for (topic, m) in rec
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
    {
        assert_eq!(m.len(), 601, "{topic}");
        assert_eq!(m.last().unwrap().log_time, 30_000_000_000, "{topic}");
    }
    // The in-process run decides at the same step: the same file byte for byte (the
    // decision is a function of the recorded values, not of timing).
    run(
        "typical_section_diverging.toml",
        &d.join("inproc.mcap"),
        &["--in-process"],
    );
    assert_eq!(
        std::fs::read(d.join("div.mcap")).unwrap(),
        std::fs::read(d.join("inproc.mcap")).unwrap()
    );
    // Below the flutter speed the same watch lets the run finish.
    let ok = run(
        "typical_section_stable_watched.toml",
        &d.join("ok.mcap"),
        &[],
    );
    assert_eq!(ok.metadata["asesim.end"]["status"], "complete");
    for (topic, m) in ok
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
    {
        assert_eq!(m.len(), 3001, "{topic}");
    }
}

#[test]
fn the_foxglove_log_of_a_distributed_run_is_deterministic() {
    let d = scratch("diverge-log");
    let a = run(
        "typical_section_diverging.toml",
        &d.join("a.mcap"),
        &["--foxglove"],
    );
    run(
        "typical_section_diverging.toml",
        &d.join("b.mcap"),
        &["--foxglove"],
    );
    // Same configuration, same file: the log holds simulation times and only events
    // that every run has (joins in scenario order, not in the order they happened).
    assert_eq!(
        std::fs::read(d.join("a.mcap")).unwrap(),
        std::fs::read(d.join("b.mcap")).unwrap()
    );
    let log = log_lines(&a);
    let text: Vec<&str> = log.iter().map(|l| l.2.as_str()).collect();
    assert!(
        text[0].starts_with("run typical_section_diverging started"),
        "{text:?}"
    );
    assert!(
        text[1].starts_with("node 'wing' joined (elastic / modal"),
        "{text:?}"
    );
    assert!(text[2].starts_with("node 'aero' joined"), "{text:?}");
    // Joins at the first step's time (t0 = 0), the rest at the stop (t = 30 s).
    assert_eq!(log[1].0, 0);
    let find = |p: &str| {
        log.iter()
            .find(|l| l.2.starts_with(p))
            .unwrap_or_else(|| panic!("no '{p}' in {text:?}"))
    };
    let inst = find("instability: /wing/strips:twist_rad[0] diverges at t = 30 s");
    assert_eq!((inst.0, inst.1), (30_000_000_000, 3));
    let leave = find("node 'wing' leaves: stopped by the coordinator after step 600");
    assert_eq!(leave.0, 30_000_000_000);
    let last = log.last().unwrap();
    assert!(
        last.2
            .starts_with("run stopped early, diverged, after 601 complete steps"),
        "{last:?}"
    );
    validate(&a, &d);
}

/// A node killed mid-run: the log of the aborted recording names it (the abort reason
/// from the coordinator, ERROR), after the joins.
#[test]
fn a_lost_node_is_in_the_log() {
    use std::process::{Command, Stdio};
    let d = scratch("diverge-lost");
    let scenario = asesim_tests::long_oscillator(&d, 600.0);
    let out = d.join("lost.mcap");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let hub = format!("tcp/127.0.0.1:{port}");
    let s = lockstep::Scenario::load(&scenario, asesim_nodes::DISCIPLINES).unwrap();
    let base = |b: &str| {
        let mut c = Command::new(asesim_tests::bin(b));
        c.arg("--scenario")
            .arg(&scenario)
            .args(["--run-id", "lost"])
            .env(msgs::KEY_ENV, asesim_tests::TEST_KEY)
            .stderr(Stdio::null());
        c
    };
    let mut children = Vec::new();
    let mut c = base("asesim-clock");
    c.args(["--listen", &hub, "--realtime", "5"]);
    children.push(("clock".to_owned(), c.spawn().unwrap()));
    let mut c = base("asesim-recorder");
    c.args([
        "--connect",
        &hub,
        "--listen",
        "tcp/127.0.0.1:0",
        "--foxglove",
        "--out",
    ])
    .arg(&out);
    children.push(("recorder".to_owned(), c.spawn().unwrap()));
    for n in &s.nodes {
        let mut c = base(n.discipline.binary);
        c.args([
            "--connect",
            &hub,
            "--listen",
            "tcp/127.0.0.1:0",
            "--node",
            &n.config.name,
        ]);
        children.push((n.config.name.clone(), c.spawn().unwrap()));
    }
    std::thread::sleep(Duration::from_millis(2500));
    let victim = children.iter_mut().find(|(n, _)| n == "mass_b").unwrap();
    victim.1.kill().unwrap();
    for (_, c) in &mut children {
        asesim_tests::wait_timeout(c, Duration::from_secs(20));
    }
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "aborted");
    let log = log_lines(&rec);
    let text: Vec<&str> = log.iter().map(|l| l.2.as_str()).collect();
    assert!(
        text.iter().any(|t| t.starts_with("node 'mass_b' joined")),
        "{text:?}"
    );
    let last = log.last().unwrap();
    assert_eq!(last.1, 4, "{last:?}");
    assert!(
        last.2.starts_with("run aborted after") && last.2.contains("mass_b"),
        "{last:?}"
    );
    validate(&rec, &d);
}

/// Every Foxglove message against the official schemas, with ajv (as
/// nodes/recorder/tests/foxglove.rs does; tests/run.sh installs the npm packages).
fn validate(rec: &Recording, dir: &Path) {
    let fox = root().join("tests/foxglove");
    if !fox.join("node_modules/@foxglove/schemas").exists() {
        let out = std::process::Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--prefix"])
            .arg(&fox)
            .output()
            .expect("npm (node) is needed to check the Foxglove schemas");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let mut lines = String::new();
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for (topic, msgs) in rec
        .messages
        .iter()
        .filter(|(t, _)| t.starts_with("/foxglove/"))
    {
        let (schema, se, me) = &rec.channels[topic];
        for (i, m) in msgs.iter().enumerate() {
            let line = serde_json::json!({
                "topic": topic,
                "index": i,
                "schema_name": schema,
                "schema_encoding": se,
                "schema_text": String::from_utf8(rec.schemas[schema].clone()).unwrap(),
                "message_encoding": me,
                "data": String::from_utf8(m.data.clone()).unwrap(),
            });
            lines.push_str(&line.to_string());
            lines.push('\n');
        }
        count.insert(topic, msgs.len());
    }
    let file = dir.join("foxglove.jsonl");
    std::fs::write(&file, lines).unwrap();
    let out = std::process::Command::new("node")
        .arg(fox.join("validate.mjs"))
        .arg(&file)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let n: usize = count.values().sum();
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains(&format!("{n} passed, 0 failed")),
        "{count:?}: {text}"
    );
}
