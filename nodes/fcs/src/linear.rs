//! Linear state-space forms of blocks, the realization of transfer functions, and
//! frequency responses.
//!
//! A transfer function `num(s)/den(s)` (coefficients in descending powers of `s`) is
//! realized in **controllable canonical form**: with `den` normalised to a monic
//! `s^n + a_{n-1} s^{n-1} + ... + a_0` and `num` padded to degree `n` as
//! `b_n s^n + ... + b_0`,
//!
//! ```text
//! x_i' = x_{i+1}                       (i = 1..n-1)
//! x_n' = -a_0 x_1 - ... - a_{n-1} x_n + u
//! y    = (b_0 - b_n a_0) x_1 + ... + (b_{n-1} - b_n a_{n-1}) x_n + b_n u
//! ```
//!
//! so `D = b_n` (zero when strictly proper). The same form in `z` realizes a discrete
//! transfer function.

use nalgebra::{Complex, DMatrix};

/// `x' = A x + B u`, `y = C x + D u` (or the discrete `x[k+1] = A x[k] + B u[k]`).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
}

impl StateSpace {
    /// A static gain matrix (no states): `y = D u`.
    pub fn gain(d: DMatrix<f64>) -> Self {
        let (p, m) = d.shape();
        Self {
            a: DMatrix::zeros(0, 0),
            b: DMatrix::zeros(0, m),
            c: DMatrix::zeros(p, 0),
            d,
        }
    }

    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The transfer matrix at complex frequency `s`: `C (sI - A)^-1 B + D`.
    /// `None` when `s` is a pole.
    pub fn eval(&self, s: Complex<f64>) -> Option<DMatrix<Complex<f64>>> {
        let n = self.states();
        let cd = self.d.map(|v| Complex::new(v, 0.0));
        if n == 0 {
            return Some(cd);
        }
        let mut m = self.a.map(|v| Complex::new(-v, 0.0));
        for i in 0..n {
            m[(i, i)] += s;
        }
        let b = self.b.map(|v| Complex::new(v, 0.0));
        let x = m.lu().solve(&b)?;
        let c = self.c.map(|v| Complex::new(v, 0.0));
        Some(c * x + cd)
    }
}

/// Strips leading zeros (descending powers), keeping at least one coefficient.
pub fn trim(p: &[f64]) -> Vec<f64> {
    let first = p
        .iter()
        .position(|&c| c != 0.0)
        .unwrap_or(p.len().saturating_sub(1));
    p[first.min(p.len().saturating_sub(1))..].to_vec()
}

/// The polynomial (descending powers) at `s`, by Horner's rule.
pub fn polyval(p: &[f64], s: Complex<f64>) -> Complex<f64> {
    p.iter().fold(Complex::new(0.0, 0.0), |acc, &c| {
        acc * s + Complex::new(c, 0.0)
    })
}

/// Controllable canonical realization of `num/den` (see the module docs). The caller
/// has checked that `den` is non-zero and `deg num <= deg den`.
pub fn realize(num: &[f64], den: &[f64]) -> StateSpace {
    let den = trim(den);
    let num = trim(num);
    let n = den.len() - 1;
    let lead = den[0];
    // a[i] = coefficient of s^i of the monic denominator, i = 0..n-1.
    let a: Vec<f64> = (0..n).map(|i| den[n - i] / lead).collect();
    // b[i] = coefficient of s^i of the numerator over the same leading coefficient.
    let mut b = vec![0.0; n + 1];
    for (k, &c) in num.iter().rev().enumerate() {
        b[k] = c / lead;
    }
    let bn = b[n];
    let mut am = DMatrix::zeros(n, n);
    for i in 0..n.saturating_sub(1) {
        am[(i, i + 1)] = 1.0;
    }
    if n > 0 {
        for j in 0..n {
            am[(n - 1, j)] = -a[j];
        }
    }
    let mut bm = DMatrix::zeros(n, 1);
    if n > 0 {
        bm[(n - 1, 0)] = 1.0;
    }
    let mut cm = DMatrix::zeros(1, n);
    for j in 0..n {
        cm[(0, j)] = b[j] - bn * a[j];
    }
    StateSpace {
        a: am,
        b: bm,
        c: cm,
        d: DMatrix::from_element(1, 1, bn),
    }
}

/// The roots of a polynomial (descending powers), as the eigenvalues of its companion
/// matrix.
pub fn roots(p: &[f64]) -> Vec<Complex<f64>> {
    let p = trim(p);
    let n = p.len() - 1;
    if n == 0 {
        return Vec::new();
    }
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -p[j + 1] / p[0];
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    m.complex_eigenvalues().iter().copied().collect()
}

/// Padé approximant of order (n, n) of `exp(-s T)`: (numerator, denominator) in
/// descending powers of `s`. Coefficient of `(s T)^k`:
/// `c_k = (2n-k)! n! / ((2n)! k! (n-k)!)`, with sign `(-1)^k` in the numerator.
pub fn pade(delay_s: f64, order: usize) -> (Vec<f64>, Vec<f64>) {
    let fact = |k: usize| (1..=k).fold(1.0f64, |a, i| a * i as f64);
    let n = order;
    let mut num = vec![0.0; n + 1];
    let mut den = vec![0.0; n + 1];
    for k in 0..=n {
        let c = fact(2 * n - k) * fact(n) / (fact(2 * n) * fact(k) * fact(n - k))
            * delay_s.powi(k as i32);
        // Descending powers: s^k sits at index n - k.
        den[n - k] = c;
        num[n - k] = if k % 2 == 0 { c } else { -c };
    }
    (num, den)
}

/// Magnitude (absolute) and phase (degrees, in (-180, 180]) of a complex gain.
pub fn mag_phase_deg(g: Complex<f64>) -> (f64, f64) {
    (g.norm(), g.arg().to_degrees())
}

/// Frequency response of a SISO state-space at each frequency (Hz): complex gains.
pub fn siso_response(ss: &StateSpace, freqs_hz: &[f64]) -> Vec<Option<Complex<f64>>> {
    freqs_hz
        .iter()
        .map(|&f| {
            let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
            ss.eval(s).map(|m| m[(0, 0)])
        })
        .collect()
}

/// A vector of `n` frequencies spaced logarithmically from `f0` to `f1` (Hz).
pub fn logspace(f0: f64, f1: f64, n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![f0];
    }
    let (l0, l1) = (f0.ln(), f1.ln());
    (0..n)
        .map(|i| (l0 + (l1 - l0) * i as f64 / (n - 1) as f64).exp())
        .collect()
}
