//! `asesim info FILE | head -1`: a reader that goes away mid-output ends the command
//! quietly (status 141, as a C tool killed by SIGPIPE), never with a Rust panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, bin, root, scratch};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    let d = scratch("pipe");
    let out = d.join("osc.mcap");
    let r = asesim_run(
        &root().join("configs/scenarios/oscillator.toml"),
        &out,
        &["--in-process"],
        Duration::from_secs(60),
    );
    assert!(r.status.success(), "{}", r.stderr);
    // The reader goes away at once, before `info` has read the file and printed
    // anything: its first line meets a closed pipe.
    let mut c = Command::new(bin("asesim"))
        .arg("info")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let o = c.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(o.status.code(), Some(141), "{err}");
    // With a reader, the same command prints its report.
    let o = Command::new(bin("asesim"))
        .arg("info")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    let mut first = String::new();
    BufReader::new(&o.stdout[..]).read_line(&mut first).unwrap();
    assert!(first.starts_with("file:"), "{first}");
}
