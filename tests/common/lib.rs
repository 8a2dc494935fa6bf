//! Helpers of the end-to-end tests: where the built binaries are, running them under a
//! timeout, reading a recording back with the mcap crate's reader.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// The folder of the release binaries (the test executable lives in its `deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_owned();
    for b in [
        "asesim",
        "asesim-clock",
        "asesim-recorder",
        "asesim-oscillator",
    ] {
        assert!(
            dir.join(b).exists(),
            "{} is not built: run `cargo build --release --workspace --bins` before the tests (tests/run.sh does)",
            dir.join(b).display()
        );
    }
    dir
}

pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A fresh scratch folder for one test. The first call of a test process also removes
/// the scratch folders of test processes that have ended (`asesim-test-{pid}-*` whose
/// pid is gone), so that runs do not pile up in the temporary folder while the folders
/// of the last run stay to be looked at.
pub fn scratch(name: &str) -> PathBuf {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    SWEPT.call_once(remove_ended_scratch);
    let d = std::env::temp_dir().join(format!("asesim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Removes `asesim-test-{pid}-*` folders of processes that no longer run (Linux: no
/// /proc/{pid}; elsewhere nothing is removed).
fn remove_ended_scratch() {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix("asesim-test-")) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().filter(|p| p.parse::<u32>().is_ok()) else {
            continue;
        };
        if !Path::new("/proc").join(pid).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Output of a finished command.
#[derive(Debug)]
pub struct Ran {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
    pub wall: Duration,
}

/// Runs a command to completion, killing it after `timeout`.
pub fn run_with_timeout(mut c: Command, timeout: Duration) -> Ran {
    let t = Instant::now();
    let mut child = c
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_timeout(&mut child, timeout);
    let o = child.wait_with_output().unwrap();
    Ran {
        status: out,
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        wall: t.elapsed(),
    }
}

/// Waits for a child, killing it (and failing the test) after `timeout`.
pub fn wait_timeout(child: &mut Child, timeout: Duration) -> ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            panic!("process {} did not end within {timeout:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `asesim run SCENARIO --out OUT [extra...]`, under a timeout.
pub fn asesim_run(scenario: &Path, out: &Path, extra: &[&str], timeout: Duration) -> Ran {
    let mut c = Command::new(bin("asesim"));
    c.arg("run").arg(scenario).arg("--out").arg(out).args(extra);
    run_with_timeout(c, timeout)
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Msg {
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub data: Vec<u8>,
}

/// A recording read back with the mcap crate's reader.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// topic -> (schema name, schema encoding, message encoding)
    pub channels: BTreeMap<String, (String, String, String)>,
    pub messages: BTreeMap<String, Vec<Msg>>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub schemas: BTreeMap<String, Vec<u8>>,
}

pub fn read_mcap(path: &Path) -> Recording {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut rec = Recording::default();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        let (sn, se, sd) = match &ch.schema {
            Some(s) => (s.name.clone(), s.encoding.clone(), s.data.to_vec()),
            None => (String::new(), String::new(), Vec::new()),
        };
        rec.schemas.insert(sn.clone(), sd);
        rec.channels
            .insert(ch.topic.clone(), (sn, se, ch.message_encoding.clone()));
        rec.messages.entry(ch.topic.clone()).or_default().push(Msg {
            log_time: m.log_time,
            publish_time: m.publish_time,
            sequence: m.sequence,
            data: m.data.to_vec(),
        });
    }
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("the recording has no summary: it was not finalized");
    for idx in &summary.metadata_indexes {
        let md = mcap::read::metadata(&bytes, idx).unwrap();
        rec.metadata.insert(md.name.clone(), md.metadata.clone());
    }
    rec
}

/// The final value of field `field` on `topic`.
pub fn last_field(rec: &Recording, topic: &str, field: &str) -> f64 {
    let m = rec.messages[topic].last().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
    v[field].as_f64().unwrap()
}

/// The processes of one distributed run, started directly (not through the launcher)
/// so that a test can signal each.
#[derive(Debug)]
pub struct Procs {
    pub clock: Child,
    pub recorder: Child,
    pub nodes: Vec<(String, Child)>,
}

impl Procs {
    pub fn node(&mut self, name: &str) -> &mut Child {
        &mut self.nodes.iter_mut().find(|(n, _)| n == name).unwrap().1
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for c in std::iter::once(&mut self.clock)
            .chain(std::iter::once(&mut self.recorder))
            .chain(self.nodes.iter_mut().map(|(_, c)| c))
        {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Starts the coordinator, the recorder and every node of `scenario` as processes.
/// The coordinator's stderr is piped (to read its error); the others inherit.
/// The run key of the processes a test starts by hand (a run's processes share one;
/// `asesim run` makes its own). Public: a test is no secret.
pub const TEST_KEY: &str = "7e577e577e577e577e577e577e577e577e577e577e577e577e577e577e577e57";

pub fn spawn_run(scenario: &Path, run_id: &str, out: &Path, clock_args: &[&str]) -> Procs {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let hub = format!("tcp/127.0.0.1:{port}");
    let s = lockstep::Scenario::load(scenario, asesim_nodes::DISCIPLINES).unwrap();
    let base = |b: &str| {
        let mut c = Command::new(bin(b));
        c.arg("--scenario")
            .arg(scenario)
            .args(["--run-id", run_id])
            .env(msgs::KEY_ENV, TEST_KEY);
        c
    };
    let mut c = base("asesim-clock");
    c.args(["--listen", &hub])
        .args(clock_args)
        .stderr(Stdio::piped());
    let clock = c.spawn().unwrap();
    let peer = |c: &mut Command| {
        c.args(["--connect", &hub, "--listen", "tcp/127.0.0.1:0"]);
    };
    let mut c = base("asesim-recorder");
    peer(&mut c);
    c.arg("--out").arg(out);
    let recorder = c.spawn().unwrap();
    let nodes = s
        .nodes
        .iter()
        .map(|n| {
            let mut c = base(n.discipline.binary);
            peer(&mut c);
            c.args(["--node", &n.config.name]);
            (n.config.name.clone(), c.spawn().unwrap())
        })
        .collect();
    Procs {
        clock,
        recorder,
        nodes,
    }
}

/// A copy of the oscillator scenario lasting `t_end_s`, written into `dir`.
pub fn long_oscillator(dir: &Path, t_end_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/scenarios/oscillator.toml")).unwrap();
    let text = text.replace("t_end_s = 20.0", &format!("t_end_s = {t_end_s:?}"));
    let p = dir.join("long_oscillator.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The oscillator's parameters from a scenario, for the exact solution.
pub fn oscillator_params(
    s: &lockstep::Scenario,
) -> (
    oscillator::MassParams,
    oscillator::MassParams,
    oscillator::CouplingParams,
) {
    let p = |n: &str| toml::Value::Table(s.node(n).unwrap().config.params.clone());
    (
        p("mass_a").try_into().unwrap(),
        p("mass_b").try_into().unwrap(),
        p("coupling").try_into().unwrap(),
    )
}
