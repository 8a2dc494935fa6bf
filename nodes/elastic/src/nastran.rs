//! Import of NASTRAN normal-modes results (SOL 103): eigenvectors from a punch file
//! (`DISPLACEMENT(PUNCH) = ALL` or `VECTOR(PUNCH)`), frequencies and generalized
//! masses from the f06 real-eigenvalue table, and grid positions from the bulk data's
//! GRID cards.
//!
//! What is read:
//! - punch: `$EIGENVALUE = <lambda>  MODE = <n>` headers, then per grid point a line
//!   `<id> G <T1> <T2> <T3>` and a `-CONT-` line `<R1> <R2> <R3>` (columns 73-80, the
//!   line counter, are ignored). Real output only; `$COMPLEX` output is refused.
//! - f06: the `R E A L   E I G E N V A L U E S` table (mode, extraction order,
//!   eigenvalue, radians, cycles, generalized mass, generalized stiffness), over as many
//!   pages as it takes.
//! - bulk data: `GRID` cards in small fixed fields (8 columns) or free fields (commas),
//!   with CP and CD blank or 0 (positions and displacements in the basic system, which
//!   must be x aft, y right, z up, as the usual aircraft basic system is).
//!
//! Units: `length_m` and `force_n` say what one model length and force unit are (1, 1 for
//! SI; 0.0254 and 4.4482216 for in-lbf-s); lengths and translations are scaled by
//! `length_m` and generalized masses by `force_n * length_m` (the modal coordinate keeps
//! its scale, so the kinetic energy is converted).
//!
//! Every error names the file and the line (and card) it comes from.

use crate::modal::{Grid, ModalData, Mode};
use lockstep::ConfigError;
use std::collections::BTreeMap;
use std::path::Path;

/// Model units in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    pub length_m: f64,
    pub force_n: f64,
}

impl Default for Units {
    fn default() -> Self {
        Self {
            length_m: 1.0,
            force_n: 1.0,
        }
    }
}

/// One mode of a punch file.
#[derive(Debug, Clone, PartialEq)]
pub struct PunchMode {
    pub mode: usize,
    pub eigenvalue: f64,
    /// Grid id -> [T1, T2, T3, R1, R2, R3] in model units.
    pub shape: BTreeMap<u64, [f64; 6]>,
}

/// One row of the f06 real-eigenvalue table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EigenRow {
    pub mode: usize,
    pub eigenvalue: f64,
    pub cycles_hz: f64,
    pub generalized_mass: f64,
}

fn err(file: &Path, line: usize, what: impl Into<String>) -> ConfigError {
    ConfigError::new(file, format!("line {line}"), what)
}

fn num(file: &Path, line: usize, tok: &str, what: &str) -> Result<f64, ConfigError> {
    // NASTRAN may write 1.0-3 for 1.0E-3 in bulk data; the punch and f06 use E.
    let t = tok.trim();
    let parsed = t.parse::<f64>().ok().or_else(|| {
        let b = t.as_bytes();
        (1..b.len())
            .rev()
            .find(|&i| (b[i] == b'-' || b[i] == b'+') && b[i - 1] != b'E' && b[i - 1] != b'e')
            .and_then(|i| format!("{}E{}", &t[..i], &t[i..]).parse::<f64>().ok())
    });
    match parsed {
        Some(v) if v.is_finite() => Ok(v),
        _ => Err(err(file, line, format!("{what}: '{t}' is not a number"))),
    }
}

/// Reads the eigenvectors of a punch file.
pub fn read_punch(file: &Path, text: &str) -> Result<Vec<PunchMode>, ConfigError> {
    let mut modes: Vec<PunchMode> = Vec::new();
    let mut pending: Option<(u64, [f64; 3], usize)> = None;
    let mut in_vector = false;
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line: String = raw.chars().take(72).collect();
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(h) = t.strip_prefix('$') {
            let h = h.trim();
            if h.starts_with("COMPLEX")
                || h.starts_with("REAL-IMAGINARY")
                || h.starts_with("MAGNITUDE-PHASE")
            {
                return Err(err(file, ln, format!("'${h}': complex output is not read (a SOL 103 real eigenvector is expected)")));
            }
            if h.starts_with("EIGENVECTOR") || h.starts_with("DISPLACEMENTS") {
                in_vector = true;
            } else if h.starts_with("EIGENVALUE") {
                if let Some((g, _, l)) = pending {
                    return Err(err(
                        file,
                        l,
                        format!("grid {g} has no -CONT- line with its rotations"),
                    ));
                }
                // $EIGENVALUE =  2.3192090E+03  MODE =     1
                let rest = h
                    .trim_start_matches("EIGENVALUE")
                    .trim_start()
                    .trim_start_matches('=');
                let mut parts = rest.split("MODE");
                let ev = parts.next().unwrap_or("");
                let md = parts
                    .next()
                    .ok_or_else(|| err(file, ln, "$EIGENVALUE card without 'MODE ='"))?;
                let lam = num(file, ln, ev, "$EIGENVALUE")?;
                let md = md.trim().trim_start_matches('=').trim();
                let mode: usize = md.parse().map_err(|_| {
                    err(
                        file,
                        ln,
                        format!("$EIGENVALUE card: mode number '{md}' is not an integer"),
                    )
                })?;
                modes.push(PunchMode {
                    mode,
                    eigenvalue: lam,
                    shape: BTreeMap::new(),
                });
            } else if h.starts_with("SUBCASE")
                || h.starts_with("TITLE")
                || h.starts_with("SUBTITLE")
                || h.starts_with("LABEL")
                || h.starts_with("REAL OUTPUT")
            {
            } else {
                // Other headers ($ELEMENT STRESSES, $SPCF, ...) end the vector block.
                in_vector = h.starts_with("EIGENVECTOR");
            }
            continue;
        }
        if !in_vector {
            continue;
        }
        let tok: Vec<&str> = t.split_whitespace().collect();
        if tok[0] == "-CONT-" {
            let Some((g, tr, _)) = pending.take() else {
                return Err(err(file, ln, "-CONT- line without a grid line before it"));
            };
            if tok.len() != 4 {
                return Err(err(
                    file,
                    ln,
                    format!(
                        "-CONT- line of grid {g}: expected 3 rotations, found {} values",
                        tok.len() - 1
                    ),
                ));
            }
            let r: Vec<f64> = tok[1..]
                .iter()
                .map(|s| num(file, ln, s, "rotation"))
                .collect::<Result<_, _>>()?;
            let Some(m) = modes.last_mut() else {
                return Err(err(
                    file,
                    ln,
                    "eigenvector data before any $EIGENVALUE card",
                ));
            };
            if m.shape
                .insert(g, [tr[0], tr[1], tr[2], r[0], r[1], r[2]])
                .is_some()
            {
                return Err(err(
                    file,
                    ln,
                    format!("grid {g} appears twice in mode {}", m.mode),
                ));
            }
            continue;
        }
        if let Some((g, _, l)) = pending {
            return Err(err(
                file,
                l,
                format!("grid {g} has no -CONT- line with its rotations"),
            ));
        }
        if tok.len() != 5 {
            return Err(err(
                file,
                ln,
                format!(
                    "expected '<grid id> G <T1> <T2> <T3>', found {} fields",
                    tok.len()
                ),
            ));
        }
        let g: u64 = tok[0]
            .parse()
            .map_err(|_| err(file, ln, format!("grid id '{}' is not an integer", tok[0])))?;
        if tok[1] != "G" {
            return Err(err(file, ln, format!("point {g} is of type '{}': only grid points (G) are read, not scalar (S) or extra (E) points", tok[1])));
        }
        let v: Vec<f64> = tok[2..]
            .iter()
            .map(|s| num(file, ln, s, "translation"))
            .collect::<Result<_, _>>()?;
        pending = Some((g, [v[0], v[1], v[2]], ln));
    }
    if let Some((g, _, l)) = pending {
        return Err(err(
            file,
            l,
            format!("grid {g} has no -CONT- line with its rotations"),
        ));
    }
    if modes.is_empty() {
        return Err(ConfigError::new(
            file,
            "",
            "no '$EIGENVALUE = ... MODE = ...' card: not a normal-modes punch file",
        ));
    }
    Ok(modes)
}

/// Reads the real-eigenvalue table of an f06 file.
pub fn read_f06_eigenvalues(file: &Path, text: &str) -> Result<Vec<EigenRow>, ConfigError> {
    let mut rows: Vec<EigenRow> = Vec::new();
    let mut in_table = false;
    let mut seen = false;
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        if line.contains("R E A L   E I G E N V A L U E S") {
            in_table = true;
            seen = true;
            continue;
        }
        if !in_table {
            continue;
        }
        let tok: Vec<&str> = line.split_whitespace().collect();
        if tok.is_empty() || tok[0] == "MODE" || tok[0] == "NO." {
            continue;
        }
        let (Ok(mode), true) = (
            tok[0].parse::<usize>(),
            tok.len() > 1 && tok[1].parse::<usize>().is_ok(),
        ) else {
            // A page header ("1 TITLE ... PAGE n") or the next table ends this block.
            in_table = false;
            continue;
        };
        if tok.len() != 7 {
            return Err(err(file, ln, format!("real-eigenvalue table row of mode {mode}: expected 7 columns (mode, order, eigenvalue, radians, cycles, generalized mass, stiffness), found {}", tok.len())));
        }
        let eigenvalue = num(file, ln, tok[2], "EIGENVALUE")?;
        let cycles_hz = num(file, ln, tok[4], "CYCLES")?;
        let generalized_mass = num(file, ln, tok[5], "GENERALIZED MASS")?;
        if rows.iter().any(|r| r.mode == mode) {
            return Err(err(
                file,
                ln,
                format!("mode {mode} appears twice in the real-eigenvalue table"),
            ));
        }
        rows.push(EigenRow {
            mode,
            eigenvalue,
            cycles_hz,
            generalized_mass,
        });
    }
    if !seen {
        return Err(ConfigError::new(
            file,
            "",
            "no 'R E A L   E I G E N V A L U E S' table: not an f06 of a normal-modes run",
        ));
    }
    Ok(rows)
}

/// Splits a bulk-data line into fields: free field (commas) or small fixed field (8 columns).
fn fields(line: &str) -> Vec<String> {
    if line.contains(',') {
        line.split(',').map(|s| s.trim().to_string()).collect()
    } else {
        let chars: Vec<char> = line.chars().take(72).collect();
        chars
            .chunks(8)
            .map(|c| c.iter().collect::<String>().trim().to_string())
            .collect()
    }
}

/// Reads the GRID cards of a bulk-data file: id -> position in model units.
pub fn read_grids(file: &Path, text: &str) -> Result<BTreeMap<u64, [f64; 3]>, ConfigError> {
    let mut grids = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        if line.starts_with('$') {
            continue;
        }
        let upper = line.to_ascii_uppercase();
        if upper.starts_with("GRID*") {
            return Err(err(
                file,
                ln,
                "GRID* (large field) cards are not read; write GRID in small or free fields",
            ));
        }
        if !(upper.starts_with("GRID ") || upper.starts_with("GRID,") || upper.trim_end() == "GRID")
        {
            continue;
        }
        let f = fields(line);
        let get = |k: usize| f.get(k).map(|s| s.as_str()).unwrap_or("");
        let id: u64 = get(1)
            .parse()
            .map_err(|_| err(file, ln, format!("GRID: id '{}' is not an integer", get(1))))?;
        for (k, name) in [(2, "CP"), (6, "CD")] {
            let v = get(k);
            if !(v.is_empty() || v == "0") {
                return Err(err(file, ln, format!("GRID {id}: {name} = {v}; only the basic coordinate system (blank or 0) is read")));
            }
        }
        let mut x = [0.0; 3];
        for (k, xk) in x.iter_mut().enumerate() {
            let s = get(3 + k);
            *xk = if s.is_empty() {
                0.0
            } else {
                num(file, ln, s, &format!("GRID {id} X{}", k + 1))?
            };
        }
        if grids.insert(id, x).is_some() {
            return Err(err(file, ln, format!("GRID {id} is defined twice")));
        }
    }
    Ok(grids)
}

/// Builds modal data from a punch file, an f06 file and a bulk-data file (their texts
/// and paths for errors). Grid points are named by their NASTRAN ids. Modes are those
/// of the punch file, in mode order; the f06 table must hold each of them, with the
/// same eigenvalue (within 1e-5 relative, the 7-digit printing). Modes of zero or
/// negative eigenvalue (rigid-body modes) are left out: they belong to the rigid body.
pub fn import(
    punch: (&Path, &str),
    f06: (&Path, &str),
    bulk: (&Path, &str),
    units: Units,
) -> Result<ModalData, ConfigError> {
    let pm = read_punch(punch.0, punch.1)?;
    let table = read_f06_eigenvalues(f06.0, f06.1)?;
    let grids = read_grids(bulk.0, bulk.1)?;
    let mut modes = Vec::new();
    for m in &pm {
        let Some(row) = table.iter().find(|r| r.mode == m.mode) else {
            return Err(ConfigError::new(
                f06.0,
                "",
                format!(
                    "the real-eigenvalue table has no mode {} (which the punch file holds)",
                    m.mode
                ),
            ));
        };
        if (row.eigenvalue - m.eigenvalue).abs()
            > 1e-5 * row.eigenvalue.abs().max(m.eigenvalue.abs())
        {
            return Err(ConfigError::new(
                f06.0,
                "",
                format!("mode {}: eigenvalue {} differs from the punch file's {} (files of different runs?)", m.mode, row.eigenvalue, m.eigenvalue),
            ));
        }
        if row.cycles_hz <= 0.0 || m.eigenvalue <= 0.0 {
            continue;
        }
        let mut shape = BTreeMap::new();
        for (g, v) in &m.shape {
            if !grids.contains_key(g) {
                return Err(ConfigError::new(
                    punch.0,
                    "",
                    format!(
                        "mode {} refers to grid {g}, which no GRID card of {} defines",
                        m.mode,
                        bulk.0.display()
                    ),
                ));
            }
            let l = units.length_m;
            shape.insert(
                g.to_string(),
                [v[0] * l, v[1] * l, v[2] * l, v[3], v[4], v[5]],
            );
        }
        modes.push(Mode {
            name: format!("{}", m.mode),
            frequency_hz: m.eigenvalue.sqrt() / (2.0 * std::f64::consts::PI),
            generalized_mass_kg: row.generalized_mass * units.force_n * units.length_m,
            damping_ratio: None,
            structural_damping_g: None,
            shape,
        });
    }
    let data = ModalData {
        nastran: None,
        description: format!(
            "Imported from NASTRAN: {}, {}, {}",
            punch.0.display(),
            f06.0.display(),
            bulk.0.display()
        ),
        grids: grids
            .iter()
            .map(|(id, x)| Grid {
                name: id.to_string(),
                position_m: x.map(|v| v * units.length_m),
            })
            .collect(),
        modes,
        strips: Vec::new(),
        sensors: Vec::new(),
    };
    data.validate(punch.0)?;
    Ok(data)
}

/// [`import`] from file paths.
pub fn import_files(
    punch: &Path,
    f06: &Path,
    bulk: &Path,
    units: Units,
) -> Result<ModalData, ConfigError> {
    let read = |p: &Path| {
        lockstep::files::read_to_string(p)
            .map_err(|e| ConfigError::new(p, "", format!("cannot read: {e}")))
    };
    let (a, b, c) = (read(punch)?, read(f06)?, read(bulk)?);
    import((punch, &a), (f06, &b), (bulk, &c), units)
}
