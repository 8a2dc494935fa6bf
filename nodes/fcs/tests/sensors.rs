//! The library's sensors that see the whole motion (`accelerometer_at`, `vanes_at`,
//! `pitot_static_system`, issue 17 item 4), run through the real RK4 stages
//! (lockstep::Participant) on a known motion, against numbers computed by hand here
//! and against published tables.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use util::{library_path, run};

const G0: f64 = 9.80665;

/// A motion with every term: c.g. load factors (0.1, 0.05, 1.5) g, body rates
/// omega = (0.3, 0.2, 0.4) rad/s, omega' = (0.5, -0.2, 0.1) rad/s^2, an accelerometer at
/// r = (5, 2, -1) m, elastic acceleration (0.2, -0.3, 0.4) m/s^2 in the structural frame
/// (x aft, y right, z up). By hand:
///   omega' x r = (0.2 - 0.2, 0.5 + 0.5, 1 + 1) = (0, 1, 2)
///   omega x r = (-0.2 - 0.8, 2 + 0.3, 0.6 - 1) = (-1, 2.3, -0.4)
///   omega x (omega x r) = (-0.08 - 0.92, -0.4 + 0.12, 0.69 + 0.2) = (-1, -0.28, 0.89)
///     (check: (omega.r) omega - |omega|^2 r = 1.5 omega - 0.29 r, the same)
///   elastic in body axes (x fwd, z down) = (-0.2, -0.3, -0.4)
///   sum = (-1.2, 0.42, 2.49) m/s^2 of specific force added to g0 (0.1, 0.05, -1.5),
/// so n = (0.1 - 1.2/g0, 0.05 + 0.42/g0, 1.5 - 2.49/g0) (n_z up). The lags (tau 0.02 s)
/// start at 0: y = n (1 - exp(-t/tau)). RK4 at dt = 1 ms, |lambda h| = 0.05, 200 steps:
/// bound 200 * 0.05^5/120 = 5.2e-7 of |n| (tolerance 1e-6 |n|).
#[test]
fn three_axis_accelerometer_sees_the_whole_rigid_and_elastic_motion() {
    let lib = library_path();
    let mut text = format!("include = [{:?}]\n", lib.display().to_string());
    text.push_str(
        r#"
[[output]]
port = "s"
kind = "FcsSignals"
signals = ["acc.nx", "acc.ny", "acc.nz"]
"#,
    );
    for (n, v) in [
        ("nx", 0.1),
        ("ny", 0.05),
        ("nz", 1.5),
        ("p", 0.3),
        ("q", 0.2),
        ("r", 0.4),
        ("pd", 0.5),
        ("qd", -0.2),
        ("rd", 0.1),
        ("ex", 0.2),
        ("ey", -0.3),
        ("ez", 0.4),
    ] {
        text.push_str(&format!(
            "[[block]]\nname = \"{n}\"\ntype = \"constant\"\nvalue = {v:?}\n"
        ));
    }
    text.push_str(
        r#"
[[block]]
name = "acc"
type = "accelerometer_at"
inputs = { nx = "nx", ny = "ny", nz = "nz", p = "p", q = "q", r = "r", p_dot = "pd", q_dot = "qd", r_dot = "rd", ax_el = "ex", ay_el = "ey", az_el = "ez" }
params = { x_m = 5.0, y_m = 2.0, z_m = -1.0, tau_s = 0.02 }
"#,
    );
    let y = run(&text, 1e-3, 200);
    let want = [0.1 - 1.2 / G0, 0.05 + 0.42 / G0, 1.5 - 2.49 / G0];
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        for i in 0..3 {
            let exact = want[i] * (1.0 - (-t / 0.02).exp());
            assert!(
                (v[i] - exact).abs() < 1e-6 * want[i].abs(),
                "t {t} axis {i}: {} vs {exact}",
                v[i]
            );
        }
    }
    // The readings settle on the hand values (e^-10 of the way left at 0.2 s).
    let last = y.last().unwrap();
    for i in 0..3 {
        assert!((last[i] - want[i]).abs() < 1e-4 * want[i].abs(), "{i}");
    }
}

/// Vanes at r = (6, 0, -0.5) m (forward and above the c.g.) with V = 100 m/s,
/// alpha = 0.1, beta = 0.05 rad and omega = (0.3, 0.5, 0.2) rad/s. By hand:
/// omega x r = (0.5 (-0.5) - 0, 0.2 (6) - 0.3 (-0.5), 0 - 0.5 (6)) = (-0.25, 1.35, -3),
/// added to V (cos a cos b, sin b, sin a cos b); local alpha = atan2(w, u), beta =
/// asin(v/|v|). The lags start at those values (alpha0, beta0), so the reading is
/// constant: exact to rounding (1e-14).
#[test]
fn vanes_read_the_local_flow_angles() {
    let (a, b) = (0.1f64, 0.05f64);
    let v = [
        100.0 * a.cos() * b.cos() - 0.25,
        100.0 * b.sin() + 1.35,
        100.0 * a.sin() * b.cos() - 3.0,
    ];
    let vt = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let (al, bl) = (v[2].atan2(v[0]), (v[1] / vt).asin());
    let text = format!(
        r#"include = [{lib:?}]
[[output]]
port = "s"
kind = "FcsSignals"
signals = ["vane.alpha", "vane.beta"]
[[block]]
name = "v"
type = "constant"
value = 100.0
[[block]]
name = "a"
type = "constant"
value = 0.1
[[block]]
name = "b"
type = "constant"
value = 0.05
[[block]]
name = "p"
type = "constant"
value = 0.3
[[block]]
name = "q"
type = "constant"
value = 0.5
[[block]]
name = "r"
type = "constant"
value = 0.2
[[block]]
name = "vane"
type = "vanes_at"
inputs = {{ v_tas = "v", alpha = "a", beta = "b", p = "p", q = "q", r = "r" }}
params = {{ x_m = 6.0, y_m = 0.0, z_m = -0.5, alpha0 = {al:?}, beta0 = {bl:?} }}
"#,
        lib = library_path().display().to_string()
    );
    for row in run(&text, 1e-3, 50) {
        assert!(
            (row[0] - al).abs() < 1e-14 && (row[1] - bl).abs() < 1e-14,
            "{row:?} vs {al} {bl}"
        );
    }
    // The small-angle form of the old aoa_vane subsystem, alpha - x q / V, is within
    // 1e-3 rad of this (second-order terms of beta and the p, r products).
    assert!((al - (0.1 - 6.0 * 0.5 / 100.0)).abs() < 1e-3);
}

/// Pitot-static at 5000 m, Mach 0.8. Sources: U.S. Standard Atmosphere 1976, Table I
/// (geometric 5000 m: p = 5.4048e4 Pa, a = 320.545 m/s); NACA Report 1135 Table I
/// (M = 0.8: p/p_t = 0.65602, so p_t/p = 1.524344); calibrated airspeed by hand from
/// qc = p (p_t/p - 1) = 28339.7 Pa: a0 sqrt(5 ((qc/p0 + 1)^(2/7) - 1)) = 205.596 m/s
/// (p0 = 101325 Pa, a0 = 340.294 m/s). Tolerances: the tables' printed digits
/// (5 in p: 3 Pa; 6 in a: Mach to 2e-5; p/p_t to 5e-6: qc to 0.3 %... within 10 Pa,
/// CAS to 0.05 m/s). The lags start at the expected pressures, so the readings hold.
#[test]
fn pitot_static_matches_the_standard_atmosphere_and_naca_1135() {
    let ps = 54048.0;
    let pt = ps / 0.65602;
    let text = format!(
        r#"include = [{lib:?}]
[[output]]
port = "s"
kind = "FcsSignals"
signals = ["air.ps", "air.pt", "air.qc", "air.mach", "air.cas"]
[[block]]
name = "v"
type = "constant"
value = {v:?}
[[block]]
name = "h"
type = "constant"
value = 5000.0
[[block]]
name = "air"
type = "pitot_static_system"
inputs = {{ v_tas = "v", h = "h" }}
params = {{ ps0_pa = {ps:?}, pt0_pa = {pt:?} }}
"#,
        lib = library_path().display().to_string(),
        v = 0.8 * 320.545,
    );
    let y = run(&text, 1e-3, 100);
    let last = y.last().unwrap();
    eprintln!("pitot-static at 5000 m, M 0.8: {last:?}");
    assert!((last[0] - ps).abs() < 3.0, "static {}", last[0]);
    assert!(
        (last[1] / last[0] - 1.524344).abs() < 2e-5,
        "pt/ps {}",
        last[1] / last[0]
    );
    assert!((last[2] - 28339.7).abs() < 10.0, "qc {}", last[2]);
    assert!((last[3] - 0.8).abs() < 2e-5, "mach {}", last[3]);
    assert!((last[4] - 205.596).abs() < 0.05, "cas {}", last[4]);
}

/// Supersonic: behind the pitot's normal shock at Mach 2 (NACA 1135 Table II:
/// p_t2/p_1 = 0.72087 x 7.8244 = 5.6404, 4-5 digits), and the air-data computer gives
/// Mach 2 back (its Rayleigh inversion) to 1e-4.
#[test]
fn pitot_static_above_mach_one_uses_rayleigh() {
    let text = r#"
[[output]]
port = "s"
kind = "FcsSignals"
signals = ["ps", "pt", "m"]
[[block]]
name = "v"
type = "constant"
value = 590.588
[[block]]
name = "h"
type = "constant"
value = 11000.0
[[block]]
name = "ps"
type = "pitot_static"
inputs = ["v", "h"]
measure = "static_pressure"
[[block]]
name = "pt"
type = "pitot_static"
inputs = ["v", "h"]
measure = "total_pressure"
[[block]]
name = "m"
type = "air_data_computer"
inputs = ["ps", "pt"]
measure = "mach"
"#;
    // USSA76 Table I at 11000 m geometric (10981 m geopotential): T = 216.774 K,
    // a = 295.154 m/s; the Mach the block sees is V / a of the model (about 2.001).
    let y = run(text, 1e-3, 2);
    let row = &y[0];
    let a = atmos::Atmosphere::Us76.at(11000.0).speed_of_sound_m_s;
    assert!((a - 295.154).abs() < 0.002, "{a}");
    let m = 590.588 / a;
    assert!((row[2] - m).abs() < 1e-9, "{} vs {m}", row[2]);
    let r2: f64 = 166.9216 * 2f64.powi(7) / 27f64.powf(2.5);
    assert!((r2 - 0.72087 * 7.8244).abs() < 5e-4);
    assert!((row[1] / row[0] - fcs::sensors::total_over_static(m)).abs() < 1e-12);
}

#[test]
fn bad_sensor_blocks_name_the_field() {
    for (extra, field, words) in [
        ("type = \"specific_force\"\ninputs = [\"u\", \"u\"]\nposition_m = [0.0, 0.0, 0.0]\naxis = \"x\"", "inputs", "takes 9 signals"),
        ("type = \"specific_force\"\ninputs = [\"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\"]\nposition_m = [0.0, 0.0]\naxis = \"x\"", "position_m", "[x, y, z]"),
        ("type = \"specific_force\"\ninputs = [\"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\", \"u\"]\nposition_m = [0.0, 0.0, 0.0]\naxis = \"w\"", "axis", "\"x\", \"y\" or \"z\""),
        ("type = \"flow_angle\"\ninputs = [\"u\", \"u\", \"u\", \"u\", \"u\", \"u\"]\nposition_m = [0.0, 0.0, 0.0]\nangle = \"gamma\"", "angle", "\"alpha\" or \"beta\""),
        ("type = \"pitot_static\"\ninputs = [\"u\", \"u\"]\nmeasure = \"dynamic\"", "measure", "static_pressure"),
        ("type = \"pitot_static\"\ninputs = [\"u\", \"u\"]\nmeasure = \"total_pressure\"\natmosphere = \"mars\"", "atmosphere", "us76"),
        ("type = \"air_data_computer\"\ninputs = [\"u\", \"u\"]\nmeasure = \"eas\"", "measure", "calibrated_airspeed"),
    ] {
        let e = util::load(&format!("[[block]]\nname = \"u\"\ntype = \"clock\"\n[[block]]\nname = \"s\"\n{extra}\n"))
            .map(|_| ())
            .unwrap_err();
        let s = e.to_string();
        assert!(e.field.contains(field) && s.contains(words), "{s}");
    }
}

/// The example of docs/fcs.md ("Sensors that see the whole motion") loads as written
/// (its include pointed at the library), with the input ports it names.
#[test]
fn the_docs_example_loads() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let doc = std::fs::read_to_string(root.join("docs/fcs.md")).unwrap();
    let sec = &doc[doc.find("## Sensors that see the whole motion").unwrap()..];
    let start = sec.find("```toml\n").unwrap() + 8;
    let text = &sec[start..start + sec[start..].find("```").unwrap()];
    let text = text.replace(
        "\"../../fcs/library.toml\"",
        &format!("{:?}", library_path().display().to_string()),
    );
    let m = util::load(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    use lockstep::Module;
    let ports: Vec<String> = m.inputs().iter().map(|i| i.name.clone()).collect();
    assert_eq!(ports, ["accel", "state", "elastic"]);
}
