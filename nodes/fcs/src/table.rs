//! Table interpolation for lookup blocks and gain schedules: linear between
//! breakpoints, held at the end values outside them (JSBSim's convention; Simulink's
//! default extrapolates instead).

/// Checks that breakpoints are finite and strictly increasing.
pub fn check_breakpoints(bp: &[f64]) -> Result<(), String> {
    if bp.is_empty() {
        return Err("needs at least one breakpoint".into());
    }
    if bp.iter().any(|v| !v.is_finite()) {
        return Err("breakpoints must be finite".into());
    }
    if let Some(i) = (1..bp.len()).find(|&i| bp[i] <= bp[i - 1]) {
        return Err(format!(
            "breakpoints must be strictly increasing, but [{}] = {} follows [{}] = {}",
            i,
            bp[i],
            i - 1,
            bp[i - 1]
        ));
    }
    Ok(())
}

/// The interval index `i` and fraction `f` of `x` in `bp` (clamped): the value is
/// `(1-f) v[i] + f v[i+1]`.
fn locate(bp: &[f64], x: f64) -> (usize, f64) {
    let n = bp.len();
    if n == 1 || x <= bp[0] {
        return (0, 0.0);
    }
    if x >= bp[n - 1] {
        return (n - 2, 1.0);
    }
    // Binary search for the last breakpoint <= x.
    let i = bp.partition_point(|&b| b <= x) - 1;
    (i, (x - bp[i]) / (bp[i + 1] - bp[i]))
}

/// 1-D linear interpolation, clamped.
pub fn interp1(bp: &[f64], v: &[f64], x: f64) -> f64 {
    if bp.len() == 1 {
        return v[0];
    }
    let (i, f) = locate(bp, x);
    (1.0 - f) * v[i] + f * v[i + 1]
}

/// 2-D bilinear interpolation, clamped; `v` is row-major with rows along `bp1`.
pub fn interp2(bp1: &[f64], bp2: &[f64], v: &[f64], x1: f64, x2: f64) -> f64 {
    let n2 = bp2.len();
    let (i, f) = if bp1.len() == 1 {
        (0, 0.0)
    } else {
        locate(bp1, x1)
    };
    let row = |r: usize| interp1(bp2, &v[r * n2..(r + 1) * n2], x2);
    if bp1.len() == 1 {
        return row(0);
    }
    (1.0 - f) * row(i) + f * row(i + 1)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let bp = [0.0, 1.0, 3.0];
        let v = [0.0, 10.0, 30.0];
        assert_eq!(interp1(&bp, &v, 2.0), 20.0);
        assert_eq!(interp1(&bp, &v, -1.0), 0.0);
        assert_eq!(interp1(&bp, &v, 5.0), 30.0);
        // f(x1, x2) = x1 + 10 x2 is reproduced exactly by bilinear interpolation.
        let v2 = [0.0, 10.0, 1.0, 11.0];
        assert!((interp2(&[0.0, 1.0], &[0.0, 1.0], &v2, 0.25, 0.5) - 5.25).abs() < 1e-15);
        assert!(check_breakpoints(&[0.0, 0.0]).is_err());
    }
}
