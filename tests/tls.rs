//! Whole runs over zenoh's TLS transport, with access control by certificate.
//!
//! Every process of the oscillator scenario (clock, recorder, mass_a, mass_b, coupling)
//! is a zenoh client of one `asesim router`, all links mutual TLS with certificates
//! made by configs/tls/gen_certs.sh; the router's ACL (also made by gen_certs.sh)
//! lets only the common name `asesim-node` use the run's key space `asesim/RUN/**`.
//!
//! - `acl_by_certificate_common_name`: a session with a valid certificate of the run's
//!   CA but common name `intruder` is admitted by mutual TLS, yet the router drops
//!   its puts into the run's key space and sends it nothing from there, while a
//!   session with the run's certificate, on the same router at the same time, gets
//!   both through (the control: the probe does reach a listed subscriber).
//! - `whole_runs_over_mutual_tls` (needs the zenoh-link-tls fix, see below): the run
//!   over TLS, REPEATS times, each recording byte-identical to the in-process run (the
//!   lockstep's claim: the transport never changes a bit). During the first, paced
//!   run, the intruder subscribes to the run and puts, on mass_a's state key, a
//!   message of a foreign schema version, which stops a run if delivered
//!   (tests/bad_input.rs shows that over plain TCP): the run completes, unchanged.
//!
//! zenoh 1.10.2's TLS link (zenoh-link-tls src/unicast.rs, `inner:
//! UnsafeCell<TlsStream>`, eclipse-zenoh/zenoh issue 2557) reads and writes one rustls
//! connection from its RX and TX tasks at the same time. rustls's
//! `process_new_packets` (rustls 0.23.49 src/conn.rs:919) swaps the connection's
//! `state` out for `Err(HandshakeNotComplete)` while it decrypts, and the writer's
//! `PlaintextSink::write` (conn.rs:394, `check_error`) reads that field: the writer
//! either sees the placeholder error (the link is closed: a node "died") or clones a
//! half-written one (`memory allocation of 94679295915944 bytes failed` in
//! `rustls::Error::clone`). Measured here with the unpatched build: 0 whole runs out
//! of 13 attempts (default, lowlatency, qos off, TLS only between two routers, this
//! test). With the fix (configs/tls/zenoh-link-tls-2557.patch: one std Mutex around
//! the stream, held only inside each non-blocking poll) 29 out of 29 (20 of them by
//! this test). The workspace uses the patched crate (vendor/zenoh-link-tls, through
//! `[patch.crates-io]` in the root Cargo.toml), so the whole-run test runs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{bin, read_mcap, root, run_with_timeout, scratch};
use dist::{assert_same_payloads, command, free_port, reference, Group};
use msgs::{encode, key, Envelope, MassState, Payload, Topic};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Whole runs over TLS in `whole_runs_over_mutual_tls`. The unpatched link failed
/// every one of 12 attempts, most within 1000 steps: 5 runs of 2000 steps each tell a
/// fixed link from a broken one.
const REPEATS: usize = 5;

const RUN_ID: &str = "osc-tls";

fn sh(c: &mut Command) {
    let mut n = Command::new(c.get_program());
    n.args(c.get_args());
    let r = run_with_timeout(n, Duration::from_secs(60));
    assert!(r.status.success(), "{:?}: {}{}", c, r.stdout, r.stderr);
}

/// Certificates and zenoh configurations for run RUN_ID on `port` (gen_certs.sh), plus
/// an intruder's certificate from the same CA with a common name the ACL does not list.
fn certificates(d: &Path, port: u16) -> PathBuf {
    let tls = d.join("tls");
    let script = root().join("configs/tls/gen_certs.sh");
    sh(Command::new(&script).args([
        tls.to_str().unwrap(),
        RUN_ID,
        "localhost",
        &port.to_string(),
    ]));
    sh(Command::new(&script).args(["--issue", tls.to_str().unwrap(), "intruder", "intruder"]));
    tls
}

/// A client session of the router over mutual TLS, presenting certificate `name`.
fn session(tls: &Path, port: u16, name: &str) -> zenoh::Session {
    let d = tls.display();
    let text = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [\"tls/localhost:{port}\"] }},
           scouting: {{ multicast: {{ enabled: false }} }},
           transport: {{ link: {{ tls: {{ root_ca_certificate: \"{d}/ca.pem\",
             enable_mtls: true, connect_private_key: \"{d}/{name}-key.pem\",
             connect_certificate: \"{d}/{name}.pem\" }} }} }} }}"
    );
    zenoh::open(zenoh::Config::from_json5(&text).unwrap())
        .wait()
        .unwrap_or_else(|e| panic!("certificate {name} was refused by mutual TLS: {e}"))
}

fn start_router(g: &mut Group, tls: &Path) {
    let mut r = Command::new(bin("asesim"));
    r.args(["router", "--max-s", "600", "--zenoh-config"])
        .arg(tls.join("router.json5"));
    g.spawn("router", r);
    let t = Instant::now();
    while !g.stderr("router").contains("routing") {
        assert!(t.elapsed() < Duration::from_secs(20), "{}", g.all_stderr());
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What a subscriber received: everything, and the samples whose payload is
/// `INTRUDER`.
#[derive(Debug, Default)]
struct Heard {
    all: AtomicUsize,
    intruder: AtomicUsize,
}

const INTRUDER: &[u8] = b"intruder";

/// A subscriber on `k` counting what it receives.
fn counter(s: &zenoh::Session, k: &str) -> (zenoh::pubsub::Subscriber<()>, Arc<Heard>) {
    let n = Arc::new(Heard::default());
    let m = Arc::clone(&n);
    let sub = s
        .declare_subscriber(k.to_owned())
        .callback(move |sample| {
            m.all.fetch_add(1, Ordering::Relaxed);
            if *sample.payload().to_bytes() == *INTRUDER {
                m.intruder.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .unwrap();
    (sub, n)
}

fn wait_until(what: &str, timeout: Duration, f: impl Fn() -> bool) -> bool {
    let t = Instant::now();
    while !f() {
        if t.elapsed() > timeout {
            eprintln!("timed out waiting for {what}");
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    true
}

#[test]
fn acl_by_certificate_common_name() {
    let d = scratch("tls-acl");
    let port = free_port();
    let tls = certificates(&d, port);
    let mut g = Group::new(&d);
    start_router(&mut g, &tls);
    let member = session(&tls, port, "node");
    let listener = session(&tls, port, "node");
    // Admitted: its certificate is the run's CA's. Only the ACL can keep it out. Two
    // sessions, since a session's own puts reach its own subscribers locally.
    let intruder = session(&tls, port, "intruder");
    let intruder_ear = session(&tls, port, "intruder");
    let run_keys = format!("asesim/{RUN_ID}/**");
    let probe = format!("asesim/{RUN_ID}/acl-probe");
    let (_l, heard_by_member) = counter(&listener, &run_keys);
    let (_i, heard_by_intruder) = counter(&intruder_ear, &run_keys);
    // The member's puts reach the listener (routes formed, ACL lets CN asesim-node
    // through both ways): the control that makes the checks below mean something.
    let got = wait_until("the member's probe", Duration::from_secs(10), || {
        member.put(&probe, "member").wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        heard_by_member.all.load(Ordering::Relaxed) > 0
    });
    assert!(
        got,
        "a put with the run's certificate never reached a member"
    );
    let from_member = heard_by_member.all.load(Ordering::Relaxed);
    // The intruder's puts into the run's key space: dropped at the router's ingress.
    for _ in 0..20 {
        intruder.put(&probe, INTRUDER).wait().unwrap();
        std::thread::sleep(Duration::from_millis(25));
    }
    // And the member's puts keep flowing to the member, never to the intruder (egress).
    // Sent after the intruder's on the same router: once they are in, so would the
    // intruder's be; the settling time covers the other link's lag.
    for _ in 0..20 {
        member.put(&probe, "member").wait().unwrap();
    }
    let all = wait_until("the member's last probes", Duration::from_secs(10), || {
        heard_by_member.all.load(Ordering::Relaxed) >= from_member + 20
    });
    assert!(all, "the member's probes stopped arriving");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        heard_by_member.intruder.load(Ordering::Relaxed),
        0,
        "a put of the intruder (CN intruder) reached the run's key space"
    );
    assert_eq!(
        heard_by_member.all.load(Ordering::Relaxed),
        from_member + 20
    );
    assert_eq!(
        heard_by_intruder.all.load(Ordering::Relaxed),
        0,
        "the intruder (CN intruder) received from the run's key space"
    );
    for s in [member, listener, intruder, intruder_ear] {
        let _ = s.close().wait();
    }
}

#[test]
fn whole_runs_over_mutual_tls() {
    let d = scratch("tls-runs");
    let port = free_port();
    let tls = certificates(&d, port);
    let scen = root().join("configs/scenarios/oscillator.toml");
    let reference = reference(&scen, RUN_ID, &d.join("ref.mcap"));
    let ref_bytes = std::fs::read(d.join("ref.mcap")).unwrap();
    let mut router = Group::new(&d);
    start_router(&mut router, &tls);
    let client = vec![
        "--zenoh-config".to_owned(),
        tls.join("client.json5").display().to_string(),
    ];
    for rep in 0..REPEATS {
        let out = d.join(format!("tls-{rep}.mcap"));
        let mut g = Group::new(&d.join(format!("run-{rep}")));
        std::fs::create_dir_all(&g.dir).unwrap();
        let who = ["clock", "recorder", "mass_a", "mass_b", "coupling"];
        for w in who {
            let mut c = command(&scen, RUN_ID, w, &out, &client);
            if rep == 0 && w == "clock" {
                // 20 s simulated at 4x: 5 s of wall time, for the intruder to try.
                c.args(["--realtime", "4"]);
            }
            g.spawn(w, c);
        }
        if rep == 0 {
            let intruder = session(&tls, port, "intruder");
            let ear = session(&tls, port, "intruder");
            let (_sub, heard) = counter(&ear, &format!("asesim/{RUN_ID}/**"));
            std::thread::sleep(Duration::from_millis(1500));
            assert!(g.running("clock"), "{}", g.all_stderr());
            let mut env = Envelope::new(
                RUN_ID,
                1_000_000,
                1,
                Payload::MassState(MassState {
                    position_m: 9.0,
                    velocity_m_s: 9.0,
                }),
            );
            env.version = msgs::SCHEMA_VERSION + 1;
            let k = key(
                RUN_ID,
                Topic::Data {
                    node: "mass_a",
                    port: "state",
                    stage: 1,
                },
            );
            for _ in 0..20 {
                intruder.put(&k, encode(&env)).wait().unwrap();
                std::thread::sleep(Duration::from_millis(50));
            }
            assert!(
                g.running("clock"),
                "the run ended before the intruder was done:\n{}",
                g.all_stderr()
            );
            assert_eq!(
                heard.all.load(Ordering::Relaxed),
                0,
                "the intruder (CN intruder) received the run's messages"
            );
            let _ = intruder.close().wait();
            let _ = ear.close().wait();
        }
        g.expect_success(Duration::from_secs(120));
        assert_same_payloads(&read_mcap(&out), &reference);
        assert!(
            std::fs::read(&out).unwrap() == ref_bytes,
            "run {rep}: the TLS recording's bytes differ from the in-process run's"
        );
    }
}
