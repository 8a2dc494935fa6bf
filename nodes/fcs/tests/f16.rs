//! The F-16 control laws of configs/aircraft/f16/fcs/ against the numbers of
//! shared/reference/f16/fcs_and_modes.md.

use fcs::FcsModule;
use std::path::PathBuf;

fn f16() -> FcsModule {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/aircraft/f16/fcs/f16_fcs.toml");
    FcsModule::load(&p, &Default::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn f16_law_loads() {
    let m = f16();
    assert!(m.slot("roll/fp").is_some());
    assert!(m.slot("pitch.dh").is_some());
}

/// Magnitude and phase (deg) of the path at `f` Hz.
fn bode(m: &FcsModule, from: &str, to: &str, op: &[(&str, f64)], f: f64) -> (f64, f64) {
    let op: std::collections::BTreeMap<String, f64> =
        op.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    let g = m
        .frequency_response(from, to, &op, &[f])
        .unwrap_or_else(|e| panic!("{e}"))[0];
    (g.norm(), g.arg().to_degrees())
}

#[test]
fn element_responses_match_the_loop_budget_table() {
    // fcs_and_modes.md 2.4, "frequency response of the feedback-path elements", given
    // to 3 decimals in magnitude and 0.1 deg in phase: tolerance half a unit of the
    // last digit (5e-4, 0.05 deg). Each row is a path through the F-16 diagram:
    // sensor = rate gyro, actuator = right flaperon servo (limits inactive: linear
    // region), F_p = R5, prefilter = R3.
    let m = f16();
    let freqs = [3.25, 3.9, 6.4, 11.0];
    let rows: [(&str, &str, [(f64, f64); 4]); 4] = [
        (
            "p",
            "gyro_p",
            [
                (0.926, -22.2),
                (0.898, -26.1),
                (0.779, -38.8),
                (0.586, -54.1),
            ],
        ),
        (
            "roll.da_cmd",
            "roll/act_right.pos",
            [
                (0.703, -45.3),
                (0.636, -50.5),
                (0.449, -63.3),
                (0.281, -73.7),
            ],
        ),
        (
            "p_deg",
            "roll/fp",
            [(0.792, 0.2), (0.702, 2.7), (0.447, 57.6), (2.335, 87.2)],
        ),
        (
            "p_cmd_deg",
            "roll/cmd_f",
            [
                (0.440, -63.9),
                (0.378, -67.8),
                (0.241, -76.0),
                (0.143, -81.8),
            ],
        ),
    ];
    for (from, to, want) in rows {
        for (f, (mag, ph)) in freqs.iter().zip(want) {
            let (gm, gp) = bode(&m, from, to, &[], *f);
            assert!(
                (gm - mag).abs() <= 5e-4,
                "{from}->{to} at {f} Hz: |G| {gm} vs {mag}"
            );
            assert!(
                (gp - ph).abs() <= 0.05,
                "{from}->{to} at {f} Hz: phase {gp} vs {ph}"
            );
        }
    }
}
