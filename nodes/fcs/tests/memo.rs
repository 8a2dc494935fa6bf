//! The diagram module keeps the signals of its last evaluations (a memo per RK4 stage,
//! issue 14 item 2) so that a stage's outputs, its derivatives and the step-boundary
//! update evaluate each block once. These tests check that a module used for a
//! sequence of calls gives, at every call, the bits of a module loaded afresh for that
//! call alone: calls at the same point with other inputs or states, with only some
//! inputs there, at another stage, in any order. The diagram is the complete model's
//! (configs/aircraft/f16/fcs/f16_fcs_elastic.toml, five input ports, two outputs).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use fcs::FcsModule;
use lockstep::{Ctx, Inputs, Module};
use msgs::{AeroLoads, BodyAccelerations, ElasticMotion, Payload, PilotCommands, RigidBodyState};
use std::path::PathBuf;

fn load() -> FcsModule {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/aircraft/f16/fcs/f16_fcs_elastic.toml");
    let set = [("use_servo", 1.0), ("dh0", -1.4), ("nz0", 0.99)]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    FcsModule::load(&p, &set).unwrap_or_else(|e| panic!("{e}"))
}

/// The five inputs (pilot, state, accel, elastic, air), scaled by `k`.
fn inputs(k: f64) -> Vec<Option<Payload>> {
    let state = RigidBodyState {
        v_m_s: 290.0 * k,
        alpha_rad: 0.004 * k,
        beta_rad: 0.001 * k,
        velocity_body_m_s: [290.0, 1.0, 2.0],
        p_rad_s: 0.03 * k,
        q_rad_s: -0.01 * k,
        r_rad_s: 0.002 * k,
        phi_rad: 0.1,
        theta_rad: 0.004,
        psi_rad: 0.0,
        body_from_ned: [1.0, 0.0, 0.0, 0.0],
        position_ned_m: [0.0, 0.0, -4572.0],
        h_m: 4572.0,
        gravity_m_s2: 9.79,
        quaternion_norm: 1.0,
    };
    let accel = BodyAccelerations {
        v_dot_m_s2: 0.1,
        alpha_dot_rad_s: 0.0,
        beta_dot_rad_s: 0.0,
        velocity_body_dot_m_s2: [0.0; 3],
        omega_dot_body_rad_s2: [0.0; 3],
        n_x: 0.01,
        n_y: 0.02 * k,
        n_z: 1.0 + 0.1 * k,
        location_names: Vec::new(),
        n_x_at: Vec::new(),
        n_y_at: Vec::new(),
        n_z_at: Vec::new(),
    };
    let elastic = ElasticMotion {
        modal_q: vec![0.0; 3],
        modal_q_rate_per_s: vec![0.0; 3],
        displacement_m: vec![[0.0; 3]; 2],
        rotation_rad: vec![[0.0; 3]; 2],
        velocity_m_s: vec![[0.0; 3]; 2],
        rotation_rate_rad_s: vec![[0.01 * k, -0.02 * k, 0.005 * k], [1.0, 2.0, 3.0]],
    };
    let air = AeroLoads {
        force_body_n: [0.0; 3],
        moment_body_n_m: [0.0; 3],
        force_per_alpha_dot_n_s: [0.0; 3],
        moment_per_alpha_dot_n_m_s: [0.0; 3],
        wind_body_m_s: [0.0; 3],
        airspeed_m_s: 290.0,
        alpha_air_rad: 0.004,
        beta_air_rad: 0.0,
        mach: 0.9,
        qbar_pa: 40_000.0 * k,
    };
    let pilot = PilotCommands {
        nz_cmd_g: 0.1 * k,
        roll_rate_cmd_rad_s: 0.035 * k,
        pedal_rad: 0.0,
        throttle: 0.45,
    };
    let by_port = |name: &str| -> Payload {
        match name {
            "pilot" => pilot.into(),
            "state" => state.into(),
            "accel" => accel.clone().into(),
            "elastic" => elastic.clone().into(),
            "air" => air.into(),
            other => panic!("unexpected input port {other}"),
        }
    };
    load()
        .inputs()
        .iter()
        .map(|s| Some(by_port(&s.name)))
        .collect()
}

/// One call: an output port (`Some`) or the derivatives (`None`), at `stage`, with
/// states scaled by `kx`, inputs scaled by `ku`, only the ports in `present` given.
#[derive(Clone, Copy)]
struct Call {
    port: Option<usize>,
    stage: u8,
    kx: f64,
    ku: f64,
    present: u8,
}

/// The result's bits: the output's JSON or the derivatives'.
fn call(m: &FcsModule, c: Call, x0: &[f64], z: &[f64]) -> Vec<u8> {
    let ctx = Ctx {
        step: 7,
        stage: c.stage,
        t_s: 0.007 + [0.0, 0.0005, 0.0005, 0.001][usize::from(c.stage - 1)],
        dt_s: 0.001,
    };
    let x: Vec<f64> = x0.iter().map(|v| v * c.kx).collect();
    let mut u = inputs(c.ku);
    for (i, v) in u.iter_mut().enumerate() {
        if c.present & (1 << i) == 0 {
            *v = None;
        }
    }
    let specs = m.inputs();
    let inputs = Inputs::new(&specs, &u);
    match c.port {
        Some(p) => m
            .output(p, &ctx, &x, z, &inputs)
            .unwrap()
            .to_json()
            .unwrap(),
        None => {
            let mut dx = vec![0.0; x.len()];
            m.derivatives(&ctx, &x, z, &inputs, &mut dx).unwrap();
            dx.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect()
        }
    }
}

#[test]
fn a_module_used_again_gives_the_bits_of_a_fresh_one() {
    let fresh = load();
    let x0: Vec<f64> = (0..fresh.initial_state().len())
        .map(|i| 0.01 * (i as f64 + 1.0).sin())
        .collect();
    let z = fresh.initial_discrete();
    let outs = fresh.outputs();
    let all = (1u8 << fresh.inputs().len()) - 1;
    // The ports each output reads (its feedthrough): only those given, as the runner
    // does before the others have come.
    let reads = |p: usize| outs[p].feedthrough.iter().fold(0u8, |m, &i| m | (1 << i));
    let (surfaces, signals) = (0, 1);
    let mut seq = Vec::new();
    for (kx, ku) in [(1.0, 1.0), (1.0, 1.5), (2.0, 1.5), (1.0, 1.0)] {
        for stage in [1, 2, 4, 1] {
            seq.push(Call {
                port: Some(surfaces),
                stage,
                kx,
                ku,
                present: reads(surfaces),
            });
            seq.push(Call {
                port: Some(signals),
                stage,
                kx,
                ku,
                present: reads(signals),
            });
            seq.push(Call {
                port: None,
                stage,
                kx,
                ku,
                present: all,
            });
            // Again at the same point, in another order, with every input there.
            seq.push(Call {
                port: Some(signals),
                stage,
                kx,
                ku,
                present: all,
            });
            seq.push(Call {
                port: None,
                stage,
                kx,
                ku,
                present: all,
            });
        }
        // The same point but for one input (the later calls must not reuse blocks
        // evaluated from the other value).
        seq.push(Call {
            port: Some(surfaces),
            stage: 3,
            kx,
            ku,
            present: all,
        });
        seq.push(Call {
            port: None,
            stage: 3,
            kx,
            ku: ku * 1.01,
            present: all,
        });
        seq.push(Call {
            port: Some(surfaces),
            stage: 3,
            kx,
            ku,
            present: all,
        });
    }
    let reused = load();
    for (i, c) in seq.iter().enumerate() {
        let want = call(&load(), *c, &x0, &z);
        let got = call(&reused, *c, &x0, &z);
        assert_eq!(got, want, "call {i} (port {:?}, stage {})", c.port, c.stage);
    }
    // The inputs and states matter, so that the test tests something.
    let a = call(&load(), seq[2], &x0, &z);
    assert_ne!(a, call(&load(), Call { ku: 1.5, ..seq[2] }, &x0, &z));
    assert_ne!(a, call(&load(), Call { kx: 2.0, ..seq[2] }, &x0, &z));
}
