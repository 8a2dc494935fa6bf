//! Subsystems (the paper's MACROs): one definition, many instances, nesting.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use util::{library_path, run};

#[test]
fn one_servo_definition_two_instances_two_responses() {
    // The library's first-order servo, instantiated twice with bandwidths 10 and 40
    // rad/s, both driven by a step of 0.1 (rates 1 and 4 /s, inside the rate limit
    // 10/s). Inside the limits pos = 0.1 (1 - exp(-a t)). RK4 bound at h = 1 ms:
    // 1000 (a h)^5 / 120 times 0.1 = 8.5e-8 for a = 40 (8.3e-11 for a = 10):
    // tolerance 1e-7. A third instance with rate_max 0.05/s is rate-limited: it ramps at
    // exactly 0.05/s (tolerance 1e-12), which shows the rate output of the subsystem.
    let lib = library_path();
    let y = run(
        &format!(
            r#"
            include = ["{}"]
            [[output]]
            port = "s"
            kind = "FcsSignals"
            signals = ["slow.pos", "fast.pos", "limited.pos", "limited.rate"]
            [[block]]
            name = "u"
            type = "step"
            value = 0.1
            [[block]]
            name = "slow"
            type = "servo1"
            inputs = {{ cmd = "u" }}
            params = {{ bandwidth_rad_s = 10.0, pos_max = 1.0, rate_max = 10.0 }}
            [[block]]
            name = "fast"
            type = "servo1"
            inputs = {{ cmd = "u" }}
            params = {{ bandwidth_rad_s = 40.0, pos_max = 1.0, rate_max = 10.0 }}
            [[block]]
            name = "limited"
            type = "servo1"
            inputs = {{ cmd = "u" }}
            params = {{ bandwidth_rad_s = 40.0, pos_max = 1.0, rate_max = 0.05 }}
            "#,
            lib.display()
        ),
        1e-3,
        1000,
    );
    let mut worst: f64 = 0.0;
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * 1e-3;
        let slow = 0.1 * (1.0 - (-10.0 * t).exp());
        let fast = 0.1 * (1.0 - (-40.0 * t).exp());
        assert!((v[0] - slow).abs() < 1e-7, "slow t {t}: {} vs {slow}", v[0]);
        assert!((v[1] - fast).abs() < 1e-7, "fast t {t}: {} vs {fast}", v[1]);
        worst = worst.max((v[0] - slow).abs()).max((v[1] - fast).abs());
        // Rate-limited while 40 (0.1 - pos) > 0.05, i.e. pos < 0.09875 (t < 1.975 s).
        assert!((v[2] - 0.05 * t).abs() < 1e-12, "limited t {t}");
        assert!((v[3] - 0.05).abs() < 1e-12);
    }
    eprintln!("servo instances: max error {worst:e} (tolerance 1e-7)");
}

#[test]
fn nested_subsystems_and_parameter_expressions() {
    // servo1_inertia nests servo1 and surface_inertia; with bandwidth a = 20 and an
    // inertia of wn = 60, zeta = 0.6, the path cmd -> surface position is
    // a/(s+a) * wn^2/(s^2 + 2 zeta wn s + wn^2). Checked at 20 frequencies, relative
    // 1e-12 (exact realizations).
    let lib = library_path();
    let m = util::load(&format!(
        r#"
        include = ["{}"]
        [params]
        w = 60.0
        [[input]]
        port = "in"
        kind = "FcsSignals"
        fields = {{ "values[0]" = "u" }}
        [[block]]
        name = "act"
        type = "servo1_inertia"
        inputs = {{ cmd = "u" }}
        params = {{ bandwidth_rad_s = 20.0, pos_max = 1.0, rate_max = 10.0, inertia_wn_rad_s = "w", inertia_zeta = "w / 100" }}
        "#,
        lib.display()
    ))
    .unwrap_or_else(|e| panic!("{e}"));
    let freqs = fcs::linear::logspace(0.1, 50.0, 20);
    let g = m
        .frequency_response("u", "act.pos", &Default::default(), &freqs)
        .unwrap();
    for (f, g) in freqs.iter().zip(g) {
        let s = nalgebra::Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
        let want = 20.0 / (s + 20.0) * 3600.0 / (s * s + 72.0 * s + 3600.0);
        assert!(((g - want) / want).norm() < 1e-12, "{f} Hz: {g} vs {want}");
    }
    assert!(m.slot("act/surface/rate").is_some());
}
