//! CPU placement of a distributed run (`asesim run --cpus`): every process of the run
//! (and every thread of each) is confined to the cpus asked for, the default rule puts
//! them all on one cpu, a list outside the allowed cpus is refused before anything
//! starts, and the placement changes no bit of the recording.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, root, run_with_timeout, scratch};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(60);

/// The value of `key` in /proc/<pid>/status (or a task's status file).
fn status_field(path: &Path, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .map(|v| v.trim_start_matches(':').trim().to_owned())
}

/// A cpu list as /proc prints it (`0-1,3`).
fn parse_list(s: &str) -> Vec<usize> {
    let mut v = Vec::new();
    for part in s.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => v.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap()),
            None => v.push(part.parse().unwrap()),
        }
    }
    v
}

fn allowed() -> Vec<usize> {
    parse_list(&status_field(Path::new("/proc/self/status"), "Cpus_allowed_list").unwrap())
}

/// The children of `parent`: pid -> (comm, the Cpus_allowed_list of each of its threads).
fn children(parent: u32) -> BTreeMap<u32, (String, Vec<String>)> {
    let mut out = BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let p = e.path();
        if status_field(&p.join("status"), "PPid") != Some(parent.to_string()) {
            continue;
        }
        let comm = std::fs::read_to_string(p.join("comm")).unwrap_or_default();
        let mut masks = Vec::new();
        if let Ok(tasks) = std::fs::read_dir(p.join("task")) {
            for t in tasks.flatten() {
                if let Some(m) = status_field(&t.path().join("status"), "Cpus_allowed_list") {
                    masks.push(m);
                }
            }
        }
        out.insert(pid, (comm.trim().to_owned(), masks));
    }
    out
}

/// `asesim run` of the oscillator paced at 20x real time (1 s of stepping), and the
/// cpu masks of its processes' threads read while it runs (once all five processes are
/// there with their zenoh threads started). Returns stdout and, per process, its name
/// and its threads' masks.
fn run_and_watch(out: &Path, extra: &[&str]) -> (String, Vec<(String, Vec<String>)>) {
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let mut child = Command::new(bin("asesim"))
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(out)
        .args(["--realtime", "20"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let mut seen = Vec::new();
    while t.elapsed() < TIMEOUT {
        let c = children(child.id());
        // clock, recorder, mass_a, mass_b, coupling; each with its runtime's threads.
        if c.len() == 5 && c.values().all(|(_, m)| m.len() > 2) {
            seen = c.into_values().collect();
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = asesim_tests::wait_timeout(&mut child, TIMEOUT);
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        st.success(),
        "asesim run {extra:?} failed: {stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !seen.is_empty(),
        "never saw the run's five processes: {stdout}"
    );
    (stdout, seen)
}

#[test]
fn every_process_of_a_run_goes_where_asked_and_no_bit_changes() {
    let cpus = allowed();
    let last = *cpus.last().unwrap();
    let d = scratch("placement");

    // A list: every thread of every process confined to it (the last allowed cpu, so
    // that on a 2-cpu machine it is not where the scheduler starts things anyway).
    let (stdout, masks) = run_and_watch(&d.join("list.mcap"), &["--cpus", &last.to_string()]);
    assert!(
        stdout.contains(&format!("placement: {last} -> every process on cpu {last}")),
        "{stdout}"
    );
    for (name, m) in &masks {
        assert!(m.iter().all(|x| *x == last.to_string()), "{name}: {m:?}");
    }
    let mut names: Vec<&str> = masks.iter().map(|(n, _)| n.as_str()).collect();
    names.sort_unstable();
    // comm is cut at 15 characters.
    assert_eq!(
        names,
        [
            "asesim-clock",
            "asesim-oscillat",
            "asesim-oscillat",
            "asesim-oscillat",
            "asesim-recorder"
        ]
    );

    // The default rule: the nodes on one allowed cpu (the least busy one), the
    // coordinator and the recorder on the others (with two or more), as the run says.
    let (stdout, masks) = run_and_watch(&d.join("auto.mcap"), &[]);
    if cpus.len() >= 2 {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("placement: auto -> nodes on cpu "))
            .unwrap_or_else(|| panic!("no placement line: {stdout}"));
        let after = |key: &str| {
            let rest = &line[line.find(key).unwrap_or_else(|| panic!("{line}")) + key.len()..];
            rest.split([',', ' ']).next().unwrap().to_owned()
        };
        let nodes = after("nodes on cpu ");
        let watchers = line
            .split("coordinator and recorder on ")
            .nth(1)
            .and_then(|r| r.split(" (allowed").next())
            .map(|r| {
                r.trim_start_matches("cpus ")
                    .trim_start_matches("cpu ")
                    .to_owned()
            })
            .unwrap_or_else(|| panic!("{line}"));
        assert!(cpus.contains(&nodes.parse().unwrap()), "{line}");
        assert_ne!(nodes, watchers, "{line}");
        for (name, m) in &masks {
            let want = if name.starts_with("asesim-oscillat") {
                &nodes
            } else {
                &watchers
            };
            assert!(m.iter().all(|x| x == want), "{name}: {m:?} ({line})");
        }
    } else {
        assert!(
            stdout.contains("placement: auto -> left to the scheduler"),
            "{stdout}"
        );
    }

    // Left to the scheduler, unpaced: the same file, byte for byte.
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let r = asesim_tests::asesim_run(
        &scenario,
        &d.join("none.mcap"),
        &["--cpus", "none"],
        TIMEOUT,
    );
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    assert!(
        r.stdout
            .contains("placement: none -> left to the scheduler"),
        "{}",
        r.stdout
    );
    let none = std::fs::read(d.join("none.mcap")).unwrap();
    assert!(
        none == std::fs::read(d.join("list.mcap")).unwrap(),
        "--cpus {last} changed the recording"
    );
    assert!(
        none == std::fs::read(d.join("auto.mcap")).unwrap(),
        "--cpus auto changed the recording"
    );
}

#[test]
fn cpus_outside_the_allowed_set_are_refused_before_anything_starts() {
    let cpus = allowed();
    let d = scratch("placement-bad");
    let scenario = root().join("configs/scenarios/oscillator.toml");
    let out = d.join("never.mcap");
    let outside = cpus.last().unwrap() + 1;
    let r = asesim_tests::asesim_run(
        &scenario,
        &out,
        &["--cpus", &format!("0-{outside}")],
        TIMEOUT,
    );
    assert!(!r.status.success());
    assert!(
        r.stderr.contains(&format!("--cpus 0-{outside}: "))
            && r.stderr.contains("not among the cpus this process may use"),
        "{}",
        r.stderr
    );
    assert!(!out.exists(), "a refused run wrote {}", out.display());

    // Not a cpu list: clap names the option and what it takes.
    let r = asesim_tests::asesim_run(&scenario, &out, &["--cpus", "first"], TIMEOUT);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("--cpus") && r.stderr.contains("expected auto, none or a cpu list"),
        "{}",
        r.stderr
    );

    // --cpus is about the processes of a distributed run.
    let r = asesim_tests::asesim_run(&scenario, &out, &["--in-process", "--cpus", "0"], TIMEOUT);
    assert!(!r.status.success());
    assert!(
        r.stderr
            .contains("--cpus places the processes of a distributed run"),
        "{}",
        r.stderr
    );

    // Started under taskset with one cpu, the other is not allowed any more.
    if cpus.len() >= 2 && Command::new("taskset").arg("-V").output().is_ok() {
        let (first, last) = (cpus[0], *cpus.last().unwrap());
        let mut c = Command::new("taskset");
        c.args(["-c", &last.to_string()])
            .arg(bin("asesim"))
            .arg("run")
            .arg(&scenario)
            .arg("--out")
            .arg(&out)
            .args(["--cpus", &first.to_string()]);
        let r = run_with_timeout(c, TIMEOUT);
        assert!(!r.status.success());
        assert!(
            r.stderr.contains(&format!(
                "--cpus {first}: cpu {first} not among the cpus this process may use ({last})"
            )),
            "{}",
            r.stderr
        );
    }
}
