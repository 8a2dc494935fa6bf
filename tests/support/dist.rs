//! Shared by the distributed-systems tests (faults_more, bad_input, foreign_node,
//! multihost): starting one participant of a run at a time, in any order, with any
//! zenoh options or command prefix (`ip netns exec NS`), and comparing recordings.
#![allow(dead_code)]

/// The run key of every process a test starts by hand.
pub use asesim_tests::TEST_KEY;

/// Steps per record batch of asesim's nodes (`zbus::RECORD_BATCH_STEPS`): a node
/// killed or hung mid-run takes the steps of its unsent batch with it, so such a
/// recording ends at the last multiple of this before the step the node had reached.
pub const RECORD_BATCH_STEPS: u64 = 8;

use asesim_tests::{bin, read_mcap, run_with_timeout, Recording};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A free loopback TCP port (bound, then released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The command of participant `who` of a run: "clock", "recorder" or a node name (its
/// discipline's binary). `zenoh` are the zenoh options (--connect/--listen/--mode).
pub fn command(scenario: &Path, run_id: &str, who: &str, out: &Path, zenoh: &[String]) -> Command {
    let s = lockstep::Scenario::load(scenario, asesim_nodes::DISCIPLINES).unwrap();
    let mut c = match who {
        "clock" => Command::new(bin("asesim-clock")),
        "recorder" => {
            let mut c = Command::new(bin("asesim-recorder"));
            c.arg("--out").arg(out);
            c
        }
        node => {
            let n = s.node(node).unwrap_or_else(|| panic!("no node {node}"));
            let mut c = Command::new(bin(n.discipline.binary));
            c.args(["--node", node]);
            c
        }
    };
    c.arg("--scenario")
        .arg(scenario)
        .args(["--run-id", run_id])
        .args(zenoh);
    c
}

/// The same command run as `prefix... program args...` (e.g. in a network namespace).
pub fn prefixed(prefix: &[&str], c: &Command) -> Command {
    let Some((first, rest)) = prefix.split_first() else {
        let mut n = Command::new(c.get_program());
        n.args(c.get_args());
        return n;
    };
    let mut n = Command::new(first);
    n.args(rest).arg(c.get_program()).args(c.get_args());
    n
}

/// The processes of one run, each with its stderr captured to a file; all killed when
/// dropped (a failing test leaves nothing behind).
#[derive(Debug)]
pub struct Group {
    pub dir: PathBuf,
    pub procs: Vec<(String, Child)>,
}

impl Group {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_owned(),
            procs: Vec::new(),
        }
    }

    /// Starts `c` as participant `name`.
    pub fn spawn(&mut self, name: &str, mut c: Command) {
        let log = std::fs::File::create(self.log_path(name)).unwrap();
        let child = c
            .env(msgs::KEY_ENV, TEST_KEY)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.procs.push((name.to_owned(), child));
    }

    fn log_path(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.stderr"))
    }

    /// What participant `name` wrote on stderr so far.
    pub fn stderr(&self, name: &str) -> String {
        std::fs::read_to_string(self.log_path(name)).unwrap_or_default()
    }

    pub fn child(&mut self, name: &str) -> &mut Child {
        &mut self
            .procs
            .iter_mut()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no process {name}"))
            .1
    }

    pub fn pid(&mut self, name: &str) -> nix::unistd::Pid {
        nix::unistd::Pid::from_raw(i32::try_from(self.child(name).id()).unwrap())
    }

    pub fn running(&mut self, name: &str) -> bool {
        self.child(name).try_wait().unwrap().is_none()
    }

    /// Waits for every process (at most `timeout` in all); panics, with every
    /// process's stderr, if one is still running then.
    pub fn wait_all(&mut self, timeout: Duration) -> Vec<(String, ExitStatus)> {
        let t = Instant::now();
        let mut done: Vec<Option<ExitStatus>> = vec![None; self.procs.len()];
        loop {
            for (i, (_, c)) in self.procs.iter_mut().enumerate() {
                if done[i].is_none() {
                    done[i] = c.try_wait().unwrap();
                }
            }
            if done.iter().all(Option::is_some) {
                break;
            }
            if t.elapsed() > timeout {
                let logs = self.all_stderr();
                panic!("the run did not end within {timeout:?}:\n{logs}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.procs
            .iter()
            .zip(done)
            .map(|((n, _), s)| (n.clone(), s.unwrap()))
            .collect()
    }

    /// Waits for the processes `names` (at most `timeout` in all) and asserts that each
    /// exited 0; the others (a router, a relay) are left to the drop.
    pub fn expect_success_of(&mut self, names: &[&str], timeout: Duration) {
        let t = Instant::now();
        for n in names {
            let left = timeout.saturating_sub(t.elapsed());
            let t1 = Instant::now();
            let st = loop {
                if let Some(s) = self.child(n).try_wait().unwrap() {
                    break s;
                }
                if t1.elapsed() > left {
                    panic!("{n} did not end within {timeout:?}:\n{}", self.all_stderr());
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            assert!(st.success(), "{n} exited with {st}\n{}", self.all_stderr());
        }
    }

    /// Every process's stderr, labelled.
    pub fn all_stderr(&self) -> String {
        self.procs
            .iter()
            .map(|(n, _)| format!("--- {n}:\n{}", self.stderr(n)))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Waits for every process and asserts that each exited 0.
    pub fn expect_success(&mut self, timeout: Duration) {
        let st = self.wait_all(timeout);
        for (n, s) in &st {
            assert!(s.success(), "{n} exited with {s}\n{}", self.all_stderr());
        }
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        for (_, c) in &mut self.procs {
            // A stopped process must be continued to die of SIGKILL promptly.
            if let Ok(pid) = i32::try_from(c.id()) {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(pid),
                    nix::sys::signal::Signal::SIGCONT,
                );
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The peer-mode options of the loopback runs: the coordinator listens on `hub`, every
/// other participant connects to it and listens on a port of its own (gossip meshes
/// them), as `asesim run` does.
pub fn hub_opts(hub: &str) -> Vec<String> {
    vec!["--listen".into(), hub.into()]
}

pub fn peer_opts(hub: &str) -> Vec<String> {
    vec![
        "--connect".into(),
        hub.into(),
        "--listen".into(),
        "tcp/127.0.0.1:0".into(),
    ]
}

/// The in-process reference recording of `scenario` as run `run_id` (the monolithic
/// RK4 result: the distributed design's claim is bit-identity with it).
pub fn reference(scenario: &Path, run_id: &str, out: &Path) -> Recording {
    let mut c = Command::new(bin("asesim"));
    c.arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(["--in-process", "--run-id", run_id]);
    let r = run_with_timeout(c, Duration::from_secs(120));
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    read_mcap(out)
}

/// Asserts that two recordings hold the same channels and byte-identical messages.
pub fn assert_same_payloads(a: &Recording, b: &Recording) {
    assert_eq!(a.channels, b.channels);
    for (topic, ma) in &a.messages {
        let mb = &b.messages[topic];
        assert_eq!(ma.len(), mb.len(), "{topic}: message counts differ");
        for (i, (x, y)) in ma.iter().zip(mb).enumerate() {
            assert_eq!(x, y, "{topic}: message {i} differs");
        }
    }
}

/// Asserts that `partial` (an aborted recording) holds, on every channel, exactly the
/// first messages of `full`, byte for byte, and at least `complete` of them.
pub fn assert_prefix(partial: &Recording, full: &Recording, complete: usize) {
    assert_eq!(partial.channels, full.channels);
    for (topic, mp) in &partial.messages {
        if topic == "/foxglove/log" {
            // Events, not steps: they name the run and say how it ended.
            continue;
        }
        let mf = &full.messages[topic];
        // The Foxglove scene and frames are not one message per step.
        assert!(
            mp.len() >= complete || topic.starts_with("/foxglove/"),
            "{topic}: {} messages for {complete} complete steps",
            mp.len()
        );
        for (i, (x, y)) in mp.iter().zip(mf).enumerate() {
            assert_eq!(
                x, y,
                "{topic}: message {i} differs from the undisturbed run"
            );
        }
    }
}

/// A copy of the oscillator scenario with `t_end_s` and text replacements, in `dir`.
pub fn oscillator_variant(dir: &Path, file: &str, t_end_s: f64, edits: &[(&str, &str)]) -> PathBuf {
    let mut text =
        std::fs::read_to_string(asesim_tests::root().join("configs/scenarios/oscillator.toml"))
            .unwrap();
    text = text.replace("t_end_s = 20.0", &format!("t_end_s = {t_end_s:?}"));
    for (a, b) in edits {
        assert!(text.contains(a), "scenario has no '{a}'");
        text = text.replacen(a, b, 1);
    }
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

/// The step and stage named in a coordinator error "... at step N stage S ...".
pub fn step_named(err: &str) -> Option<(u64, u8)> {
    let i = err.find("at step ")?;
    let mut it = err[i + 8..].split_whitespace();
    let step = it.next()?.trim_end_matches([':', ',']).parse().ok()?;
    let stage = match (it.next(), it.next()) {
        (Some("stage"), Some(s)) => s.trim_end_matches([':', ',', ')']).parse().ok()?,
        _ => 0,
    };
    Some((step, stage))
}
