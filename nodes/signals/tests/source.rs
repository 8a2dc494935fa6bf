//! The source modules: base plus the sum of the channels, unit conversion at load,
//! sampling at stage or step times.
// Tests fail by panicking; the lints against panics are for code that reads config.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use lockstep::{Ctx, Inputs, Module, STAGE_FRACTION};
use msgs::{Gust, Payload, PayloadType, PilotCommands};
use signals::{Source, SourceKind};
use std::f64::consts::{PI, TAU};

fn source(kind: SourceKind, text: &str) -> Source {
    let t: toml::Table = toml::from_str(text).unwrap();
    Source::from_params(kind, &t).unwrap_or_else(|e| panic!("{e}"))
}

fn ctx(step: u64, stage: u8, t0: f64, dt: f64) -> Ctx {
    Ctx {
        step,
        stage,
        t_s: lockstep::scenario::stage_time(t0, dt, step, STAGE_FRACTION[usize::from(stage - 1)]),
        dt_s: dt,
    }
}

fn out<T: PayloadType + Clone>(s: &Source, c: &Ctx) -> T {
    let p: Payload = s.output(0, c, &[], &[], &Inputs::new(&[], &[])).unwrap();
    T::from_payload(&p).unwrap().clone()
}

#[test]
fn shapes_on_one_field_add_to_the_base() {
    // Definition: field = base + sum of its channels. Step of 2 at 1 s plus a sine of
    // 0.5 at 1 Hz from 0 s plus base 1: at t = 1.1 s, 1 + 2 + 0.5 sin(2 pi 1.1).
    // Tolerance 1e-12 (one sine and two additions).
    let s = source(
        SourceKind::Pilot,
        r#"
        base = { nz_cmd_g = 1.0 }
        [[channel]]
        field = "nz_cmd_g"
        shape = "step"
        start_s = 1.0
        amplitude = 2.0
        [[channel]]
        field = "nz_cmd_g"
        shape = "sine"
        amplitude = 0.5
        frequency_hz = 1.0
        [[channel]]
        field = "roll_rate_cmd_deg_s"
        shape = "step"
        amplitude = 90.0
        offset = -10.0
        "#,
    );
    let c = ctx(11, 1, 0.0, 0.1);
    let p: PilotCommands = out(&s, &c);
    assert!(
        (p.nz_cmd_g - (3.0 + 0.5 * (TAU * c.t_s).sin())).abs() < 1e-12,
        "{p:?}"
    );
    // Degrees converted at load: (90 - 10) deg/s = 4 pi / 9 rad/s.
    assert!(
        (p.roll_rate_cmd_rad_s - 80.0 * PI / 180.0).abs() < 1e-15,
        "{p:?}"
    );
    assert_eq!((p.pedal_rad, p.throttle), (0.0, 0.0));
}

#[test]
fn gust_fields_map_to_ned_axes() {
    let s = source(
        SourceKind::Gust,
        r#"
        base = { wind_north_m_s = -3.0 }
        [[channel]]
        field = "wind_east_m_s"
        shape = "step"
        amplitude = 4.0
        [[channel]]
        field = "wind_down_m_s"
        shape = "one_minus_cosine"
        amplitude = 6.0
        duration_s = 2.0
        "#,
    );
    let g: Gust = out(&s, &ctx(100, 1, 0.0, 0.01));
    assert!((g.wind_ned_m_s[2] - 6.0).abs() < 1e-12);
    assert_eq!(&g.wind_ned_m_s[..2], &[-3.0, 4.0]);
}

#[test]
fn step_sampling_holds_the_step_start_value_through_the_stages() {
    // sampling = "step": every stage of step k sees the value at t_k. An edge at
    // t_{k+1} = 0.3 s (step 3 at dt 0.1) is seen by stage 4 of step 2 with stage sampling,
    // not with step sampling. The random sample (hold 0.05 s = half a step) is the one
    // of t_k at all four stages.
    let text = |sampling: &str| {
        format!(
            r#"
            sampling = "{sampling}"
            [[channel]]
            field = "wind_east_m_s"
            shape = "step"
            start_s = 0.3
            amplitude = 1.0
            [[channel]]
            field = "wind_down_m_s"
            shape = "random"
            amplitude = 1.0
            seed = 5
            hold_s = 0.05
            "#
        )
    };
    let held = source(SourceKind::Gust, &text("step"));
    let staged = source(SourceKind::Gust, &text("stage"));
    let (t0, dt) = (0.0, 0.1);
    let stage4_staged: Gust = out(&staged, &ctx(2, 4, t0, dt));
    assert_eq!(stage4_staged.wind_ned_m_s[1], 1.0);
    for k in 0..20u64 {
        let first: Gust = out(&held, &ctx(k, 1, t0, dt));
        assert_eq!(first.wind_ned_m_s[2], signals::random::uniform(5, 2 * k));
        for stage in 2..=4 {
            let g: Gust = out(&held, &ctx(k, stage, t0, dt));
            assert_eq!(g, first, "step {k} stage {stage}");
        }
    }
}

#[test]
fn bad_sampling_is_named() {
    let t: toml::Table = toml::from_str("sampling = \"minor\"").unwrap();
    let e = Source::from_params(SourceKind::Surfaces, &t).unwrap_err();
    assert_eq!(
        e.to_string(),
        "params.sampling: unknown sampling 'minor' (known: stage, step)"
    );
}
