//! Beam modal generator against analytic and published frequencies.
#![allow(clippy::unwrap_used, clippy::panic, clippy::needless_range_loop)]

use elastic::{BeamModel, BeamSet, ModalData};
use std::path::Path;

fn beam(text: &str) -> BeamModel {
    BeamModel::parse(Path::new("test.toml"), text).unwrap()
}

/// Largest |component| k over all grids of mode m.
fn peak(d: &ModalData, m: usize, k: usize) -> f64 {
    d.modes[m]
        .shape
        .values()
        .map(|s| s[k].abs())
        .fold(0.0, f64::max)
}

/// Frequencies (rad/s) of the modes dominated by component k (2 = flap T3, 4 = twist R2,
/// 0 = chordwise T1), for decoupled beams where the other components are zero.
fn of_kind(d: &ModalData, k: usize) -> Vec<f64> {
    (0..d.modes.len())
        .filter(|&m| {
            let p = peak(d, m, k);
            [0, 2, 4]
                .iter()
                .all(|&o| o == k || peak(d, m, o) < 1e-6 * p)
        })
        .map(|m| d.modes[m].omega_rad_s())
        .collect()
}

const UNIFORM: &str = r#"
root = "clamped"
modes = 14
[[segment]]
y_start_m = 0.0
y_end_m = 2.0
elements = 40
ei_flap_n_m2 = 1.0e4
ei_chord_n_m2 = 4.0e4
gj_n_m2 = 5.0e3
mass_kg_per_m = 10.0
inertia_ea_kg_m = 0.5
"#;

#[test]
fn uniform_cantilever_matches_euler_bernoulli_and_st_venant() {
    // Source: analytic clamped-free Euler-Bernoulli beam, w_n = (beta_n L)^2 sqrt(EI/(m L^4)),
    // beta_n L = 1.87510407, 4.69409113, 7.85475744 (e.g. Blevins, Formulas for Natural
    // Frequency and Mode Shape, table 8-1); St Venant torsion w_n = (2n-1) pi/(2L)
    // sqrt(GJ/I). Tolerance 0.5 % (issue 5, item 2).
    let d = beam(UNIFORM).modes(BeamSet::Symmetric).unwrap();
    let (l, m, ei, gj, i) = (2.0f64, 10.0f64, 1.0e4f64, 5.0e3f64, 0.5f64);
    let bl = [1.875_104_07, 4.694_091_13, 7.854_757_44];
    let flap = of_kind(&d, 2);
    let chord = of_kind(&d, 0);
    let tors = of_kind(&d, 4);
    assert!(
        flap.len() >= 3 && tors.len() >= 2 && !chord.is_empty(),
        "{flap:?} {tors:?} {chord:?}"
    );
    for n in 0..3 {
        let exact = bl[n] * bl[n] / (l * l) * (ei / m).sqrt();
        assert!(
            (flap[n] / exact - 1.0).abs() < 5e-3,
            "flap {n}: {} vs {exact}",
            flap[n]
        );
        eprintln!("flap {n}: rel err {:.2e}", flap[n] / exact - 1.0);
    }
    // The other plane: EI_chord = 4 EI_flap doubles the frequency.
    let exact = bl[0] * bl[0] / (l * l) * (4.0 * ei / m).sqrt();
    assert!(
        (chord[0] / exact - 1.0).abs() < 5e-3,
        "chord: {} vs {exact}",
        chord[0]
    );
    for n in 0..2 {
        let exact = (2 * n + 1) as f64 * std::f64::consts::PI / (2.0 * l) * (gj / i).sqrt();
        assert!(
            (tors[n] / exact - 1.0).abs() < 5e-3,
            "torsion {n}: {} vs {exact}",
            tors[n]
        );
        eprintln!("torsion {n}: rel err {:.2e}", tors[n] / exact - 1.0);
    }
}

#[test]
fn goland_wing_frequencies() {
    // Source: reference/aeroelastic/goland_wing.toml [natural_frequencies.computed_exact]
    // (exact coupled bending-torsion solution): 48.155, 95.718, 243.77, 347.61 rad/s.
    // Tolerance: README, "FE/Ritz with 3 or more modes per field: 1e-4 (first two
    // modes)"; the third and fourth are 5-digit values, 2e-4 (README, general), plus the
    // O(h^2) error of linear torsion elements, (3 pi / 2 / 120)^2 / 24 = 6e-5.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/beams/goland_wing.toml");
    let d = BeamModel::load(&path)
        .unwrap()
        .modes(BeamSet::Symmetric)
        .unwrap();
    let expect = [48.155, 95.718, 243.77, 347.61];
    let tol = [1e-4, 1e-4, 2e-4, 2e-4];
    for n in 0..4 {
        let w = d.modes[n].omega_rad_s();
        eprintln!(
            "Goland mode {}: {w:.5} rad/s, rel err {:.2e}",
            n + 1,
            w / expect[n] - 1.0
        );
        assert!(
            (w / expect[n] - 1.0).abs() < tol[n],
            "mode {}: {w} vs {}",
            n + 1,
            expect[n]
        );
    }
}

#[test]
fn tip_mass_and_tip_inertia() {
    // Source: cantilever with a tip mass M_t = m L: frequency equation
    // 1 + cos(bL) cosh(bL) + (M_t/(m L)) bL (cos(bL) sinh(bL) - sin(bL) cosh(bL)) = 0
    // (Blevins, table 8-8), solved here by bisection; torsion with a tip inertia J_t = I L:
    // kL tan(kL) = I L / J_t = 1, kL = 0.86033359. Tolerance 0.5 % (as item 2).
    let text = UNIFORM.to_string()
        + r#"
[[lumped]]
name = "tip store"
y_m = 2.0
mass_kg = 20.0
inertia_kg_m2 = [0.0, 1.0, 0.0]
"#;
    let d = beam(&text).modes(BeamSet::Symmetric).unwrap();
    let f = |b: f64| 1.0 + b.cos() * b.cosh() + b * (b.cos() * b.sinh() - b.sin() * b.cosh());
    let (mut lo, mut hi) = (0.5, 1.8);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let bl = 0.5 * (lo + hi);
    let exact = bl * bl / 4.0 * (1.0e4f64 / 10.0).sqrt();
    let flap = of_kind(&d, 2);
    assert!(
        (flap[0] / exact - 1.0).abs() < 5e-3,
        "{} vs {exact} (bL = {bl})",
        flap[0]
    );
    let tors = of_kind(&d, 4);
    let exact_t = 0.860_333_59 / 2.0 * (5.0e3f64 / 0.5).sqrt();
    assert!(
        (tors[0] / exact_t - 1.0).abs() < 5e-3,
        "{} vs {exact_t}",
        tors[0]
    );
}

#[test]
fn centerline_sets_are_the_free_free_beam() {
    // Source: a half-wing of length L on the centerline is half of a free-free beam of
    // length 2L. Free-free bending: beta (2L) = 4.73004074 (symmetric), 7.85320462
    // (antisymmetric); free-free torsion w_n = n pi/(2L) sqrt(GJ/I), n = 1 antisymmetric,
    // n = 2 symmetric. Rigid modes (3 symmetric, 2 antisymmetric) are left out.
    // Tolerance 0.5 %.
    let text = UNIFORM.replace("clamped", "centerline");
    let b = beam(&text);
    let (l2, ei, m, gj, i) = (4.0f64, 1.0e4f64, 10.0, 5.0e3f64, 0.5);
    let s = b.modes(BeamSet::Symmetric).unwrap();
    let a = b.modes(BeamSet::Antisymmetric).unwrap();
    let bend = |bl: f64| bl * bl / (l2 * l2) * (ei / m).sqrt();
    let tor = |n: f64| n * std::f64::consts::PI / l2 * (gj / i).sqrt();
    let close = |x: f64, y: f64| (x / y - 1.0).abs() < 5e-3;
    assert!(
        close(of_kind(&s, 2)[0], bend(4.730_040_74)),
        "{:?}",
        of_kind(&s, 2)
    );
    assert!(
        close(of_kind(&a, 2)[0], bend(7.853_204_62)),
        "{:?}",
        of_kind(&a, 2)
    );
    assert!(close(of_kind(&s, 4)[0], tor(2.0)), "{:?}", of_kind(&s, 4));
    assert!(close(of_kind(&a, 4)[0], tor(1.0)), "{:?}", of_kind(&a, 4));
    assert!(s.modes[0].name.starts_with('S') && a.modes[0].name.starts_with('A'));
}

#[test]
fn mirrored_half_wing_reflects_shapes_and_doubles_mass() {
    // Mirror image of a symmetric mode: translations (x, -y, z), rotations (-x, y, -z)
    // (rotations are axial vectors); antisymmetric: the negative.
    let half = beam(&UNIFORM.replace("clamped", "centerline"));
    let mut full = half.clone();
    full.mirror = true;
    for set in [BeamSet::Symmetric, BeamSet::Antisymmetric] {
        let h = half.modes(set).unwrap();
        let f = full.modes(set).unwrap();
        let sign = if set == BeamSet::Symmetric { 1.0 } else { -1.0 };
        assert_eq!(
            f.modes[0].generalized_mass_kg,
            2.0 * h.modes[0].generalized_mass_kg
        );
        let r = f.modes[0].shape["N40"];
        let l = f.modes[0].shape["N40L"];
        let refl = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
        for k in 0..6 {
            assert_eq!(l[k], sign * refl[k] * r[k]);
        }
        assert_eq!(
            f.grids
                .iter()
                .find(|g| g.name == "N40L")
                .unwrap()
                .position_m[1],
            -2.0
        );
    }
}

#[test]
fn bad_beams_name_the_field() {
    for (bad, field) in [
        (
            UNIFORM.replace("ei_flap_n_m2 = 1.0e4", "ei_flap_n_m2 = -1.0"),
            "segment[0].ei_flap_n_m2",
        ),
        (
            UNIFORM.replace("mass_kg_per_m = 10.0", "mass_kg_per_m = 0.0"),
            "segment[0].mass_kg_per_m",
        ),
        (
            UNIFORM.replace("gj_n_m2 = 5.0e3", "gj_n_m2 = 0.0"),
            "segment[0].gj_n_m2",
        ),
        (
            UNIFORM.to_string() + "[[lumped]]\nname = \"x\"\ny_m = 1.01\nmass_kg = 1.0\n",
            "lumped[0] ('x').y_m",
        ),
    ] {
        let e = BeamModel::parse(Path::new("wing.toml"), &bad).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().starts_with("wing.toml"), "{e}");
    }
    let e = BeamModel::parse(
        Path::new("wing.toml"),
        &UNIFORM.replace("elements = 40", "elements = 40\nbogus = 1"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("line"), "{e}");
}

#[test]
fn lumped_store_adds_its_rigid_body_inertia() {
    // Rigid-body kinetic energy of the assembled mass matrix: for a rigid motion v,
    // v^T M v is the mass (plunge), the moment of inertia about the x axis (roll:
    // uz = y, rx = 1) or about the elastic axis (pitch: ry = 1) of the beam plus the
    // store, by the parallel-axis theorem (rigid-body mechanics, exact up to round-off).
    let text = UNIFORM.to_string()
        + r#"
[[lumped]]
name = "missile"
y_m = 2.0
mass_kg = 20.0
cg_offset_m = [-0.3, 0.1, -0.2]
inertia_kg_m2 = [1.5, 0.7, 2.5]
"#;
    let b = beam(&text.replace(
        "inertia_ea_kg_m = 0.5",
        "inertia_ea_kg_m = 0.5\ncg_aft_of_ea_m = 0.1",
    ));
    let a = b.assemble();
    let n = a.y_m.len();
    let rigid = |f: &dyn Fn(f64) -> [f64; 5]| {
        let mut v = nalgebra::DVector::zeros(5 * n);
        for (i, &y) in a.y_m.iter().enumerate() {
            let d = f(y);
            for k in 0..5 {
                v[5 * i + k] = d[k];
            }
        }
        v
    };
    // dof order per node: ux, uz, rx, ry, rz
    let plunge = rigid(&|_| [0.0, 1.0, 0.0, 0.0, 0.0]);
    let roll = rigid(&|y| [0.0, y, 1.0, 0.0, 0.0]);
    let pitch = rigid(&|_| [0.0, 0.0, 0.0, 1.0, 0.0]);
    let e =
        |u: &nalgebra::DVector<f64>, v: &nalgebra::DVector<f64>| (u.transpose() * &a.m * v)[(0, 0)];
    let (m, l, ms) = (10.0, 2.0, 20.0);
    let (dx, dy, dz) = (-0.3f64, 0.1f64, -0.2f64);
    let close = |x: f64, y: f64| (x - y).abs() < 1e-9 * y.abs().max(1.0);
    assert!(close(e(&plunge, &plunge), m * l + ms));
    assert!(close(
        e(&roll, &roll),
        m * l.powi(3) / 3.0 + ms * ((l + dy).powi(2) + dz * dz) + 1.5
    ));
    assert!(close(
        e(&pitch, &pitch),
        0.5 * l + ms * (dx * dx + dz * dz) + 0.7
    ));
    // Static unbalance: c.g. 0.1 m aft on the beam, the store 0.3 m ahead: a nose-up
    // pitch lowers points aft, so the plunge-pitch coupling is -sum(m x).
    assert!(close(e(&plunge, &pitch), -(m * l * 0.1) - ms * dx));
}

#[test]
fn tip_missile_lowers_the_antisymmetric_frequencies() {
    // Rayleigh's theorem: adding mass (no stiffness) cannot raise any natural frequency
    // (the k-th eigenvalue is monotone in M). Checked on the shipped illustrative
    // half-wing with and without its missile, both sets.
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/beams/half_wing_tip_missile.toml");
    let with = BeamModel::load(&path).unwrap();
    let mut without = with.clone();
    without.lumped.retain(|l| l.name != "missile");
    for set in [BeamSet::Symmetric, BeamSet::Antisymmetric] {
        let a = with.modes(set).unwrap();
        let b = without.modes(set).unwrap();
        assert_eq!(a.modes.len(), 6);
        for k in 0..6 {
            assert!(
                a.modes[k].frequency_hz <= b.modes[k].frequency_hz * (1.0 + 1e-12),
                "{set:?} mode {}",
                k + 1
            );
        }
        assert!(
            a.modes[0].frequency_hz < 0.99 * b.modes[0].frequency_hz,
            "{set:?}: the missile must matter"
        );
        assert_eq!(a.strips.len(), 13);
        assert_eq!(a.sensors.len(), 2);
    }
}

#[test]
fn modes_command_writes_a_loadable_modal_file() {
    let dir = std::env::temp_dir().join(format!("asesim-modes-cmd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("goland.toml");
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/beams/goland_wing.toml");
    let table = elastic::modes_command(&input, BeamSet::Symmetric, &out).unwrap();
    let d = ModalData::load(&out).unwrap();
    assert_eq!(d.modes.len(), 6);
    assert!(table.contains("48.15"), "{table}");
    let e = elastic::modes_command(
        Path::new("/nonexistent/beam.toml"),
        BeamSet::Symmetric,
        &out,
    )
    .unwrap_err();
    assert!(e.to_string().contains("/nonexistent/beam.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
