//! The F-16-class wing with tip missiles (configs/beams/f16_wing_tip_missile.toml, made
//! by tools/gen_f16_beam.py) against the reference FE results of
//! reference/f16/fcs_and_modes.md section 6.4.
#![allow(clippy::unwrap_used, clippy::panic)]

use elastic::{BeamModel, BeamSet, ModalData};
use std::path::Path;

fn model() -> BeamModel {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/beams/f16_wing_tip_missile.toml");
    BeamModel::load(&p).unwrap()
}

fn freqs(d: &ModalData, n: usize) -> Vec<f64> {
    d.modes.iter().take(n).map(|m| m.frequency_hz).collect()
}

/// Tolerance: the reference's FE is the same element type and count (48 Hermite/linear
/// elements, consistent mass); it notes that 24 elements agree with 48 within 0.25 %.
/// Ours evaluates the section laws at element midpoints, an error of the same order, and
/// the reference prints 3-4 digits: 0.5 %.
const TOL: f64 = 0.005;

fn check(label: &str, got: &[f64], want: &[f64]) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            ((g - w) / w).abs() < TOL,
            "{label} mode {}: {g:.3} Hz vs reference {w} Hz ({:+.3} %)",
            i + 1,
            100.0 * (g - w) / w
        );
    }
}

#[test]
fn missiles_on_frequencies_match_the_reference() {
    let b = model();
    let a = b.modes(BeamSet::Antisymmetric).unwrap();
    check(
        "antisymmetric, launcher + AIM-9",
        &freqs(&a, 10),
        &[
            6.40, 11.00, 34.98, 43.26, 80.9, 86.1, 121.4, 154.6, 163.0, 200.7,
        ],
    );
    let s = b.modes(BeamSet::Symmetric).unwrap();
    check(
        "symmetric, launcher + AIM-9",
        &freqs(&s, 5),
        &[5.24, 10.38, 33.10, 43.31, 80.4],
    );
}

#[test]
fn missiles_off_and_clean_tip_frequencies_match_the_reference() {
    let mut b = model();
    b.modes = 5;
    b.lumped.retain(|l| l.name != "missile");
    check(
        "antisymmetric, launcher only",
        &freqs(&b.modes(BeamSet::Antisymmetric).unwrap(), 5),
        &[10.47, 17.03, 40.49, 43.84, 81.8],
    );
    check(
        "symmetric, launcher only",
        &freqs(&b.modes(BeamSet::Symmetric).unwrap(), 5),
        &[9.09, 16.63, 38.74, 43.85, 81.7],
    );
    b.lumped.retain(|l| l.name != "launcher");
    check(
        "antisymmetric, clean tip",
        &freqs(&b.modes(BeamSet::Antisymmetric).unwrap(), 5),
        &[18.65, 38.52, 59.82, 72.85, 109.0],
    );
}

#[test]
fn first_antisymmetric_mode_shape_matches_the_reference() {
    // Reference 6.4, A1 normalised to w = 1 m at the tip elastic axis: body roll -0.304
    // rad (starboard wing up positive = our R1 about x aft at the root), tip twist +2.02
    // rad, generalized mass 3376 kg for the whole aircraft. Tolerance: 2 % on the shape
    // (3 printed digits, and our shapes are evaluated on the same stations), 2 % on the
    // mass (it goes as the square of the normalisation).
    let a = model().modes(BeamSet::Antisymmetric).unwrap();
    let m = &a.modes[0];
    let tip = m
        .shape
        .iter()
        .find(|(n, _)| {
            a.grids
                .iter()
                .any(|g| &g.name == *n && (g.position_m[1] - 4.572).abs() < 1e-9)
        })
        .unwrap()
        .1;
    let root = m
        .shape
        .iter()
        .find(|(n, _)| {
            a.grids
                .iter()
                .any(|g| &g.name == *n && g.position_m[1] == 0.0)
        })
        .unwrap()
        .1;
    let s = 1.0 / tip[2];
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            ((got - want) / want).abs() < 0.02,
            "{what}: {got:.4} vs reference {want}"
        );
    };
    close(root[3] * s, -0.304, "body roll");
    close(tip[4] * s, 2.017, "tip twist");
    close(
        m.generalized_mass_kg * s * s,
        3376.0,
        "generalized mass (kg)",
    );
}

#[test]
fn both_sets_interleave_by_frequency() {
    // Reference 6.4, missiles on: S 5.24, A 6.40, S 10.38, A 11.00 Hz; each set's modes
    // keep their names (S1, A1, ...), and the two sets are mass-orthogonal by symmetry, so
    // one modal file holds the whole aircraft's elastic modes.
    let d = model().modes(BeamSet::Both).unwrap();
    let names: Vec<&str> = d.modes.iter().take(4).map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["S1", "A1", "S2", "A2"]);
    check("both sets", &freqs(&d, 4), &[5.24, 6.40, 10.38, 11.00]);
    let mut half = model();
    half.mirror = false;
    let e = half.modes(BeamSet::Both).unwrap_err();
    assert!(e.contains("mirror = true"), "{e}");
}
