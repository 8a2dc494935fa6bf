//! The F-16 flown closed-loop through its flight-control system (configs/scenarios/
//! f16_closed_loop_{roll,loop,skid}.toml): pilot -> fcs -> aero/engine, the rigid body's
//! state, load factors and air data back into the FCS sensors. Each scenario runs
//! DISTRIBUTED through the real binaries (one process per node, zenoh on loopback) under
//! a timeout, and the recording is checked against numbers from outside the run: the
//! trim of the nonlinear model (aero::trim), its roll derivatives, and the linear model
//! of the control law (fcs::FcsModule::linear_model).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch, Recording};
use std::f64::consts::PI;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(120);
const DEG: f64 = PI / 180.0;
const FT: f64 = 0.3048;

/// The wings-level trim the three scenarios start from (the request of
/// configs/trim/f16_maneuver_entry.toml).
const ENTRY_TRIM: &str = r#"
aircraft = "../aircraft/f16"
atmosphere = "us76"
gravity = { model = "inverse_square" }
cg_m = [-1.0351008, 0.0, 0.0]
airspeed_m_s = 200.0
altitude_m = 3000.0
[flight]
kind = "level"
"#;

/// The skid turn the pilot of f16_closed_loop_skid.toml flies to (the request of
/// configs/trim/f16_skid_turn.toml).
const SKID_TRIM: &str = r#"
aircraft = "../aircraft/f16"
atmosphere = "us76"
gravity = { model = "inverse_square" }
cg_m = [-1.0351008, 0.0, 0.0]
airspeed_m_s = 200.0
altitude_m = 3000.0
[flight]
kind = "skid_turn"
turn_rate_rad_s = 0.017453292519943295
"#;

/// One step-boundary sample of the run.
#[derive(Debug, Clone, Copy, Default)]
struct S {
    t: f64,
    p: f64,
    r: f64,
    alpha: f64,
    beta: f64,
    phi: f64,
    theta: f64,
    psi: f64,
    h: f64,
    nz: f64,
    /// Rudder position from the FCS, deg.
    dr_deg: f64,
}

fn json(m: &asesim_tests::Msg) -> serde_json::Value {
    serde_json::from_slice(&m.data).unwrap()
}

/// The samples of a recording: /rigid/state, /rigid/accel and /fcs/signals side by side
/// (one message per step boundary on each, `stages = false`).
fn samples(rec: &Recording) -> Vec<S> {
    let st = &rec.messages["/rigid/state"];
    let ac = &rec.messages["/rigid/accel"];
    let sg = &rec.messages["/fcs/signals"];
    assert_eq!(st.len(), ac.len());
    assert_eq!(st.len(), sg.len());
    st.iter()
        .zip(ac)
        .zip(sg)
        .map(|((s, a), g)| {
            assert_eq!(s.log_time, a.log_time);
            let (s, a, g) = (json(s), json(a), json(g));
            let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
            let names = g["names"].as_array().unwrap();
            let i = names
                .iter()
                .position(|n| n.as_str().unwrap().starts_with("yaw.dr "))
                .or_else(|| names.iter().position(|n| n.as_str().unwrap() == "yaw.dr"))
                .expect("yaw.dr among the FCS signals");
            S {
                t: 0.0,
                p: f(&s, "p_rad_s"),
                r: f(&s, "r_rad_s"),
                alpha: f(&s, "alpha_rad"),
                beta: f(&s, "beta_rad"),
                phi: f(&s, "phi_rad"),
                theta: f(&s, "theta_rad"),
                psi: f(&s, "psi_rad"),
                h: f(&s, "h_m"),
                nz: f(&a, "n_z"),
                dr_deg: g["values"][i].as_f64().unwrap(),
            }
        })
        .zip(st)
        .map(|(mut x, m)| {
            x.t = m.log_time as f64 * 1e-9;
            x
        })
        .collect()
}

/// Runs a scenario distributed (the default of `asesim run`) and returns its samples;
/// `t_end_s` cuts it short (a copy in the scratch folder, its files named absolutely),
/// to keep the wall time of CI to a few seconds.
fn run(name: &str, t_end_s: Option<f64>) -> Vec<S> {
    let d = scratch(name);
    let mut scenario = root().join(format!("configs/scenarios/{name}.toml"));
    if let Some(t) = t_end_s {
        let text = std::fs::read_to_string(&scenario).unwrap();
        let aircraft = root().join("configs/aircraft");
        let mut doc: toml::Table = toml::from_str(&text).unwrap();
        doc.get_mut("run")
            .and_then(|r| r.as_table_mut())
            .unwrap()
            .insert("t_end_s".into(), toml::Value::Float(t));
        let text = toml::to_string(&doc)
            .unwrap()
            .replace("\"../aircraft/", &format!("\"{}/", aircraft.display()));
        scenario = d.join(format!("{name}.toml"));
        std::fs::write(&scenario, text).unwrap();
    }
    let out = d.join("dist.mcap");
    let r = asesim_run(&scenario, &out, &[], TIMEOUT);
    assert!(
        r.status.success(),
        "asesim run {name} failed: {}\n{}",
        r.stdout,
        r.stderr
    );
    eprintln!("{name}: {:?} wall (distributed)", r.wall);
    let rec = read_mcap(&out);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    samples(&rec)
}

fn trim(text: &str) -> (aero::trim::TrimResult, aero::Aircraft) {
    let req: aero::trim::TrimRequest = toml::from_str(text).unwrap();
    let base = root().join("configs/trim");
    let r = aero::trim::trim_request(&req, &base, "closed_loop test").unwrap();
    let mut ac = aero::Aircraft::load_dir(
        &base.join(&req.aircraft),
        aero::ModelOptions {
            atmosphere: req.atmosphere,
            gravity: req.gravity,
        },
    )
    .unwrap();
    if let Some(cg) = req.cg_m {
        ac.set_cg(cg);
    }
    (r, ac)
}

/// Derivatives of the roll acceleration p' of the nonlinear model at a trim, by central
/// differences of Stevens & Lewis's 13-state form (its p' includes the I_xz coupling):
/// L_p (1/s), L_da (1/s^2 per rad of aileron), and the terms the one-degree-of-freedom
/// roll mode leaves out: L_beta (1/s^2 per rad), L_r (1/s), L_dr (1/s^2 per rad).
#[derive(Debug, Clone, Copy)]
struct RollDerivatives {
    lp: f64,
    lda: f64,
    lbeta: f64,
    lr: f64,
    ldr: f64,
}

fn roll_derivatives(r: &aero::trim::TrimResult, ac: &aero::Aircraft) -> RollDerivatives {
    let s = &r.state;
    let x = [
        s.v_m_s / FT,
        s.alpha_rad,
        s.beta_rad,
        s.phi_rad,
        s.theta_rad,
        s.psi_rad,
        s.p_rad_s,
        s.q_rad_s,
        s.r_rad_s,
        0.0,
        0.0,
        s.h_m / FT,
        r.power_pct,
    ];
    let c = &r.controls;
    let u = [
        c.throttle,
        c.elevator_rad.to_degrees(),
        c.aileron_rad.to_degrees(),
        c.rudder_rad.to_degrees(),
    ];
    let pdot = |x: &[f64; 13], u: &[f64; 4]| ac.stevens_xdot(x, u).unwrap()[6];
    // Steps 1e-4 rad (rad/s) and 1e-3 deg: inside one cell of the piecewise-linear tables.
    let dx = |i: usize, h: f64| {
        let (mut a, mut b) = (x, x);
        a[i] += h;
        b[i] -= h;
        (pdot(&a, &u) - pdot(&b, &u)) / (2.0 * h)
    };
    let du = |i: usize, h: f64| {
        let (mut a, mut b) = (u, u);
        a[i] += h;
        b[i] -= h;
        (pdot(&x, &a) - pdot(&x, &b)) / (2.0 * h) / DEG
    };
    RollDerivatives {
        lp: dx(6, 1e-4),
        lda: du(2, 1e-3),
        lbeta: dx(2, 1e-4),
        lr: dx(8, 1e-4),
        ldr: du(3, 1e-3),
    }
}

/// The roll-rate step response of the linear closed loop: the law's linear model from
/// (p_cmd, p) to the aileron (prefilter, rate gyro, K_p at this qbar, flaperon
/// actuators, mixing) around the one-degree-of-freedom roll mode
/// p' = L_p p + L_da da. Returns p(t) at `times` (s after the step) for a command
/// `pc` (rad/s), integrated by RK4 at 0.1 ms (error ~ (h/tau)^4, negligible).
fn roll_step_linear(
    d: &RollDerivatives,
    law: &fcs::LinearModel,
    pc: f64,
    times: &[f64],
) -> Vec<f64> {
    let ss = &law.ss;
    let n = ss.states();
    let f = |x: &[f64]| -> Vec<f64> {
        let p = x[0];
        let xl = &x[1..];
        let da = ss.d[(0, 0)] * pc
            + ss.d[(0, 1)] * p
            + (0..n).map(|j| ss.c[(0, j)] * xl[j]).sum::<f64>();
        let mut dx = vec![d.lp * p + d.lda * da];
        dx.extend((0..n).map(|i| {
            ss.b[(i, 0)] * pc + ss.b[(i, 1)] * p + (0..n).map(|j| ss.a[(i, j)] * xl[j]).sum::<f64>()
        }));
        dx
    };
    let h = 1e-4;
    let mut x = vec![0.0; n + 1];
    let mut t = 0.0;
    let mut out = Vec::new();
    for &tt in times {
        while t < tt - 1e-9 {
            let k1 = f(&x);
            let x2: Vec<f64> = x.iter().zip(&k1).map(|(a, k)| a + 0.5 * h * k).collect();
            let k2 = f(&x2);
            let x3: Vec<f64> = x.iter().zip(&k2).map(|(a, k)| a + 0.5 * h * k).collect();
            let k3 = f(&x3);
            let x4: Vec<f64> = x.iter().zip(&k3).map(|(a, k)| a + h * k).collect();
            let k4 = f(&x4);
            for (i, xi) in x.iter_mut().enumerate() {
                *xi += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            t += h;
        }
        out.push(x[0]);
    }
    out
}

/// Time (linearly interpolated between samples) at which `y` first reaches `level`.
fn crossing(t: &[f64], y: &[f64], level: f64) -> f64 {
    for k in 1..y.len() {
        if y[k - 1] < level && y[k] >= level {
            return t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]);
        }
    }
    panic!("never reaches {level}");
}

fn wrap(a: f64) -> f64 {
    a - (a / (2.0 * PI)).round() * 2.0 * PI
}

/// Roll-rate command barrel roll: the roll rate settles where the linear model of the
/// law around the aircraft's roll mode puts it (the proportional law's steady-state
/// ratio K/(1+K) of the command, about 0.64), with its rise time.
#[test]
fn roll_rate_step_settles_as_the_linear_model_of_the_law_predicts() {
    let s = run("f16_closed_loop_roll", None);
    let (tr, ac) = trim(ENTRY_TRIM);
    // The scenario starts at this trim (its numbers are copied from it): 1e-9 rad.
    assert!((s[0].alpha - tr.state.alpha_rad).abs() < 1e-9);
    let d = roll_derivatives(&tr, &ac);
    let law = fcs::FcsModule::load(
        &root().join("configs/aircraft/f16/fcs/f16_fcs_closed_loop.toml"),
        &Default::default(),
    )
    .unwrap();
    let air = ac.options.atmosphere.at(tr.state.h_m);
    let qbar = 0.5 * air.density_kg_m3 * tr.state.v_m_s.powi(2);
    let op = [("qbar".to_string(), qbar)].into_iter().collect();
    let lin = law.linear_model(&["p_cmd", "p"], &["da_rad"], &op).unwrap();
    let (t_step, pc) = (0.5, 90.0 * DEG);
    let after: Vec<&S> = s.iter().filter(|x| x.t >= t_step - 1e-9).collect();
    let tau: Vec<f64> = after.iter().map(|x| x.t - t_step).collect();
    let p_run: Vec<f64> = after.iter().map(|x| x.p).collect();
    let p_lin = roll_step_linear(&d, &lin, pc, &tau);

    // The law's DC gain from the roll-rate error to the aileron is K_p (rad per rad/s;
    // 0.12 at qbar < 400 psf, roll.toml R7), so the 1-DOF steady state is
    // p/pc = K/(1 + K), K = L_da K_p / L_p.
    let k = d.lda * 0.12 / d.lp;
    let ratio = k / (1.0 + k);
    let p_end_lin = *p_lin.last().unwrap();
    eprintln!(
        "roll: L_p {:.4} 1/s, L_da {:.3} 1/s^2, L_beta {:.3}, L_r {:.4}, L_dr {:.3}; K = {k:.4}, p/pc = {ratio:.4}; linear p(4.5 s) = {:.3} deg/s",
        d.lp,
        d.lda,
        d.lbeta,
        d.lr,
        d.ldr,
        p_end_lin / DEG
    );
    // The linear model's end value is its DC gain: 1e-6 relative (8 roll-mode time
    // constants of ~0.1 s have passed).
    assert!((p_end_lin / pc - ratio).abs() < 1e-6 * ratio);

    // Settled part (1 s after the step to the end): the run against the linear model,
    // corrected quasi-statically for the rolling moments the 1-DOF model leaves out
    // (sideslip, yaw rate and the yaw damper's rudder, read from the run):
    // dp = (L_beta beta + L_r r + L_dr dr) / -(L_p + L_da K_p). Tolerance 2 % of the
    // settled rate: the derivatives are taken at the trim alpha (1.47 deg) while alpha
    // moves by up to 1.5 deg as the CAS holds n_z through the roll; L_p and L_da change
    // by about that much across it in the Stevens & Lewis tables.
    let stiff = -(d.lp + d.lda * 0.12);
    let mut worst: f64 = 0.0;
    let mut worst_1dof: f64 = 0.0;
    for (i, x) in after.iter().enumerate() {
        if tau[i] < 1.0 {
            continue;
        }
        let dp = (d.lbeta * x.beta + d.lr * x.r + d.ldr * x.dr_deg * DEG) / stiff;
        worst = worst.max((x.p - (p_lin[i] + dp)).abs());
        worst_1dof = worst_1dof.max((x.p - p_lin[i]).abs());
    }
    eprintln!(
        "roll: settled rate vs linear model + coupling: worst {:.3} deg/s ({:.2} %); vs the 1-DOF model alone: {:.3} deg/s",
        worst / DEG,
        100.0 * worst / p_end_lin,
        worst_1dof / DEG
    );
    assert!(
        worst < 0.02 * p_end_lin,
        "settled roll rate differs from the linear prediction by {} deg/s",
        worst / DEG
    );

    // Rise time 10 % -> 90 %, each response against its own settled value (the run's:
    // its mean over the last second). The coupling moments above lift the run's level
    // by dp while the sideslip builds up behind the roll, which moves its 90 % crossing
    // by up to 0.9 dp over the slope of the response there: tolerance that (from the
    // linear model's slope at its 90 % crossing) plus 5 ms for the 10 ms sampling.
    let tl: Vec<f64> = tau.clone();
    let last_s: Vec<f64> = after
        .iter()
        .filter(|x| x.t > after.last().unwrap().t - 1.0)
        .map(|x| x.p)
        .collect();
    let p_end_run = last_s.iter().sum::<f64>() / last_s.len() as f64;
    let rise = |y: &[f64], fin: f64| crossing(&tl, y, 0.9 * fin) - crossing(&tl, y, 0.1 * fin);
    let rise_lin = rise(&p_lin, p_end_lin);
    let rise_run = rise(&p_run, p_end_run);
    let t90 = crossing(&tl, &p_lin, 0.9 * p_end_lin);
    let k90 = tl.iter().position(|&t| t > t90).unwrap();
    let slope = (p_lin[k90] - p_lin[k90 - 1]) / (tl[k90] - tl[k90 - 1]);
    let tol = 0.9 * (p_end_run - p_end_lin).abs() / slope + 0.005;
    eprintln!(
        "roll: rise time 10-90 %: run {rise_run:.4} s (settled {:.3} deg/s), linear model {rise_lin:.4} s; tolerance {tol:.4} s",
        p_end_run / DEG
    );
    assert!(
        (rise_run - rise_lin).abs() < tol,
        "rise time {rise_run} s vs {rise_lin} s"
    );
    // A barrel roll: past inverted, more than 200 deg of bank by the end (the linear
    // model's rate integrates to about 245 deg over the 4.5 s).
    let mut bank = 0.0;
    for w in s.windows(2) {
        bank += wrap(w[1].phi - w[0].phi);
    }
    eprintln!("roll: {:.1} deg of bank", bank / DEG);
    assert!(bank > 200.0 * DEG);
}

/// Load-factor command loop: the CAS brings the accelerometer to the commanded 1 + 3 g
/// and the aircraft pulls up through the vertical (the first 11 s of the 22 s loop).
#[test]
fn load_factor_command_pulls_up_at_the_commanded_g() {
    let s = run("f16_closed_loop_loop", Some(11.0));
    // Pull-up (0.5 s to the vertical): the peak load factor. The CAS's integrator drives
    // its error to zero, n_z - 1 = g_cmd - 0.334 q_wo (pitch.toml; the alpha limiter is
    // off below 15 deg - 0.7 K_q q_wo), where the q washout s/(s+1) of a pitch rate
    // ramping at q' reads q' x 1 s. In the pull q' is 0.2-0.4 deg/s^2, so n_z settles
    // 0.07-0.13 g short of the command, plus the integrator's lag behind the ramp:
    // tolerance 0.2 g (5 %).
    let up = s
        .iter()
        .position(|x| x.theta > 85.0 * DEG)
        .expect("the loop never passes 85 deg of pitch");
    let nz_peak = s[..up].iter().map(|x| x.nz).fold(f64::MIN, f64::max);
    eprintln!(
        "loop: n_z peak {nz_peak:.4} g before 85 deg of pitch at {:.2} s (commanded 4 g)",
        s[up].t
    );
    assert!((nz_peak - 4.0).abs() < 0.2, "peak n_z {nz_peak} g vs 4 g");
    // No departure: alpha below the limiter's region (25 deg), the wings level (p below
    // 1 deg/s: the symmetric pull excites no roll beyond the engine's gyroscopic
    // coupling).
    let amax = s.iter().map(|x| x.alpha).fold(f64::MIN, f64::max);
    let pmax = s.iter().map(|x| x.p.abs()).fold(0.0, f64::max);
    eprintln!(
        "loop: alpha max {:.2} deg, |p| max {:.4} deg/s",
        amax / DEG,
        pmax / DEG
    );
    assert!(amax < 25.0 * DEG);
    assert!(pmax < 1.0 * DEG);
}

/// Rudder-pedal skid turn: the pedal and roll stick of the skid-turn trim (through the
/// law) hold its sideslip, the wings level and the altitude.
#[test]
fn rudder_pedal_skid_turn_holds_sideslip_and_altitude() {
    let s = run("f16_closed_loop_skid", None);
    let (tr, _) = trim(SKID_TRIM);
    let beta_trim = tr.state.beta_rad;
    let settled: Vec<&S> = s.iter().filter(|x| x.t >= 5.0).collect();
    let h0 = s[0].h;
    // Sideslip: the trim's within 0.3 deg from 2 s after the inputs stop moving (the
    // Dutch roll, damped by the yaw damper, has decayed by then; the remaining
    // difference comes from the FCS holding n_z = 1 where the trim has n_z = cos of its
    // small bank and the engine's state lagging its throttle).
    let db = settled
        .iter()
        .map(|x| (x.beta - beta_trim).abs())
        .fold(0.0, f64::max);
    // Altitude: within 15 m of the entry (the CAS holds n_z = 1 g; the phugoid and the
    // 0.2 % n_z difference give a few metres over 10 s).
    let dh = s.iter().map(|x| (x.h - h0).abs()).fold(0.0, f64::max);
    // Wings level: bank within 3 deg (the proportional roll law leaves a rate error
    // that the pilot's fixed stick does not trim out exactly).
    let dphi = s.iter().map(|x| x.phi.abs()).fold(0.0, f64::max);
    let last = s.last().unwrap();
    let first = settled[0];
    let turn = wrap(last.psi - first.psi) / (last.t - first.t);
    eprintln!(
        "skid: beta trim {:.4} deg, run within {:.4} deg; altitude within {dh:.2} m; bank within {:.3} deg; heading rate {:.4} deg/s",
        beta_trim / DEG,
        db / DEG,
        dphi / DEG,
        turn / DEG
    );
    assert!(db < 0.3 * DEG, "sideslip off the trim by {} deg", db / DEG);
    assert!(dh < 15.0, "altitude off by {dh} m");
    assert!(dphi < 3.0 * DEG, "bank {} deg", dphi / DEG);
    // The turn: the trim's 1 deg/s within 15 % (the sideslip's side force turns the
    // flight path; the heading rate is still converging on it, the flight path lagging
    // the sideslip by its side-force time constant mV/(qbar S C_Y_beta) of several s).
    assert!(
        (turn / DEG - 1.0).abs() < 0.15,
        "heading rate {} deg/s",
        turn / DEG
    );
}
