//! The inputs discipline in a scenario: the demo runs in-process reproducibly and
//! publishes the closed-form values; bad configurations are refused with errors that
//! name the file and the field.
// Tests fail by panicking; the lints against panics are for code that reads config.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use lockstep::{InProcess, Module, Scenario, Sink};
use msgs::{ControlInputs, Gust, Payload, PayloadType, PilotCommands};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn demo_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios/inputs_demo.toml")
}

/// Every message of a run: (node, port, step, stage, payload, its JSON bytes).
#[derive(Default)]
struct Keep(Vec<(usize, usize, u64, u8, Payload, Vec<u8>)>);

impl Sink for Keep {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        step: u64,
        stage: u8,
        payload: &Payload,
    ) -> Result<(), String> {
        let json = payload.to_json().map_err(|e| e.to_string())?;
        self.0
            .push((node, port, step, stage, payload.clone(), json));
        Ok(())
    }
}

fn run(s: &Scenario) -> Keep {
    let mut keep = Keep::default();
    InProcess::new(s).unwrap().run(&mut keep).unwrap();
    keep
}

fn at<'a, T: PayloadType>(k: &'a Keep, s: &Scenario, node: &str, step: u64, stage: u8) -> &'a T {
    let n = s.nodes.iter().position(|n| n.config.name == node).unwrap();
    let m =
        k.0.iter()
            .find(|m| m.0 == n && m.2 == step && m.3 == stage)
            .unwrap_or_else(|| panic!("no message from {node} at step {step} stage {stage}"));
    T::from_payload(&m.4).unwrap()
}

#[test]
fn demo_runs_twice_with_identical_outputs() {
    let s = Scenario::load(&demo_path(), &[signals::DISCIPLINE]).unwrap();
    let a = run(&s);
    let b = run(&s);
    // 3 nodes x 2001 steps; steps 0..1999 publish at 4 stages, the last at stage 1 only
    // (the lockstep's last step evaluates outputs only).
    assert_eq!(a.0.len(), 3 * (2000 * 4 + 1));
    assert_eq!(a.0.len(), b.0.len());
    for (x, y) in a.0.iter().zip(&b.0) {
        assert_eq!((x.0, x.1, x.2, x.3), (y.0, y.1, y.2, y.3));
        // Byte-identical JSON (floats written to round-trip their bits).
        assert_eq!(x.5, y.5, "node {} step {} stage {}", x.0, x.2, x.3);
    }
}

#[test]
fn demo_publishes_the_closed_form_values() {
    // Expected values from the scenario's definitions by hand (tolerance 1e-12: one
    // rounding of the degree conversion and of the closed forms).
    let s = Scenario::load(&demo_path(), &[signals::DISCIPLINE]).unwrap();
    let k = run(&s);
    let d2r = PI / 180.0;
    // t = 1.5 s (step 150, stage 1): trim elevator plus the first half of the doublet.
    let c: &ControlInputs = at(&k, &s, "surfaces", 150, 1);
    assert!(
        (c.elevator_rad - (-0.756 + 1.0) * d2r).abs() < 1e-12,
        "{c:?}"
    );
    assert_eq!(c.throttle, 0.137);
    assert_eq!(c.aileron_rad, 0.0);
    // t = 2.5 s (step 249, stage 2 is at 2.495 s; step 250 stage 1 at 2.5 s): second half.
    let c: &ControlInputs = at(&k, &s, "surfaces", 250, 1);
    assert!(
        (c.elevator_rad - (-0.756 - 1.0) * d2r).abs() < 1e-12,
        "{c:?}"
    );
    // Throttle ramp: at 14 s, halfway up the 0.1 rise.
    let c: &ControlInputs = at(&k, &s, "surfaces", 1400, 1);
    assert!((c.throttle - (0.137 + 0.05)).abs() < 1e-12, "{c:?}");
    // Rudder: gaussian sample floor(t / 0.05) of seed 2026, times 0.002 rad. At step 37
    // stage 4 (t = 0.38 s) that is sample 7.
    let c: &ControlInputs = at(&k, &s, "surfaces", 37, 4);
    assert_eq!(c.rudder_rad, 0.002 * signals::random::gaussian(2026, 7));

    // Pilot: the nz schedule is 1.5 g halfway up its 2 -> 3 s ramp (stage 2 of step 249
    // is at 2.495 s: 1.485 g).
    let p: &PilotCommands = at(&k, &s, "pilot", 250, 1);
    assert!((p.nz_cmd_g - 1.5).abs() < 1e-12, "{p:?}");
    let p: &PilotCommands = at(&k, &s, "pilot", 249, 2);
    assert!((p.nz_cmd_g - 1.485).abs() < 1e-12, "{p:?}");
    let p: &PilotCommands = at(&k, &s, "pilot", 1050, 1);
    assert!((p.roll_rate_cmd_rad_s - 60.0 * d2r).abs() < 1e-12, "{p:?}");
    assert_eq!(p.throttle, 0.5);

    // Gust: the 1-cosine peak (8 m/s) at 4.5 s; zero before 4 s; the step crosswind.
    let g: &Gust = at(&k, &s, "gust", 450, 1);
    assert!((g.wind_ned_m_s[2] - 8.0).abs() < 1e-12, "{g:?}");
    let g: &Gust = at(&k, &s, "gust", 399, 3);
    assert_eq!(g.wind_ned_m_s[2], 0.0);
    let g: &Gust = at(&k, &s, "gust", 1500, 1);
    assert_eq!(g.wind_ned_m_s[1], 5.0);
    let g: &Gust = at(&k, &s, "gust", 1499, 4);
    assert_eq!(g.wind_ned_m_s[1], 5.0, "stage 4 of step 1499 is at t_1500");
    let g: &Gust = at(&k, &s, "gust", 1499, 3);
    assert_eq!(g.wind_ned_m_s[1], 0.0);
}

#[test]
fn modules_have_no_states_inputs_or_feedthrough() {
    let s = Scenario::load(&demo_path(), &[signals::DISCIPLINE]).unwrap();
    for n in &s.nodes {
        let m: Box<dyn Module> = s.build_module(&n.config.name).unwrap();
        assert!(m.inputs().is_empty());
        assert!(m.state_names().is_empty() && m.discrete_names().is_empty());
        assert!(m.outputs().iter().all(|o| o.feedthrough.is_empty()));
    }
    let ports: Vec<_> = s.channels().into_iter().map(|c| (c.0, c.1)).collect();
    assert_eq!(
        ports,
        [
            ("surfaces".to_owned(), "controls".to_owned()),
            ("pilot".to_owned(), "commands".to_owned()),
            ("gust".to_owned(), "gust".to_owned()),
        ]
    );
}

/// Loads the demo with `from` replaced by `to` (from a private copy) and returns the error.
fn broken(name: &str, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(demo_path()).unwrap();
    assert!(text.contains(from), "the demo no longer contains {from:?}");
    let dir = std::env::temp_dir().join(format!("signals-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let e = match Scenario::load(&path, &[signals::DISCIPLINE]) {
        Ok(_) => panic!("{name}: the broken scenario loaded"),
        Err(e) => e.to_string(),
    };
    let _ = std::fs::remove_file(&path);
    assert!(
        e.contains(&path.display().to_string()),
        "{name}: no file in {e}"
    );
    e
}

#[test]
fn bad_inputs_name_the_file_and_the_field() {
    let e = broken(
        "unknown_field",
        "duration_s = 2.0\n",
        "duration_s = 2.0\nwidth_s = 1.0\n",
    );
    assert!(
        e.ends_with("node[0] ('surfaces'): params.channel[0].width_s: unknown field for shape 'doublet' (its fields: start_s, offset, amplitude, duration_s)"),
        "{e}"
    );

    let e = broken(
        "unknown_shape",
        "shape = \"doublet\"",
        "shape = \"triplet\"",
    );
    assert!(
        e.contains(
            "params.channel[0].shape: unknown shape 'triplet' (known: step, pulse, doublet,"
        ),
        "{e}"
    );

    let e = broken(
        "negative_duration",
        "duration_s = 2.0\n",
        "duration_s = -2.0\n",
    );
    assert!(
        e.ends_with("params.channel[0].duration_s: must be a positive number of s, got -2"),
        "{e}"
    );

    let e = broken(
        "schedule_order",
        "[0.0, 2.0, 3.0, 8.0, 9.0]",
        "[0.0, 2.0, 3.0, 3.0, 9.0]",
    );
    assert!(
        e.ends_with("node[1] ('pilot'): params.channel[0].times_s[3]: times must be strictly increasing, but 3 s follows 3 s"),
        "{e}"
    );

    let e = broken(
        "unknown_channel_field",
        "field = \"nz_cmd_g\"",
        "field = \"nz_g\"",
    );
    assert!(
        e.contains("params.channel[0].field: unknown field 'nz_g' for module 'pilot'"),
        "{e}"
    );

    let e = broken("unknown_base_field", "throttle = 0.5", "trottle = 0.5");
    assert!(
        e.contains("params.base.trottle: unknown field for module 'pilot'"),
        "{e}"
    );

    let e = broken(
        "unknown_params_key",
        "[node.params.base]\nthrottle = 0.5",
        "[node.params.bias]\nthrottle = 0.5",
    );
    assert!(e.contains("params: unknown field `bias`"), "{e}");

    let e = broken(
        "twice",
        "elevator_deg = -0.756\n",
        "elevator_deg = -0.756\nelevator_rad = 0.0\n",
    );
    assert!(e.contains("sets the same field as"), "{e}");
}
