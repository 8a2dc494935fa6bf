//! Tables of lookup blocks and gain schedules: the shared [`tables`] crate, the same
//! implementation (and the same extrapolation options) as the aerodynamic tables.
//! Linear between breakpoints; beyond them each axis does what the block's
//! `extrapolate` says: `"clamp"` (the default: the end value held, JSBSim's convention
//! and what these blocks always did) or `"linear"` (the end interval continued), one
//! for every axis or a list with one per axis.

pub use tables::{check_breakpoints, Extrapolation};

/// The extrapolation of each of `d` axes from a block's `extrapolate` field (absent:
/// clamp): a string, or an array of one string per axis.
pub fn extrapolation(v: Option<&toml::Value>, d: usize) -> Result<Vec<Extrapolation>, String> {
    let one = |s: &str| {
        Extrapolation::from_name(s).ok_or_else(|| {
            format!(
                "unknown extrapolation '{s}' (expected {})",
                Extrapolation::NAMES.join(" or ")
            )
        })
    };
    match v {
        None => Ok(vec![Extrapolation::Clamp; d]),
        Some(toml::Value::String(s)) => Ok(vec![one(s)?; d]),
        Some(toml::Value::Array(a)) if a.len() == d => a
            .iter()
            .map(|x| {
                x.as_str()
                    .ok_or_else(|| "expected a string".to_owned())
                    .and_then(one)
            })
            .collect(),
        Some(toml::Value::Array(a)) => Err(format!("{} entries for {d} axes", a.len())),
        Some(other) => Err(format!(
            "expected \"clamp\", \"linear\" or an array of them, got {}",
            other.type_str()
        )),
    }
}

/// A checked table of breakpoint sets (slowest first) and row-major values.
pub fn grid(
    bps: Vec<Vec<f64>>,
    values: Vec<f64>,
    extrap: &[Extrapolation],
) -> Result<tables::Grid, String> {
    let axes = bps
        .into_iter()
        .zip(extrap)
        .map(|(bp, &e)| tables::Axis::new(bp, e))
        .collect::<Result<Vec<_>, _>>()?;
    tables::Grid::new(axes, values)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let c = extrapolation(None, 1).unwrap();
        let g = grid(vec![vec![0.0, 1.0, 3.0]], vec![0.0, 10.0, 30.0], &c).unwrap();
        assert_eq!(g.eval(&[2.0]), 20.0);
        assert_eq!(g.eval(&[-1.0]), 0.0);
        assert_eq!(g.eval(&[5.0]), 30.0);
        let l = extrapolation(Some(&toml::Value::String("linear".into())), 1).unwrap();
        let g = grid(vec![vec![0.0, 1.0, 3.0]], vec![0.0, 10.0, 30.0], &l).unwrap();
        assert!((g.eval(&[5.0]) - 50.0).abs() < 1e-12);
        // f(x1, x2) = x1 + 10 x2 is reproduced exactly by bilinear interpolation.
        let c2 = extrapolation(None, 2).unwrap();
        let g2 = grid(
            vec![vec![0.0, 1.0], vec![0.0, 1.0]],
            vec![0.0, 10.0, 1.0, 11.0],
            &c2,
        )
        .unwrap();
        assert!((g2.eval(&[0.25, 0.5]) - 5.25).abs() < 1e-15);
        assert!(check_breakpoints(&[0.0, 0.0]).is_err());
        assert!(extrapolation(Some(&toml::Value::String("cubic".into())), 1).is_err());
    }
}
