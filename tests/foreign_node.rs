//! Nodes in another language, on the Python node kit of python/ (asesim_node:
//! eclipse-zenoh for Python, pinned in tests/requirements.txt), which knows only the
//! documented envelope layout (msgs crate docs) and node protocol (zbus crate docs):
//!
//! * the oscillator's `coupling` node (python/examples/coupling.py): the same IEEE 754
//!   double operations in the same order (k*(x_b - x_a) + c*(v_b - v_a), then
//!   negation), and CPython, like rustc, does not fuse a*b+c;
//! * the F-16 roll law (python/examples/f16_roll.py) as the `fcs` node of
//!   tests/configs/foreign/f16_roll_python.toml, against the Rust rigid, aero, engine
//!   and pilot nodes: every block with the fcs crate's arithmetic (asesim_node.blocks)
//!   and the kit's participant with lockstep's RK4 in the same order.
//!
//! So the recordings must equal the all-Rust runs byte for byte: the tolerance is zero.
//! The kit's codec is also checked against bytes msgs encodes (the fixture of its
//! pytest suite, python/tests/data/rust_envelopes.jsonl, is what this file's
//! `the_kits_wire_fixture_is_what_msgs_encodes` finds; `ASESIM_WRITE_FIXTURE=1` writes it).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/dist.rs"]
mod dist;

use asesim_tests::{read_mcap, root, scratch};
use dist::{
    assert_same_payloads, command, free_port, hub_opts, oscillator_variant, peer_opts, reference,
    Group,
};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// `python3 -m asesim_node CLASS --scenario S --node NODE ...`: the kit from the
/// checkout (PYTHONPATH), so the test needs no `pip install ./python`.
fn python_node(class: &str, scen: &Path, node: &str, run_id: &str, zenoh: &[String]) -> Command {
    let mut c = Command::new("python3");
    c.env("PYTHONPATH", root().join("python"))
        .args(["-m", "asesim_node"])
        .arg(root().join(class))
        .arg("--scenario")
        .arg(scen)
        .args(["--node", node, "--run-id", run_id])
        .args(zenoh);
    c
}

/// The recorder of a run started by hand, writing the Foxglove channels as
/// `asesim run` (the reference) does by default, so the two files can be equal.
fn recorder(scen: &Path, run_id: &str, out: &Path, zenoh: &[String]) -> Command {
    let mut c = Command::new(asesim_tests::bin("asesim-recorder"));
    c.arg("--out")
        .arg(out)
        .arg("--foxglove")
        .arg("--scenario")
        .arg(scen)
        .args(["--run-id", run_id])
        .args(zenoh);
    c
}

fn python_coupling(scen: &Path, run_id: &str, zenoh: &[String]) -> Command {
    python_node(
        "python/examples/coupling.py:Coupling",
        scen,
        "coupling",
        run_id,
        zenoh,
    )
}

#[test]
fn a_python_coupling_node_gives_the_rust_nodes_recording_byte_for_byte() {
    let d = scratch("python-coupling");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let run_id = "py-coupling";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    g.spawn(
        "clock",
        command(&scen, run_id, "clock", &out, &hub_opts(&hub)),
    );
    g.spawn("recorder", recorder(&scen, run_id, &out, &peer_opts(&hub)));
    for who in ["mass_a", "mass_b"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    g.spawn("coupling", python_coupling(&scen, run_id, &peer_opts(&hub)));
    g.expect_success(Duration::from_secs(180));
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    assert_eq!(rec.messages["/coupling/force_on_a"].len(), 2001);
    assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}

#[test]
fn the_python_node_is_named_when_it_is_killed() {
    // The Python node's liveliness token is what the coordinator watches, as for a
    // Rust node: kill -9 mid-run is detected and named.
    let d = scratch("python-kill");
    let scen = oscillator_variant(&d, "osc.toml", 300.0, &[]);
    let run_id = "py-kill";
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    let mut c = command(&scen, run_id, "clock", &out, &hub_opts(&hub));
    c.args(["--realtime", "50"]);
    g.spawn("clock", c);
    for who in ["recorder", "mass_a", "mass_b"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    g.spawn("coupling", python_coupling(&scen, run_id, &peer_opts(&hub)));
    std::thread::sleep(Duration::from_millis(3000));
    assert!(g.running("clock"), "{}", g.all_stderr());
    nix::sys::signal::kill(g.pid("coupling"), nix::sys::signal::Signal::SIGKILL).unwrap();
    let st = g.wait_all(Duration::from_secs(20));
    for (n, s) in &st {
        assert!(!s.success(), "{n} exited 0");
    }
    let err = g.stderr("clock");
    assert!(
        err.contains("coupling") && err.contains("died"),
        "coordinator said: {err}"
    );
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "aborted");
}

#[test]
fn the_f16_roll_law_in_python_gives_the_rust_fcs_nodes_recording_byte_for_byte() {
    // 300 steps of 10 ms; the 90 deg/s step at 0.5 s drives the flaperon actuators
    // into their 80 deg/s rate limit, so the limits are exercised too.
    let d = scratch("python-f16-roll");
    let scen = root().join("tests/configs/foreign/f16_roll_python.toml");
    let run_id = "py-f16-roll";
    let full = reference(&scen, run_id, &d.join("ref.mcap"));
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    g.spawn(
        "clock",
        command(&scen, run_id, "clock", &out, &hub_opts(&hub)),
    );
    g.spawn("recorder", recorder(&scen, run_id, &out, &peer_opts(&hub)));
    for who in ["rigid", "aero", "engine", "pilot"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    g.spawn(
        "fcs",
        python_node(
            "python/examples/f16_roll.py:F16Roll",
            &scen,
            "fcs",
            run_id,
            &peer_opts(&hub),
        ),
    );
    g.expect_success(Duration::from_secs(180));
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    assert_eq!(rec.messages["/fcs/surfaces"].len(), 301);
    // The law acts: the flaperons are well off zero after the step (a run whose law
    // did nothing would give equal files only if the Rust law did nothing too).
    let last: serde_json::Value =
        serde_json::from_slice(&rec.messages["/fcs/surfaces"][300].data).unwrap();
    assert!(last["aileron_rad"].as_f64().unwrap().abs() > 0.03, "{last}");
    assert_same_payloads(&rec, &full);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("ref.mcap")).unwrap(),
        "the files differ"
    );
}

#[test]
fn a_python_modules_error_stops_the_run_naming_the_node_and_step() {
    // A module that raises at step 50 stage 2: the kit reports it in a Failed
    // heartbeat, the coordinator aborts the run naming the node, every process exits
    // non-zero and the recording keeps the steps before (status "aborted").
    let d = scratch("python-error");
    let scen = oscillator_variant(&d, "osc.toml", 20.0, &[]);
    let module = d.join("failing.py");
    std::fs::write(
        &module,
        format!(
            "import sys\nsys.path.insert(0, {:?})\nfrom coupling import Coupling\nfrom asesim_node import ModuleError\n\n\
             class Failing(Coupling):\n    def output(self, port, ctx, x, u):\n        \
             if (ctx.step, ctx.stage) == (50, 2):\n            raise ModuleError('the spring broke')\n        \
             return super().output(port, ctx, x, u)\n",
            root().join("python/examples").display().to_string()
        ),
    )
    .unwrap();
    let run_id = "py-error";
    let out = d.join("run.mcap");
    let hub = format!("tcp/127.0.0.1:{}", free_port());
    let mut g = Group::new(&d);
    g.spawn(
        "clock",
        command(&scen, run_id, "clock", &out, &hub_opts(&hub)),
    );
    for who in ["recorder", "mass_a", "mass_b"] {
        g.spawn(who, command(&scen, run_id, who, &out, &peer_opts(&hub)));
    }
    let mut c = Command::new("python3");
    c.env("PYTHONPATH", root().join("python"))
        .args(["-m", "asesim_node"])
        .arg(format!("{}:Failing", module.display()))
        .arg("--scenario")
        .arg(&scen)
        .args(["--node", "coupling", "--run-id", run_id])
        .args(peer_opts(&hub));
    g.spawn("coupling", c);
    let st = g.wait_all(Duration::from_secs(60));
    for (n, s) in &st {
        assert!(!s.success(), "{n} exited 0\n{}", g.all_stderr());
    }
    let py = g.stderr("coupling");
    assert!(
        py.contains("node 'coupling' at step 50 stage 2: the spring broke"),
        "the Python node said: {py}"
    );
    let err = g.stderr("clock");
    assert!(
        err.contains("coupling") && err.contains("the spring broke"),
        "coordinator said: {err}"
    );
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "aborted");
}

/// Envelopes of every payload type the kit spells out, with awkward values (-0.0,
/// subnormal-adjacent, non-ASCII strings, empty vectors), as msgs encodes them.
fn fixture_envelopes() -> Vec<(&'static str, msgs::Envelope)> {
    use msgs::*;
    let e = |run: &str, step, stage, p: Payload| Envelope::new(run, step, stage, p);
    vec![
        (
            "mass_state_doc_sample",
            e(
                "run-1",
                42,
                3,
                MassState {
                    position_m: 1.5,
                    velocity_m_s: -2.25,
                }
                .into(),
            ),
        ),
        (
            "force_negative_zero",
            e("py-coupling", 7, 2, Force1D { force_n: -0.0 }.into()),
        ),
        (
            "control_inputs",
            e(
                "f16",
                1,
                4,
                ControlInputs {
                    elevator_rad: -0.030420128475927857,
                    aileron_rad: 0.1,
                    rudder_rad: -1e-300,
                    throttle: 0.24692468742713847,
                }
                .into(),
            ),
        ),
        (
            "pilot_commands",
            e(
                "f16",
                50,
                1,
                PilotCommands {
                    nz_cmd_g: 0.0,
                    roll_rate_cmd_rad_s: std::f64::consts::FRAC_PI_2,
                    pedal_rad: -0.25,
                    throttle: 1.0,
                }
                .into(),
            ),
        ),
        (
            "rigid_body_state",
            e(
                "f16",
                299,
                1,
                RigidBodyState {
                    v_m_s: 200.0,
                    alpha_rad: 0.025648195336142675,
                    beta_rad: -1.0e-3,
                    velocity_body_m_s: [199.9, 0.2, 5.1],
                    p_rad_s: 1.0 / 3.0,
                    q_rad_s: -0.0,
                    r_rad_s: 2.0e-17,
                    phi_rad: 3.0,
                    theta_rad: -0.5,
                    psi_rad: 6.25,
                    body_from_ned: [0.5, -0.5, 0.5, -0.5],
                    position_ned_m: [1.0e5, -2.5, -3000.0],
                    h_m: 3000.0,
                    gravity_m_s2: 9.797,
                    quaternion_norm: 1.0000000000000002,
                }
                .into(),
            ),
        ),
        (
            "aero_loads",
            e(
                "f16",
                3,
                2,
                AeroLoads {
                    force_body_n: [-1.0e4, 12.5, -9.0e4],
                    moment_body_n_m: [0.1, -0.2, 0.3],
                    force_per_alpha_dot_n_s: [0.0, 0.0, -1234.5],
                    moment_per_alpha_dot_n_m_s: [0.0, -77.0, 0.0],
                    wind_body_m_s: [1.0, 2.0, 3.0],
                    airspeed_m_s: 200.0,
                    alpha_air_rad: 0.0256,
                    beta_air_rad: -0.0,
                    mach: 0.6,
                    qbar_pa: 18213.25,
                }
                .into(),
            ),
        ),
        (
            "body_accelerations",
            e(
                "f16",
                4,
                3,
                BodyAccelerations {
                    v_dot_m_s2: 0.5,
                    alpha_dot_rad_s: -0.01,
                    beta_dot_rad_s: 0.0,
                    velocity_body_dot_m_s2: [0.5, -0.25, 0.125],
                    omega_dot_body_rad_s2: [1.5, 0.0, -1.5],
                    n_x: 0.01,
                    n_y: -0.02,
                    n_z: 1.0,
                    location_names: vec!["pilot".into(), "tip_\u{e9}\u{2708}".into()],
                    n_x_at: vec![0.1, 0.2],
                    n_y_at: vec![0.3, 0.4],
                    n_z_at: vec![1.1, 0.9],
                }
                .into(),
            ),
        ),
        (
            "engine_output",
            e(
                "f16",
                5,
                4,
                EngineOutput {
                    thrust_n: 12000.0,
                    force_body_n: [12000.0, 0.0, 0.0],
                    moment_body_n_m: [0.0, 0.0, 0.0],
                    angular_momentum_body_kg_m2_s: [216.9, 0.0, 0.0],
                    power_pct: 16.03528920151837,
                }
                .into(),
            ),
        ),
        (
            "fcs_signals",
            e(
                "f16",
                6,
                1,
                FcsSignals {
                    names: vec!["p_cmd_deg [deg/s]".into(), "roll.da [deg]".into()],
                    values: vec![90.0, -3.554424976720251],
                }
                .into(),
            ),
        ),
        (
            "fcs_signals_empty",
            e(
                "f16",
                0,
                1,
                FcsSignals {
                    names: vec![],
                    values: vec![],
                }
                .into(),
            ),
        ),
        (
            "gust",
            e(
                "f16",
                8,
                2,
                Gust {
                    wind_ned_m_s: [1.0, -2.0, 0.5],
                    wind_rate_ned_m_s2: [0.0, 0.1, 0.0],
                    wind_body_m_s: [0.0, 0.0, -3.0],
                    wind_rate_body_m_s2: [0.0, 0.0, 0.0],
                    rotation_body_rad_s: [0.01, 0.0, -0.01],
                }
                .into(),
            ),
        ),
        (
            "strip_motion",
            e(
                "wing",
                10,
                3,
                StripMotion {
                    plunge_m: vec![0.01, -0.02],
                    plunge_rate_m_s: vec![0.1, -0.2],
                    twist_rad: vec![0.001, 0.0],
                    twist_rate_rad_s: vec![-0.0, 0.5],
                }
                .into(),
            ),
        ),
        (
            "strip_loads",
            e(
                "wing",
                11,
                4,
                StripLoads {
                    lift_n: vec![100.0],
                    moment_n_m: vec![-10.0],
                    lift_per_plunge_accel_kg: vec![-1.5],
                    lift_per_twist_accel_kg_m: vec![0.25],
                    moment_per_plunge_accel_kg_m: vec![0.125],
                    moment_per_twist_accel_kg_m2: vec![-0.0625],
                }
                .into(),
            ),
        ),
        (
            "status_failed",
            e(
                "f16",
                3,
                0,
                Status {
                    node: "fcs".into(),
                    phase: NodePhase::Failed,
                    step: 3,
                    stage: 2,
                    compute_ns: 123,
                    wait_ns: u64::MAX,
                    error: Some("boom \u{2708}".into()),
                }
                .into(),
            ),
        ),
        (
            "status_running",
            e(
                "f16",
                0,
                0,
                Status {
                    node: "fcs".into(),
                    phase: NodePhase::Running,
                    step: 0,
                    stage: 0,
                    compute_ns: 0,
                    wait_ns: 0,
                    error: None,
                }
                .into(),
            ),
        ),
        (
            "control_start",
            e(
                "f16",
                0,
                0,
                Control::Start {
                    last_step: 300,
                    granted_step: 299,
                }
                .into(),
            ),
        ),
        (
            "control_grant",
            e("f16", 0, 0, Control::Grant { up_to_step: 7 }.into()),
        ),
        (
            "control_abort",
            e(
                "f16",
                0,
                0,
                Control::Abort {
                    reason: "node 'fcs' died".into(),
                }
                .into(),
            ),
        ),
        ("control_end", e("f16", 0, 0, Control::End.into())),
        (
            "wait_state",
            e(
                "f16",
                9,
                0,
                WaitState {
                    node: "_clock".into(),
                    step: 9,
                    stage: 4,
                    computing_ns: 5,
                    missing: vec!["rigid/state".into()],
                    sent: vec!["surfaces".into(), "signals".into()],
                    hang_timeout_ns: 1_500_000_000,
                }
                .into(),
            ),
        ),
    ]
}

/// The fixture's text: one JSON object a line, the envelope's stamp, its payload type
/// and JSON fields (as the recorder writes them: floats that parse back to the same
/// bits) and its msgs bytes in hex; then one message sealed with the test run key.
fn fixture_text() -> String {
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    let mut out = String::new();
    for (name, env) in fixture_envelopes() {
        let fields: serde_json::Value =
            serde_json::from_slice(&env.payload.to_json().unwrap()).unwrap();
        let line = serde_json::json!({
            "name": name,
            "run_id": env.run_id,
            "step": env.step,
            "stage": env.stage,
            "kind": env.payload.kind().name(),
            "fields": fields,
            "hex": hex(&msgs::encode(&env)),
        });
        out.push_str(&line.to_string());
        out.push('\n');
    }
    let (_, env) = &fixture_envelopes()[0];
    let key_expr = "asesim/run-1/data/mass_a/state/3";
    let mut sealed = msgs::encode(env);
    let plain = hex(&sealed);
    msgs::RunKey::from_hex(asesim_tests::TEST_KEY)
        .unwrap()
        .seal(key_expr, 5, &mut sealed);
    let line = serde_json::json!({
        "name": "sealed",
        "key_hex": asesim_tests::TEST_KEY,
        "key_expr": key_expr,
        "seq": 5,
        "envelope_hex": plain,
        "hex": hex(&sealed),
    });
    out.push_str(&line.to_string());
    out.push('\n');
    out
}

#[test]
fn the_kits_wire_fixture_is_what_msgs_encodes() {
    let path = root().join("python/tests/data/rust_envelopes.jsonl");
    let text = fixture_text();
    if std::env::var_os("ASESIM_WRITE_FIXTURE").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        on_disk == text,
        "{} is not what msgs encodes now: rerun with ASESIM_WRITE_FIXTURE=1 (and the kit's pytest) if the layout changed on purpose",
        path.display()
    );
}
