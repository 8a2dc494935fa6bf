//! A loop broken at a named signal (one numeric field of one node's input, see
//! [`lockstep::linear::Cut`]) and its open-loop frequency response there: gain and
//! phase crossovers, gain and phase margins, and the closed-loop eigenvalues beside them.
//!
//! With the wire cut, the coupled model is linearized about the operating point (the
//! injected input held at the value the closed loop has there) into
//!
//! ```text
//! x' = A x + B u      u: the cut field of the downstream input (injected)
//! y  = C x + D u      y: the same field of the upstream output
//! ```
//!
//! and closing the wire again is `u = y`. The open-loop transfer function is stated in
//! the negative-feedback convention of the control textbooks:
//!
//! ```text
//! L(s) = -(C (sI - A)^-1 B + D),   closed loop: 1 + L(s) = 0 (return difference 1 + L)
//! ```
//!
//! so that a loop whose controller subtracts the measurement has a positive low-frequency
//! `L`, the gain margin is `1/|L|` at a phase crossover (phase of L = -180 deg + k 360 deg),
//! and the phase margin is `180 deg + phase(L)` at a gain crossover (`|L| = 1`). These
//! give closed-loop stability in the usual way when the open loop is stable (the
//! open-loop poles are reported; with unstable ones read the Nyquist criterion).
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let s = lockstep::Scenario::load("scenario.toml".as_ref(), &[fcs::DISCIPLINE])?;
//! let sys = lockstep::linear::System::new(&s)?;
//! let cut = sys.cut("body.controls:aileron_rad")?;
//! let ol = stability::openloop::open_loop(&sys, 0.0, &cut, &Default::default())?;
//! print!("{}", ol.table());
//! println!("GM {:?} dB, PM {:?} deg", ol.gain_margin_db(), ol.phase_margin_deg());
//! # Ok(()) }
//! ```

use crate::linearize::{eigen, jacobian_of, Eigen};
use crate::StabilityError;
use lockstep::linear::{Cut, System};
use nalgebra::{Complex, DMatrix, DVector};
use std::f64::consts::PI;
use std::fmt::Write as _;

/// A logarithmic frequency grid, Hz.
#[derive(Debug, Clone, PartialEq)]
pub struct FreqGrid {
    pub f0_hz: f64,
    pub f1_hz: f64,
    /// Points of the printed table (crossovers are searched on a finer grid).
    pub n: usize,
}

impl Default for FreqGrid {
    fn default() -> Self {
        Self {
            f0_hz: 0.01,
            f1_hz: 100.0,
            n: 41,
        }
    }
}

impl FreqGrid {
    /// `n` frequencies, log-spaced from f0 to f1.
    pub fn frequencies(&self) -> Vec<f64> {
        log_space(self.f0_hz, self.f1_hz, self.n)
    }

    fn check(&self) -> Result<(), StabilityError> {
        if !(self.f0_hz > 0.0 && self.f1_hz > self.f0_hz && self.f1_hz.is_finite()) {
            return Err(StabilityError::Linear(format!(
                "frequency range {} .. {} Hz: expected 0 < f0 < f1",
                self.f0_hz, self.f1_hz
            )));
        }
        if self.n < 2 {
            return Err(StabilityError::Linear(
                "the frequency grid needs at least 2 points".into(),
            ));
        }
        Ok(())
    }
}

fn log_space(f0: f64, f1: f64, n: usize) -> Vec<f64> {
    let (a, b) = (f0.ln(), f1.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1).max(1) as f64).exp())
        .collect()
}

/// One frequency of the open-loop response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreqPoint {
    pub freq_hz: f64,
    /// L(j 2 pi f).
    pub l: Complex<f64>,
    /// |L|.
    pub mag: f64,
    /// 20 log10 |L|.
    pub mag_db: f64,
    /// Phase of L, deg, unwrapped along the frequency axis from the grid's start.
    pub phase_deg: f64,
}

/// A crossover: where |L| = 1 (gain crossover) or the phase of L is -180 deg + k 360 deg
/// (phase crossover).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    pub freq_hz: f64,
    pub mag: f64,
    /// Unwrapped phase, deg.
    pub phase_deg: f64,
    /// At a phase crossover the gain margin, dB (`-20 log10 |L|`); at a gain crossover
    /// the phase margin, deg (`180 + phase`, wrapped into (-180, 180]).
    pub margin: f64,
}

/// The loop broken at one signal: linear model, response, crossovers and margins.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    /// The cut, `node.input:field`.
    pub signal: String,
    /// The upstream output, `node/port`.
    pub from: String,
    pub t_s: f64,
    pub state_names: Vec<String>,
    /// The operating value of the cut field (the closed loop's, held while cut).
    pub u0: f64,
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    /// The row `C`, as a column.
    pub c: DVector<f64>,
    pub d: f64,
    /// Largest Jacobian column error estimate (relative).
    pub column_error: f64,
    /// Eigenvalues of A: the open loop's poles.
    pub open_poles: Vec<Eigen>,
    /// Eigenvalues of A + B (1 - D)^-1 C: the loop closed again (u = y).
    pub closed_poles: Vec<Eigen>,
    /// The response on the grid.
    pub response: Vec<FreqPoint>,
    pub gain_crossovers: Vec<Crossing>,
    pub phase_crossovers: Vec<Crossing>,
    /// The grid the crossovers were searched over.
    pub grid: FreqGrid,
}

/// Linearizes `sys` at its initial state at `t_s` with the loop broken at `cut`, and
/// evaluates the open-loop response over `grid`.
pub fn open_loop(
    sys: &System,
    t_s: f64,
    cut: &Cut,
    grid: &FreqGrid,
) -> Result<OpenLoop, StabilityError> {
    grid.check()?;
    let x0 = sys.initial_state();
    let n = x0.len();
    // The operating point: the wire's value with the loop closed.
    let (_, u0) = sys.derivatives_cut(t_s, &x0, cut, None)?;
    let mut z0 = x0.clone();
    z0.push(u0);
    let f = |z: &[f64]| -> Result<Vec<f64>, StabilityError> {
        let (mut dx, y) = sys.derivatives_cut(t_s, &z[..n], cut, Some(z[n]))?;
        dx.push(y);
        Ok(dx)
    };
    let (j, _, errs) = jacobian_of(&z0, n + 1, &f)?;
    let a = j.view((0, 0), (n, n)).into_owned();
    let b = DVector::from_fn(n, |i, _| j[(i, n)]);
    let c = DVector::from_fn(n, |i, _| j[(n, i)]);
    let d = j[(n, n)];
    if (1.0 - d).abs() < 1e-12 {
        return Err(StabilityError::Linear(format!(
            "{}: D = {d}: the loop closed at this signal is algebraic (1 - D = 0)",
            cut.signal
        )));
    }
    let closed = &a + &b * c.transpose() / (1.0 - d);
    let open_poles = eigen(&a)?;
    let closed_poles = eigen(&closed)?;
    let state_names = sys.state_names();
    let from = sys
        .wires()
        .into_iter()
        .find(|(w, _, _)| cut.signal.starts_with(&format!("{w}:")))
        .map(|(_, f, _)| f)
        .unwrap_or_default();
    let mut ol = OpenLoop {
        signal: cut.signal.clone(),
        from,
        t_s,
        state_names,
        u0,
        a,
        b,
        c,
        d,
        column_error: errs.iter().copied().fold(0.0, f64::max),
        open_poles,
        closed_poles,
        response: Vec::new(),
        gain_crossovers: Vec::new(),
        phase_crossovers: Vec::new(),
        grid: grid.clone(),
    };
    ol.response = ol.response_over(&grid.frequencies())?;
    ol.find_crossings()?;
    Ok(ol)
}

impl OpenLoop {
    /// L(j 2 pi f) = -(C (j 2 pi f I - A)^-1 B + D).
    pub fn at(&self, freq_hz: f64) -> Result<Complex<f64>, StabilityError> {
        let n = self.a.nrows();
        if n == 0 {
            return Ok(Complex::new(-self.d, 0.0));
        }
        let s = Complex::new(0.0, 2.0 * PI * freq_hz);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let a = Complex::new(-self.a[(i, j)], 0.0);
            if i == j {
                a + s
            } else {
                a
            }
        });
        let b = DVector::from_fn(n, |i, _| Complex::new(self.b[i], 0.0));
        let x = m.lu().solve(&b).ok_or_else(|| {
            StabilityError::Linear(format!(
                "jwI - A is singular at {freq_hz} Hz (an open-loop pole on the imaginary axis)"
            ))
        })?;
        let g: Complex<f64> = (0..n).map(|i| x[i] * self.c[i]).sum::<Complex<f64>>() + self.d;
        Ok(-g)
    }

    /// The response at `freqs` (increasing), the phase unwrapped along them.
    pub fn response_over(&self, freqs: &[f64]) -> Result<Vec<FreqPoint>, StabilityError> {
        let mut out: Vec<FreqPoint> = Vec::with_capacity(freqs.len());
        for &f in freqs {
            let l = self.at(f)?;
            let phase_deg = match out.last() {
                Some(p) => p.phase_deg + (l / p.l).arg().to_degrees(),
                None => l.arg().to_degrees(),
            };
            out.push(FreqPoint {
                freq_hz: f,
                l,
                mag: l.norm(),
                mag_db: 20.0 * l.norm().log10(),
                phase_deg,
            });
        }
        Ok(out)
    }

    fn find_crossings(&mut self) -> Result<(), StabilityError> {
        // A grid fine enough that the phase moves by well under 180 deg between points
        // (400 per decade), so that unwrapping and bracketing are unambiguous.
        let decades = (self.grid.f1_hz / self.grid.f0_hz).log10();
        let n = ((decades * 400.0).ceil() as usize).max(self.grid.n).max(2);
        let fine = self.response_over(&log_space(self.grid.f0_hz, self.grid.f1_hz, n))?;
        let mut gains = Vec::new();
        let mut phases = Vec::new();
        for w in fine.windows(2) {
            let (p, q) = (w[0], w[1]);
            if (p.mag - 1.0) * (q.mag - 1.0) <= 0.0 && p.mag != q.mag && q.mag != 1.0 {
                let f = self.refine(p, q, &|r: &FreqPoint| r.mag.ln())?;
                let r = self.point_from(p, f)?;
                gains.push(Crossing {
                    freq_hz: f,
                    mag: r.mag,
                    phase_deg: r.phase_deg,
                    margin: wrap180(180.0 + r.phase_deg),
                });
            }
            // Every -180 + k 360 the phase passes between p and q.
            let (lo, hi) = (p.phase_deg.min(q.phase_deg), p.phase_deg.max(q.phase_deg));
            let k0 = ((lo + 180.0) / 360.0).ceil() as i64;
            let k1 = ((hi + 180.0) / 360.0).floor() as i64;
            for k in k0..=k1 {
                let target = -180.0 + 360.0 * k as f64;
                if target == q.phase_deg && q.phase_deg != p.phase_deg {
                    continue; // found from the next interval, once
                }
                let f = self.refine(p, q, &|r: &FreqPoint| r.phase_deg - target)?;
                let r = self.point_from(p, f)?;
                phases.push(Crossing {
                    freq_hz: f,
                    mag: r.mag,
                    phase_deg: r.phase_deg,
                    margin: -20.0 * r.mag.log10(),
                });
            }
        }
        self.gain_crossovers = gains;
        self.phase_crossovers = phases;
        Ok(())
    }

    /// The response at `f`, its phase unwrapped from the nearby point `p`.
    fn point_from(&self, p: FreqPoint, f: f64) -> Result<FreqPoint, StabilityError> {
        let l = self.at(f)?;
        Ok(FreqPoint {
            freq_hz: f,
            l,
            mag: l.norm(),
            mag_db: 20.0 * l.norm().log10(),
            phase_deg: p.phase_deg + (l / p.l).arg().to_degrees(),
        })
    }

    /// Bisection in log frequency for the zero of `g` between grid points `p`, `q`, to
    /// round-off.
    fn refine(
        &self,
        p: FreqPoint,
        q: FreqPoint,
        g: &dyn Fn(&FreqPoint) -> f64,
    ) -> Result<f64, StabilityError> {
        let (mut a, mut b) = (p.freq_hz.ln(), q.freq_hz.ln());
        let ga = g(&p);
        if ga == 0.0 {
            return Ok(p.freq_hz);
        }
        for _ in 0..80 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            let gm = g(&self.point_from(p, m.exp())?);
            if gm == 0.0 {
                return Ok(m.exp());
            }
            if (gm > 0.0) == (ga > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        Ok((0.5 * (a + b)).exp())
    }

    /// The gain margin, dB: of the phase crossovers, the one closest to 0 dB.
    pub fn gain_margin_db(&self) -> Option<f64> {
        self.gain_margin().map(|c| c.margin)
    }

    /// The phase crossover that sets the gain margin.
    pub fn gain_margin(&self) -> Option<&Crossing> {
        self.phase_crossovers
            .iter()
            .min_by(|a, b| a.margin.abs().total_cmp(&b.margin.abs()))
    }

    /// The phase margin, deg: of the gain crossovers, the one closest to 0.
    pub fn phase_margin_deg(&self) -> Option<f64> {
        self.phase_margin().map(|c| c.margin)
    }

    /// The gain crossover that sets the phase margin.
    pub fn phase_margin(&self) -> Option<&Crossing> {
        self.gain_crossovers
            .iter()
            .min_by(|a, b| a.margin.abs().total_cmp(&b.margin.abs()))
    }

    /// Open-loop poles with Re > 0 (counting each conjugate pair twice).
    pub fn unstable_open_poles(&self) -> usize {
        self.open_poles
            .iter()
            .filter(|e| e.re > 0.0)
            .map(|e| if e.im > 0.0 { 2 } else { 1 })
            .sum()
    }

    /// The least damped closed-loop pole (oscillatory if there is one).
    pub fn closed_least_damped(&self) -> Option<&Eigen> {
        let osc = self
            .closed_poles
            .iter()
            .filter(|e| e.is_oscillatory())
            .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio));
        osc.or_else(|| {
            self.closed_poles
                .iter()
                .max_by(|a, b| a.re.total_cmp(&b.re))
        })
    }

    /// What `asesim linearize --break` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "loop broken at {} (fed by {}), t = {} s, operating value {}",
            self.signal, self.from, self.t_s, self.u0
        );
        let _ = writeln!(
            s,
            "L(s) = -(C (sI - A)^-1 B + D): negative-feedback convention, return difference 1 + L(s); \
             u = the injected {}, y = the same field of {}; closed loop u = y",
            self.signal, self.from
        );
        let _ = writeln!(
            s,
            "{} states, D = {:e}; Jacobian column error estimate at most {:.1e} (relative)",
            self.state_names.len(),
            self.d,
            self.column_error
        );
        let _ = writeln!(
            s,
            "open-loop poles in the right half-plane: {}{}",
            self.unstable_open_poles(),
            if self.unstable_open_poles() > 0 {
                " (margins alone do not give closed-loop stability: read the Nyquist plot)"
            } else {
                ""
            }
        );
        for c in &self.gain_crossovers {
            let _ = writeln!(
                s,
                "gain crossover  (|L| = 1):        f = {:.6} Hz, phase {:.3} deg, phase margin {:.3} deg",
                c.freq_hz, c.phase_deg, c.margin
            );
        }
        if self.gain_crossovers.is_empty() {
            let _ = writeln!(
                s,
                "gain crossover: none in {} .. {} Hz",
                self.grid.f0_hz, self.grid.f1_hz
            );
        }
        for c in &self.phase_crossovers {
            let _ = writeln!(
                s,
                "phase crossover (phase = {:.0} deg): f = {:.6} Hz, |L| = {:.6}, gain margin {:.3} dB (factor {:.6})",
                c.phase_deg,
                c.freq_hz,
                c.mag,
                c.margin,
                1.0 / c.mag
            );
        }
        if self.phase_crossovers.is_empty() {
            let _ = writeln!(
                s,
                "phase crossover: none in {} .. {} Hz",
                self.grid.f0_hz, self.grid.f1_hz
            );
        }
        let g = self
            .gain_margin_db()
            .map_or("none".into(), |g| format!("{g:.3} dB"));
        let p = self
            .phase_margin_deg()
            .map_or("none".into(), |p| format!("{p:.3} deg"));
        let _ = writeln!(s, "gain margin {g}, phase margin {p}");
        if let Some(e) = self.closed_least_damped() {
            let _ = writeln!(
                s,
                "closed loop (u = y): least damped pole {:.6} {:+.6}j 1/s, f_n {:.6} Hz, zeta {:.6} ({})",
                e.re,
                e.im,
                e.freq_hz,
                e.damping_ratio,
                if e.re > 0.0 {
                    "unstable"
                } else if e.re < 0.0 {
                    "stable"
                } else {
                    "neutral"
                }
            );
        }
        let _ = writeln!(
            s,
            "{:>12} {:>14} {:>12} {:>12}",
            "f [Hz]", "|L|", "|L| [dB]", "phase [deg]"
        );
        for p in &self.response {
            let _ = writeln!(
                s,
                "{:>12.6} {:>14.6e} {:>12.4} {:>12.4}",
                p.freq_hz, p.mag, p.mag_db, p.phase_deg
            );
        }
        s
    }

    /// The response as CSV: freq_hz, re, im, mag, mag_db, phase_deg.
    pub fn csv(&self) -> String {
        let mut s = String::from("freq_hz,re,im,mag,mag_db,phase_deg\n");
        for p in &self.response {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                p.freq_hz, p.l.re, p.l.im, p.mag, p.mag_db, p.phase_deg
            );
        }
        s
    }
}

/// `x` wrapped into (-180, 180].
fn wrap180(x: f64) -> f64 {
    let mut y = (x + 180.0).rem_euclid(360.0) - 180.0;
    if y == -180.0 {
        y = 180.0;
    }
    y
}
