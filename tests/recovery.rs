//! Crash-safe recording, end to end: the recorder of a distributed run killed with
//! SIGKILL mid-run leaves a file that `asesim recover` turns into an indexed recording
//! holding an exact prefix of the undisturbed run (whole steps, whole chunks of
//! recorder::chunk_steps = 25 steps of the oscillator's 0.01 s); `run --in-process`
//! interrupted by SIGTERM or SIGINT finalizes its file with every completed step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{
    asesim_run, bin, long_oscillator, read_mcap, run_with_timeout, scratch, wait_timeout,
};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn pid(c: &std::process::Child) -> Pid {
    Pid::from_raw(i32::try_from(c.id()).unwrap())
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_recoverable_prefix_of_the_run() {
    let d = scratch("killrec");
    let scen = long_oscillator(&d, 600.0);
    // The undisturbed run (in-process: the same bytes as distributed).
    let reference = d.join("reference.mcap");
    let r = asesim_run(
        &scen,
        &reference,
        &["--in-process"],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let reference = read_mcap(&reference);

    let out = d.join("killed.mcap");
    let hub = format!("tcp/127.0.0.1:{}", dist::free_port());
    let run = "kill-recorder";
    let mut g = dist::Group::new(&d);
    let listen = ["--listen".to_owned(), hub.clone()];
    g.spawn("clock", dist::command(&scen, run, "clock", &out, &listen));
    let peer = [
        "--connect".to_owned(),
        hub.clone(),
        "--listen".to_owned(),
        "tcp/127.0.0.1:0".to_owned(),
    ];
    for who in ["recorder", "mass_a", "mass_b", "coupling"] {
        g.spawn(who, dist::command(&scen, run, who, &out, &peer));
    }
    // Well under way (joining takes well under a second; 600 s take longer than 4 s).
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        g.running("clock"),
        "the run ended first:\n{}",
        g.all_stderr()
    );
    kill(g.pid("recorder"), Signal::SIGKILL).unwrap();
    let t = Instant::now();
    for (name, st) in g.wait_all(Duration::from_secs(15)) {
        assert!(!st.success(), "{name} exited 0 without the recorder");
    }
    eprintln!("every process gone {:?} after the kill", t.elapsed());

    // Unfinalized: the readers read it up to the open chunk and say so.
    let mut c = Command::new(bin("asesim"));
    c.arg("info").arg(&out);
    let info = run_with_timeout(c, Duration::from_secs(60));
    assert!(info.status.success(), "{}", info.stderr);
    assert!(
        info.stdout
            .contains("WARNING:   the file is truncated at offset")
            && info.stdout.contains("asesim recover"),
        "{}",
        info.stdout
    );

    let fixed = d.join("recovered.mcap");
    let mut c = Command::new(bin("asesim"));
    c.arg("recover").arg(&out).arg("--out").arg(&fixed);
    let r = run_with_timeout(c, Duration::from_secs(60));
    assert!(r.status.success(), "{}", r.stderr);
    eprintln!("{}", r.stdout);
    assert!(
        r.stdout.contains("complete steps") && r.stdout.contains("stopped at offset"),
        "{}",
        r.stdout
    );
    // The mcap crate's reader needs the summary: the recovered file is finalized.
    let rec = read_mcap(&fixed);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted");
    let steps: usize = end["complete_steps"].parse().unwrap();
    assert!(steps >= 100, "only {steps} steps recovered:\n{}", r.stdout);
    assert_eq!(steps % 25, 0, "the file ends at a chunk boundary");
    assert!(
        r.stdout.contains(&format!("kept {steps} complete steps")),
        "{}",
        r.stdout
    );
    // (Besides the Foxglove log, which every recording carries by default.)
    let outputs: Vec<_> = rec
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
        .collect();
    assert_eq!(outputs.len(), 4, "{:?}", rec.messages.keys());
    for (topic, m) in outputs {
        assert_eq!(m.len(), steps, "{topic}");
        // The same values, bit for bit, as the undisturbed run.
        assert_eq!(m[..], reference.messages[topic][..steps], "{topic}");
    }
}

fn interrupted_in_process_run_is_finalized(sig: Signal, name: &str) {
    let d = scratch(name);
    // 20000 s of the oscillator: about a minute in-process, so it is mid-run at 1.5 s.
    let scen = long_oscillator(&d, 20000.0);
    let out = d.join("interrupted.mcap");
    let mut child = Command::new(bin("asesim"))
        .arg("run")
        .arg(&scen)
        .args(["--in-process", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(child.try_wait().unwrap().is_none(), "the run ended first");
    kill(pid(&child), sig).unwrap();
    let st = wait_timeout(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    // It exits (status 1, not killed by the signal) naming the signal and the file.
    assert_eq!(st.code(), Some(1), "{err}");
    assert!(
        err.contains("interrupted") && err.contains("interrupted.mcap"),
        "{err}"
    );
    let rec = read_mcap(&out);
    let end = &rec.metadata["asesim.end"];
    assert_eq!(end["status"], "aborted");
    assert!(end["reason"].contains("interrupted"), "{}", end["reason"]);
    let steps: usize = end["complete_steps"].parse().unwrap();
    assert!(steps > 1000 && steps < 2_000_001, "{steps} steps");
    // (The recorded outputs; the Foxglove channels, on by default, hold fewer.)
    for (topic, m) in rec
        .messages
        .iter()
        .filter(|(t, _)| !t.starts_with("/foxglove/"))
    {
        assert_eq!(m.len(), steps, "{topic}");
        assert_eq!(m.last().unwrap().log_time, (steps as u64 - 1) * 10_000_000);
    }
}

#[test]
fn run_in_process_finalizes_its_file_on_sigterm() {
    interrupted_in_process_run_is_finalized(Signal::SIGTERM, "sigterm");
}

#[test]
fn run_in_process_finalizes_its_file_on_sigint() {
    interrupted_in_process_run_is_finalized(Signal::SIGINT, "sigint");
}
