//! TLS: a zenoh router (`asesim router`) over mutual TLS with certificates and zenoh
//! configurations made by configs/tls/gen_certs.sh. A client with the run's node
//! certificate connects; a client without a certificate, or with a certificate of
//! another CA (gen_certs.sh run again makes a new CA), is refused by the router's
//! mutual TLS.
//!
//! Whole runs over TLS and access control by certificate common name are in
//! tests/tls.rs (whole runs need zenoh-link-tls patched for eclipse-zenoh/zenoh issue
//! 2557; see docs/distributed.md).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{bin, root, run_with_timeout, scratch};
use dist::{free_port, Group};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn sh(c: &mut Command) {
    let mut n = Command::new(c.get_program());
    n.args(c.get_args());
    if let Some(d) = c.get_current_dir() {
        n.current_dir(d);
    }
    let r = run_with_timeout(n, Duration::from_secs(60));
    assert!(r.status.success(), "{:?}: {}{}", c, r.stdout, r.stderr);
}

fn client_config(dir: &Path, port: u16, cert: Option<&str>) -> zenoh::Config {
    let d = dir.display();
    let mtls = match cert {
        Some(n) => format!(
            "enable_mtls: true, connect_private_key: \"{d}/{n}-key.pem\", connect_certificate: \"{d}/{n}.pem\","
        ),
        None => String::new(),
    };
    let text = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [\"tls/localhost:{port}\"] }},
           scouting: {{ multicast: {{ enabled: false }} }},
           transport: {{ link: {{ tls: {{ root_ca_certificate: \"{d}/ca.pem\", {mtls} }} }} }} }}"
    );
    zenoh::Config::from_json5(&text).unwrap()
}

#[test]
fn mutual_tls_admits_only_the_runs_certificates() {
    let d = scratch("tls");
    let (tls, other) = (d.join("tls"), d.join("other-ca"));
    let port = free_port();
    for dir in [&tls, &other] {
        sh(Command::new(root().join("configs/tls/gen_certs.sh")).args([
            dir.to_str().unwrap(),
            "osc-tls",
            "localhost",
            &port.to_string(),
        ]));
    }
    let mut g = Group::new(&d);
    let mut r = Command::new(bin("asesim"));
    r.args(["router", "--max-s", "60", "--zenoh-config"])
        .arg(tls.join("router.json5"));
    g.spawn("router", r);
    let t = Instant::now();
    while !g.stderr("router").contains("routing") {
        assert!(t.elapsed() < Duration::from_secs(20), "{}", g.all_stderr());
        std::thread::sleep(Duration::from_millis(20));
    }
    // The run's certificate: admitted (the configuration every process is given).
    let member = zenoh::Config::from_file(tls.join("client.json5")).unwrap();
    let member = zenoh::open(member).wait();
    assert!(
        member.is_ok(),
        "the run's certificate was refused: {:?}",
        member.err()
    );
    // No certificate: refused.
    let stranger = zenoh::open(client_config(&tls, port, None)).wait();
    assert!(
        stranger.is_err(),
        "a client without a certificate connected"
    );
    // A certificate of another CA (trusting the router's CA, so only the router's check
    // of the client certificate stands in the way): refused.
    std::fs::copy(tls.join("ca.pem"), other.join("router-ca.pem")).unwrap();
    let d2 = other.display();
    let text = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [\"tls/localhost:{port}\"] }},
           scouting: {{ multicast: {{ enabled: false }} }},
           transport: {{ link: {{ tls: {{ root_ca_certificate: \"{d2}/router-ca.pem\",
             enable_mtls: true, connect_private_key: \"{d2}/node-key.pem\",
             connect_certificate: \"{d2}/node.pem\" }} }} }} }}"
    );
    let forged = zenoh::open(zenoh::Config::from_json5(&text).unwrap()).wait();
    assert!(forged.is_err(), "a certificate of another CA was admitted");
    if let Ok(m) = member {
        let _ = m.close().wait();
    }
}
