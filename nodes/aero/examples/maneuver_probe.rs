//! Prints the time history of an F-16 scenario run in-process (every `--every` s):
//! `cargo run --release -p aero --example maneuver_probe -- configs/scenarios/f16_loop.toml 0.5`.
//! A tool for shaping pilot-input schedules; the checks are in tests/maneuvers.rs.

use lockstep::{InProcess, Scenario, Sink};
use msgs::{Payload, RigidBodyState};
use std::path::PathBuf;

struct Keep {
    rigid: usize,
    states: Vec<RigidBodyState>,
    nz: Vec<f64>,
}

impl Sink for Keep {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        _: u64,
        stage: u8,
        p: &Payload,
    ) -> Result<(), String> {
        if node == self.rigid && stage == 1 {
            match (port, p) {
                (0, Payload::RigidBodyState(s)) => self.states.push(*s),
                (1, Payload::BodyAccelerations(a)) => self.nz.push(a.n_z),
                _ => {}
            }
        }
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = PathBuf::from(args.first().ok_or("give a scenario")?);
    if args.get(1).map(String::as_str) == Some("trim") {
        let (req, r) = aero::trim::trim_file(&path)?;
        print!("{}", r.report(&req));
        return Ok(());
    }
    let every: f64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(0.5);
    let s = Scenario::load(
        &path,
        &[rigid::DISCIPLINE, aero::DISCIPLINE, signals::DISCIPLINE],
    )?;
    let rigid = s
        .nodes
        .iter()
        .position(|n| n.config.name == "rigid")
        .ok_or("no rigid node")?;
    let mut k = Keep {
        rigid,
        states: Vec::new(),
        nz: Vec::new(),
    };
    let t0 = std::time::Instant::now();
    InProcess::new(&s)?.run(&mut k)?;
    eprintln!("{} steps in {:?}", s.last_step, t0.elapsed());
    let dt = s.run().dt_s;
    let n = (every / dt).round().max(1.0) as usize;
    let d = 180.0 / std::f64::consts::PI;
    println!(
        "   t      V    alpha   beta    phi   theta    psi      h       p       q       r     nz"
    );
    for (i, st) in k.states.iter().enumerate() {
        if i % n == 0 || i + 1 == k.states.len() {
            println!(
                "{:6.2} {:6.1} {:6.2} {:6.2} {:7.1} {:6.1} {:7.1} {:7.1} {:7.2} {:7.2} {:7.2} {:6.2}",
                i as f64 * dt, st.v_m_s, st.alpha_rad * d, st.beta_rad * d, st.phi_rad * d,
                st.theta_rad * d, st.psi_rad * d, st.h_m, st.p_rad_s * d, st.q_rad_s * d,
                st.r_rad_s * d, k.nz.get(i).copied().unwrap_or(f64::NAN)
            );
        }
    }
    // Extremes: pitch, and the nose's angle in the initial vertical plane, unwrapped.
    let (mut tmax, mut tmin, mut gam, mut last, mut gmax) =
        (f64::MIN, f64::MAX, 0.0f64, 0.0f64, f64::MIN);
    for st in &k.states {
        tmax = tmax.max(st.theta_rad);
        tmin = tmin.min(st.theta_rad);
        let c = rigid::dcm_body_from_ned(&st.body_from_ned);
        let g = (-c[0][2]).atan2(c[0][0]);
        let mut d = g - last;
        d -= (d / (2.0 * std::f64::consts::PI)).round() * 2.0 * std::f64::consts::PI;
        gam += d;
        gmax = gmax.max(gam);
        last = g;
    }
    // Roll rate averaged over each full turn of bank (unwrapped phi), after 2 s.
    let mut un = 0.0f64;
    let mut prev = k.states[0].phi_rad;
    let mut mark: Option<(f64, f64)> = None;
    for (i, st) in k.states.iter().enumerate() {
        let mut dp = st.phi_rad - prev;
        dp -= (dp / (2.0 * std::f64::consts::PI)).round() * 2.0 * std::f64::consts::PI;
        un += dp;
        prev = st.phi_rad;
        let t = i as f64 * dt;
        if t >= 2.0 {
            match mark {
                None => mark = Some((t, un)),
                Some((t0, u0)) if (un - u0).abs() >= 2.0 * std::f64::consts::PI => {
                    println!(
                        "roll {:.2}..{:.2} s: mean p {:.3} deg/s",
                        t0,
                        t,
                        (un - u0) / (t - t0) * d
                    );
                    mark = Some((t, un));
                }
                _ => {}
            }
        }
    }
    let hs: Vec<f64> = k.states.iter().map(|s| s.h_m).collect();
    println!(
        "theta max {:.4} min {:.4} deg; loop angle {:.2} deg (max {:.2}); h {:.1}..{:.1}",
        tmax * d,
        tmin * d,
        gam * d,
        gmax * d,
        hs.iter().cloned().fold(f64::MAX, f64::min),
        hs.iter().cloned().fold(f64::MIN, f64::max)
    );
    Ok(())
}
