//! The elastic-modal module: n of N modes, K = M w^2 (Eq. 24), modal equations
//! (Eq. 25) forced by G = Phi^T P (Eq. 26), with the aerodynamic apparent mass moved to
//! the mass side. Preprocessing is cached (the paper's RRFLAG).

use crate::beam::{BeamModel, BeamSet};
use crate::modal::{Attachment, ModalData, ModeSelection};
use lockstep::scenario::params;
use lockstep::{ConfigError, Ctx, InputSpec, Inputs, Module, ModuleError, NodeConfig, OutputSpec};
use msgs::{ElasticAcceleration, ElasticMotion, Payload, PayloadKind, StripLoads, StripMotion};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// `[node.params]` of a `modal` node (see the crate docs for an example).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalParams {
    /// A modal file (format of [`ModalData`]), relative to the scenario's folder, or
    pub modal_file: Option<String>,
    /// a beam file (format of [`BeamModel`]) whose modes are computed at load (and
    /// cached).
    pub beam_file: Option<String>,
    /// For a beam on a centerline: which set ("symmetric" or "antisymmetric").
    pub beam_set: Option<BeamSet>,
    /// 1-based mode numbers to keep, or
    pub modes: Option<Vec<usize>>,
    /// keep the modes in [lo, hi] Hz. Neither: all modes of the file.
    pub frequency_range_hz: Option<[f64; 2]>,
    /// Overrides every selected mode's damping ratio.
    pub damping_ratio: Option<f64>,
    /// Whether the node takes `StripLoads` on input `loads` (false: free vibration).
    #[serde(default = "yes")]
    pub aerodynamics: bool,
    /// Initial modal displacements of the selected modes (missing entries are 0).
    #[serde(default)]
    pub q0: Vec<f64>,
    #[serde(default)]
    pub q_rate0_per_s: Vec<f64>,
    /// Publish the motion of every grid point on port `grids`.
    #[serde(default = "yes")]
    pub grid_output: bool,
    /// Publish the sensors' elastic accelerations on port `sensor_accelerations`
    /// (direct feedthrough from `loads`: one more hop per stage).
    #[serde(default)]
    pub acceleration_output: bool,
    /// Cache the preprocessing keyed by a hash of its inputs (RRFLAG).
    #[serde(default = "yes")]
    pub cache: bool,
    /// Where the cache lives (relative to the scenario's folder); default
    /// `$ASESIM_CACHE_DIR`, else `<system temp>/asesim-cache`.
    pub cache_dir: Option<String>,
}

fn yes() -> bool {
    true
}

/// Everything the time loop needs, computed once from the modal data (and cached).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prepared {
    pub key: String,
    pub mode_names: Vec<String>,
    pub omega_rad_s: Vec<f64>,
    pub generalized_mass_kg: Vec<f64>,
    pub zeta: Vec<f64>,
    /// Per strip, per selected mode: plunge (T3, up) and twist (R2, nose up).
    pub strip_plunge: Vec<Vec<f64>>,
    pub strip_twist: Vec<Vec<f64>>,
    /// Per sensor / grid point: 6 rows of n (T1 T2 T3 R1 R2 R3 per unit q).
    pub sensor_shapes: Vec<[Vec<f64>; 6]>,
    pub grid_shapes: Vec<[Vec<f64>; 6]>,
}

const CACHE_FORMAT: &str = "asesim-elastic-prepared-1";

/// The source of everything that computes [`Prepared`]: part of the cache key, so that
/// a changed build never reuses a preprocessing of the old code.
const PREPROCESSING_SOURCE: [&str; 8] = [
    include_str!("module.rs"),
    include_str!("modal.rs"),
    include_str!("beam.rs"),
    include_str!("nastran.rs"),
    include_str!("f06.rs"),
    include_str!("spline.rs"),
    include_str!("eigen.rs"),
    include_str!("typical.rs"),
];

/// FNV-1a, 64 bit: a hash that is the same on every machine and Rust release.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn shapes_at(data: &ModalData, sel: &[usize], at: &Attachment) -> [Vec<f64>; 6] {
    let mut rows: [Vec<f64>; 6] = Default::default();
    for &m in sel {
        let s = data.point_shape(m, at);
        for k in 0..6 {
            rows[k].push(s[k]);
        }
    }
    rows
}

impl Prepared {
    /// The preprocessing of the selected modes of `data` (`file` names it in errors).
    pub fn compute(
        data: &ModalData,
        sel: &[usize],
        file: &Path,
        key: String,
    ) -> Result<Self, ConfigError> {
        let strips = data.strip_attachments(file)?;
        let sensors = data.sensor_attachments(file)?;
        let mut strip_plunge = Vec::new();
        let mut strip_twist = Vec::new();
        for a in &strips {
            let s = shapes_at(data, sel, a);
            strip_plunge.push(s[2].clone());
            strip_twist.push(s[4].clone());
        }
        let sensor_shapes = sensors.iter().map(|a| shapes_at(data, sel, a)).collect();
        let grid_shapes = (0..data.grids.len())
            .map(|g| {
                shapes_at(
                    data,
                    sel,
                    &Attachment {
                        grids: vec![(g, 1.0)],
                        offset_m: [0.0; 3],
                        spline: None,
                    },
                )
            })
            .collect();
        Ok(Self {
            key,
            mode_names: sel.iter().map(|&i| data.modes[i].name.clone()).collect(),
            omega_rad_s: sel.iter().map(|&i| data.modes[i].omega_rad_s()).collect(),
            generalized_mass_kg: sel
                .iter()
                .map(|&i| data.modes[i].generalized_mass_kg)
                .collect(),
            zeta: sel.iter().map(|&i| data.modes[i].zeta()).collect(),
            strip_plunge,
            strip_twist,
            sensor_shapes,
            grid_shapes,
        })
    }
}

/// The output ports, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Port {
    Strips,
    Sensors,
    Grids,
    SensorAccelerations,
}

/// The elastic-modal module. States: q (n) then dq/dt (n).
#[derive(Debug, Clone)]
pub struct Elastic {
    prep: Prepared,
    aerodynamics: bool,
    grid_output: bool,
    acceleration_output: bool,
    q0: Vec<f64>,
    qd0: Vec<f64>,
    /// Whether the preprocessing came from the cache (a repeated run).
    pub from_cache: bool,
    /// Where the cache file is (if caching).
    pub cache_file: Option<PathBuf>,
    /// Number of strips / sensors (for checking the loads' lengths).
    n_strips: usize,
    /// The strips' plunge and twist per unit q, as matrices (strips x modes), for the
    /// generalized forces and the apparent mass by matrix products.
    phi_h: DMatrix<f64>,
    phi_t: DMatrix<f64>,
    /// Buffers of the accelerations' products and solve, reused from one evaluation
    /// to the next (a module is evaluated by one thread at a time).
    work: RefCell<Work>,
}

/// The accelerations' buffers: the generalized forces, the products of the apparent
/// mass, the effective mass and its LU factors.
#[derive(Debug, Clone)]
struct Work {
    g_lift: DVector<f64>,
    g_moment: DVector<f64>,
    xh: DMatrix<f64>,
    xt: DMatrix<f64>,
    a_h: DMatrix<f64>,
    a_t: DMatrix<f64>,
    m_eff: DMatrix<f64>,
    rhs: Vec<f64>,
    pivots: Vec<(usize, usize)>,
}

impl Work {
    fn new(ns: usize, n: usize) -> Self {
        Self {
            g_lift: DVector::zeros(n),
            g_moment: DVector::zeros(n),
            xh: DMatrix::zeros(ns, n),
            xt: DMatrix::zeros(ns, n),
            a_h: DMatrix::zeros(n, n),
            a_t: DMatrix::zeros(n, n),
            m_eff: DMatrix::zeros(n, n),
            rhs: Vec::with_capacity(n),
            pivots: Vec::with_capacity(n),
        }
    }
}

/// The dot product of `a` and `b` as nalgebra's `dot` (0.33) computes it for vectors of
/// a dynamic length, bit for bit: eight running sums over the entries by their index
/// modulo 8, added pairwise (0 + 4, 1 + 5, 2 + 6, 3 + 7) into the result, then the
/// entries past the last multiple of 8 in order.
#[inline]
fn dot8(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in ar.iter().zip(br) {
        res += x * y;
    }
    res
}

/// `out = p^T x` for the column-major `p` (rows x n) and `x` (rows x m): the bits of
/// nalgebra's `p.tr_mul(&x)` (each entry is [`dot8`] of two columns), `out` n x m.
fn tr_mul_into(p: &[f64], x: &[f64], rows: usize, out: &mut [f64]) {
    if rows == 0 {
        out.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    let n = p.len() / rows;
    for (j, xc) in x.chunks_exact(rows).enumerate() {
        for (i, pc) in p.chunks_exact(rows).enumerate() {
            out[i + j * n] = dot8(pc, xc);
        }
    }
}

/// `(-alpha) * x + y` as nalgebra's `axpy(-alpha, x, 1)` computes it, bit for bit.
#[inline(always)]
fn axpy_neg(alpha: f64, x: f64, y: f64) -> f64 {
    -alpha * x * 1.0 + 1.0 * y
}

/// LU factorization with partial pivoting of the n x n column-major `a` in place, the
/// row swaps in `pivots`: the arithmetic of `nalgebra::LU::new` (0.33), operation for
/// operation, so that [`lu_solve`] gives the bits of `a.lu().solve(b)` with no
/// allocation (checked against nalgebra in the tests).
fn lu_factor(a: &mut [f64], n: usize, pivots: &mut Vec<(usize, usize)>) {
    pivots.clear();
    let at = |r: usize, c: usize| r + c * n;
    for i in 0..n {
        // icamax: the first largest |a| of the column from the diagonal down.
        let mut piv = i;
        let mut max = a[at(i, i)].abs();
        for r in i + 1..n {
            let v = a[at(r, i)].abs();
            if v > max {
                max = v;
                piv = r;
            }
        }
        let diag = a[at(piv, i)];
        if diag == 0.0 {
            continue;
        }
        if piv != i {
            pivots.push((i, piv));
            for c in 0..i {
                a.swap(at(i, c), at(piv, c));
            }
            a.swap(at(i, i), at(piv, i));
        }
        let inv_diag = 1.0 / diag;
        for r in i + 1..n {
            a[at(r, i)] *= inv_diag;
        }
        for k in i + 1..n {
            if piv != i {
                a.swap(at(i, k), at(piv, k));
            }
            let p = a[at(i, k)];
            for r in i + 1..n {
                a[at(r, k)] = axpy_neg(p, a[at(r, i)], a[at(r, k)]);
            }
        }
    }
}

/// Solves `LU x = b` in place from [`lu_factor`]'s result (`LU::solve_mut`'s
/// arithmetic); `false` if U has a zero on its diagonal (the matrix is singular).
fn lu_solve(lu: &[f64], n: usize, pivots: &[(usize, usize)], b: &mut [f64]) -> bool {
    let at = |r: usize, c: usize| r + c * n;
    for &(i, p) in pivots {
        b.swap(i, p);
    }
    // L has a unit diagonal.
    for i in 0..n.saturating_sub(1) {
        let coeff = b[i] / 1.0;
        for r in i + 1..n {
            b[r] = axpy_neg(coeff, lu[at(r, i)], b[r]);
        }
    }
    for i in (0..n).rev() {
        let diag = lu[at(i, i)];
        if diag == 0.0 {
            return false;
        }
        let coeff = b[i] / diag;
        b[i] = coeff;
        for r in 0..i {
            b[r] = axpy_neg(coeff, lu[at(r, i)], b[r]);
        }
    }
    true
}

/// Rows = strips, columns = modes.
fn strip_matrix(rows: &[Vec<f64>], n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), n, |s, i| rows[s][i])
}

fn resolve(dir: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_owned()
    } else {
        dir.join(p)
    }
}

fn cfg(e: ConfigError) -> ModuleError {
    ModuleError::new(e.to_string())
}

impl Elastic {
    /// Builds the module from its params; relative paths are taken from `dir`.
    pub fn from_params(p: &ModalParams, dir: &Path) -> Result<Self, ModuleError> {
        let sel = match (&p.modes, &p.frequency_range_hz) {
            (Some(_), Some(_)) => {
                return Err(ModuleError::new(
                    "params: give modes or frequency_range_hz, not both",
                ))
            }
            (Some(ix), None) => ModeSelection::Indices(ix.clone()),
            (None, Some([lo, hi])) => {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(ModuleError::new(format!(
                        "params.frequency_range_hz: [{lo}, {hi}] is not an interval of Hz"
                    )));
                }
                ModeSelection::FrequencyRange(*lo, *hi)
            }
            (None, None) => ModeSelection::All,
        };
        if let Some(z) = p.damping_ratio {
            if !(z.is_finite() && (0.0..1.0).contains(&z)) {
                return Err(ModuleError::new(format!(
                    "params.damping_ratio must be in [0, 1), got {z}"
                )));
            }
        }
        // The cache key covers every input of the preprocessing: the file's bytes, the
        // beam set, the selection, this crate's version and the source of the code.
        let (file, text) = match (&p.modal_file, &p.beam_file) {
            (Some(f), None) => (resolve(dir, f), "modal"),
            (None, Some(f)) => (resolve(dir, f), "beam"),
            _ => {
                return Err(ModuleError::new(
                    "params: give exactly one of modal_file and beam_file",
                ))
            }
        };
        let bytes = lockstep::files::read(&file)
            .map_err(|e| ModuleError::new(format!("{}: cannot read: {e}", file.display())))?;
        let mut key_text = format!(
            "{CACHE_FORMAT}|{}|{text}|{:?}|{:?}|{:?}|{}",
            env!("CARGO_PKG_VERSION"),
            p.beam_set,
            p.modes,
            p.frequency_range_hz,
            fnv1a64(&bytes)
        );
        for src in PREPROCESSING_SOURCE {
            key_text.push_str(&format!("|{:016x}", fnv1a64(src.as_bytes())));
        }
        // A modal file that takes its modes from NASTRAN files: their bytes too.
        if p.modal_file.is_some() {
            for f in ModalData::referenced_files(&file, &String::from_utf8_lossy(&bytes)) {
                let b = lockstep::files::read(&f)
                    .map_err(|e| ModuleError::new(format!("{}: cannot read: {e}", f.display())))?;
                key_text.push_str(&format!("|{}", fnv1a64(&b)));
            }
        }
        let key = format!("{:016x}", fnv1a64(key_text.as_bytes()));
        let cache_file = if p.cache {
            let d = match &p.cache_dir {
                Some(c) => resolve(dir, c),
                None => std::env::var_os("ASESIM_CACHE_DIR")
                    .map(PathBuf::from)
                    .unwrap_or_else(|| std::env::temp_dir().join("asesim-cache")),
            };
            Some(d.join(format!("elastic-{key}.json")))
        } else {
            None
        };
        let cached = cache_file
            .as_ref()
            .and_then(|c| std::fs::read(c).ok())
            .and_then(|b| serde_json::from_slice::<Prepared>(&b).ok())
            .filter(|pr| pr.key == key);
        let from_cache = cached.is_some();
        let mut prep = match cached {
            Some(pr) => pr,
            None => {
                let text = String::from_utf8(bytes)
                    .map_err(|_| ModuleError::new(format!("{}: not UTF-8 text", file.display())))?;
                let data = if p.beam_file.is_some() {
                    let beam = BeamModel::parse(&file, &text).map_err(cfg)?;
                    let set = p.beam_set.unwrap_or(BeamSet::Symmetric);
                    beam.modes(set)
                        .map_err(|e| ModuleError::new(format!("{}: {e}", file.display())))?
                } else {
                    ModalData::parse(&file, &text).map_err(cfg)?
                };
                let sel = data.select(&sel, &file).map_err(cfg)?;
                let pr = Prepared::compute(&data, &sel, &file, key).map_err(cfg)?;
                if let Some(c) = &cache_file {
                    // The cache only saves time: failing to write it is not an error.
                    // Written under a temporary name and renamed, so that the node
                    // processes of a distributed run, which all build this module,
                    // never read a half-written file.
                    let tmp = c.with_extension(format!("json.{}.tmp", std::process::id()));
                    let ok = c
                        .parent()
                        .map(|d| std::fs::create_dir_all(d).is_ok())
                        .unwrap_or(true)
                        && serde_json::to_vec(&pr)
                            .map(|b| std::fs::write(&tmp, b).is_ok())
                            .unwrap_or(false)
                        && std::fs::rename(&tmp, c).is_ok();
                    if !ok {
                        tracing::warn!(
                            "elastic: could not write the preprocessing cache {}",
                            c.display()
                        );
                    }
                }
                pr
            }
        };
        if let Some(z) = p.damping_ratio {
            prep.zeta.iter_mut().for_each(|v| *v = z);
        }
        let n = prep.omega_rad_s.len();
        for (name, v) in [("q0", &p.q0), ("q_rate0_per_s", &p.q_rate0_per_s)] {
            if v.len() > n {
                return Err(ModuleError::new(format!(
                    "params.{name} has {} entries but {n} modes are selected",
                    v.len()
                )));
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(ModuleError::new(format!("params.{name} must be finite")));
            }
        }
        let mut q0 = p.q0.clone();
        q0.resize(n, 0.0);
        let mut qd0 = p.q_rate0_per_s.clone();
        qd0.resize(n, 0.0);
        Ok(Self {
            n_strips: prep.strip_plunge.len(),
            phi_h: strip_matrix(&prep.strip_plunge, prep.omega_rad_s.len()),
            phi_t: strip_matrix(&prep.strip_twist, prep.omega_rad_s.len()),
            work: RefCell::new(Work::new(prep.strip_plunge.len(), prep.omega_rad_s.len())),
            prep,
            aerodynamics: p.aerodynamics,
            grid_output: p.grid_output,
            acceleration_output: p.acceleration_output,
            q0,
            qd0,
            from_cache,
            cache_file,
        })
    }

    /// Builds from a `[node.params]` table.
    pub fn from_node(node: &NodeConfig, dir: &Path) -> Result<Self, ModuleError> {
        let p: ModalParams = params(node)?;
        Self::from_params(&p, dir)
    }

    /// A module straight from modal data in memory (all modes; for tests and tools).
    pub fn from_data(
        data: &ModalData,
        aerodynamics: bool,
        q0: Vec<f64>,
    ) -> Result<Self, ModuleError> {
        let f = Path::new("<modal data>");
        data.validate(f).map_err(cfg)?;
        let sel: Vec<usize> = (0..data.modes.len()).collect();
        let prep = Prepared::compute(data, &sel, f, String::new()).map_err(cfg)?;
        let n = sel.len();
        let mut q0 = q0;
        q0.resize(n, 0.0);
        Ok(Self {
            n_strips: prep.strip_plunge.len(),
            phi_h: strip_matrix(&prep.strip_plunge, prep.omega_rad_s.len()),
            phi_t: strip_matrix(&prep.strip_twist, prep.omega_rad_s.len()),
            work: RefCell::new(Work::new(prep.strip_plunge.len(), prep.omega_rad_s.len())),
            prep,
            aerodynamics,
            grid_output: true,
            acceleration_output: true,
            q0,
            qd0: vec![0.0; n],
            from_cache: false,
            cache_file: None,
        })
    }

    pub fn prepared(&self) -> &Prepared {
        &self.prep
    }

    pub fn n_modes(&self) -> usize {
        self.prep.omega_rad_s.len()
    }

    /// Modal accelerations q'' at state (q, q') under `loads` (None: no aerodynamics).
    pub fn accelerations(
        &self,
        q: &[f64],
        qd: &[f64],
        loads: Option<&StripLoads>,
    ) -> Result<Vec<f64>, ModuleError> {
        let mut qdd = vec![0.0; self.n_modes()];
        self.accelerations_into(q, qd, loads, &mut qdd)?;
        Ok(qdd)
    }

    /// [`Elastic::accelerations`] into `qdd` (length n), with no allocation.
    pub fn accelerations_into(
        &self,
        q: &[f64],
        qd: &[f64],
        loads: Option<&StripLoads>,
        qdd: &mut [f64],
    ) -> Result<(), ModuleError> {
        match self.work.try_borrow_mut() {
            Ok(mut w) => self.accelerations_in(&mut w, q, qd, loads, qdd),
            Err(_) => {
                let mut w = Work::new(self.n_strips, self.n_modes());
                self.accelerations_in(&mut w, q, qd, loads, qdd)
            }
        }
    }

    fn accelerations_in(
        &self,
        w: &mut Work,
        q: &[f64],
        qd: &[f64],
        loads: Option<&StripLoads>,
        qdd: &mut [f64],
    ) -> Result<(), ModuleError> {
        let pr = &self.prep;
        let n = self.n_modes();
        // Structural terms, K = M w^2 (Eq. 24) and C = 2 zeta w M.
        let rhs = &mut w.rhs;
        rhs.clear();
        rhs.extend((0..n).map(|i| {
            let (w, m) = (pr.omega_rad_s[i], pr.generalized_mass_kg[i]);
            -m * (2.0 * pr.zeta[i] * w * qd[i] + w * w * q[i])
        }));
        let Some(l) = loads else {
            for ((a, r), m) in qdd.iter_mut().zip(rhs.iter()).zip(&pr.generalized_mass_kg) {
                *a = r / m;
            }
            return Ok(());
        };
        let ns = self.n_strips;
        let lens = [
            ("lift_n", l.lift_n.len()),
            ("moment_n_m", l.moment_n_m.len()),
            ("lift_per_plunge_accel_kg", l.lift_per_plunge_accel_kg.len()),
            (
                "lift_per_twist_accel_kg_m",
                l.lift_per_twist_accel_kg_m.len(),
            ),
            (
                "moment_per_plunge_accel_kg_m",
                l.moment_per_plunge_accel_kg_m.len(),
            ),
            (
                "moment_per_twist_accel_kg_m2",
                l.moment_per_twist_accel_kg_m2.len(),
            ),
        ];
        for (name, len) in lens {
            if len != ns {
                return Err(ModuleError::new(format!(
                    "input loads: {name} has {len} entries, the modal file has {ns} strips"
                )));
            }
        }
        // G = Phi^T P (Eq. 26): work of lift on plunge (both up) and moment on twist
        // (both nose up). The apparent-mass part, linear in (h'', theta'') = Phi q'',
        // goes to the left: (M - Phi^T A Phi) q'' = G0 - C q' - K q. The products have
        // the arithmetic of nalgebra's `tr_mul` (checked in the tests), into kept buffers.
        let (ph, pt) = (&self.phi_h, &self.phi_t);
        tr_mul_into(ph.as_slice(), &l.lift_n, ns, w.g_lift.as_mut_slice());
        tr_mul_into(pt.as_slice(), &l.moment_n_m, ns, w.g_moment.as_mut_slice());
        // Per strip (lift, moment) = A (h'', theta''): Phi^T A Phi by two products.
        let rows = |x: &mut DMatrix<f64>, a: &[f64], b: &[f64]| {
            if ns == 0 {
                return;
            }
            let cols = x
                .as_mut_slice()
                .chunks_exact_mut(ns)
                .zip(ph.as_slice().chunks_exact(ns))
                .zip(pt.as_slice().chunks_exact(ns));
            for ((xc, hc), tc) in cols {
                for ((((v, h), t), a), b) in xc.iter_mut().zip(hc).zip(tc).zip(a).zip(b) {
                    *v = a * h + b * t;
                }
            }
        };
        rows(
            &mut w.xh,
            &l.lift_per_plunge_accel_kg,
            &l.lift_per_twist_accel_kg_m,
        );
        rows(
            &mut w.xt,
            &l.moment_per_plunge_accel_kg_m,
            &l.moment_per_twist_accel_kg_m2,
        );
        tr_mul_into(ph.as_slice(), w.xh.as_slice(), ns, w.a_h.as_mut_slice());
        tr_mul_into(pt.as_slice(), w.xt.as_slice(), ns, w.a_t.as_mut_slice());
        for ((m, a), b) in w
            .m_eff
            .as_mut_slice()
            .iter_mut()
            .zip(w.a_h.as_slice())
            .zip(w.a_t.as_slice())
        {
            *m = -(a + b);
        }
        for (i, r) in rhs.iter_mut().enumerate() {
            w.m_eff[(i, i)] += pr.generalized_mass_kg[i];
            *r += w.g_lift[i] + w.g_moment[i];
        }
        lu_factor(w.m_eff.as_mut_slice(), n, &mut w.pivots);
        if !lu_solve(w.m_eff.as_slice(), n, &w.pivots, rhs) {
            return Err(ModuleError::new("the effective mass M - Phi^T A Phi is singular (apparent-mass coefficients cancel the structure's mass)"));
        }
        qdd.copy_from_slice(rhs);
        Ok(())
    }

    fn ports(&self) -> Vec<Port> {
        let mut p = vec![Port::Strips, Port::Sensors];
        if self.grid_output {
            p.push(Port::Grids);
        }
        if self.acceleration_output {
            p.push(Port::SensorAccelerations);
        }
        p
    }

    fn loads<'a>(&self, u: &Inputs<'a>) -> Result<Option<&'a StripLoads>, ModuleError> {
        if self.aerodynamics {
            Ok(Some(u.get_as::<StripLoads>(0)?))
        } else {
            Ok(None)
        }
    }

    /// The motion of the points of `shapes` into `out` (its vectors reused).
    fn motion_into(shapes: &[[Vec<f64>; 6]], q: &[f64], qd: &[f64], out: &mut ElasticMotion) {
        let pick = |s: &[Vec<f64>; 6], v: &[f64], off: usize| {
            [dot(&s[off], v), dot(&s[off + 1], v), dot(&s[off + 2], v)]
        };
        refill(&mut out.modal_q, q.iter().copied());
        refill(&mut out.modal_q_rate_per_s, qd.iter().copied());
        refill(
            &mut out.displacement_m,
            shapes.iter().map(|s| pick(s, q, 0)),
        );
        refill(&mut out.rotation_rad, shapes.iter().map(|s| pick(s, q, 3)));
        refill(&mut out.velocity_m_s, shapes.iter().map(|s| pick(s, qd, 0)));
        refill(
            &mut out.rotation_rate_rad_s,
            shapes.iter().map(|s| pick(s, qd, 3)),
        );
    }
}

/// The sum of the products, in order (the outputs' projection on the shapes).
fn dot(r: &[f64], v: &[f64]) -> f64 {
    r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
}

/// `K` sums [`dot`] `(rows[k], vs[k])` side by side: each the same additions in the same
/// order from the same start as `Iterator::sum` (the bits of `dot`), the `K` chains
/// interleaved so that one does not wait for another's additions.
fn dots<const K: usize>(rows: [&[f64]; K], vs: [&[f64]; K]) -> [f64; K] {
    let len = rows[0].len();
    if (0..K).any(|k| rows[k].len() != len || vs[k].len() != len) {
        return std::array::from_fn(|k| dot(rows[k], vs[k]));
    }
    let start: f64 = std::iter::empty::<f64>().sum();
    let mut acc = [start; K];
    for i in 0..len {
        for k in 0..K {
            acc[k] += rows[k][i] * vs[k][i];
        }
    }
    acc
}

/// `v` holding exactly the items of `it`, its storage reused.
fn refill<T>(v: &mut Vec<T>, it: impl Iterator<Item = T>) {
    v.clear();
    v.extend(it);
}

fn empty_motion() -> ElasticMotion {
    ElasticMotion {
        modal_q: Vec::new(),
        modal_q_rate_per_s: Vec::new(),
        displacement_m: Vec::new(),
        rotation_rad: Vec::new(),
        velocity_m_s: Vec::new(),
        rotation_rate_rad_s: Vec::new(),
    }
}

impl Module for Elastic {
    fn inputs(&self) -> Vec<InputSpec> {
        if self.aerodynamics {
            vec![InputSpec::new("loads", PayloadKind::StripLoads)]
        } else {
            Vec::new()
        }
    }
    fn outputs(&self) -> Vec<OutputSpec> {
        let ft: &[usize] = if self.aerodynamics { &[0] } else { &[] };
        self.ports()
            .into_iter()
            .map(|p| match p {
                Port::Strips => OutputSpec::new("strips", PayloadKind::StripMotion, &[]),
                Port::Sensors => OutputSpec::new("sensors", PayloadKind::ElasticMotion, &[]),
                Port::Grids => OutputSpec::new("grids", PayloadKind::ElasticMotion, &[]),
                Port::SensorAccelerations => {
                    OutputSpec::new("sensor_accelerations", PayloadKind::ElasticAcceleration, ft)
                }
            })
            .collect()
    }
    fn state_names(&self) -> Vec<String> {
        let names = &self.prep.mode_names;
        let label = |i: usize| {
            if names[i].is_empty() {
                format!("{}", i + 1)
            } else {
                names[i].clone()
            }
        };
        (0..self.n_modes())
            .map(|i| format!("q_{}", label(i)))
            .chain((0..self.n_modes()).map(|i| format!("q_rate_{}_per_s", label(i))))
            .collect()
    }
    fn initial_state(&self) -> Vec<f64> {
        self.q0.iter().chain(&self.qd0).copied().collect()
    }
    fn output(
        &self,
        port: usize,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let mut y = Payload::Force1D(msgs::Force1D { force_n: 0.0 });
        self.output_into(port, ctx, x, z, u, &mut y)?;
        Ok(y)
    }
    fn output_into(
        &self,
        port: usize,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
    ) -> Result<(), ModuleError> {
        let n = self.n_modes();
        let (q, qd) = (&x[..n], &x[n..2 * n]);
        let pr = &self.prep;
        let port = match (port, self.grid_output) {
            (0, _) => Port::Strips,
            (1, _) => Port::Sensors,
            (2, true) => Port::Grids,
            (2, false) | (3, true) if self.acceleration_output => Port::SensorAccelerations,
            _ => return Err(ModuleError::new(format!("no output port {port}"))),
        };
        match port {
            Port::Strips => {
                if !matches!(out, Payload::StripMotion(_)) {
                    *out = StripMotion {
                        plunge_m: Vec::new(),
                        plunge_rate_m_s: Vec::new(),
                        twist_rad: Vec::new(),
                        twist_rate_rad_s: Vec::new(),
                    }
                    .into();
                }
                if let Payload::StripMotion(m) = out {
                    for v in [
                        &mut m.plunge_m,
                        &mut m.plunge_rate_m_s,
                        &mut m.twist_rad,
                        &mut m.twist_rate_rad_s,
                    ] {
                        v.clear();
                    }
                    for (h, t) in pr.strip_plunge.iter().zip(&pr.strip_twist) {
                        let d = dots([h, h, t, t], [q, qd, q, qd]);
                        m.plunge_m.push(d[0]);
                        m.plunge_rate_m_s.push(d[1]);
                        m.twist_rad.push(d[2]);
                        m.twist_rate_rad_s.push(d[3]);
                    }
                }
            }
            Port::Sensors | Port::Grids => {
                if !matches!(out, Payload::ElasticMotion(_)) {
                    *out = empty_motion().into();
                }
                if let Payload::ElasticMotion(m) = out {
                    let shapes = if port == Port::Sensors {
                        &pr.sensor_shapes
                    } else {
                        &pr.grid_shapes
                    };
                    Self::motion_into(shapes, q, qd, m);
                }
            }
            Port::SensorAccelerations => {
                let qdd = self.accelerations(q, qd, self.loads(u)?)?;
                let pick =
                    |s: &[Vec<f64>; 6], off: usize| [0, 1, 2].map(|k| dot(&s[off + k], &qdd));
                *out = ElasticAcceleration {
                    acceleration_m_s2: pr.sensor_shapes.iter().map(|s| pick(s, 0)).collect(),
                    angular_acceleration_rad_s2: pr
                        .sensor_shapes
                        .iter()
                        .map(|s| pick(s, 3))
                        .collect(),
                    modal_q_accel_per_s2: qdd,
                }
                .into();
            }
        }
        Ok(())
    }
    fn derivatives(
        &self,
        _: &Ctx,
        x: &[f64],
        _: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        let n = self.n_modes();
        let loads = self.loads(u)?;
        let (dq, dqd) = dx[..2 * n].split_at_mut(n);
        self.accelerations_into(&x[..n], &x[n..2 * n], loads, dqd)?;
        dq.copy_from_slice(&x[n..2 * n]);
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A reproducible pseudo-random sequence in [-1, 1) (xorshift64*).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
            (v >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    #[test]
    fn side_by_side_sums_give_the_bits_of_one_sum() {
        // Including -0.0 products (the start of the sum matters) and mismatched lengths.
        let mut rng = Rng(7);
        for len in 0..25 {
            let mut a: Vec<Vec<f64>> = (0..4)
                .map(|_| (0..len).map(|_| rng.next() * 1e6).collect())
                .collect();
            let b: Vec<f64> = (0..len).map(|_| rng.next()).collect();
            if len > 2 {
                a[1].iter_mut().for_each(|v| *v = -0.0);
                a[3].pop();
            }
            let d = dots([&a[0], &a[1], &a[2], &a[3]], [&b, &b, &b, &b]);
            for k in 0..4 {
                assert_eq!(
                    d[k].to_bits(),
                    dot(&a[k], &b).to_bits(),
                    "len {len}, row {k}"
                );
            }
        }
    }

    #[test]
    fn products_give_the_bits_of_nalgebra() {
        // p^T x of every shape to 40 rows (remainders of 0..7 past the eights), with
        // magnitudes that make the order of the sums matter: nalgebra's tr_mul bits.
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        for rows in 0..41 {
            for (n, m) in [(1, 1), (3, 2), (10, 10), (10, 1), (7, 12)] {
                let p = DMatrix::from_fn(rows, n, |_, _| {
                    rng.next() * 10f64.powi((rng.next() * 8.0) as i32)
                });
                let x = DMatrix::from_fn(rows, m, |_, _| {
                    rng.next() * 10f64.powi((rng.next() * 8.0) as i32)
                });
                let want = p.tr_mul(&x);
                let mut got = vec![f64::NAN; n * m];
                tr_mul_into(p.as_slice(), x.as_slice(), rows, &mut got);
                for (a, b) in want.as_slice().iter().zip(&got) {
                    assert_eq!(a.to_bits(), b.to_bits(), "{rows} rows, {n} x {m}");
                }
            }
        }
    }

    #[test]
    fn lu_gives_the_bits_of_nalgebra() {
        // Random matrices of every size to 12 (pivoting on most columns), some with a
        // dominant diagonal (no pivoting), some singular, with zeros and repeated
        // magnitudes (ties of the pivot search): the same solution bits as
        // `DMatrix::lu().solve()`, and singular where it says None.
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut pivots = Vec::new();
        for case in 0..3000 {
            let n = 1 + case % 12;
            let mut a = DMatrix::from_fn(n, n, |_, _| rng.next());
            match case % 5 {
                1 => {
                    for i in 0..n {
                        a[(i, i)] += 4.0 * n as f64;
                    }
                }
                2 => a.iter_mut().for_each(|v| *v = (*v * 4.0).round() / 2.0),
                3 if n > 1 => {
                    let c = a.column(0).clone_owned();
                    a.set_column(n - 1, &(c * 2.0));
                }
                _ => {}
            }
            let b: Vec<f64> = (0..n).map(|_| rng.next() * 1e3).collect();
            let want = a.clone().lu().solve(&DVector::from_column_slice(&b));
            let mut lu = a.clone();
            let mut x = b.clone();
            lu_factor(lu.as_mut_slice(), n, &mut pivots);
            let ok = lu_solve(lu.as_slice(), n, &pivots, &mut x);
            match want {
                Some(w) => {
                    assert!(ok, "case {case}: nalgebra solved it");
                    for (p, q) in w.iter().zip(&x) {
                        assert_eq!(p.to_bits(), q.to_bits(), "case {case} (n = {n})");
                    }
                }
                None => assert!(!ok, "case {case}: nalgebra found it singular"),
            }
        }
    }
}
