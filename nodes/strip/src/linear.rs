//! The linear aeroelastic system of a modal structure with strip aerodynamics, as a
//! state-space matrix, its eigenvalues, and the flutter and divergence speeds found on
//! them. It uses the same strip formulas ([`crate::theory`]) as the lockstep module, so
//! it is the eigenvalue reference for a time-domain run of the same model.
//!
//! Structure: `M q'' + D q' + K q = G`, with `G = sum over strips (phi_h L + phi_theta M)`
//! (generalized forces, Eq. 26 of the paper). States `x = [q, q', z]` with two Jones lag
//! states per strip (none for the steady and quasi-steady models). The apparent-mass
//! part of the loads is moved to the mass side, as the elastic node does.

use crate::theodorsen::harmonic_loads;
use crate::theory::{lag_rates, loads, AeroModel, Motion, Section};
use crate::TipStore;
use nalgebra::{Complex, DMatrix, DVector};

/// The structure in generalized coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    pub mass: DMatrix<f64>,
    pub damping: DMatrix<f64>,
    pub stiffness: DMatrix<f64>,
}

impl Structure {
    /// Normal modes: diagonal `M = diag(m_i)`, `K = diag(m_i w_i^2)`,
    /// `D = diag(2 zeta_i m_i w_i)` (Eq. 24 of the paper).
    pub fn modal(generalized_mass_kg: &[f64], omega_rad_s: &[f64], damping_ratio: &[f64]) -> Self {
        let n = generalized_mass_kg.len();
        let m = &generalized_mass_kg;
        Self {
            mass: DMatrix::from_fn(n, n, |i, j| if i == j { m[i] } else { 0.0 }),
            stiffness: DMatrix::from_fn(n, n, |i, j| {
                if i == j {
                    m[i] * omega_rad_s[i].powi(2)
                } else {
                    0.0
                }
            }),
            damping: DMatrix::from_fn(n, n, |i, j| {
                if i == j {
                    2.0 * damping_ratio.get(i).copied().unwrap_or(0.0) * m[i] * omega_rad_s[i]
                } else {
                    0.0
                }
            }),
        }
    }
}

/// One strip: its section and its motion per unit generalized coordinate.
#[derive(Debug, Clone, PartialEq)]
pub struct StripShape {
    pub section: Section,
    /// Plunge (up) at the reference axis per unit q_k, m.
    pub plunge: Vec<f64>,
    /// Twist (nose up) per unit q_k, rad.
    pub twist: Vec<f64>,
}

/// Why a linear analysis failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    #[error("strip {strip}: {what} has {got} entries, the structure has {n} coordinates")]
    Shape {
        strip: usize,
        what: &'static str,
        got: usize,
        n: usize,
    },
    #[error("the structure's matrices are not square of one size")]
    Matrices,
    #[error("the mass matrix with apparent mass is singular")]
    SingularMass,
    #[error("the eigenvalues did not converge at U = {0} m/s")]
    Eigen(f64),
}

/// A structure with strips in a flow of density `rho_kg_m3`.
#[derive(Debug, Clone, PartialEq)]
pub struct System {
    pub structure: Structure,
    pub strips: Vec<StripShape>,
    pub model: AeroModel,
    pub rho_kg_m3: f64,
    /// Stores' own normal forces (quasi-steady) on their strips.
    pub stores: Vec<TipStore>,
}

/// A flutter (or divergence) point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    pub speed_m_s: f64,
    /// Im(s) of the eigenvalue that crosses, rad/s (0 for divergence).
    pub omega_rad_s: f64,
}

impl System {
    /// The system of a modal structure (normal modes of generalized mass m_i, frequency
    /// w_i, damping ratio zeta_i) and strips, with the shapes at the strips per strip
    /// and per mode (`plunge[strip][mode]`, m; `twist[strip][mode]`, rad): the model
    /// that the elastic node and the strip module integrate in time.
    #[allow(clippy::too_many_arguments)]
    pub fn from_modal(
        generalized_mass_kg: &[f64],
        omega_rad_s: &[f64],
        damping_ratio: &[f64],
        plunge: &[Vec<f64>],
        twist: &[Vec<f64>],
        sections: &[Section],
        model: AeroModel,
        rho_kg_m3: f64,
    ) -> Self {
        Self {
            structure: Structure::modal(generalized_mass_kg, omega_rad_s, damping_ratio),
            strips: sections
                .iter()
                .enumerate()
                .map(|(k, s)| StripShape {
                    section: *s,
                    plunge: plunge.get(k).cloned().unwrap_or_default(),
                    twist: twist.get(k).cloned().unwrap_or_default(),
                })
                .collect(),
            model,
            rho_kg_m3,
            stores: Vec::new(),
        }
    }

    /// The system with a store's normal force added on its strip.
    pub fn with_store(mut self, store: TipStore) -> Self {
        self.stores.push(store);
        self
    }

    fn n(&self) -> usize {
        self.structure.mass.nrows()
    }

    fn check(&self) -> Result<(), LinearError> {
        let n = self.n();
        let s = &self.structure;
        for m in [&s.mass, &s.damping, &s.stiffness] {
            if m.nrows() != n || m.ncols() != n {
                return Err(LinearError::Matrices);
            }
        }
        for (i, st) in self.strips.iter().enumerate() {
            for (what, v) in [("plunge", &st.plunge), ("twist", &st.twist)] {
                if v.len() != n {
                    return Err(LinearError::Shape {
                        strip: i,
                        what,
                        got: v.len(),
                        n,
                    });
                }
            }
        }
        Ok(())
    }

    /// The number of states: 2n + lag states.
    pub fn states(&self) -> usize {
        2 * self.n() + self.model.lag_states() * self.strips.len()
    }

    /// The state matrix `A` of `x' = A x` at airspeed `u_m_s`, x = [q, q', z].
    pub fn state_matrix(&self, u_m_s: f64) -> Result<DMatrix<f64>, LinearError> {
        self.check()?;
        let n = self.n();
        let nl = self.model.lag_states();
        let ns = self.states();
        // Mass with apparent mass moved to the left-hand side.
        let mut meff = self.structure.mass.clone();
        for st in &self.strips {
            let l = loads(
                self.model,
                &st.section,
                self.rho_kg_m3,
                u_m_s,
                &Motion::default(),
                &[0.0; 2],
            );
            for i in 0..n {
                for j in 0..n {
                    meff[(i, j)] -= st.plunge[i]
                        * (l.lift_per_h_accel_kg * st.plunge[j]
                            + l.lift_per_theta_accel_kg_m * st.twist[j])
                        + st.twist[i]
                            * (l.moment_per_h_accel_kg_m * st.plunge[j]
                                + l.moment_per_theta_accel_kg_m2 * st.twist[j]);
                }
            }
        }
        let minv = meff.try_inverse().ok_or(LinearError::SingularMass)?;
        let mut a = DMatrix::zeros(ns, ns);
        for i in 0..n {
            a[(i, n + i)] = 1.0;
        }
        // Column by column: the response of the (linear) loads and lag rates to a unit
        // state.
        for c in 0..ns {
            let mut x = DVector::zeros(ns);
            x[c] = 1.0;
            let mut g = DVector::zeros(n);
            for (k, st) in self.strips.iter().enumerate() {
                let mut m = Motion::default();
                for i in 0..n {
                    m.h_m += st.plunge[i] * x[i];
                    m.h_rate_m_s += st.plunge[i] * x[n + i];
                    m.theta_rad += st.twist[i] * x[i];
                    m.theta_rate_rad_s += st.twist[i] * x[n + i];
                }
                let z: Vec<f64> = (0..nl).map(|j| x[2 * n + nl * k + j]).collect();
                let l = loads(self.model, &st.section, self.rho_kg_m3, u_m_s, &m, &z);
                let (mut lift, mut moment) = (l.lift_n, l.moment_n_m);
                for store in self.stores.iter().filter(|s| s.strip == k) {
                    let (nf, nm) = store.loads(self.rho_kg_m3, u_m_s, &m);
                    lift += nf;
                    moment += nm;
                }
                for i in 0..n {
                    g[i] += st.plunge[i] * lift + st.twist[i] * moment;
                }
                if nl > 0 {
                    let mut dz = [0.0; 2];
                    lag_rates(self.model, &st.section, u_m_s, &m, &z, &mut dz);
                    for j in 0..nl {
                        a[(2 * n + nl * k + j, c)] = dz[j];
                    }
                }
            }
            let s = &self.structure;
            let q = x.rows(0, n);
            let qd = x.rows(n, n);
            let rhs = g - &s.stiffness * q - &s.damping * qd;
            let acc = &minv * rhs;
            for i in 0..n {
                a[(n + i, c)] = acc[i];
            }
        }
        Ok(a)
    }

    /// The state matrix with the lag states of strips that share a lag pole combined
    /// into a minimal set: the lag terms of a group enter as `B (s + lambda)^-1 C` with
    /// `B C = A_sz A_zs` of rank at most n, factored by SVD. The eigenvalues are those of
    /// [`System::state_matrix`] less the unobservable copies of the lag poles (which
    /// would otherwise repeat once per strip, a multiplicity the QR iteration does not
    /// resolve).
    pub fn reduced_state_matrix(&self, u_m_s: f64) -> Result<DMatrix<f64>, LinearError> {
        let a = self.state_matrix(u_m_s)?;
        let ns = 2 * self.n();
        let nz = a.nrows() - ns;
        if nz == 0 {
            return Ok(a);
        }
        // Group lag states by their (diagonal) pole.
        let mut groups: Vec<(f64, Vec<usize>)> = Vec::new();
        for k in ns..a.nrows() {
            let lam = a[(k, k)];
            match groups.iter_mut().find(|g| g.0 == lam) {
                Some(g) => g.1.push(k),
                None => groups.push((lam, vec![k])),
            }
        }
        let mut blocks = Vec::new();
        for (lam, idx) in &groups {
            let mut p = DMatrix::zeros(ns, ns);
            for &k in idx {
                for i in 0..ns {
                    for j in 0..ns {
                        p[(i, j)] += a[(i, k)] * a[(k, j)];
                    }
                }
            }
            let svd = p.svd(true, true);
            let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
                return Err(LinearError::Eigen(u_m_s));
            };
            let smax = svd.singular_values.max();
            let r: Vec<usize> = (0..ns)
                .filter(|&i| svd.singular_values[i] > 1e-13 * smax && smax > 0.0)
                .collect();
            blocks.push((*lam, r.len(), u, vt, svd.singular_values.clone(), r));
        }
        let nr: usize = blocks.iter().map(|b| b.1).sum();
        let mut out = DMatrix::zeros(ns + nr, ns + nr);
        out.view_mut((0, 0), (ns, ns))
            .copy_from(&a.view((0, 0), (ns, ns)));
        let mut off = ns;
        for (lam, _, u, vt, sv, r) in &blocks {
            for (c, &i) in r.iter().enumerate() {
                for row in 0..ns {
                    out[(row, off + c)] = u[(row, i)] * sv[i];
                    out[(off + c, row)] = vt[(i, row)];
                }
                out[(off + c, off + c)] = *lam;
            }
            off += r.len();
        }
        Ok(out)
    }

    /// The eigenvalues at `u_m_s` (of the [`System::reduced_state_matrix`]), sorted by
    /// increasing imaginary part.
    pub fn eigenvalues(&self, u_m_s: f64) -> Result<Vec<Complex<f64>>, LinearError> {
        let mut a = self.reduced_state_matrix(u_m_s)?;
        // Structural (about omega^2) and kinematic (1) entries differ by orders of
        // magnitude; the QR iteration converges only on the balanced matrix.
        balance(&mut a);
        let schur = nalgebra::linalg::Schur::try_new(a, f64::EPSILON, 100_000)
            .ok_or(LinearError::Eigen(u_m_s))?;
        let mut e: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
        e.sort_by(|x, y| x.im.total_cmp(&y.im).then(x.re.total_cmp(&y.re)));
        Ok(e)
    }

    /// The oscillatory eigenvalues (Im > 0) at `u_m_s`, by increasing frequency.
    pub fn oscillatory(&self, u_m_s: f64) -> Result<Vec<Complex<f64>>, LinearError> {
        let e = self.eigenvalues(u_m_s)?;
        let scale = e.iter().map(|s| s.norm()).fold(0.0, f64::max);
        Ok(e.into_iter().filter(|s| s.im > 1e-9 * scale).collect())
    }

    /// The least-damped oscillatory eigenvalue: (largest Re(s)/|s|, its Im(s)).
    fn worst(&self, u_m_s: f64) -> Result<(f64, f64), LinearError> {
        let e = self.oscillatory(u_m_s)?;
        Ok(e.iter()
            .map(|s| (s.re / s.norm(), s.im))
            .fold(
                (f64::NEG_INFINITY, 0.0),
                |a, b| if b.0 > a.0 { b } else { a },
            ))
    }

    /// The lowest speed in `(u_lo, u_hi]` at which an oscillatory eigenvalue reaches
    /// Re(s) > 0: scanned in `n_scan` steps, then bisected to a relative 1e-12.
    /// Undamped steady-flow systems sit at Re(s) = 0 up to flutter: a margin of 1e-10
    /// of |s| separates rounding from instability.
    pub fn flutter(
        &self,
        u_lo: f64,
        u_hi: f64,
        n_scan: usize,
    ) -> Result<Option<Crossing>, LinearError> {
        let unstable = |u: f64| -> Result<bool, LinearError> { Ok(self.worst(u)?.0 > 1e-10) };
        let Some((mut lo, mut hi)) = bracket(u_lo, u_hi, n_scan, &unstable)? else {
            return Ok(None);
        };
        while hi - lo > 1e-12 * hi {
            let mid = 0.5 * (lo + hi);
            if unstable(mid)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(Some(Crossing {
            speed_m_s: hi,
            omega_rad_s: self.worst(hi)?.1,
        }))
    }

    /// The lowest speed in `(u_lo, u_hi]` at which a real eigenvalue crosses zero
    /// (static divergence: the determinant of A changes sign there).
    pub fn divergence(
        &self,
        u_lo: f64,
        u_hi: f64,
        n_scan: usize,
    ) -> Result<Option<Crossing>, LinearError> {
        let s0 = det_sign(self.state_matrix(u_lo)?);
        let flipped =
            |u: f64| -> Result<bool, LinearError> { Ok(det_sign(self.state_matrix(u)?) != s0) };
        let Some((mut lo, mut hi)) = bracket(u_lo, u_hi, n_scan, &flipped)? else {
            return Ok(None);
        };
        while hi - lo > 1e-12 * hi {
            let mid = 0.5 * (lo + hi);
            if flipped(mid)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(Some(Crossing {
            speed_m_s: hi,
            omega_rad_s: 0.0,
        }))
    }
}

impl System {
    /// The flutter matrix `-w^2 M + i w D + K - Q(U, w)` for harmonic motion at `omega`,
    /// with the exact Theodorsen function on every strip (whatever [`System::model`]).
    pub fn flutter_matrix(
        &self,
        u_m_s: f64,
        omega_rad_s: f64,
    ) -> Result<DMatrix<Complex<f64>>, LinearError> {
        self.check()?;
        let n = self.n();
        let s = &self.structure;
        let w = omega_rad_s;
        let mut f = DMatrix::from_fn(n, n, |i, j| {
            Complex::new(
                s.stiffness[(i, j)] - w * w * s.mass[(i, j)],
                w * s.damping[(i, j)],
            )
        });
        for (k, st) in self.strips.iter().enumerate() {
            for j in 0..n {
                let (mut l, mut m) = harmonic_loads(
                    &st.section,
                    self.rho_kg_m3,
                    u_m_s,
                    w,
                    Complex::new(st.plunge[j], 0.0),
                    Complex::new(st.twist[j], 0.0),
                );
                for store in self.stores.iter().filter(|s| s.strip == k) {
                    // N = 1/2 rho S CN_alpha (U^2 theta - U i w h), quasi-steady.
                    if u_m_s > 0.0 {
                        let q = 0.5
                            * self.rho_kg_m3
                            * store.reference_area_m2
                            * store.normal_force_slope_per_rad;
                        let nf = Complex::new(
                            q * u_m_s * u_m_s * st.twist[j],
                            -q * u_m_s * w * st.plunge[j],
                        );
                        l += nf;
                        m += nf * store.arm_ahead_m;
                    }
                }
                for i in 0..n {
                    f[(i, j)] -= l * st.plunge[i] + m * st.twist[i];
                }
            }
        }
        Ok(f)
    }

    /// The flutter point with exact Theodorsen aerodynamics: Newton on det = 0 in real
    /// (U, omega), from `guess` (e.g. the Jones-model [`System::flutter`] point, within
    /// a few per cent of it).
    pub fn flutter_theodorsen(&self, guess: Crossing) -> Result<Crossing, LinearError> {
        let det = |u: f64, w: f64| -> Result<Complex<f64>, LinearError> {
            Ok(self.flutter_matrix(u, w)?.determinant())
        };
        let (mut u, mut w) = (guess.speed_m_s, guess.omega_rad_s);
        for _ in 0..60 {
            let f0 = det(u, w)?;
            let (du, dw) = (1e-7 * u, 1e-7 * w);
            let fu = (det(u + du, w)? - f0) / du;
            let fw = (det(u, w + dw)? - f0) / dw;
            // Solve [Re fu, Re fw; Im fu, Im fw] [x; y] = -[Re f0; Im f0].
            let d = fu.re * fw.im - fw.re * fu.im;
            if d == 0.0 || !d.is_finite() {
                return Err(LinearError::Eigen(u));
            }
            let x = -(f0.re * fw.im - fw.re * f0.im) / d;
            let y = -(fu.re * f0.im - f0.re * fu.im) / d;
            u += x;
            w += y;
            if !(u > 0.0 && w > 0.0) {
                return Err(LinearError::Eigen(u));
            }
            if x.abs() < 1e-12 * u && y.abs() < 1e-12 * w {
                return Ok(Crossing {
                    speed_m_s: u,
                    omega_rad_s: w,
                });
            }
        }
        Err(LinearError::Eigen(u))
    }
}

/// Balances `a` by a diagonal similarity of powers of 2, so that each row and column
/// have comparable norms (Parlett & Reinsch, Numer. Math. 13, 1969; the eigenvalues are
/// unchanged, and exactly so, since the scaling is by powers of the radix).
pub fn balance(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    loop {
        let mut done = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / 2.0;
            while c < g {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while c > g {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
        if done {
            return;
        }
    }
}

/// The sign of a determinant, from the LU factors (the product itself over- or
/// underflows for hundreds of states).
fn det_sign(a: DMatrix<f64>) -> f64 {
    let lu = a.lu();
    let mut sign = lu.p().determinant::<f64>();
    for d in lu.u().diagonal().iter() {
        if *d == 0.0 {
            return 0.0;
        }
        if *d < 0.0 {
            sign = -sign;
        }
    }
    sign
}

/// The first scan interval (lo, hi] where `pred` turns true.
fn bracket(
    u_lo: f64,
    u_hi: f64,
    n: usize,
    pred: &dyn Fn(f64) -> Result<bool, LinearError>,
) -> Result<Option<(f64, f64)>, LinearError> {
    let n = n.max(1);
    let mut prev = u_lo;
    for i in 1..=n {
        let u = u_lo + (u_hi - u_lo) * i as f64 / n as f64;
        if pred(u)? {
            return Ok(Some((prev, u)));
        }
        prev = u;
    }
    Ok(None)
}
