//! Issue 14 item 1: the in-process runner and a participant allocate nothing per step
//! in steady state. This binary's global allocator counts every allocation
//! (stats_alloc's instrumented system allocator); after a warm-up of a few steps
//! (buffers reach their sizes, the output pools their depth), N more steps must make
//! zero allocations. The sink keeps nothing (no recorder: the recorder's own copies
//! are its business, nodes/recorder), as `asesim bench` measures the in-process run.
//!
//! No test harness (`harness = false` in Cargo.toml): the harness's threads would be
//! counted too. Run: `cargo test --release -p asesim-tests --test zero_alloc`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::{InProcess, NullSink, Participant, Progress, Scenario, SharedOutgoing};
use msgs::{AeroLoads, EngineOutput, Payload};
use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};
use std::alloc::System;
use std::sync::Arc;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Steps run before counting, and steps counted.
const WARM_UP: u64 = 20;
const COUNTED: u64 = 200;

fn scenario(name: &str) -> Scenario {
    let path = asesim_tests::root().join(format!("configs/scenarios/{name}.toml"));
    Scenario::load(&path, asesim_nodes::DISCIPLINES).unwrap()
}

/// Allocations (and reallocations) made by `COUNTED` in-process steps of `name` after
/// the warm-up.
fn in_process(name: &str) -> (usize, usize) {
    let s = scenario(name);
    assert!(
        s.last_step > WARM_UP + COUNTED + 1,
        "{name}: too short a run"
    );
    let mut run = InProcess::new(&s).unwrap();
    let mut sink = NullSink;
    run.run_until(WARM_UP, &mut sink).unwrap();
    let region = Region::new(GLOBAL);
    run.run_until(WARM_UP + COUNTED, &mut sink).unwrap();
    let c = region.change();
    (c.allocations, c.reallocations)
}

/// Allocations made by `COUNTED` steps of the F-16's rigid body as a participant alone,
/// fed shared inputs (the same two values at every stage) and its outputs let go.
fn participant() -> (usize, usize) {
    let s = scenario("f16_level");
    let m = s.build_module("rigid").unwrap();
    let mut p = Participant::new("rigid", m, 0.0, 0.01, 10_000).unwrap();
    let aero = Arc::new(Payload::AeroLoads(AeroLoads {
        force_body_n: [0.0, 0.0, -90_000.0],
        moment_body_n_m: [0.0; 3],
        force_per_alpha_dot_n_s: [0.0; 3],
        moment_per_alpha_dot_n_m_s: [0.0; 3],
        wind_body_m_s: [0.0; 3],
        airspeed_m_s: 150.0,
        alpha_air_rad: 0.06,
        beta_air_rad: 0.0,
        mach: 0.45,
        qbar_pa: 12_000.0,
    }));
    let engine = Arc::new(Payload::EngineOutput(EngineOutput {
        thrust_n: 5_000.0,
        force_body_n: [5_000.0, 0.0, 0.0],
        moment_body_n_m: [0.0; 3],
        angular_momentum_body_kg_m2_s: [216.9, 0.0, 0.0],
        power_pct: 10.0,
    }));
    let mut out: Vec<SharedOutgoing> = Vec::with_capacity(8);
    let step = |p: &mut Participant, out: &mut Vec<SharedOutgoing>| {
        for _ in 0..4 {
            let (k, g) = p.position();
            p.deliver_shared(0, k, g, aero.clone()).unwrap();
            p.deliver_shared(1, k, g, engine.clone()).unwrap();
            assert_eq!(p.advance_shared(out).unwrap(), Progress::Blocked);
            // Two outputs a stage (state, accelerations), then let go, as a bus does.
            assert_eq!(out.len(), 2);
            out.clear();
        }
    };
    assert_eq!(p.advance_shared(&mut out).unwrap(), Progress::Blocked);
    out.clear();
    for _ in 0..WARM_UP {
        step(&mut p, &mut out);
    }
    let region = Region::new(GLOBAL);
    for _ in 0..COUNTED {
        step(&mut p, &mut out);
    }
    let c = region.change();
    (c.allocations, c.reallocations)
}

fn main() {
    let mut failed = 0;
    let (a, r) = participant();
    println!("participant (F-16 rigid body), {COUNTED} steps: {a} allocations, {r} reallocations");
    if a + r != 0 {
        failed += 1;
    }
    // The complete model (6-DOF, tables, engine, 32 Jones strips, 10 modes, the full
    // FCS), the missiles-on check case and the Goland wing (strip module): their strip,
    // elastic and FCS modules write into the runner's buffers and keep their own
    // (issue 14 items 1-2).
    let checked = [
        "oscillator",
        "f16_level",
        "f16_missiles_on",
        "f16_complete",
        "goland_flutter",
    ];
    for name in checked {
        let (a, r) = in_process(name);
        println!("in-process {name}, {COUNTED} steps: {a} allocations, {r} reallocations");
        if a + r != 0 {
            failed += 1;
        }
    }
    if failed > 0 {
        println!("0 passed, {failed} failed");
        std::process::exit(1);
    }
    println!("{} passed, 0 failed", checked.len() + 1);
}
