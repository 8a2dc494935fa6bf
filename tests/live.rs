//! The live view (`asesim run --live`, docs/foxglove.md "Live view") watched by a real
//! client of the Foxglove WebSocket protocol: `@foxglove/ws-protocol`'s FoxgloveClient
//! (npm, pinned in tests/foxglove_live/package-lock.json; tests/run.sh installs it),
//! driven by tests/foxglove_live/client.mjs, which subscribes to every channel the
//! server advertises and keeps every message until the server closes.
//!
//! What is asserted, against the recording the same run wrote:
//! - the advertised channels are the recording's: the same topics, message encoding,
//!   schema names, schema encodings and schema text;
//! - per channel, every message received is the recording's message of that channel at
//!   that log time, with the same JSON bytes, in the recording's order;
//! - on a run paced at real time (distributed, `--realtime 1`: 10 MB/s of JSON for the
//!   missiles-on case) none is missing: the viewer is local and keeps up, so a drop
//!   fails the test. Unpaced (in-process, about 10x real time here, 100 MB/s) a viewer
//!   may fall behind and lose messages, which is what a slow viewer is allowed: there
//!   the received ones must be in the recording, in order, and every channel must
//!   have been received;
//! - the recording is the same bytes as the same run's without `--live`;
//! - a viewer that subscribes to everything and then never reads does not stop the run
//!   (it ends, whatever the viewer does) or change its bytes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{bin, read_mcap, root, run_with_timeout, scratch, wait_timeout, Recording};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

/// Installs tests/foxglove_live's pinned npm packages once (tests/run.sh does it first).
fn install_npm() {
    static ONCE: Mutex<()> = Mutex::new(());
    let _g = ONCE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = root().join("tests/foxglove_live");
    if dir.join("node_modules/@foxglove/ws-protocol").exists()
        && dir.join("node_modules/ws").exists()
    {
        return;
    }
    let out = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund", "--prefix"])
        .arg(&dir)
        .output()
        .expect("npm (node) is needed for the live view's client");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The client, connecting to `port` (it retries until the server listens).
fn viewer(port: u16, out: &Path, stall: bool) -> Child {
    let mut c = Command::new("node");
    c.arg(root().join("tests/foxglove_live/client.mjs"))
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if stall {
        c.arg("--stall");
    }
    c.spawn()
        .expect("node is needed for the live view's client")
}

/// What the client saw.
struct Seen {
    protocol: String,
    /// topic -> (message encoding, schema name, schema encoding, schema)
    channels: BTreeMap<String, (String, String, String, String)>,
    /// topic -> (log time, data), in arrival order.
    messages: BTreeMap<String, Vec<(u64, String)>>,
    count: usize,
    /// The server's capabilities and its time messages (simulation time, ns).
    capabilities: Vec<String>,
    times: Vec<u64>,
}

fn read_seen(path: &Path) -> Seen {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("the client wrote no {}: {e}", path.display()));
    let v: Value = serde_json::from_str(&text).unwrap();
    let s = |v: &Value| v.as_str().unwrap_or_default().to_owned();
    let mut channels = BTreeMap::new();
    for c in v["channels"].as_array().unwrap() {
        channels.insert(
            s(&c["topic"]),
            (
                s(&c["encoding"]),
                s(&c["schemaName"]),
                s(&c["schemaEncoding"]),
                s(&c["schema"]),
            ),
        );
    }
    let mut messages: BTreeMap<String, Vec<(u64, String)>> = BTreeMap::new();
    let all = v["messages"].as_array().unwrap();
    for m in all {
        messages
            .entry(s(&m["topic"]))
            .or_default()
            .push((s(&m["log_time_ns"]).parse().unwrap(), s(&m["data"])));
    }
    Seen {
        protocol: s(&v["protocol"]),
        channels,
        messages,
        count: all.len(),
        capabilities: v["capabilities"]
            .as_array()
            .unwrap()
            .iter()
            .map(s)
            .collect(),
        times: v["times"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| s(&t["t_ns"]).parse().unwrap())
            .collect(),
    }
}

/// The assertions of the module's docs; `all`: none may be missing.
fn check_seen_is_recording(seen: &Seen, rec: &Recording, what: &str, all: bool) {
    assert_eq!(seen.protocol, "foxglove.sdk.v1", "{what}: subprotocol");
    let want: BTreeMap<String, (String, String, String, String)> = rec
        .channels
        .iter()
        .map(|(t, (sn, se, me))| {
            let schema = String::from_utf8(rec.schemas[sn].clone()).unwrap();
            (t.clone(), (me.clone(), sn.clone(), se.clone(), schema))
        })
        .collect();
    assert_eq!(
        seen.channels.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>(),
        "{what}: the advertised topics are the recording's"
    );
    for (t, w) in &want {
        assert_eq!(&seen.channels[t], w, "{what}: channel {t}");
    }
    let (mut total, mut received) = (0, 0);
    for (t, msgs) in &rec.messages {
        let got = seen.messages.get(t).map(Vec::as_slice).unwrap_or_default();
        assert!(!got.is_empty(), "{what}: nothing received on {t}");
        // Each received message is the next recorded one at its log time (a log time
        // may hold several messages of the log channel: the first not yet matched).
        let mut k = 0;
        for (i, g) in got.iter().enumerate() {
            while k < msgs.len() && msgs[k].log_time < g.0 {
                assert!(
                    !all,
                    "{what}: {t}: the message at {} ns was not received",
                    msgs[k].log_time
                );
                k += 1;
            }
            let Some(m) = msgs.get(k).filter(|m| m.log_time == g.0) else {
                panic!("{what}: {t}: received message {i} at {} ns, which the recording has not (or not in this order)", g.0);
            };
            assert!(
                g.1.as_bytes() == m.data.as_slice(),
                "{what}: {t} message {i} (t {} ns): the {} bytes received differ from the recording's {}",
                m.log_time,
                g.1.len(),
                m.data.len()
            );
            k += 1;
        }
        if all {
            assert_eq!(
                got.len(),
                msgs.len(),
                "{what}: {t}: {} messages received of the {} recorded",
                got.len(),
                msgs.len()
            );
        }
        total += msgs.len();
        received += got.len();
    }
    assert_eq!(
        seen.count, received,
        "{what}: messages received on no recorded channel"
    );
    // The simulation time, for a viewer that stamps messages with the server's time
    // (Lichtblick): advertised, sent, only forward, each a recorded step's log time.
    assert!(
        seen.capabilities.iter().any(|c| c == "time"),
        "{what}: the server does not advertise its time: {:?}",
        seen.capabilities
    );
    assert!(!seen.times.is_empty(), "{what}: no time message");
    assert!(
        seen.times.windows(2).all(|w| w[0] < w[1]),
        "{what}: the time went back or repeated"
    );
    let log_times: std::collections::BTreeSet<u64> = rec
        .messages
        .values()
        .flat_map(|m| m.iter().map(|x| x.log_time))
        .collect();
    assert!(
        seen.times.iter().all(|t| log_times.contains(t)),
        "{what}: a time message that is no recorded log time"
    );
    eprintln!("{what}: {received} of the {total} recorded messages received");
}

/// `asesim run SCENARIO --out OUT ARGS... --live=127.0.0.1:PORT --live-wait` with a
/// client; returns the run's (status, stderr, the wall its summary gives) and the client.
fn run_watched(
    scenario: &Path,
    out: &Path,
    args: &[&str],
    seen: &Path,
    stall: bool,
) -> (std::process::ExitStatus, String, String, Child) {
    let port = free_port();
    let mut run = Command::new(bin("asesim"))
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(args)
        .arg(format!("--live=127.0.0.1:{port}"))
        .arg("--live-wait")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let client = viewer(port, seen, stall);
    let status = wait_timeout(&mut run, Duration::from_secs(300));
    let mut out = String::new();
    run.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let mut err = String::new();
    run.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    (status, err, summary_wall(&out), client)
}

/// The "wall X s" of a run's summary (the run itself: after the wait for a viewer,
/// before the live view's linger).
fn summary_wall(stdout: &str) -> String {
    stdout
        .split_whitespace()
        .collect::<Vec<_>>()
        .windows(3)
        .find(|w| w[0] == "wall" && w[2] == "s")
        .map(|w| format!("{} s", w[1]))
        .unwrap_or_else(|| "?".into())
}

fn finish_client(mut c: Child) -> String {
    let status = wait_timeout(&mut c, Duration::from_secs(60));
    let mut out = String::new();
    c.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let mut err = String::new();
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "the client failed: {out}{err}");
    out
}

/// The default run (missiles on: its Foxglove scene, transforms and log too) in-process:
/// what a fast viewer receives is the recording; the file is the same bytes with and
/// without a viewer, and with one that never reads.
#[test]
fn a_viewer_receives_what_is_recorded_and_changes_nothing() {
    install_npm();
    let dir = scratch("live-f16");
    let scenario = root().join("configs/scenarios/f16_missiles_on.toml");
    let plain = dir.join("plain.mcap");
    let ran = asesim_tests::asesim_run(
        &scenario,
        &plain,
        &["--in-process"],
        Duration::from_secs(300),
    );
    assert!(ran.status.success(), "{}", ran.stderr);
    let plain_bytes = std::fs::read(&plain).unwrap();
    let rec = read_mcap(&plain);
    assert!(rec.channels.contains_key(recorder::foxglove::SCENE_TOPIC));

    // A viewer that reads everything.
    let (watched, seen_path) = (dir.join("watched.mcap"), dir.join("seen.json"));
    let (status, err, wall_fast, client) =
        run_watched(&scenario, &watched, &["--in-process"], &seen_path, false);
    assert!(status.success(), "{err}");
    assert!(err.contains("live view: ws://localhost:"), "{err}");
    finish_client(client);
    let seen = read_seen(&seen_path);
    check_seen_is_recording(
        &seen,
        &read_mcap(&watched),
        "in-process, fast viewer",
        false,
    );
    assert!(
        std::fs::read(&watched).unwrap() == plain_bytes,
        "the recording watched live differs from the same run's without --live"
    );

    // A viewer that subscribes to everything, then never reads: the run still ends,
    // with the same bytes, and what the viewer did not take is dropped.
    let (stalled, seen_path) = (dir.join("stalled.mcap"), dir.join("stalled.json"));
    let (status, err, wall_stalled, mut client) =
        run_watched(&scenario, &stalled, &["--in-process"], &seen_path, true);
    assert!(status.success(), "{err}");
    assert!(
        std::fs::read(&stalled).unwrap() == plain_bytes,
        "the recording with a viewer that never reads differs from the same run's without --live"
    );
    // The client subscribed (the run waited for it), then stopped reading: it is ours
    // to end.
    let _ = client.kill();
    let _ = client.wait();
    let mut out = String::new();
    client
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    assert!(
        out.contains(&format!("subscribed {}", rec.channels.len())),
        "the stalled client did not subscribe to every channel: {out}"
    );
    // Not a timed assertion: the figures, for the reader of the test's output.
    eprintln!(
        "run's wall: without --live {}, fast viewer {wall_fast}, viewer that never reads {wall_stalled}",
        summary_wall(&ran.stdout)
    );
}

/// Distributed and paced at real time: the recorder process serves the live view, and a
/// local viewer receives every message.
#[test]
fn a_distributed_paced_run_is_served_by_its_recorder() {
    install_npm();
    let dir = scratch("live-dist");
    let scenario = root().join("configs/scenarios/f16_missiles_on.toml");
    let plain = dir.join("plain.mcap");
    let mut c = Command::new(bin("asesim"));
    c.arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&plain)
        .args(["--realtime", "1"]);
    let ran = run_with_timeout(c, Duration::from_secs(300));
    assert!(ran.status.success(), "{}", ran.stderr);
    let (watched, seen_path) = (dir.join("watched.mcap"), dir.join("seen.json"));
    let (status, err, _, client) =
        run_watched(&scenario, &watched, &["--realtime", "1"], &seen_path, false);
    assert!(status.success(), "{err}");
    finish_client(client);
    check_seen_is_recording(
        &read_seen(&seen_path),
        &read_mcap(&watched),
        "distributed, --realtime 1",
        true,
    );
    assert!(
        std::fs::read(&watched).unwrap() == std::fs::read(&plain).unwrap(),
        "the distributed recording watched live differs from the same run's without --live"
    );
}

/// Bad addresses are refused naming the flag's value; a port in use names the address.
#[test]
fn a_bad_or_busy_address_is_refused() {
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let dir = scratch("live-bad");
    let mut c = Command::new(bin("asesim"));
    c.arg("run")
        .arg(&scenario)
        .arg("--in-process")
        .arg("--out")
        .arg(dir.join("x.mcap"))
        .arg("--live=nowhere:notaport");
    let ran = run_with_timeout(c, Duration::from_secs(60));
    assert!(!ran.status.success());
    assert!(ran.stderr.contains("'nowhere:notaport'"), "{}", ran.stderr);
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let mut c = Command::new(bin("asesim"));
    c.arg("run")
        .arg(&scenario)
        .arg("--in-process")
        .arg("--out")
        .arg(dir.join("y.mcap"))
        .arg(format!("--live={port}"));
    let ran = run_with_timeout(c, Duration::from_secs(60));
    assert!(!ran.status.success());
    assert!(
        ran.stderr
            .contains(&format!("live view: cannot listen on 127.0.0.1:{port}")),
        "{}",
        ran.stderr
    );
    drop(busy);
}

/// `asesim deploy --live --live-wait` (two "hosts" on this machine, the peer deployment
/// of tests/deploy.rs with a join timeout of 1 s): the run waits for a viewer well past
/// the deployment's join timeout, then runs when one subscribes, and records the same
/// bytes as the same run in-process without a viewer.
#[test]
fn a_deployment_waits_for_its_viewer() {
    install_npm();
    let d = scratch("live-deploy");
    let scen = dist::oscillator_variant(&d, "osc.toml", 5.0, &[]);
    let run_id = "osc-deploy-peers";
    let reference = d.join("ref.mcap");
    dist::reference(&scen, run_id, &reference);
    let out = d.join("run.mcap");
    let text =
        std::fs::read_to_string(root().join("configs/deploy/oscillator_peers_loopback.toml"))
            .unwrap()
            .replace("../scenarios/oscillator.toml", &scen.display().to_string())
            .replace(
                "recordings/osc-deploy-peers.mcap",
                &out.display().to_string(),
            )
            .replace("17447", &free_port().to_string())
            .replace(
                "run_id = \"osc-deploy-peers\"\n",
                "run_id = \"osc-deploy-peers\"\njoin_timeout_s = 1.0\n",
            );
    assert!(text.contains("join_timeout_s = 1.0"), "{text}");
    let file = d.join("deploy.toml");
    std::fs::write(&file, text).unwrap();
    let f = file.display().to_string();
    let port = free_port();
    let live = format!("--live=127.0.0.1:{port}");
    let deploy = |host: &str| {
        let mut c = Command::new(bin("asesim"));
        c.args(["deploy", &f, "--host", host, &live, "--live-wait"]);
        c
    };
    let mut g = dist::Group::new(&d);
    g.spawn("two", deploy("two"));
    std::thread::sleep(Duration::from_millis(500));
    g.spawn("one", deploy("one"));
    // Four times the join timeout with no viewer: both hosts still waiting (the run
    // alone takes well under a second).
    std::thread::sleep(Duration::from_secs(4));
    assert!(
        g.running("one") && g.running("two"),
        "the deployment did not wait for its viewer:\n{}",
        g.all_stderr()
    );
    let seen_path = d.join("seen.json");
    let client = viewer(port, &seen_path, false);
    g.expect_success(Duration::from_secs(120));
    finish_client(client);
    check_seen_is_recording(
        &read_seen(&seen_path),
        &read_mcap(&out),
        "asesim deploy --live-wait",
        false,
    );
    assert!(
        std::fs::read(&out).unwrap() == std::fs::read(&reference).unwrap(),
        "the deployment watched live differs from the same run in-process without --live"
    );
}
