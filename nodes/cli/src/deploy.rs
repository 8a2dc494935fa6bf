//! `asesim deploy`: runs this host's share of a run described by a deployment file
//! (which process runs on which host, with which zenoh mode and endpoints), kept
//! separate from the scenario (what is simulated). Every host runs the same command
//! with its own `--host`; docs/distributed.md walks through a two-machine run.
//!
//! ```toml
//! scenario = "../scenarios/oscillator.toml"   # relative to this file
//! run_id = "osc-two-hosts"                     # default: the scenario's run.name
//! out = "recordings/osc-two-hosts.mcap"        # on the recorder's host
//!
//! [[host]]
//! name = "alpha"
//! router = ["tcp/0.0.0.0:7447"]               # start `asesim router` here, listening there
//! mode = "client"
//! connect = ["tcp/127.0.0.1:7447"]
//! run = ["clock", "recorder", "mass_a", "mass_b"]
//!
//! [[host]]
//! name = "beta"
//! mode = "client"
//! connect = ["tcp/alpha.example:7447"]
//! run = ["coupling"]
//! ```
//!
//! Checks before anything starts: every node of the scenario runs on exactly one host,
//! the clock and the recorder exactly once, no unknown process names, valid modes.
//! Errors name the file and the field.

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A deployment file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// The scenario, relative to the deployment file.
    pub scenario: PathBuf,
    #[serde(default)]
    pub run_id: Option<String>,
    /// The recording, on the recorder's host (relative paths: to the working folder).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Coordinator options.
    #[serde(default)]
    pub realtime: Option<f64>,
    #[serde(default)]
    pub join_timeout_s: Option<f64>,
    #[serde(default)]
    pub hang_timeout_s: Option<f64>,
    /// The run key (64 hex digits, `asesim keygen FILE`), relative to the deployment
    /// file; every host needs a copy. Without it, ASESIM_RUN_KEY in the environment.
    #[serde(default)]
    pub key_file: Option<PathBuf>,
    #[serde(rename = "host")]
    pub hosts: Vec<Host>,
}

/// One host's share of the run.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Host {
    pub name: String,
    /// zenoh mode of this host's processes: "peer" (default) or "client".
    #[serde(default = "peer")]
    pub mode: String,
    #[serde(default)]
    pub connect: Vec<String>,
    #[serde(default)]
    pub listen: Vec<String>,
    /// A zenoh JSON5 file (TLS, ACL, ...), relative to the deployment file.
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    /// If not empty: start a zenoh router (`asesim router`) here, listening on these.
    #[serde(default)]
    pub router: Vec<String>,
    /// The processes: "clock", "recorder" and node names of the scenario.
    pub run: Vec<String>,
}

fn peer() -> String {
    "peer".to_owned()
}

/// The largest timeout a deployment may give, s (a week: beyond it is a typo).
pub const MAX_TIMEOUT_S: f64 = 604_800.0;
/// The largest pace, in multiples of real time.
pub const MAX_REALTIME: f64 = 1e6;

/// Checks a zenoh endpoint as zenoh reads it (`proto/address`), and for the IP
/// protocols that the address is `host:port` with a port that exists (0, any port,
/// only where one listens) and that a numeric host is a real address.
pub fn check_endpoint(e: &str, listening: bool) -> Result<(), String> {
    let ep: zenoh::config::EndPoint = e
        .parse()
        .map_err(|x| format!("not a zenoh endpoint: {x}"))?;
    let proto = ep.protocol().as_str().to_owned();
    let addr = ep.address().as_str().to_owned();
    match proto.as_str() {
        "tcp" | "udp" | "tls" | "quic" | "ws" => {
            let Some((host, port)) = addr.rsplit_once(':') else {
                return Err("expected host:port after the protocol".into());
            };
            let port: u32 = port
                .parse()
                .map_err(|_| format!("port '{port}' is not a number"))?;
            if port > 65535 || (port == 0 && !listening) {
                return Err(format!(
                    "port {port} does not exist (1..65535{})",
                    if listening { ", or 0 for any" } else { "" }
                ));
            }
            if let Some(v6) = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
                v6.parse::<std::net::Ipv6Addr>()
                    .map_err(|_| format!("'{host}' is not an IPv6 address"))?;
            } else if host.chars().all(|c| c.is_ascii_digit() || c == '.') {
                host.parse::<std::net::Ipv4Addr>()
                    .map_err(|_| format!("'{host}' is not an IPv4 address"))?;
            } else if host.is_empty()
                || !host
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-')
            {
                return Err(format!("'{host}' is not a host name"));
            }
            Ok(())
        }
        "unixsock-stream" | "unixpipe" | "vsock" | "serial" => {
            if addr.is_empty() {
                Err("no address after the protocol".into())
            } else {
                Ok(())
            }
        }
        p => Err(format!(
            "unknown protocol '{p}' (tcp, udp, tls, quic, ws, unixsock-stream)"
        )),
    }
}

const CLOCK: &str = "clock";
const RECORDER: &str = "recorder";

/// Whether `path` is a deployment file (it has `[[host]]` tables) rather than a
/// scenario; an unreadable or malformed file is left to the scenario loader to name.
pub fn is_deployment(path: &Path) -> bool {
    lockstep::scenario::read_bounded(path)
        .ok()
        .and_then(|b| String::from_utf8(b).ok())
        .and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| t.contains_key("host"))
}

impl Deployment {
    /// Loads and checks `path` against its scenario.
    pub fn load(path: &Path) -> Result<(Self, lockstep::Scenario)> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut d: Deployment =
            toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        d.scenario = dir.join(&d.scenario);
        d.key_file = d.key_file.take().map(|k| dir.join(k));
        for h in &mut d.hosts {
            h.zenoh_config = h.zenoh_config.take().map(|z| dir.join(z));
        }
        let s = lockstep::Scenario::load(&d.scenario, asesim_nodes::DISCIPLINES)
            .with_context(|| format!("{}: scenario", path.display()))?;
        let f = path.display();
        if let Some(id) = &d.run_id {
            if !msgs::valid_name(id) {
                bail!("{f}: run_id '{id}': expected letters, digits, _ and -, not starting with _");
            }
        }
        if d.hosts.is_empty() {
            bail!("{f}: no [[host]]: expected at least one");
        }
        // Every value handed on to the processes is checked here, so that a bad one
        // stops every host before anything starts (not one host failing while the
        // others wait).
        if let Some(x) = d.realtime {
            if !(x.is_finite() && x > 0.0 && x <= MAX_REALTIME) {
                bail!("{f}: realtime: must be a positive multiple of real time up to {MAX_REALTIME}, got {x}");
            }
        }
        for (name, v) in [
            ("join_timeout_s", d.join_timeout_s),
            ("hang_timeout_s", d.hang_timeout_s),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0 && v <= MAX_TIMEOUT_S) {
                    bail!("{f}: {name}: must be a positive number of seconds up to {MAX_TIMEOUT_S}, got {v}");
                }
            }
        }
        if let Some(o) = &d.out {
            let t = o.to_string_lossy();
            if t.is_empty() || t.ends_with('/') || o.file_name().is_none() {
                bail!("{f}: out: '{t}' names no file (the recording, e.g. recordings/run.mcap)");
            }
        }
        for (i, h) in d.hosts.iter().enumerate() {
            for (field, list, listening) in [
                ("connect", &h.connect, false),
                ("listen", &h.listen, true),
                ("router", &h.router, true),
            ] {
                for (k, e) in list.iter().enumerate() {
                    check_endpoint(e, listening).map_err(|m| {
                        anyhow!("{f}: host[{i}] ('{}').{field}[{k}]: '{e}': {m}", h.name)
                    })?;
                }
            }
            if let Some(z) = &h.zenoh_config {
                // Named as the deployment writes it (relative to its folder).
                let shown = z.strip_prefix(dir).unwrap_or(z).display();
                let field = format!("{f}: host[{i}] ('{}').zenoh_config = '{shown}'", h.name);
                lockstep::scenario::read_bounded(z)
                    .map_err(|e| anyhow!("{field}: cannot read: {e}"))?;
                zenoh::Config::from_file(z).map_err(|e| anyhow!("{field}: {e}"))?;
            }
        }
        let mut placed: BTreeMap<String, String> = BTreeMap::new();
        for (i, h) in d.hosts.iter().enumerate() {
            if !matches!(h.mode.as_str(), "peer" | "client") {
                bail!(
                    "{f}: host[{i}] ('{}').mode: expected \"peer\" or \"client\", got \"{}\"",
                    h.name,
                    h.mode
                );
            }
            if d.hosts[..i].iter().any(|o| o.name == h.name) {
                bail!("{f}: host[{i}].name: '{}' is used twice", h.name);
            }
            for p in &h.run {
                if p != CLOCK && p != RECORDER && s.node(p).is_none() {
                    let names: Vec<_> = s.nodes.iter().map(|n| n.config.name.as_str()).collect();
                    bail!(
                        "{f}: host[{i}] ('{}').run: '{p}' is neither \"clock\", \"recorder\" nor a node of {} (its nodes: {})",
                        h.name,
                        d.scenario.display(),
                        names.join(", ")
                    );
                }
                if let Some(other) = placed.insert(p.clone(), h.name.clone()) {
                    bail!(
                        "{f}: host[{i}] ('{}').run: '{p}' already runs on host '{other}'",
                        h.name
                    );
                }
            }
        }
        let mut wanted = vec![CLOCK.to_owned(), RECORDER.to_owned()];
        wanted.extend(s.nodes.iter().map(|n| n.config.name.clone()));
        let missing: Vec<_> = wanted.iter().filter(|w| !placed.contains_key(*w)).collect();
        if !missing.is_empty() {
            bail!(
                "{f}: host[*].run: nothing runs {:?}: every node, the clock and the recorder must run on one host",
                missing
            );
        }
        Ok((d, s))
    }

    /// The run key as hex: from `key_file`, else ASESIM_RUN_KEY; the error names the
    /// field.
    pub fn run_key(&self, path: &Path) -> Result<String> {
        let f = path.display();
        let key = match &self.key_file {
            Some(k) => zbus::wire::run_key(Some(k)).with_context(|| format!("{f}: key_file"))?,
            None => zbus::wire::run_key(None).map_err(|_| {
                anyhow!(
                    "{f}: key_file: no run key: every host of a deployment needs the same key \
                     (`asesim keygen FILE`, copied to each host, named by key_file), or {} \
                     set on every host",
                    msgs::KEY_ENV
                )
            })?,
        };
        Ok(key.to_hex())
    }

    fn host(&self, name: &str, path: &Path) -> Result<&Host> {
        self.hosts.iter().find(|h| h.name == name).ok_or_else(|| {
            let names: Vec<_> = self.hosts.iter().map(|h| h.name.as_str()).collect();
            anyhow!(
                "{}: no host '{name}' (its hosts: {})",
                path.display(),
                names.join(", ")
            )
        })
    }
}

#[derive(Debug, clap::Args)]
pub struct DeployArgs {
    /// The deployment file.
    deployment: PathBuf,
    /// Which host of the deployment this machine is.
    #[arg(long)]
    host: Option<String>,
    /// Only check the deployment (and its scenario), start nothing.
    #[arg(long)]
    check: bool,
    /// Where this host's processes go (the router too): `none` (default: hosts of one
    /// deployment may share a machine, e.g. network namespaces), `auto` (every process
    /// on one cpu, as `asesim run` does) or a cpu list (`0`, `0,1`, `0-1`).
    #[arg(long, value_name = "LIST|auto|none", default_value = "none")]
    cpus: crate::placement::Cpus,
    /// Leave the Foxglove channels (frames, aircraft scene, log) out of the recording
    /// of the host that runs the recorder (they are written by default).
    #[arg(long)]
    no_foxglove: bool,
    // `--live[=ADDR]` serves the run live to Foxglove from the host that runs the
    // recorder; `--live-wait` (given on the clock's host too) starts the run once a
    // viewer has subscribed: the recorder waits for it, and the clock for the recorder
    // however long that takes (the deployment's join_timeout_s does not apply).
    #[command(flatten)]
    live: zbus::LiveArgs,
}

pub fn run(a: &DeployArgs) -> Result<()> {
    let (d, s) = Deployment::load(&a.deployment)?;
    let run_key = d.run_key(&a.deployment)?;
    if a.check {
        for h in &d.hosts {
            println!(
                "{}: {} ({}) runs {}",
                a.deployment.display(),
                h.name,
                h.mode,
                h.run.join(", ")
            );
        }
        return Ok(());
    }
    let Some(host) = &a.host else {
        bail!(
            "--host: which host of {} is this machine?",
            a.deployment.display()
        );
    };
    let h = d.host(host, &a.deployment)?;
    let placement = crate::placement::Placement::new(&a.cpus, 1, "--cpus")?.for_scenario(&s, &[]);
    let plan = placement.plan(0);
    if a.cpus != crate::placement::Cpus::None {
        println!("{}", placement.describe());
    }
    let bins = crate::launch::bin_dir()?;
    let run_id = d.run_id.clone().unwrap_or_else(|| s.run().name.clone());
    let scen = d.scenario.display().to_string();
    let mut zenoh: Vec<String> = vec!["--mode".into(), h.mode.clone()];
    for c in &h.connect {
        zenoh.extend(["--connect".into(), c.clone()]);
    }
    for l in &h.listen {
        zenoh.extend(["--listen".into(), l.clone()]);
    }
    if let Some(z) = &h.zenoh_config {
        zenoh.extend(["--zenoh-config".into(), z.display().to_string()]);
    }
    let interrupted = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&interrupted))?;
    }
    let mut router: Option<Child> = None;
    if !h.router.is_empty() {
        let mut c = Command::new(bins.join("asesim"));
        c.arg("router");
        for l in &h.router {
            c.args(["--listen", l]);
        }
        if let Some(z) = &h.zenoh_config {
            c.arg("--zenoh-config").arg(z);
        }
        router = Some(
            crate::placement::spawn(&mut c, plan.nodes.as_deref())
                .context("cannot start the router")?,
        );
        // Clients give up at once if their router is not there yet.
        std::thread::sleep(Duration::from_millis(500));
    }
    let part = crate::placement::connected_parts(&s, &[]);
    let mut procs: Vec<(String, Child)> = Vec::new();
    let mut start = || -> Result<()> {
        for p in &h.run {
            // The nodes on one cpu under SCHED_BATCH, as `asesim run` starts them (each
            // on its connected part's cpu where the plan deals parts).
            let (cpus, policy) = match p.as_str() {
                CLOCK => (plan.clock.clone(), None),
                RECORDER => (plan.recorder.clone(), None),
                _ => {
                    let first = zbus::split_nodes(p).into_iter().next().unwrap_or_default();
                    plan.node_process(&part, &first)?
                }
            };
            let mut c = match p.as_str() {
                CLOCK => {
                    let mut c = Command::new(bins.join("asesim-clock"));
                    if let Some(x) = d.realtime {
                        c.args(["--realtime", &x.to_string()]);
                    }
                    if a.live.live_wait {
                        // The recorder joins once a viewer has come: however long that
                        // takes (as `asesim run --live-wait`).
                        c.args(["--join-timeout-s", "604800"]);
                    } else if let Some(x) = d.join_timeout_s {
                        c.args(["--join-timeout-s", &x.to_string()]);
                    }
                    if let Some(x) = d.hang_timeout_s {
                        c.args(["--hang-timeout-s", &x.to_string()]);
                    }
                    c
                }
                RECORDER => {
                    let mut c = Command::new(bins.join("asesim-recorder"));
                    let out = d
                        .out
                        .clone()
                        .unwrap_or_else(|| PathBuf::from(format!("recordings/{run_id}.mcap")));
                    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                        std::fs::create_dir_all(dir)
                            .with_context(|| format!("cannot create {}", dir.display()))?;
                    }
                    c.arg("--out").arg(out);
                    if a.no_foxglove {
                        c.arg("--no-foxglove");
                    }
                    if let Some(addr) = a.live.live {
                        c.arg(format!("--live={addr}"));
                        if a.live.live_wait {
                            c.arg("--live-wait");
                        }
                    }
                    c
                }
                node => {
                    let n = s.node(node).ok_or_else(|| anyhow!("no node {node}"))?;
                    let mut c = Command::new(bins.join(n.discipline.binary));
                    c.args(["--node", node]);
                    c
                }
            };
            c.args(["--scenario", &scen, "--run-id", &run_id])
                .args(&zenoh)
                .env(msgs::KEY_ENV, &run_key);
            let child = crate::placement::spawn_as(&mut c, cpus.as_deref(), policy)
                .with_context(|| format!("cannot start {p}"))?;
            procs.push((p.clone(), child));
        }
        Ok(())
    };
    let started = start();
    let failure = supervise(&mut procs, &interrupted, started.is_err());
    if let Some(mut r) = router {
        // Other hosts' processes end at about the same time as ours: let their last
        // messages through before the router goes.
        std::thread::sleep(Duration::from_secs(2));
        if let Ok(pid) = i32::try_from(r.id()) {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGTERM,
            );
        }
        let _ = r.wait();
    }
    started?;
    if let Some(f) = failure {
        bail!("host '{host}': {f}");
    }
    Ok(())
}

/// Waits for every process; after the first failure (or an interrupt) waits 4 s for
/// the others to end on their own (the coordinator aborts them), then SIGTERM, then
/// after 8 s SIGKILL. Returns the first failure.
fn supervise(
    procs: &mut [(String, Child)],
    interrupted: &AtomicBool,
    already: bool,
) -> Option<String> {
    let mut failure = already.then(|| "a process could not be started".to_owned());
    let mut since = already.then(Instant::now);
    let mut done: Vec<bool> = vec![false; procs.len()];
    let mut termed = false;
    loop {
        for (i, (n, c)) in procs.iter_mut().enumerate() {
            if !done[i] {
                if let Ok(Some(st)) = c.try_wait() {
                    done[i] = true;
                    if !st.success() && failure.is_none() {
                        failure = Some(format!("{n} exited with {st}"));
                        since = Some(Instant::now());
                    }
                }
            }
        }
        if done.iter().all(|&d| d) {
            return failure;
        }
        if interrupted.load(Ordering::Relaxed) && since.is_none() {
            failure = Some("interrupted".to_owned());
            since = Some(Instant::now());
        }
        if let Some(t) = since {
            if t.elapsed() > Duration::from_secs(4) && !termed {
                for (i, (_, c)) in procs.iter().enumerate() {
                    if !done[i] {
                        if let Ok(pid) = i32::try_from(c.id()) {
                            let _ = nix::sys::signal::kill(
                                nix::unistd::Pid::from_raw(pid),
                                nix::sys::signal::Signal::SIGTERM,
                            );
                        }
                    }
                }
                termed = true;
            }
            if t.elapsed() > Duration::from_secs(8) {
                for (i, (_, c)) in procs.iter_mut().enumerate() {
                    if !done[i] {
                        let _ = c.kill();
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
