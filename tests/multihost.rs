//! Several hosts: three network namespaces made by the test itself (iproute2; root
//! needed, as on the developers' machines and CI), the processes of one run spread
//! over them as zenoh clients of a router (`asesim router`) on the first:
//!
//! ```text
//!   h1 (10.200.12.1, 10.200.13.1): asesim router, clock, recorder [tcp relay]
//!   h2 (10.200.12.2) --veth-- h1 : mass_a, mass_b
//!   h3 (10.200.13.3) --veth-- h1 : coupling
//! ```
//!
//! Every address is inside these namespaces; nothing leaves the machine. The recorded
//! payloads must equal the single-host run byte for byte; then again with the h3 link
//! through a userspace relay (tests/py/tcp_relay.py) adding 5 ms +- 2 ms each way and a
//! 0.5 s outage mid-run (shorter than the 1.5 s hang timeout and zenoh's 10 s lease),
//! and with the kernel link of h3 set down for 0.4 s mid-run: still identical, only
//! slower.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{asesim_run, bin, read_mcap, root, run_with_timeout, scratch};
use dist::{assert_same_payloads, command, oscillator_variant, prefixed, reference, Group};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn ip(args: &[&str]) {
    let mut c = Command::new("ip");
    c.args(args);
    let r = run_with_timeout(c, Duration::from_secs(10));
    assert!(
        r.status.success(),
        "ip {}: {} (the multi-host tests need iproute2 and root: tests/run.sh installs iproute2)",
        args.join(" "),
        r.stderr
    );
}

/// Three namespaces joined by two veth pairs; deleted (with their links) on drop.
struct Hosts {
    ns: [String; 3],
}

impl Hosts {
    fn new(tag: &str) -> Self {
        let id = std::process::id() % 100_000;
        let ns = [1, 2, 3].map(|i| format!("asesim-{id}-{tag}-h{i}"));
        let h = Hosts { ns };
        let [h1, h2, h3] = &h.ns;
        for n in &h.ns {
            ip(&["netns", "add", n]);
            ip(&["-n", n, "link", "set", "lo", "up"]);
        }
        for (peer, net, host) in [(h2, "12", "2"), (h3, "13", "3")] {
            // Interface names at most 15 characters, unique while in the root namespace.
            let a = format!("a{id}{tag}{net}");
            let b = format!("b{id}{tag}{net}");
            ip(&["link", "add", &a, "type", "veth", "peer", "name", &b]);
            ip(&["link", "set", &a, "netns", h1]);
            ip(&["link", "set", &b, "netns", peer]);
            ip(&[
                "-n",
                h1,
                "addr",
                "add",
                &format!("10.200.{net}.1/24"),
                "dev",
                &a,
            ]);
            ip(&[
                "-n",
                peer,
                "addr",
                "add",
                &format!("10.200.{net}.{host}/24"),
                "dev",
                &b,
            ]);
            ip(&["-n", h1, "link", "set", &a, "up"]);
            ip(&["-n", peer, "link", "set", &b, "up"]);
        }
        h
    }

    fn exec(&self, i: usize) -> Vec<String> {
        vec![
            "ip".into(),
            "netns".into(),
            "exec".into(),
            self.ns[i].clone(),
        ]
    }

    /// The name of h3's end of its link (for taking it down).
    fn h3_link(&self) -> (String, String) {
        let id = std::process::id() % 100_000;
        let tag = self.ns[2].rsplit('-').nth(1).unwrap_or_default().to_owned();
        (self.ns[2].clone(), format!("b{id}{tag}13"))
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.ns {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
    }
}

fn in_ns(h: &Hosts, i: usize, c: &Command) -> Command {
    let p = h.exec(i);
    let p: Vec<&str> = p.iter().map(String::as_str).collect();
    prefixed(&p, c)
}

fn client(ep: &str) -> Vec<String> {
    vec![
        "--mode".into(),
        "client".into(),
        "--connect".into(),
        ep.into(),
    ]
}

/// Waits until `name`'s stderr contains `text`.
fn wait_for_line(g: &Group, name: &str, text: &str, timeout: Duration) {
    let t = Instant::now();
    while !g.stderr(name).contains(text) {
        assert!(
            t.elapsed() < timeout,
            "{name} did not say '{text}' within {timeout:?}:\n{}",
            g.all_stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[derive(Clone, Copy)]
enum Link {
    Direct,
    /// Through tests/py/tcp_relay.py, with an outage `at` s after the relay starts.
    Relay {
        outage_at_s: f64,
    },
    /// Direct, with h3's kernel link down for 0.4 s, `at` s after the run starts.
    Down {
        at_s: f64,
    },
}

/// One run over the three hosts; returns the recording's path.
fn three_host_run(
    d: &Path,
    scen: &Path,
    run_id: &str,
    tag: &str,
    link: Link,
    clock_args: &[&str],
) -> std::path::PathBuf {
    let h = Hosts::new(tag);
    let out = d.join(format!("{tag}.mcap"));
    let mut g = Group::new(d);
    let mut r = Command::new(bin("asesim"));
    r.args([
        "router",
        "--listen",
        "tcp/10.200.12.1:7447",
        "--listen",
        "tcp/10.200.13.1:7447",
        "--max-s",
        "300",
    ]);
    g.spawn("router", in_ns(&h, 0, &r));
    wait_for_line(&g, "router", "routing", Duration::from_secs(20));
    let h3_ep = match link {
        Link::Relay { outage_at_s } => {
            let mut c = Command::new("python3");
            c.arg(root().join("tests/py/tcp_relay.py")).args([
                "--listen",
                "10.200.13.1:7448",
                "--to",
                "10.200.13.1:7447",
                "--delay-ms",
                "5",
                "--jitter-ms",
                "2",
                "--outage-at-s",
                &outage_at_s.to_string(),
                "--outage-s",
                "0.5",
                "--max-s",
                "300",
            ]);
            g.spawn("relay", in_ns(&h, 0, &c));
            wait_for_line(&g, "relay", "tcp_relay:", Duration::from_secs(20));
            "tcp/10.200.13.1:7448"
        }
        _ => "tcp/10.200.13.1:7447",
    };
    let h1_ep = "tcp/10.200.12.1:7447";
    for (who, host, ep) in [
        ("clock", 0, h1_ep),
        ("recorder", 0, h1_ep),
        ("mass_a", 1, h1_ep),
        ("mass_b", 1, h1_ep),
        ("coupling", 2, h3_ep),
    ] {
        let mut c = command(scen, run_id, who, &out, &client(ep));
        if who == "clock" {
            c.args(clock_args);
        }
        g.spawn(who, in_ns(&h, host, &c));
    }
    let t0 = Instant::now();
    match link {
        Link::Relay { outage_at_s } => {
            wait_for_line(&g, "relay", "link down", Duration::from_secs(60));
            // The outage must fall inside the run, not after it.
            std::thread::sleep(Duration::from_millis(600));
            assert!(
                g.running("clock"),
                "the run ended before the outage at {outage_at_s} s was over"
            );
        }
        Link::Down { at_s } => {
            std::thread::sleep(Duration::from_secs_f64(at_s));
            assert!(
                g.running("clock"),
                "the run ended before the link went down"
            );
            let (ns, dev) = h.h3_link();
            ip(&["-n", &ns, "link", "set", &dev, "down"]);
            std::thread::sleep(Duration::from_millis(400));
            ip(&["-n", &ns, "link", "set", &dev, "up"]);
            assert!(g.running("clock"), "the run ended during the outage");
        }
        Link::Direct => {}
    }
    // Only the run's processes: the router and the relay are ended by the drop.
    g.expect_success_of(
        &["clock", "recorder", "mass_a", "mass_b", "coupling"],
        Duration::from_secs(240),
    );
    eprintln!("{tag}: the run took {:?}", t0.elapsed());
    out
}

#[test]
fn three_hosts_through_a_router_equal_one_host() {
    let d = scratch("multihost");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "multihost";
    let reference = reference(&scen, run_id, &d.join("ref.mcap"));
    // The single-host distributed run (peer mode over loopback).
    let single = asesim_run(
        &scen,
        &d.join("single.mcap"),
        &["--run-id", run_id],
        Duration::from_secs(120),
    );
    assert!(single.status.success(), "{}", single.stderr);
    let single = read_mcap(&d.join("single.mcap"));
    assert_same_payloads(&single, &reference);
    let out = three_host_run(&d, &scen, run_id, "d", Link::Direct, &[]);
    assert_same_payloads(&read_mcap(&out), &single);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("single.mcap")).unwrap()
    );
}

#[test]
fn a_slow_jittery_link_with_an_outage_changes_nothing() {
    let d = scratch("multihost-relay");
    // 3 s simulated (300 steps): every stage crosses the relay twice, ~40 ms a step.
    let scen = oscillator_variant(&d, "osc.toml", 3.0, &[]);
    let run_id = "multihost-relay";
    let reference = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = three_host_run(
        &d,
        &scen,
        run_id,
        "r",
        Link::Relay { outage_at_s: 5.0 },
        &[],
    );
    assert_same_payloads(&read_mcap(&out), &reference);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap()
    );
}

#[test]
fn a_link_set_down_briefly_changes_nothing() {
    let d = scratch("multihost-down");
    // 100 s simulated at 20x (5 s of wall time), so that the run is still going when
    // the link goes down 2.5 s in; TCP retransmits what was lost while it was down.
    let scen = oscillator_variant(&d, "osc.toml", 100.0, &[]);
    let run_id = "multihost-down";
    let reference = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = three_host_run(
        &d,
        &scen,
        run_id,
        "k",
        Link::Down { at_s: 2.5 },
        &["--realtime", "20"],
    );
    assert_same_payloads(&read_mcap(&out), &reference);
}

/// zenoh access control on the router: only the link to h2 (where every process of
/// the run is) may use the run's key space. A stranger on h3, whose messages would
/// stop the run if delivered (a foreign schema version on mass_a/state: see
/// tests/bad_input.rs, where the same message does stop a run without ACL), connects
/// and publishes mid-run: the run completes, byte-identical to the undisturbed run.
/// The subject is the router's interface, so this is access control by network
/// attachment; by certificate (CN) it would be the TLS transport, see
/// docs/distributed.md for why that is not used yet.
#[test]
fn the_router_acl_keeps_a_stranger_out_of_the_run() {
    let d = scratch("multihost-acl");
    // 100 s simulated at 20x: 5 s of wall time, for the stranger to try.
    let scen = oscillator_variant(&d, "osc.toml", 100.0, &[]);
    let run_id = "multihost-acl";
    let reference = reference(&scen, run_id, &d.join("ref.mcap"));
    let h = Hosts::new("a");
    let id = std::process::id() % 100_000;
    let to_h2 = format!("a{id}a12");
    let acl = format!(
        r#"{{
  mode: "router",
  listen: {{ endpoints: ["tcp/10.200.12.1:7447", "tcp/10.200.13.1:7447"] }},
  scouting: {{ multicast: {{ enabled: false }} }},
  access_control: {{
    enabled: true,
    default_permission: "deny",
    rules: [{{
      id: "run-key-space",
      messages: ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                 "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
      flows: ["ingress", "egress"],
      permission: "allow",
      key_exprs: ["asesim/{run_id}/**"],
    }}],
    subjects: [{{ id: "run-hosts", interfaces: ["{to_h2}"] }}],
    policies: [{{ rules: ["run-key-space"], subjects: ["run-hosts"] }}],
  }},
}}"#
    );
    let acl_file = d.join("router-acl.json5");
    std::fs::write(&acl_file, acl).unwrap();
    let out = d.join("acl.mcap");
    let mut g = Group::new(&d);
    let mut r = Command::new(bin("asesim"));
    r.args(["router", "--max-s", "300", "--zenoh-config"])
        .arg(&acl_file);
    g.spawn("router", in_ns(&h, 0, &r));
    wait_for_line(&g, "router", "routing", Duration::from_secs(20));
    for who in ["clock", "recorder", "mass_a", "mass_b", "coupling"] {
        let mut c = command(&scen, run_id, who, &out, &client("tcp/10.200.12.1:7447"));
        if who == "clock" {
            c.args(["--realtime", "20"]);
        }
        g.spawn(who, in_ns(&h, 1, &c));
    }
    std::thread::sleep(Duration::from_millis(1500));
    assert!(g.running("clock"), "{}", g.all_stderr());
    let mut s = Command::new("python3");
    s.arg(root().join("tests/py/stranger.py")).args([
        "--connect",
        "tcp/10.200.13.1:7447",
        "--run",
        run_id,
        "--count",
        "20",
    ]);
    g.spawn("stranger", in_ns(&h, 2, &s));
    g.expect_success_of(&["stranger"], Duration::from_secs(30));
    assert!(g.stderr("stranger").contains("put 20 messages"));
    assert!(
        g.running("clock"),
        "the run ended before the stranger was done"
    );
    g.expect_success_of(
        &["clock", "recorder", "mass_a", "mass_b", "coupling"],
        Duration::from_secs(120),
    );
    assert_same_payloads(&read_mcap(&out), &reference);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap()
    );
}
