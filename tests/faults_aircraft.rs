//! Faults on every process of a real aircraft run (issue 13 item 2): for the
//! missiles-on check case and the complete model (configs/scenarios/f16_missiles_on.toml
//! and f16_complete.toml, cut to 1 s simulated and paced at 0.2x real time so that a
//! fault lands mid-run), each process in turn (every node, the recorder, the
//! coordinator) is killed with SIGKILL, and, in another run, stopped with SIGSTOP past
//! the default 1.5 s hang timeout. Each time:
//! - the fault is detected within 2 s of the signal (the coordinator's error, or for
//!   the coordinator itself every other process gone) and the error names the process;
//! - every other process exits non-zero, all within 3 s of the signal;
//! - the recording holds every completed step, each byte for byte the undisturbed
//!   run's (the in-process run), as many as the coordinator's report says, and that
//!   count agrees with the step the report names (the run reached step S: steps
//!   0..S-1 are complete, step S may be).
//!
//! And a run in which aircraft nodes, the recorder and the coordinator are each paused
//! for 0.6 s (SIGSTOP, SIGCONT: within the timeout) is byte-identical to the in-process
//! run.
//!
//! The runs of one scenario go two at a time (the paced runs use about a sixth of a
//! cpu each): the whole file takes about 1.5 min on 2 cores.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{bin, read_mcap, root, run_with_timeout, scratch, Recording};
use dist::{
    assert_prefix, command, free_port, hub_opts, peer_opts, reference, step_named, Group,
    RECORD_BATCH_STEPS,
};
use nix::sys::signal::{kill, Signal};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const REALTIME: &str = "0.2";
/// Detection bound (issue 13): signal to the coordinator's error.
const DETECT: Duration = Duration::from_secs(2);
/// Signal to every other process gone (the recorder finalizes its file first).
const GONE: Duration = Duration::from_secs(3);

/// A copy of a shipped scenario, cut to `t_end_s`, with its relative paths made absolute.
fn short_copy(name: &str, t_end_s: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/scenarios").join(name)).unwrap();
    let r = root();
    let text = text
        .replace("\"../../", &format!("\"{}/", r.display()))
        .replace("\"../", &format!("\"{}/configs/", r.display()))
        .replace("t_end_s = 3.0", &format!("t_end_s = {t_end_s}"));
    let out = dir.join(name);
    std::fs::write(&out, text).unwrap();
    out
}

/// The run's processes as the tests name them: "clock", "recorder" and every node.
fn processes(scen: &Path) -> Vec<String> {
    let s = lockstep::Scenario::load(scen, asesim_nodes::DISCIPLINES).unwrap();
    let mut v = vec!["clock".to_owned(), "recorder".to_owned()];
    v.extend(s.nodes.iter().map(|n| n.config.name.clone()));
    v
}

fn start(scen: &Path, run_id: &str, out: &Path, dir: &Path, procs: &[String]) -> Group {
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(dir);
    for who in procs {
        let opts = if who == "clock" {
            hub_opts(&hub)
        } else {
            peer_opts(&hub)
        };
        let mut c = command(scen, run_id, who, out, &opts);
        if who == "clock" {
            c.args(["--realtime", REALTIME]);
        }
        g.spawn(who, c);
    }
    g
}

/// Waits (at most 20 s) until every process has joined and the run is well under
/// way: the recording has grown past `size` (a fifth of the whole run's file: the
/// recorder closes a chunk every 0.25 s simulated, a quarter of these runs).
fn under_way(g: &mut Group, out: &Path, procs: &[String], size: u64) {
    let t = Instant::now();
    loop {
        for n in procs {
            assert!(
                g.running(n),
                "{n} ended before the fault\n{}",
                g.all_stderr()
            );
        }
        if std::fs::metadata(out).map_or(0, |m| m.len()) > size {
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the run did not get under way\n{}",
            g.all_stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What one fault did, for the report of the test.
#[derive(Debug)]
struct Seen {
    detect: Duration,
    gone: Duration,
    complete: u64,
}

fn fault(scen: &Path, full: &(Recording, u64), dir: &Path, victim: &str, sig: Signal) -> Seen {
    let (full, size) = (&full.0, full.1);
    let procs = processes(scen);
    let tag = format!(
        "{}-{victim}",
        if sig == Signal::SIGKILL {
            "kill"
        } else {
            "stop"
        }
    );
    let d = dir.join(&tag);
    std::fs::create_dir_all(&d).unwrap();
    let out = d.join("run.mcap");
    let run_id = tag.replace('_', "-");
    let mut g = start(scen, &run_id, &out, &d, &procs);
    under_way(&mut g, &out, &procs, size / 5);
    let t = Instant::now();
    kill(g.pid(victim), sig).unwrap();
    let others: Vec<&String> = procs.iter().filter(|p| *p != victim).collect();
    let (mut detect, mut gone) = (None, None);
    while gone.is_none() {
        if detect.is_none() && victim != "clock" && g.stderr("clock").contains("aborting") {
            detect = Some(t.elapsed());
        }
        // The coordinator itself: detected when the first of the others says it is
        // gone (each exits right after; every one gone is the GONE bound).
        if detect.is_none()
            && victim == "clock"
            && others
                .iter()
                .any(|n| g.stderr(n).contains("the coordinator went"))
        {
            detect = Some(t.elapsed());
        }
        if others.iter().all(|n| !g.running(n)) {
            gone = Some(t.elapsed());
        }
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "{tag}: the run did not end\n{}",
            g.all_stderr()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let gone = gone.unwrap();
    let detect = detect.unwrap_or(gone);
    for n in &others {
        let st = g.child(n).try_wait().unwrap().unwrap();
        assert!(!st.success(), "{tag}: {n} exited 0\n{}", g.all_stderr());
    }
    assert!(detect < DETECT, "{tag}: detected after {detect:?}");
    assert!(
        gone < GONE,
        "{tag}: every other process gone after {gone:?}"
    );
    let clock = g.stderr("clock");
    let name = match victim {
        "recorder" => "_recorder",
        n => n,
    };
    if victim == "clock" {
        for n in &others {
            let e = g.stderr(n);
            assert!(
                e.contains("coordinator went away") || e.contains("coordinator went silent"),
                "{tag}: {n} said: {e}"
            );
        }
    } else {
        let what = if sig == Signal::SIGKILL {
            "died"
        } else {
            "stopped answering"
        };
        assert!(
            clock.contains(&format!("node '{name}' {what}")),
            "{tag}: coordinator said: {clock}"
        );
    }
    if victim == "recorder" {
        // Nothing finalized the file: rebuilt from its chunks, it is a prefix of the
        // undisturbed run.
        let whole = d.join("recovered.mcap");
        let mut c = Command::new(bin("asesim"));
        c.arg("recover").arg(&out).arg("--out").arg(&whole);
        let r = run_with_timeout(c, Duration::from_secs(60));
        assert!(
            r.status.success(),
            "{tag}: recover: {}{}",
            r.stdout,
            r.stderr
        );
        let rec = read_mcap(&whole);
        let complete = rec.messages.values().map(Vec::len).min().unwrap_or(0);
        assert!(complete > 0, "{tag}: nothing recovered");
        assert_prefix(&rec, full, complete);
        return Seen {
            detect,
            gone,
            complete: complete as u64,
        };
    }
    let rec = read_mcap(&out);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted", "{tag}: {end:?}");
    let complete: u64 = end["complete_steps"].parse().unwrap();
    assert!(complete > 20, "{tag}: only {complete} steps recorded");
    assert_prefix(&rec, full, complete as usize);
    // Each channel of a step holds exactly the complete steps (none beyond, none
    // missing); the Foxglove channels are not one message per step.
    for (topic, m) in rec
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
    {
        assert_eq!(m.len() as u64, complete, "{tag}: {topic}");
    }
    if victim != "clock" {
        assert!(
            clock.contains(&format!("the recording holds {complete} complete steps")),
            "{tag}: coordinator said: {clock}"
        );
        // The final error line (the first, "aborting ...", is said at detection).
        let last = clock
            .lines()
            .find(|l| l.contains("error:"))
            .unwrap_or_default();
        assert!(last.contains("run stopped at step"), "{tag}: {clock}");
        let (step, _) = step_named(last).unwrap_or_else(|| panic!("{tag}: {clock}"));
        // Steps before S are complete, S may be; a node killed or stopped took its
        // unsent record batch (at most RECORD_BATCH_STEPS steps) with it.
        assert!(
            step.saturating_sub(RECORD_BATCH_STEPS) <= complete && complete <= step + 1,
            "{tag}: the report names step {step}, the recording holds {complete} steps"
        );
    }
    Seen {
        detect,
        gone,
        complete,
    }
}

/// Every process of `name` killed, then stopped, in runs two at a time.
fn every_process(name: &str) {
    let dir = scratch(&format!("faults-{}", name.replace('.', "-")));
    let scen = short_copy(name, 1.0, &dir);
    let full = reference(&scen, "ref", &dir.join("ref.mcap"));
    let full = (full, std::fs::metadata(dir.join("ref.mcap")).unwrap().len());
    let mut cases: Vec<(String, Signal)> = Vec::new();
    for p in processes(&scen) {
        cases.push((p.clone(), Signal::SIGKILL));
        cases.push((p, Signal::SIGSTOP));
    }
    let queue = Mutex::new(cases);
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let Some((victim, sig)) = queue.lock().unwrap().pop() else {
                    return;
                };
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    fault(&scen, &full, &dir, &victim, sig)
                }));
                results.lock().unwrap().push((victim, sig, r));
            });
        }
    });
    let mut failed = Vec::new();
    for (victim, sig, r) in results.into_inner().unwrap() {
        match r {
            // The measurements docs/distributed.md quotes (run with --nocapture).
            Ok(seen) => eprintln!(
                "{name}: {sig:?} {victim}: named after {:.3} s, every other process gone after {:.3} s, {} complete steps",
                seen.detect.as_secs_f64(),
                seen.gone.as_secs_f64(),
                seen.complete
            ),
            Err(e) => {
                let msg = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_default();
                failed.push(format!("{sig:?} {victim}: {msg}"));
            }
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n\n"));
}

#[test]
fn every_process_of_the_missiles_on_case_killed_and_stopped() {
    every_process("f16_missiles_on.toml");
}

#[test]
fn every_process_of_the_complete_model_killed_and_stopped() {
    every_process("f16_complete.toml");
}

#[test]
fn pausing_aircraft_nodes_within_the_timeout_changes_nothing() {
    let dir = scratch("faults-pause");
    let scen = short_copy("f16_complete.toml", 1.5, &dir);
    reference(&scen, "pause", &dir.join("ref.mcap"));
    let size = std::fs::metadata(dir.join("ref.mcap")).unwrap().len();
    let out = dir.join("run.mcap");
    let procs = processes(&scen);
    let mut g = start(&scen, "pause", &out, &dir, &procs);
    under_way(&mut g, &out, &procs, size / 6);
    for victim in ["aero", "fcs", "modes", "recorder", "clock"] {
        assert!(
            g.running("clock"),
            "the run ended before {victim} was paused"
        );
        kill(g.pid(victim), Signal::SIGSTOP).unwrap();
        std::thread::sleep(Duration::from_millis(600));
        kill(g.pid(victim), Signal::SIGCONT).unwrap();
        std::thread::sleep(Duration::from_millis(300));
    }
    g.expect_success(Duration::from_secs(60));
    assert_eq!(read_mcap(&out).metadata["asesim.end"]["status"], "complete");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(dir.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}
