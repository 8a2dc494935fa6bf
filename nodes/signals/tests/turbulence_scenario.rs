//! The turbulence module in a run: every stage's message is the module's closed form at
//! the stage time (samples at the step, the straight line between them at the inner
//! stages, the slope as the rate), the same in two runs.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use lockstep::{InProcess, Scenario, Sink};
use msgs::{Gust, Payload, PayloadType};
use signals::turbulence::{Turbulence, TurbulenceSpec};

#[derive(Default)]
struct Keep(Vec<(u64, u8, Payload)>);

impl Sink for Keep {
    fn message(
        &mut self,
        _: usize,
        _: usize,
        step: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        self.0.push((step, stage, p.clone()));
        Ok(())
    }
}

const SCENARIO: &str = r#"
[run]
name = "turbulence_only"
dt_s = 0.01
t_end_s = 3.0
[record]
stages = true
[[node]]
name = "turbulence"
discipline = "inputs"
module = "turbulence"
[node.params]
model = "von_karman"
intensity = "light"
seed = 5
altitude_m = 200.0
airspeed_m_s = 120.0
wingspan_m = 10.0
axes = "ned"
start_s = 0.5
"#;

#[test]
fn every_stage_is_the_closed_form() {
    let dir = std::env::temp_dir().join(format!("asesim_turb_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("turbulence_only.toml");
    std::fs::write(&path, SCENARIO).unwrap();
    let s = Scenario::load(&path, &[signals::DISCIPLINE]).unwrap();
    let mut a = Keep::default();
    InProcess::new(&s).unwrap().run(&mut a).unwrap();
    let mut b = Keep::default();
    InProcess::new(&s).unwrap().run(&mut b).unwrap();
    assert_eq!(a.0.len(), 300 * 4 + 1);
    assert_eq!(a.0, b.0);
    let params = s.nodes[0].config.params.clone();
    let t = Turbulence::new(TurbulenceSpec::from_params(&params).unwrap());
    let frac = [0.0, 0.5, 0.5, 1.0];
    for (step, stage, p) in &a.0 {
        let g = Gust::from_payload(p).unwrap();
        let t_s = (*step as f64 + frac[usize::from(*stage) - 1]) * 0.01;
        let want = t.message(t_s, 0.01, *stage);
        for k in 0..3 {
            let tol = 1e-12 * want.wind_ned_m_s[k].abs().max(1e-3);
            assert!(
                (g.wind_ned_m_s[k] - want.wind_ned_m_s[k]).abs() <= tol,
                "{step}/{stage}: {g:?} vs {want:?}"
            );
        }
        if t_s < 0.5 - 1e-9 {
            assert_eq!(*g, Gust::default(), "zero before start_s = 0.5 s");
        }
        assert_eq!(g.wind_body_m_s, [0.0; 3]);
    }
    // Stage 1 of a step is a sample; stage 4 of that step is the next sample (the same
    // value as stage 1 of the next step, to round-off), and its rate is the slope.
    let get = |step: u64, stage: u8| {
        *Gust::from_payload(&a.0.iter().find(|m| m.0 == step && m.1 == stage).unwrap().2).unwrap()
    };
    let (g1, g4, n1) = (get(100, 1), get(100, 4), get(101, 1));
    for k in 0..3 {
        assert!((g4.wind_ned_m_s[k] - n1.wind_ned_m_s[k]).abs() <= 1e-9);
        let slope = (n1.wind_ned_m_s[k] - g1.wind_ned_m_s[k]) / 0.01;
        for stage in 1..=4 {
            let r = get(100, stage).wind_rate_ned_m_s2[k];
            assert!(
                (r - slope).abs() <= 1e-6 * slope.abs().max(1.0),
                "stage {stage}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
