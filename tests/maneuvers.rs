//! The paper's three F-16 maneuvers (configs/scenarios/f16_loop.toml,
//! f16_barrel_roll.toml, f16_skid_turn.toml) run distributed through the real binaries
//! (one process per node, zenoh on loopback); each recording is read back and checked
//! for the maneuver's defining property, and equals the in-process run's byte for byte.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{asesim_run, read_mcap, root, scratch, Recording};
use std::f64::consts::PI;
use std::path::Path;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(180);
const DEG: f64 = PI / 180.0;

/// One boundary sample of /rigid/state.
#[derive(Debug, Clone, Copy)]
struct S {
    t: f64,
    v: f64,
    beta: f64,
    phi: f64,
    theta: f64,
    psi: f64,
    pqr: [f64; 3],
    q: [f64; 4],
    qnorm: f64,
    h: f64,
}

fn states(rec: &Recording) -> Vec<S> {
    rec.messages["/rigid/state"]
        .iter()
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let f = |k: &str| v[k].as_f64().unwrap();
            let q = &v["body_from_ned"];
            S {
                t: m.log_time as f64 * 1e-9,
                v: f("v_m_s"),
                beta: f("beta_rad"),
                phi: f("phi_rad"),
                theta: f("theta_rad"),
                psi: f("psi_rad"),
                pqr: [f("p_rad_s"), f("q_rad_s"), f("r_rad_s")],
                q: [0, 1, 2, 3].map(|i| q[i].as_f64().unwrap()),
                qnorm: f("quaternion_norm"),
                h: f("h_m"),
            }
        })
        .collect()
}

/// Runs a scenario distributed and in-process; checks the two files are identical and
/// returns the distributed recording's rigid-body states.
fn run_both(name: &str) -> Vec<S> {
    let d = scratch(name);
    let scenario = root().join(format!("configs/scenarios/{name}.toml"));
    let run = |out: &Path, extra: &[&str]| {
        let r = asesim_run(&scenario, out, extra, TIMEOUT);
        assert!(
            r.status.success(),
            "asesim run {name} {extra:?} failed: {}\n{}",
            r.stdout,
            r.stderr
        );
        eprintln!("{name} {extra:?}: {:?} wall", r.wall);
    };
    let (dist, inproc) = (d.join("dist.mcap"), d.join("inproc.mcap"));
    run(&dist, &[]);
    run(&inproc, &["--in-process"]);
    // DESIGN: every evaluation happens at a stamped stage with the inputs of that stamp,
    // and the recorder writes in (step, stage, channel) order: the same bytes.
    assert!(
        std::fs::read(&dist).unwrap() == std::fs::read(&inproc).unwrap(),
        "{name}: the distributed and in-process recordings differ"
    );
    let rec = read_mcap(&dist);
    assert_eq!(rec.metadata["asesim.end"]["status"], "complete");
    states(&rec)
}

/// DCM (NED -> body) of a unit quaternion [w, x, y, z].
fn dcm_q(q: &[f64; 4]) -> [[f64; 3]; 3] {
    let (a, b, c, d) = (q[0], q[1], q[2], q[3]);
    [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c + a * d),
            2.0 * (b * d - a * c),
        ],
        [
            2.0 * (b * c - a * d),
            a * a - b * b + c * c - d * d,
            2.0 * (c * d + a * b),
        ],
        [
            2.0 * (b * d + a * c),
            2.0 * (c * d - a * b),
            a * a - b * b - c * c + d * d,
        ],
    ]
}

/// DCM (NED -> body) of 3-2-1 Euler angles (Stevens & Lewis Eq. 1.3-20).
fn dcm_euler(phi: f64, theta: f64, psi: f64) -> [[f64; 3]; 3] {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    [
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
        [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
    ]
}

fn wrap(a: f64) -> f64 {
    a - (a / (2.0 * PI)).round() * 2.0 * PI
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Checks common to every maneuver: the attitude quaternion is unit and the published
/// Euler angles describe the same attitude, including at the vertical.
fn check_attitude(name: &str, s: &[S]) {
    for x in s {
        // Renormalized at every step boundary: unit to rounding. Tolerance 1e-9 (the
        // issue's), far above the 1e-16 of one renormalization.
        assert!(
            (x.qnorm - 1.0).abs() < 1e-9,
            "{name}: quaternion norm {} at t = {}",
            x.qnorm,
            x.t
        );
        // The Euler angles are formed from the quaternion's DCM (atan2, asin of a
        // clamped element): their DCM must be the quaternion's. Tolerance 1e-10: the DCM
        // elements are O(1) in double precision; near the vertical asin loses digits as
        // eps / cos(theta) (2.5e-14 at 89.77 deg), still far below it.
        let (a, b) = (dcm_q(&x.q), dcm_euler(x.phi, x.theta, x.psi));
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (a[i][j] - b[i][j]).abs() < 1e-10,
                    "{name}: t = {}: DCM[{i}][{j}] of the quaternion {} vs of the Euler angles {}",
                    x.t,
                    a[i][j],
                    b[i][j]
                );
            }
        }
    }
}

/// The loop: +90 deg of pitch, over the top inverted, -90 deg, upright again, with the
/// nose's angle in the entry's vertical plane going through a full 360 deg. The
/// quaternion and theta move continuously (no step larger than the body rate allows);
/// phi and psi are continuous too except where 3-2-1 angles must turn over by 180 deg,
/// within 10 deg of the vertical, exactly twice.
#[test]
fn loop_passes_through_plus_and_minus_90_deg_of_pitch() {
    let s = run_both("f16_loop");
    check_attitude("f16_loop", &s);
    let dt = s[1].t - s[0].t;

    // The sequence of attitudes that makes a loop. Thresholds: the nose passes within
    // 1 deg of the vertical. A sample misses the exact vertical by at most q dt / 2
    // (0.3 rad/s x 0.01 s / 2 = 0.09 deg) and the engine's gyroscopic coupling yaws the
    // symmetric aircraft off the plane by a fraction of a degree.
    let find = |from: usize, what: &str, f: &dyn Fn(&S) -> bool| -> usize {
        from + s[from..]
            .iter()
            .position(f)
            .unwrap_or_else(|| panic!("f16_loop: never {what} after t = {}", s[from].t))
    };
    let up = find(0, "theta > 89 deg", &|x: &S| x.theta > 89.0 * DEG);
    let top = find(up, "inverted at the top", &|x: &S| {
        x.theta.abs() < 5.0 * DEG && x.phi.abs() > 175.0 * DEG
    });
    let down = find(top, "theta < -89 deg", &|x: &S| x.theta < -89.0 * DEG);
    let level = find(down, "upright and level", &|x: &S| {
        x.theta.abs() < 5.0 * DEG && x.phi.abs() < 5.0 * DEG
    });
    eprintln!(
        "loop: theta > 89 deg at {} s, inverted at {} s, < -89 deg at {} s, level at {} s",
        s[up].t, s[top].t, s[down].t, s[level].t
    );
    let tmax = s.iter().map(|x| x.theta).fold(f64::MIN, f64::max);
    let tmin = s.iter().map(|x| x.theta).fold(f64::MAX, f64::min);
    eprintln!("loop: theta from {} to {} deg", tmin / DEG, tmax / DEG);

    // The nose's angle in the vertical plane of the entry heading (north), unwrapped:
    // the body x axis in NED is the first row of the DCM.
    let mut gamma = 0.0f64;
    let mut last = 0.0f64;
    let mut gmax = f64::MIN;
    for x in &s {
        let c = dcm_q(&x.q);
        let g = (-c[0][2]).atan2(c[0][0]);
        gamma += wrap(g - last);
        last = g;
        gmax = gmax.max(gamma);
    }
    // 360 deg closes the loop; the 1 deg margin is the entry's own pitch (1.47 deg at
    // trim) that the loop angle starts from, less the exit's.
    assert!(
        gmax > 359.0 * DEG,
        "f16_loop: the nose turned through {} deg only",
        gmax / DEG
    );

    // Continuity, step to step. Over one step the attitude turns by at most
    // max |omega| dt (plus 5% for the change of |omega| within the step: |omega'| dt /
    // |omega| < 0.05 here), and |theta'| <= |omega|; away from the vertical
    // |phi'| <= |omega| (1 + |tan theta|), |psi'| <= |omega| / cos(theta) (Stevens &
    // Lewis Eq. 1.4-4). 1e-12 absolute: rounding while the aircraft is in trim.
    // Where the nose is within 10 deg of the vertical, 3-2-1 angles turn over: across
    // each such passage phi and psi change by 180 deg (the same attitude, written
    // (phi + 180, 180 - theta, psi + 180)), and a loop has exactly two.
    let mut passages = Vec::new();
    let mut entry: Option<&S> = None;
    for w in s.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let wmax = norm3(a.pqr).max(norm3(b.pqr));
        let bound = 1.05 * wmax * dt + 1e-12;
        let dot: f64 = (0..4).map(|i| a.q[i] * b.q[i]).sum::<f64>().abs().min(1.0);
        let angle = 2.0 * dot.acos();
        assert!(
            angle <= bound,
            "f16_loop: the attitude jumps by {angle} rad at t = {} (bound {bound})",
            b.t
        );
        assert!(
            (b.theta - a.theta).abs() <= bound,
            "f16_loop: theta jumps at t = {}",
            b.t
        );
        let th = a.theta.abs().max(b.theta.abs());
        if th < 80.0 * DEG {
            let (dphi, dpsi) = (wrap(b.phi - a.phi).abs(), wrap(b.psi - a.psi).abs());
            assert!(
                dphi <= bound * (1.0 + th.tan()),
                "f16_loop: phi jumps by {dphi} at t = {} (theta {})",
                b.t,
                th / DEG
            );
            assert!(
                dpsi <= bound / th.cos(),
                "f16_loop: psi jumps by {dpsi} at t = {}",
                b.t
            );
            if let Some(e) = entry.take() {
                passages.push((wrap(a.phi - e.phi), wrap(a.psi - e.psi), e.t, a.t));
            }
        } else if entry.is_none() {
            entry = Some(a);
        }
    }
    eprintln!("loop: vertical passages (dphi, dpsi, from, to): {passages:?}");
    assert_eq!(passages.len(), 2, "f16_loop: {passages:?}");
    for (dphi, dpsi, t0, _) in &passages {
        // 180 deg within 10 deg: the off-plane drift of phi and psi while |theta| > 80.
        assert!(
            (dphi.abs() - PI).abs() < 10.0 * DEG && (dpsi.abs() - PI).abs() < 10.0 * DEG,
            "f16_loop: across the vertical at {t0} s phi changed by {} deg, psi by {} deg",
            dphi / DEG,
            dpsi / DEG
        );
    }
}

/// The barrel roll: after the aileron is full (1.7 s) and a few roll-mode time
/// constants, the roll rate is steady: the mean roll rate of each complete turn of bank
/// from 2 s on (the issue: within 2%) is within 2% of the mean of all of them.
#[test]
fn barrel_roll_reaches_a_steady_roll_rate() {
    let s = run_both("f16_barrel_roll");
    check_attitude("f16_barrel_roll", &s);
    let mut unwrapped = 0.0f64;
    let mut rolls = Vec::new();
    let mut mark: Option<(f64, f64)> = None;
    for w in s.windows(2) {
        unwrapped += wrap(w[1].phi - w[0].phi);
        let t = w[1].t;
        if t < 2.0 - 1e-9 {
            continue;
        }
        match mark {
            None => mark = Some((t, unwrapped)),
            Some((t0, u0)) if (unwrapped - u0).abs() >= 2.0 * PI => {
                rolls.push((unwrapped - u0) / (t - t0));
                mark = Some((t, unwrapped));
            }
            _ => {}
        }
    }
    eprintln!(
        "barrel roll: mean roll rate of each turn {:?} deg/s",
        rolls.iter().map(|p| p / DEG).collect::<Vec<_>>()
    );
    assert!(rolls.len() >= 3, "only {} complete rolls", rolls.len());
    let mean = rolls.iter().sum::<f64>() / rolls.len() as f64;
    // A real roll rate, not a drift: over 200 deg/s (this input gives about 290).
    assert!(
        mean.abs() > 200.0 * DEG,
        "mean roll rate {} deg/s",
        mean / DEG
    );
    for (i, p) in rolls.iter().enumerate() {
        assert!(
            ((p - mean) / mean).abs() < 0.02,
            "roll {i}: {} deg/s vs the mean {} deg/s",
            p / DEG,
            mean / DEG
        );
    }
}

/// The skid turn: a level turn with the wings level, held by sideslip. Bands from the
/// FAA Private Pilot Airman Certification Standards (FAA-S-ACS-6, steep turns):
/// altitude within 100 ft (30.48 m) of the entry, bank within 5 deg of the specified
/// one (here 0). The turn itself: after the controls are set (3 s) and the transients
/// have decayed (5 s), the heading rate is the trim's 1 deg/s within 10% (the open-loop
/// aircraft keeps a small bank and phugoid that the trim does not have) and the
/// sideslip is the trim's (-0.0937 rad) within 5%.
#[test]
fn skid_turn_holds_altitude_with_the_wings_level() {
    let s = run_both("f16_skid_turn");
    check_attitude("f16_skid_turn", &s);
    let h0 = s[0].h;
    let mut dh: f64 = 0.0;
    let mut bank: f64 = 0.0;
    for x in &s {
        dh = dh.max((x.h - h0).abs());
        bank = bank.max(x.phi.abs());
    }
    eprintln!(
        "skid turn: altitude within {dh} m, bank within {} deg",
        bank / DEG
    );
    assert!(dh < 30.48, "altitude left the band by {dh} m");
    assert!(bank < 5.0 * DEG, "bank reached {} deg", bank / DEG);
    let a = s.iter().find(|x| x.t >= 5.0 - 1e-9).unwrap();
    let b = s.last().unwrap();
    let rate = wrap(b.psi - a.psi) / (b.t - a.t);
    eprintln!(
        "skid turn: heading rate {} deg/s, sideslip {} rad at the end, speed {} m/s",
        rate / DEG,
        b.beta,
        b.v
    );
    assert!(
        ((rate - 1.0 * DEG) / (1.0 * DEG)).abs() < 0.10,
        "heading rate {} deg/s",
        rate / DEG
    );
    for x in s.iter().filter(|x| x.t >= 5.0 - 1e-9) {
        assert!(
            ((x.beta - TRIM_BETA_RAD) / TRIM_BETA_RAD).abs() < 0.05,
            "sideslip {} rad at t = {}",
            x.beta,
            x.t
        );
    }
}

/// The sideslip of `asesim trim configs/trim/f16_skid_turn.toml`.
const TRIM_BETA_RAD: f64 = -0.09365748829675696;
