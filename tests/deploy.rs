//! Deployment files (which process runs where, zenoh mode and endpoints), separate
//! from the scenario: `asesim deploy FILE --host NAME` on each host.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{bin, read_mcap, root, run_with_timeout, scratch};
use dist::{assert_same_payloads, free_port, oscillator_variant, reference, Group};
use std::process::Command;
use std::time::Duration;

fn deploy(args: &[&str]) -> Command {
    let mut c = Command::new(bin("asesim"));
    c.arg("deploy")
        .args(args)
        .env(msgs::KEY_ENV, dist::TEST_KEY);
    c
}

#[test]
fn a_peer_deployment_over_explicit_endpoints_equals_the_in_process_run() {
    let d = scratch("deploy-peers");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "osc-deploy-peers";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let text =
        std::fs::read_to_string(root().join("configs/deploy/oscillator_peers_loopback.toml"))
            .unwrap()
            .replace("../scenarios/oscillator.toml", &scen.display().to_string())
            .replace(
                "recordings/osc-deploy-peers.mcap",
                &out.display().to_string(),
            )
            .replace("17447", &free_port().to_string());
    let file = d.join("deploy.toml");
    std::fs::write(&file, text).unwrap();
    let f = file.display().to_string();
    let mut g = Group::new(&d);
    // Host "two" (the nodes and the recorder) first: peers retry until the clock's
    // endpoint is there.
    g.spawn("two", deploy(&[&f, "--host", "two"]));
    std::thread::sleep(Duration::from_millis(500));
    g.spawn("one", deploy(&[&f, "--host", "one"]));
    g.expect_success(Duration::from_secs(120));
    let rec = read_mcap(&out);
    assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap()
    );
}

#[test]
fn the_example_deployments_check() {
    for f in [
        "oscillator_two_hosts.toml",
        "oscillator_peers_loopback.toml",
    ] {
        let p = root().join("configs/deploy").join(f);
        let r = run_with_timeout(
            deploy(&[&p.display().to_string(), "--check"]),
            Duration::from_secs(30),
        );
        assert!(r.status.success(), "{f}: {}", r.stderr);
    }
}

#[test]
fn bad_deployments_are_rejected_naming_the_field() {
    let d = scratch("deploy-bad");
    let scen = root().join("configs/scenarios/oscillator.toml");
    let good_hosts = r#"
[[host]]
name = "a"
run = ["clock", "recorder", "mass_a", "mass_b"]
[[host]]
name = "b"
run = ["coupling"]
"#;
    let head = format!("scenario = {:?}\n", scen.display().to_string());
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown field",
            format!("{head}colour = 1\n{good_hosts}"),
            "unknown field `colour`",
        ),
        (
            "unknown host field",
            format!(
                "{head}{}",
                good_hosts.replace("name = \"b\"", "name = \"b\"\nrouterz = []")
            ),
            "unknown field `routerz`",
        ),
        (
            "node twice",
            format!(
                "{head}{}",
                good_hosts.replace("[\"coupling\"]", "[\"coupling\", \"mass_a\"]")
            ),
            "host[1] ('b').run: 'mass_a' already runs on host 'a'",
        ),
        (
            "node missing",
            format!("{head}{}", good_hosts.replace("[\"coupling\"]", "[]")),
            "nothing runs [\"coupling\"]",
        ),
        (
            "unknown node",
            format!(
                "{head}{}",
                good_hosts.replace("[\"coupling\"]", "[\"coupling\", \"mass_c\"]")
            ),
            "host[1] ('b').run: 'mass_c' is neither",
        ),
        (
            "bad mode",
            format!(
                "{head}{}",
                good_hosts.replace("name = \"b\"", "name = \"b\"\nmode = \"router\"")
            ),
            "host[1] ('b').mode: expected \"peer\" or \"client\"",
        ),
        (
            "host twice",
            format!(
                "{head}{}",
                good_hosts.replace("name = \"b\"", "name = \"a\"")
            ),
            "host[1].name: 'a' is used twice",
        ),
        ("no hosts", format!("{head}host = []\n"), "no [[host]]"),
        (
            "bad run id",
            format!("{head}run_id = \"a/b\"\n{good_hosts}"),
            "run_id 'a/b'",
        ),
        (
            "wrong type",
            format!(
                "{head}{}",
                good_hosts.replace("[\"coupling\"]", "\"coupling\"")
            ),
            "invalid type",
        ),
    ];
    for (what, text, want) in cases {
        let p = d.join(format!("{}.toml", what.replace(' ', "_")));
        std::fs::write(&p, text).unwrap();
        let r = run_with_timeout(
            deploy(&[&p.display().to_string(), "--host", "a"]),
            Duration::from_secs(30),
        );
        assert!(!r.status.success(), "{what}: accepted");
        assert!(
            r.stderr.contains(want) && r.stderr.contains(&p.display().to_string()),
            "{what}: wanted '{want}' and the file name, got: {}",
            r.stderr
        );
        assert!(!r.stderr.contains("panicked"), "{what}: {}", r.stderr);
    }
}

/// The run key of a deployment: from its `key_file` (made by `asesim keygen`, mode
/// 0600), else ASESIM_RUN_KEY; without either the deployment is refused naming
/// `key_file` and saying how to make one.
#[test]
fn a_deployment_takes_its_run_key_from_key_file() {
    use std::os::unix::fs::PermissionsExt;
    let d = scratch("deploy-key");
    let key = d.join("run.key");
    let keygen = |force: bool| {
        let mut c = Command::new(bin("asesim"));
        c.arg("keygen").arg(&key);
        if force {
            c.arg("--force");
        }
        run_with_timeout(c, Duration::from_secs(30))
    };
    let r = keygen(false);
    assert!(r.status.success(), "{}", r.stderr);
    let text = std::fs::read_to_string(&key).unwrap();
    assert!(msgs::RunKey::from_hex(&text).is_ok(), "{text}");
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{mode:o}");
    // An existing key is kept unless --force.
    let r = keygen(false);
    assert!(
        !r.status.success() && r.stderr.contains("--force"),
        "{}",
        r.stderr
    );
    assert_eq!(std::fs::read_to_string(&key).unwrap(), text);
    assert!(keygen(true).status.success());
    assert_ne!(std::fs::read_to_string(&key).unwrap(), text);

    let base =
        std::fs::read_to_string(root().join("configs/deploy/oscillator_peers_loopback.toml"))
            .unwrap()
            .replace(
                "../scenarios/oscillator.toml",
                &root()
                    .join("configs/scenarios/oscillator.toml")
                    .display()
                    .to_string(),
            );
    let check = |text: &str| {
        let f = d.join("deploy.toml");
        std::fs::write(&f, text).unwrap();
        let mut c = Command::new(bin("asesim"));
        c.arg("deploy")
            .arg(&f)
            .arg("--check")
            .env_remove(msgs::KEY_ENV);
        run_with_timeout(c, Duration::from_secs(30))
    };
    let r = check(&base);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("deploy.toml: key_file: no run key")
            && r.stderr.contains("asesim keygen"),
        "{}",
        r.stderr
    );
    let with_key = base.replacen("\n[[host]]", "\nkey_file = \"run.key\"\n\n[[host]]", 1);
    let r = check(&with_key);
    assert!(r.status.success(), "{}", r.stderr);
    std::fs::write(&key, "not a key\n").unwrap();
    let r = check(&with_key);
    assert!(
        !r.status.success() && r.stderr.contains("key_file") && r.stderr.contains("64 hex digits"),
        "{}",
        r.stderr
    );
}
