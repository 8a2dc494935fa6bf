//! The modal module: free vibration through the real RK4 stages, apparent mass moved
//! to the mass side, the preprocessing cache, and bad input.
#![allow(clippy::unwrap_used, clippy::panic, clippy::needless_range_loop)]

use elastic::{typical_section_modes, Elastic, ModalData, ModalParams, TypicalSection};
use lockstep::{InProcess, Module, Participant, Progress, Scenario, Sink};
use msgs::{ElasticMotion, Payload, StripLoads};
use nalgebra::{DMatrix, DVector};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

const ONE_MODE: &str = r#"
[[grid]]
name = "tip"
position_m = [0.0, 2.0, 0.0]
[[mode]]
name = "1B"
frequency_hz = 5.0
generalized_mass_kg = 2.0
damping_ratio = 0.03
[mode.shape]
tip = [0.0, 0.0, 1.0, 0.5, 0.0, 0.0]
[[sensor]]
name = "tip"
grid = "tip"
"#;

/// Damped frequency and decay rate of a sampled response that obeys a two-term linear
/// recurrence q[k+1] = a1 q[k] + a2 q[k-1] (which the RK4 map of one mode does exactly),
/// by least squares: a1 = 2 r cos(w_d h), a2 = -r^2, r = exp(-sigma h).
fn fit(q: &[f64], h: f64) -> (f64, f64) {
    let n = q.len() - 2;
    let a = DMatrix::from_fn(n, 2, |i, j| q[i + 1 - j]);
    let b = DVector::from_fn(n, |i, _| q[i + 2]);
    let x = (a.transpose() * &a)
        .lu()
        .solve(&(a.transpose() * b))
        .unwrap();
    let r = (-x[1]).sqrt();
    ((x[0] / (2.0 * r)).acos() / h, -r.ln() / h)
}

fn zeta_omega(wd: f64, sigma: f64) -> (f64, f64) {
    let wn = (wd * wd + sigma * sigma).sqrt();
    (sigma / wn, wn)
}

#[test]
fn free_vibration_has_the_modal_frequency_and_damping() {
    // Source: the exact solution of q'' + 2 zeta w q' + w^2 q = 0 from (q0, 0),
    // q = q0 e^{-zeta w t} (cos w_d t + zeta/sqrt(1-zeta^2) sin w_d t). Tolerances: RK4's
    // amplification factor is e^z - z^5/120 + O(z^6), z = lambda h, so its eigenvalue
    // (frequency, damping) is off by about |z|^4/120 relative and the state by
    // N |z|^5/120 after N steps; we allow 10x those.
    let data = ModalData::parse(Path::new("one_mode.toml"), ONE_MODE).unwrap();
    let (q0, h, steps) = (0.01, 1e-3, 2000u64);
    let m = Elastic::from_data(&data, false, vec![q0]).unwrap();
    assert!(m.inputs().is_empty(), "no aerodynamics: no loads input");
    let mut p = Participant::new("wing", Box::new(m), 0.0, h, steps).unwrap();
    let mut out = Vec::new();
    assert_eq!(p.advance(&mut out).unwrap(), Progress::Finished);
    let mut q = Vec::new();
    let mut tip = Vec::new();
    for o in out.iter().filter(|o| o.port == 1 && o.stage == 1) {
        let Payload::ElasticMotion(e) = &o.payload else {
            panic!("sensors port carries {:?}", o.payload.kind())
        };
        q.push(e.modal_q[0]);
        tip.push(e.displacement_m[0][2]);
    }
    assert_eq!(q.len(), steps as usize + 1);
    // Sensor accelerations (port 3) against the central difference of the sensor
    // velocity: error <= h^2/6 max|v'''| = h^2 w^4 q0 / 6 (calculus).
    let mut vel = Vec::new();
    let mut acc = Vec::new();
    for o in out.iter().filter(|o| o.stage == 1) {
        match (&o.port, &o.payload) {
            (1, Payload::ElasticMotion(e)) => vel.push(e.velocity_m_s[0][2]),
            (3, Payload::ElasticAcceleration(a)) => acc.push(a.acceleration_m_s2[0][2]),
            _ => {}
        }
    }
    assert_eq!(acc.len(), vel.len());
    let w4 = (2.0 * std::f64::consts::PI * 5.0f64).powi(4);
    for k in 1..vel.len() - 1 {
        let fd = (vel[k + 1] - vel[k - 1]) / (2.0 * h);
        assert!(
            (fd - acc[k]).abs() < h * h * w4 * q0 / 6.0 + 1e-9,
            "step {k}: {fd} vs {}",
            acc[k]
        );
    }
    let (w, zeta) = (2.0 * std::f64::consts::PI * 5.0, 0.03);
    let z = w * h;
    let wd = w * (1.0f64 - zeta * zeta).sqrt();
    let mut worst = 0.0f64;
    for (k, qk) in q.iter().enumerate() {
        let t = k as f64 * h;
        let exact = q0
            * (-zeta * w * t).exp()
            * ((wd * t).cos() + zeta / (1.0f64 - zeta * zeta).sqrt() * (wd * t).sin());
        worst = worst.max((qk - exact).abs());
        assert_eq!(tip[k], *qk, "tip plunge = shape (1.0) x q");
    }
    let bound = 10.0 * steps as f64 * z.powi(5) / 120.0 * q0;
    assert!(worst < bound, "max error {worst:e} vs RK4 bound {bound:e}");
    let (wd_fit, sigma_fit) = fit(&q, h);
    let (zeta_fit, w_fit) = zeta_omega(wd_fit, sigma_fit);
    let tol = 10.0 * z.powi(4) / 120.0;
    eprintln!("w {w_fit} vs {w}, zeta {zeta_fit} vs {zeta}, max err {worst:e} (bound {bound:e})");
    assert!((w_fit / w - 1.0).abs() < tol, "frequency {w_fit} vs {w}");
    assert!(
        (zeta_fit / zeta - 1.0).abs() < tol,
        "damping {zeta_fit} vs {zeta}"
    );
}

struct Collect(Vec<f64>);
impl Sink for Collect {
    fn message(
        &mut self,
        _: usize,
        port: usize,
        _: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if let (1, 1, Payload::ElasticMotion(e)) = (port, stage, p) {
            self.0.push(e.modal_q[0]);
        }
        Ok(())
    }
}

#[test]
fn free_vibration_scenario_in_process() {
    // The shipped scenario: mode 2 of the typical section (frequency from the modal
    // file, which matches typical_section.toml's Omega_2 = 1.0255 within 2e-4), damping
    // 0.02 from params. Same RK4 tolerances as above (|z| = 0.051 here).
    let path = configs().join("scenarios/elastic_free_vibration.toml");
    let s = Scenario::load(&path, &[elastic::DISCIPLINE]).unwrap();
    let mut c = Collect(Vec::new());
    InProcess::new(&s).unwrap().run(&mut c).unwrap();
    let data = ModalData::load(&configs().join("modal/typical_section.toml")).unwrap();
    let w = data.modes[1].omega_rad_s();
    assert!((w / 1.0255 - 1.0).abs() < 2e-4);
    let h = s.run().dt_s;
    let (wd, sigma) = fit(&c.0, h);
    let (zeta_fit, w_fit) = zeta_omega(wd, sigma);
    let tol = 10.0 * (w * h).powi(4) / 120.0;
    assert!((w_fit / w - 1.0).abs() < tol, "{w_fit} vs {w}");
    assert!((zeta_fit / 0.02 - 1.0).abs() < tol, "{zeta_fit}");
    assert_eq!(c.0[0], 0.01);
}

#[test]
fn apparent_mass_goes_to_the_mass_side() {
    // Check of the modal transformation against the physical 2-DOF equations of the
    // typical section (w up, theta nose up): (M_phys - A) x'' = F - K_phys x, with A the
    // strip's apparent-mass coefficients and F = [L, M_ea]; the modal module must give
    // the same physical accelerations Phi q''. Coefficients are of the size of a flat
    // plate's in air (pi rho b^2 = 3.85 kg/m for b = 1 m).
    let p = TypicalSection::hodges_pierce();
    let data = typical_section_modes(&p).unwrap();
    let m = Elastic::from_data(&data, true, vec![]).unwrap();
    let (mm, kk) = p.matrices();
    let a = DMatrix::from_row_slice(2, 2, &[-3.85, 1.2, 0.9, -0.6]);
    let loads = StripLoads {
        lift_n: vec![12.0],
        moment_n_m: vec![-3.0],
        lift_per_plunge_accel_kg: vec![a[(0, 0)]],
        lift_per_twist_accel_kg_m: vec![a[(0, 1)]],
        moment_per_plunge_accel_kg_m: vec![a[(1, 0)]],
        moment_per_twist_accel_kg_m2: vec![a[(1, 1)]],
    };
    let phi = DMatrix::from_fn(2, 2, |r, c| {
        data.modes[c].shape["EA"][if r == 0 { 2 } else { 4 }]
    });
    let q = DVector::from_row_slice(&[0.02, -0.01]);
    let qd = DVector::from_row_slice(&[0.0, 0.0]);
    let qdd = DVector::from_vec(
        m.accelerations(q.as_slice(), qd.as_slice(), Some(&loads))
            .unwrap(),
    );
    let x = &phi * &q;
    let f = DVector::from_row_slice(&[12.0, -3.0]) - &kk * x;
    let xdd = (&mm - &a).lu().solve(&f).unwrap();
    assert!((&phi * qdd - &xdd).norm() < 1e-12 * xdd.norm(), "{xdd}");
}

#[test]
fn loads_of_the_wrong_length_are_refused() {
    let data = typical_section_modes(&TypicalSection::hodges_pierce()).unwrap();
    let m = Elastic::from_data(&data, true, vec![]).unwrap();
    let loads = StripLoads {
        lift_n: vec![1.0, 2.0],
        moment_n_m: vec![0.0],
        lift_per_plunge_accel_kg: vec![0.0],
        lift_per_twist_accel_kg_m: vec![0.0],
        moment_per_plunge_accel_kg_m: vec![0.0],
        moment_per_twist_accel_kg_m2: vec![0.0],
    };
    let e = m
        .accelerations(&[0.0, 0.0], &[0.0, 0.0], Some(&loads))
        .unwrap_err();
    assert!(
        e.0.contains("lift_n has 2 entries") && e.0.contains("1 strips"),
        "{e}"
    );
}

fn params(toml_text: &str) -> ModalParams {
    toml::from_str(toml_text).unwrap()
}

#[test]
fn a_repeated_run_reads_the_cache() {
    let dir =
        std::env::temp_dir().join(format!("asesim-elastic-cache-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("goland.toml");
    std::fs::copy(configs().join("modal/goland_wing.toml"), &file).unwrap();
    let p = params("modal_file = \"goland.toml\"\nmodes = [1, 2, 3]\ncache_dir = \"cache\"\n");
    let first = Elastic::from_params(&p, &dir).unwrap();
    assert!(!first.from_cache);
    assert!(first.cache_file.as_ref().unwrap().exists());
    let second = Elastic::from_params(&p, &dir).unwrap();
    assert!(
        second.from_cache,
        "the second run must skip the preprocessing"
    );
    assert_eq!(first.prepared(), second.prepared());
    // Another selection, or a changed file, is another key.
    let other = Elastic::from_params(
        &params("modal_file = \"goland.toml\"\nmodes = [1, 2]\ncache_dir = \"cache\"\n"),
        &dir,
    )
    .unwrap();
    assert!(!other.from_cache);
    let text = std::fs::read_to_string(&file).unwrap().replacen(
        "damping_ratio = 0.0",
        "damping_ratio = 0.01",
        1,
    );
    std::fs::write(&file, text).unwrap();
    let changed = Elastic::from_params(&p, &dir).unwrap();
    assert!(!changed.from_cache);
    assert_eq!(changed.prepared().zeta[0], 0.01);
    // A beam file is generated once and then read from the cache.
    let bp = params(&format!(
        "beam_file = \"{}\"\nmodes = [1, 2]\ncache_dir = \"cache\"\n",
        configs().join("beams/goland_wing.toml").display()
    ));
    let b1 = Elastic::from_params(&bp, &dir).unwrap();
    let b2 = Elastic::from_params(&bp, &dir).unwrap();
    assert!(!b1.from_cache && b2.from_cache);
    assert_eq!(
        b1.prepared().omega_rad_s,
        first.prepared().omega_rad_s[..2].to_vec()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_modal_input_names_the_file_and_field() {
    let f = Path::new("wing_modes.toml");
    for (bad, field, words) in [
        (
            ONE_MODE.replace("tip = [0.0, 0.0, 1.0", "root = [0.0, 0.0, 1.0"),
            "mode[0] ('1B').shape.root",
            "grid point 'root'",
        ),
        (
            ONE_MODE.replace("frequency_hz = 5.0", "frequency_hz = 0.0"),
            "mode[0] ('1B').frequency_hz",
            "> 0",
        ),
        (
            ONE_MODE.replace("generalized_mass_kg = 2.0", "generalized_mass_kg = -2.0"),
            "mode[0] ('1B').generalized_mass_kg",
            "> 0",
        ),
        (
            ONE_MODE.replace("grid = \"tip\"", "grid = \"nose\""),
            "sensor[0] ('tip').grid",
            "nose",
        ),
    ] {
        let e = ModalData::parse(f, &bad).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(
            e.to_string().starts_with("wing_modes.toml") && e.to_string().contains(words),
            "{e}"
        );
    }
    let e = ModalData::parse(f, &ONE_MODE.replace("damping_ratio", "dampnig_ratio")).unwrap_err();
    assert!(e.to_string().contains("line 9"), "{e}");
    // More modes than the file holds.
    let p = params("modal_file = \"typical_section.toml\"\nmodes = [1, 3]\ncache = false\n");
    let e = Elastic::from_params(&p, &configs().join("modal")).unwrap_err();
    assert!(
        e.0.contains("typical_section.toml")
            && e.0
                .contains("mode 3 is requested but the file holds 2 modes"),
        "{e}"
    );
    let p = params(
        "modal_file = \"typical_section.toml\"\nfrequency_range_hz = [1.0, 2.0]\ncache = false\n",
    );
    let e = Elastic::from_params(&p, &configs().join("modal")).unwrap_err();
    assert!(e.0.contains("frequency_range_hz"), "{e}");
}

#[test]
fn sensors_and_strips_follow_the_grid_rigidly() {
    // A point offset by r from its grid moves by t + R x r (small rotations); a strip
    // reference point interpolated halfway between two grids takes the mean motion.
    let text = r#"
[[grid]]
name = "A"
position_m = [0.0, 0.0, 0.0]
[[grid]]
name = "B"
position_m = [0.0, 2.0, 0.0]
[[mode]]
frequency_hz = 1.0
generalized_mass_kg = 1.0
[mode.shape]
A = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
B = [0.0, 0.0, 1.0, 0.2, 0.1, 0.0]
[[strip]]
name = "mid"
span_station_m = 1.0
width_m = 2.0
chord_m = 1.0
leading_edge_x_m = -0.25
reference_axis_x_m = 0.5
interpolate = ["A", "B"]
[[sensor]]
name = "te"
grid = "B"
position_m = [0.75, 2.0, 0.0]
"#;
    let d = ModalData::parse(Path::new("t.toml"), text).unwrap();
    let m = Elastic::from_data(&d, false, vec![1.0]).unwrap();
    let pr = m.prepared();
    // Mid strip: T3 = 0.5, R2 = 0.05, offset x = +0.5 aft: plunge 0.5 - 0.05 x 0.5.
    assert!((pr.strip_plunge[0][0] - (0.5 - 0.025)).abs() < 1e-15);
    assert!((pr.strip_twist[0][0] - 0.05).abs() < 1e-15);
    // Sensor 0.75 m aft of B: T3 = 1 - 0.1 x 0.75 (nose-up twist lowers the trailing edge).
    assert!((pr.sensor_shapes[0][2][0] - (1.0 - 0.075)).abs() < 1e-15);
    assert!((d.strips[0].a() - 0.5).abs() < 1e-15);
    let _ = ElasticMotion::clone;
}
