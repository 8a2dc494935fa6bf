//! Sampled parts (`[[sampled]]`) against an independent computation: a pitch-rate law
//! sampled at the step start and held over the RK4 stages, closed around a
//! short-period plant (itself a continuous fcs diagram), compared with the table that
//! tests/data/sampled_reference.py wrote (pure Python, the same classical RK4 and the
//! hold written from the equations).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::{InProcess, Scenario, Sink};
use msgs::Payload;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const PLANT: &str = r#"
[[input]]
port = "surf"
kind = "ControlInputs"
fields = { elevator_rad = "de" }
[[output]]
port = "state"
kind = "FcsSignals"
signals = ["alpha", "q"]
[[block]]
name = "za"
type = "gain"
input = "alpha"
gain = -1.2
[[block]]
name = "zd"
type = "gain"
input = "de"
gain = -0.2
[[block]]
name = "alpha_dot"
type = "sum"
inputs = ["za", "q", "zd"]
[[block]]
name = "alpha"
type = "integrator"
input = "alpha_dot"
[[block]]
name = "ma"
type = "gain"
input = "alpha"
gain = -4.0
[[block]]
name = "mq"
type = "gain"
input = "q"
gain = -1.5
[[block]]
name = "md"
type = "gain"
input = "de"
gain = -8.0
[[block]]
name = "q_dot"
type = "sum"
inputs = ["ma", "mq", "md"]
[[block]]
name = "q"
type = "integrator"
input = "q_dot"
"#;

const LAW: &str = r#"
[[input]]
port = "plant"
kind = "FcsSignals"
fields = { "values[1]" = "q" }
[[output]]
port = "surfaces"
kind = "ControlInputs"
fields = { elevator_rad = "act", aileron_rad = "zero", rudder_rad = "zero", throttle = "zero" }
[[output]]
port = "signals"
kind = "FcsSignals"
signals = ["law.cmd", "act"]

[subsystem.pitch_law]
inputs = ["q", "r"]
outputs = { cmd = "cmd" }
params = { kp = 0.5, ki = 2.0, kq = 0.3, tau_f = 0.05 }
[[subsystem.pitch_law.block]]
name = "qf"
type = "lag"
input = "q"
tau_s = "tau_f"
[[subsystem.pitch_law.block]]
name = "e"
type = "sum"
inputs = ["r", "qf"]
signs = "+-"
[[subsystem.pitch_law.block]]
name = "ei"
type = "integrator"
input = "e"
gain = "ki"
[[subsystem.pitch_law.block]]
name = "pe"
type = "gain"
input = "e"
gain = "kp"
[[subsystem.pitch_law.block]]
name = "kqq"
type = "gain"
input = "q"
gain = "kq"
[[subsystem.pitch_law.block]]
name = "cmd"
type = "sum"
inputs = ["pe", "ei", "kqq"]
signs = "--+"

[[block]]
name = "r"
type = "step"
time_s = 0.205
value = 0.1
[[block]]
name = "law"
type = "pitch_law"
inputs = { q = "q", r = "r" }
[[block]]
name = "act"
type = "lag"
input = "law"
tau_s = 0.0495
[[block]]
name = "zero"
type = "constant"
value = 0.0
"#;

/// Per step: plant [alpha, q] at stage 1; the law's [cmd, act] at each stage.
#[derive(Default)]
struct Rec {
    plant: usize,
    fcs: usize,
    state: Vec<[f64; 2]>,
    law: BTreeMap<(u64, u8), [f64; 2]>,
}

impl Sink for Rec {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        step: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if let Payload::FcsSignals(s) = p {
            if node == self.plant && port == 0 && stage == 1 {
                self.state.push([s.values[0], s.values[1]]);
            }
            if node == self.fcs && port == 1 {
                self.law.insert((step, stage), [s.values[0], s.values[1]]);
            }
        }
        Ok(())
    }
}

fn run(dir: &Path, case: &str, sampled: &str) -> Rec {
    std::fs::write(dir.join("plant.toml"), PLANT).unwrap();
    std::fs::write(
        dir.join(format!("law_{case}.toml")),
        format!("{LAW}\n{sampled}\n"),
    )
    .unwrap();
    let scen = dir.join(format!("scenario_{case}.toml"));
    std::fs::write(
        &scen,
        format!(
            r#"
[run]
name = "sampled_{case}"
dt_s = 0.01
t_end_s = 2.0
[[node]]
name = "plant"
discipline = "fcs"
module = "diagram"
inputs = {{ surf = "fcs/surfaces" }}
[node.params]
diagram = "plant.toml"
[[node]]
name = "fcs"
discipline = "fcs"
module = "diagram"
inputs = {{ plant = "plant/state" }}
[node.params]
diagram = "law_{case}.toml"
"#
        ),
    )
    .unwrap();
    let s = Scenario::load(&scen, &[fcs::DISCIPLINE]).unwrap_or_else(|e| panic!("{e}"));
    let mut rec = Rec {
        plant: s
            .nodes
            .iter()
            .position(|n| n.config.name == "plant")
            .unwrap(),
        fcs: s.nodes.iter().position(|n| n.config.name == "fcs").unwrap(),
        ..Default::default()
    };
    InProcess::new(&s).unwrap().run(&mut rec).unwrap();
    rec
}

/// case -> rows of (alpha, q, elevator), from the reference table.
fn reference() -> BTreeMap<String, Vec<[f64; 3]>> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/sampled_reference.csv");
    let mut out: BTreeMap<String, Vec<[f64; 3]>> = BTreeMap::new();
    for line in std::fs::read_to_string(p).unwrap().lines().skip(2) {
        let f: Vec<&str> = line.split(',').collect();
        let v = |i: usize| f[i].parse::<f64>().unwrap();
        let rows = out.entry(f[0].to_owned()).or_default();
        assert_eq!(rows.len(), f[1].parse::<usize>().unwrap());
        rows.push([v(3), v(4), v(5)]);
    }
    out
}

#[test]
fn sampled_law_matches_the_independent_computation() {
    let dir = std::env::temp_dir().join(format!("fcs-sampled-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let refs = reference();
    // (case, sample period in steps, sampled table): as CASES in the script.
    let cases = [
        ("A", 1, "[[sampled]]\nperiod_s = 0.01\nblocks = [\"law\"]"),
        (
            "B",
            2,
            "[[sampled]]\nperiod_s = 0.02\ndelay = \"one_sample\"\nblocks = [\"law\"]",
        ),
        ("C", 2, "[[sampled]]\nperiod_s = 0.02\ndelay = \"none\""),
        ("D", 3, "[[sampled]]\nperiod_s = 0.03\nblocks = [\"law\"]"),
    ];
    for (case, n, table) in cases {
        let rec = run(&dir, case, table);
        let want = &refs[case];
        assert_eq!(rec.state.len(), want.len(), "case {case}");
        // Tolerance: round-off. Each of the 200 steps rounds a handful of operations
        // (~1e-16 relative) in a different order from the script (realization of the
        // lags, Pade exponential vs exp()); the closed loop is stable, so the
        // differences stay near 1e-15 of the peak. 1e-12 of each column's peak.
        let mut worst = [0.0f64; 3];
        let peak: Vec<f64> = (0..3)
            .map(|c| want.iter().map(|r| r[c].abs()).fold(0.0, f64::max))
            .collect();
        for (k, (s, w)) in rec.state.iter().zip(want).enumerate() {
            let de = rec.law[&(k as u64, 1)][1];
            for (c, got) in [s[0], s[1], de].into_iter().enumerate() {
                let d = (got - w[c]).abs() / peak[c];
                worst[c] = worst[c].max(d);
                assert!(
                    d < 1e-12,
                    "case {case} step {k} column {c}: {got} vs {}",
                    w[c]
                );
            }
        }
        eprintln!(
            "case {case}: worst differences / peak: alpha {:.1e}, q {:.1e}, elevator {:.1e}",
            worst[0], worst[1], worst[2]
        );
        // The law's command is held over every stage of the sample's steps: the same
        // bits at stages 1..4 of steps j n .. j n + n - 1.
        for k in 0..200u64 {
            let first = rec.law[&(k - k % n, 1)][0];
            for stage in 1..=4u8 {
                assert_eq!(
                    rec.law[&(k, stage)][0].to_bits(),
                    first.to_bits(),
                    "case {case} step {k} stage {stage}"
                );
            }
        }
        // It moved: the 0.1 rad/s command at 0.205 s is first seen at the sample
        // after it (t = 0.21 s for n = 1).
        assert!(rec.law[&(200, 1)][0].abs() > 0.01);
    }
}

#[test]
fn feedthrough_follows_the_delay() {
    // With no delay, the sampled law's command reads the plant's q at stage 1 (direct
    // feedthrough, declared so the scenario orders it and finds loops); with a
    // one-sample delay it reads nothing at the same step.
    use lockstep::Module;
    let dir = std::env::temp_dir().join(format!("fcs-sampled-ft-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (delay, want) in [("none", vec![0]), ("one_sample", vec![])] {
        let f = dir.join(format!("law_{delay}.toml"));
        std::fs::write(
            &f,
            format!(
                "{LAW}\n[[sampled]]\nperiod_s = 0.02\ndelay = \"{delay}\"\nblocks = [\"law\"]\n"
            ),
        )
        .unwrap();
        let m = fcs::FcsModule::load(&f, &Default::default()).unwrap();
        let outs = m.outputs();
        assert_eq!(outs[1].feedthrough, want, "delay {delay}: signals port");
        assert!(outs[0].feedthrough.is_empty(), "the actuator lag breaks it");
    }
}

/// Per (step, stage): the values of node `node`'s FcsSignals output 0.
struct Values {
    node: usize,
    v: BTreeMap<(u64, u8), Vec<f64>>,
}

impl Sink for Values {
    fn message(
        &mut self,
        n: usize,
        port: usize,
        k: u64,
        st: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if let (true, Payload::FcsSignals(s)) = (n == self.node && port == 0, p) {
            self.v.insert((k, st), s.values.clone());
        }
        Ok(())
    }
}

#[test]
fn zero_order_hold_is_a_step_late_a_sampled_part_is_not() {
    // The clock t fed through (a) the existing zero_order_hold at the step, which shows
    // the sample of t_k from t_{k+1} (one step of computation delay; unchanged), and
    // (b) a gain of 1 in a sampled part at the step with no delay, which shows t_k at
    // every stage of step k, and (c) the same with a one-sample delay: t_{k-1}.
    let dir = std::env::temp_dir().join(format!("fcs-sampled-zoh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("src.toml"),
        "[[output]]\nport = \"t\"\nkind = \"FcsSignals\"\nsignals = [\"t\"]\n[[block]]\nname = \"t\"\ntype = \"clock\"\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("dut.toml"),
        r#"
[[input]]
port = "src"
kind = "FcsSignals"
fields = { "values[0]" = "t" }
[[output]]
port = "out"
kind = "FcsSignals"
signals = ["zoh", "now", "late"]
[[block]]
name = "zoh"
type = "zero_order_hold"
input = "t"
sample_period_s = 0.01
[[block]]
name = "now"
type = "gain"
input = "t"
gain = 1.0
[[block]]
name = "late"
type = "gain"
input = "t"
gain = 1.0
[[sampled]]
period_s = 0.01
blocks = ["now"]
[[sampled]]
period_s = 0.01
delay = "one_sample"
blocks = ["late"]
"#,
    )
    .unwrap();
    let scen = dir.join("s.toml");
    std::fs::write(
        &scen,
        r#"
[run]
name = "zoh"
dt_s = 0.01
t_end_s = 0.1
[[node]]
name = "src"
discipline = "fcs"
module = "diagram"
[node.params]
diagram = "src.toml"
[[node]]
name = "dut"
discipline = "fcs"
module = "diagram"
inputs = { src = "src/t" }
[node.params]
diagram = "dut.toml"
"#,
    )
    .unwrap();
    let s = Scenario::load(&scen, &[fcs::DISCIPLINE]).unwrap_or_else(|e| panic!("{e}"));
    let mut rec = Values {
        node: s.nodes.iter().position(|n| n.config.name == "dut").unwrap(),
        v: BTreeMap::new(),
    };
    InProcess::new(&s).unwrap().run(&mut rec).unwrap();
    let t = |k: u64| lockstep::scenario::stage_time(0.0, 0.01, k, 0.0);
    for k in 0..10u64 {
        for st in 1..=4u8 {
            let v = &rec.v[&(k, st)];
            let prev = if k == 0 { 0.0 } else { t(k - 1) };
            assert_eq!(v[0].to_bits(), prev.to_bits(), "zoh at step {k} stage {st}");
            assert_eq!(
                v[1].to_bits(),
                t(k).to_bits(),
                "sampled at step {k} stage {st}"
            );
            assert_eq!(
                v[2].to_bits(),
                prev.to_bits(),
                "delayed at step {k} stage {st}"
            );
        }
    }
}

#[test]
fn bad_sampled_tables_are_refused_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("fcs-sampled-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let zoh = "[[block]]\nname = \"h\"\ntype = \"zero_order_hold\"\ninput = \"q\"\nsample_period_s = 0.01\n";
    for (i, (extra, field, words)) in [
        ("[[sampled]]\nperiod_s = 0.01\ndelay = \"two\"", "sampled[0].delay", "not a delay"),
        ("[[sampled]]\nperiod_s = -0.01", "sampled[0].period_s", "positive"),
        ("[[sampled]]\nperiod_s = 0.01\nblocks = [\"nope\"]", "sampled[0].blocks[0]", "no block"),
        (
            "[[sampled]]\nperiod_s = 0.01\nblocks = [\"law\"]\n[[sampled]]\nperiod_s = 0.02\nblocks = [\"law/e\"]",
            "sampled[1].blocks[0]",
            "already in sampled[0]",
        ),
        ("[[sampled]]\nperiod_s = 0.01\n[[sampled]]\nperiod_s = 0.02\nblocks = [\"act\"]", "sampled[0].blocks", "whole diagram"),
        (&format!("{zoh}[[sampled]]\nperiod_s = 0.01\n"), "sampled[0]", "own period"),
        ("[[sampled]]\nperiod_s = 0.01\nrate = 2", "", "unknown field"),
    ]
    .iter()
    .enumerate()
    {
        let f = dir.join(format!("bad{i}.toml"));
        std::fs::write(&f, format!("{LAW}\n{extra}\n")).unwrap();
        let e = fcs::FcsModule::load(&f, &Default::default()).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains(&*f.to_string_lossy()) && e.field.contains(field) && s.contains(words),
            "case {i}: {s}"
        );
    }
}

/// FNV-1a over (node, port, step, stage, value bits) of every message at every stage.
struct H(u64, u64);
impl Sink for H {
    fn message(
        &mut self,
        n: usize,
        port: usize,
        k: u64,
        st: u8,
        p: &Payload,
    ) -> Result<(), String> {
        let v: Vec<f64> = match p {
            Payload::FcsSignals(s) => s.values.clone(),
            Payload::ControlInputs(c) => {
                vec![c.elevator_rad, c.aileron_rad, c.rudder_rad, c.throttle]
            }
            Payload::PilotCommands(c) => {
                vec![c.nz_cmd_g, c.roll_rate_cmd_rad_s, c.pedal_rad, c.throttle]
            }
            _ => panic!("unexpected {}", p.kind().name()),
        };
        for w in [n as u64, port as u64, k, st as u64]
            .into_iter()
            .chain(v.iter().map(|x| x.to_bits()))
        {
            for b in w.to_le_bytes() {
                self.0 = (self.0 ^ b as u64).wrapping_mul(0x100000001b3);
            }
        }
        self.1 += 1;
        Ok(())
    }
}
fn bits_of(path: &std::path::Path) -> (u64, u64) {
    let s = Scenario::load(path, &[fcs::DISCIPLINE]).unwrap_or_else(|e| panic!("{e}"));
    let mut h = H(0xcbf29ce484222325, 0);
    InProcess::new(&s).unwrap().run(&mut h).unwrap();
    (h.0, h.1)
}

#[test]
fn diagrams_without_sampled_parts_give_the_bits_they_gave_before() {
    // A diagram of every memory kind (zero_order_hold at 2 dt, discrete_tf, buffer
    // delay, rate limit, limited integrator, backlash, lags) and the F-16 law open loop.
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = std::env::temp_dir().join(format!("fcs-sampled-bits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("src.toml"), "[[output]]\nport = \"t\"\nkind = \"FcsSignals\"\nsignals = [\"s\"]\n[[block]]\nname = \"s\"\ntype = \"sine\"\namplitude = 1.0\nfrequency_hz = 1.3\nphase_rad = 0.0\nbias = 0.0\n").unwrap();
    std::fs::write(
        dir.join("dut.toml"),
        r#"
[[input]]
port = "src"
kind = "FcsSignals"
fields = { "values[0]" = "u" }
[[output]]
port = "out"
kind = "FcsSignals"
signals = ["zoh", "dtf", "buf", "rl", "lag", "int", "bl", "lag2"]
[[block]]
name = "zoh"
type = "zero_order_hold"
input = "u"
sample_period_s = 0.02
[[block]]
name = "dtf"
type = "discrete_tf"
input = "u"
num = [0.1, 0.05]
den = [1.0, -0.8]
sample_period_s = 0.01
[[block]]
name = "buf"
type = "delay"
input = "lag"
delay_s = 0.05
method = "buffer"
sample_period_s = 0.01
[[block]]
name = "rl"
type = "rate_limit"
input = "u"
rising = 2.0
[[block]]
name = "lag"
type = "lag"
input = "rl"
tau_s = 0.1
[[block]]
name = "int"
type = "integrator"
input = "u"
min = -0.1
max = 0.1
[[block]]
name = "bl"
type = "backlash"
input = "zoh"
width = 0.1
[[block]]
name = "lag2"
type = "lag"
input = "buf"
tau_s = 0.05
"#,
    )
    .unwrap();
    std::fs::write(dir.join("s.toml"), "[run]\nname = \"b\"\ndt_s = 0.01\nt_end_s = 3.0\n[[node]]\nname = \"src\"\ndiscipline = \"fcs\"\nmodule = \"diagram\"\n[node.params]\ndiagram = \"src.toml\"\n[[node]]\nname = \"dut\"\ndiscipline = \"fcs\"\nmodule = \"diagram\"\ninputs = { src = \"src/t\" }\n[node.params]\ndiagram = \"dut.toml\"\n").unwrap();
    // The hashes the code gave before sampled parts existed (commit 93d579a~1, run
    // with this test): the same bits at every stage of every step.
    assert_eq!(bits_of(&dir.join("s.toml")), (5430375252953042978, 2402));
    assert_eq!(
        bits_of(&root.join("configs/scenarios/fcs_f16_open_loop.toml")),
        (15156348812452581505, 32004)
    );
}
