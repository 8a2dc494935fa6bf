//! Lookup and schedule blocks on the shared N-D table code (`tables`, the aerodynamics'
//! implementation): the `extrapolate` option (clamp by default, linear, per axis), and
//! how far the old fcs-only interpolation (`(1-f) v_i + f v_{i+1}`, removed with issue
//! 17 item 5) differs from the shared one on the F-16 law's schedules.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use util::run;

/// Data linear in each argument (f = 3 t - 1 in 1-D; g = t + 10 c in 2-D) are
/// reproduced exactly by linear interpolation and extrapolation, so each block's value
/// is known in closed form at every t (tolerance: rounding, 1e-12): `clamp` (the
/// default) holds the end value, `linear` continues the end interval, a per-axis list
/// does each for its own axis.
#[test]
fn extrapolation_options_of_lookups_and_schedules() {
    let y = run(
        r#"
        [[output]]
        port = "s"
        kind = "FcsSignals"
        signals = ["t", "def", "clamp", "lin", "two", "sch"]
        [[block]]
        name = "t"
        type = "clock"
        [[block]]
        name = "c"
        type = "constant"
        value = 5.0
        [[block]]
        name = "def"
        type = "lookup"
        input = "t"
        breakpoints = [1.0, 2.0]
        values = [2.0, 5.0]
        [[block]]
        name = "clamp"
        type = "lookup"
        input = "t"
        breakpoints = [1.0, 2.0]
        values = [2.0, 5.0]
        extrapolate = "clamp"
        [[block]]
        name = "lin"
        type = "lookup"
        input = "t"
        breakpoints = [1.0, 2.0, 2.5]
        values = [2.0, 5.0, 6.5]
        extrapolate = "linear"
        [[block]]
        name = "two"
        type = "lookup_2d"
        inputs = ["t", "c"]
        breakpoints1 = [1.0, 2.0]
        breakpoints2 = [0.0, 1.0]
        values = [[1.0, 11.0], [2.0, 12.0]]
        extrapolate = ["clamp", "linear"]
        [[block]]
        name = "sch"
        type = "schedule"
        input = "c"
        by = "t"
        breakpoints = [1.0, 2.0]
        gains = [1.0, 2.0]
        extrapolate = "linear"
        "#,
        0.01,
        300,
    );
    for v in &y {
        let t = v[0];
        let tc = t.clamp(1.0, 2.0);
        assert!(
            (v[1] - (3.0 * tc - 1.0)).abs() < 1e-12,
            "t {t}: default {}",
            v[1]
        );
        assert!(
            (v[2] - (3.0 * tc - 1.0)).abs() < 1e-12,
            "t {t}: clamp {}",
            v[2]
        );
        assert!(
            (v[3] - (3.0 * t - 1.0)).abs() < 1e-12,
            "t {t}: linear {}",
            v[3]
        );
        assert!((v[4] - (tc + 50.0)).abs() < 1e-12, "t {t}: 2-D {}", v[4]);
        assert!((v[5] - 5.0 * t).abs() < 1e-12, "t {t}: schedule {}", v[5]);
    }
}

#[test]
fn a_bad_extrapolation_names_the_block_and_field() {
    let dir = std::env::temp_dir().join(format!("fcs-tables-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (i, (ex, words)) in [
        ("\"cubic\"", "unknown extrapolation 'cubic'"),
        ("[\"clamp\", \"linear\"]", "2 entries for 1 axes"),
        ("3", "expected \"clamp\""),
    ]
    .iter()
    .enumerate()
    {
        let f = dir.join(format!("bad{i}.toml"));
        std::fs::write(
            &f,
            format!("[[block]]\nname = \"u\"\ntype = \"clock\"\n[[block]]\nname = \"lk\"\ntype = \"lookup\"\ninput = \"u\"\nbreakpoints = [0.0, 1.0]\nvalues = [0.0, 1.0]\nextrapolate = {ex}\n"),
        )
        .unwrap();
        let e = fcs::FcsModule::load(&f, &Default::default()).unwrap_err();
        let s = e.to_string();
        assert!(
            e.field.contains("extrapolate") && s.contains(words) && s.contains("lk"),
            "{s}"
        );
    }
}

/// The fcs interpolation before the tables were shared (commit e3a6ca1~1,
/// nodes/fcs/src/table.rs), kept here only to bound the change.
fn old_interp1(bp: &[f64], v: &[f64], x: f64) -> f64 {
    let n = bp.len();
    let (i, f) = if x <= bp[0] {
        (0, 0.0)
    } else if x >= bp[n - 1] {
        (n - 2, 1.0)
    } else {
        let i = bp.partition_point(|&b| b <= x) - 1;
        (i, (x - bp[i]) / (bp[i + 1] - bp[i]))
    };
    (1.0 - f) * v[i] + f * v[i + 1]
}

/// The F-16 law's three schedules (pitch.toml K_q and 1.5 K_n, roll.toml K_p at its
/// default gains and at R7') through the shared code and the old one, dynamic pressure from 0 to
/// 60 kPa in 1 Pa steps: the same value to rounding, equal at and below the low end.
/// Bound: each form (`v_i + t (v_{i+1} - v_i)`, t by Eq. 23's `(x - x0) (1/dx)`; the old
/// `(1-f) v_i + f v_{i+1}`, f by division) rounds about four times, each by at most
/// eps max|v|, so the two differ by at most 8 eps max(|v_i|, |v_{i+1}|).
/// This is the only change of bits the sharing makes, and only where a closed-loop
/// run's dynamic pressure lies between a schedule's breakpoints or above its last.
#[test]
fn f16_schedules_differ_from_the_old_interpolation_by_rounding_only() {
    let ex = fcs::table::extrapolation(None, 1).unwrap();
    let mut worst = 0.0f64;
    for (bp, g) in [
        ([5250.0, 15280.0], [1.0, 0.32]),
        ([12500.0, 43200.0], [1.5, 0.66]),
        ([19152.0, 23940.0], [0.12, 0.12]),
        ([19152.0, 23940.0], [0.20, 0.10]),
    ] {
        let grid = fcs::table::grid(vec![bp.to_vec()], g.to_vec(), &ex).unwrap();
        for k in 0..=60000 {
            let q = k as f64;
            let (a, b) = (grid.eval(&[q]), old_interp1(&bp, &g, q));
            let scale = g[0].abs().max(g[1].abs());
            let d = (a - b).abs() / (f64::EPSILON * scale);
            assert!(d <= 8.0, "qbar {q}: shared {a:e}, old {b:e}: {d} eps");
            if q <= bp[0] {
                assert_eq!(a.to_bits(), b.to_bits(), "qbar {q}");
            }
            worst = worst.max(d);
        }
    }
    eprintln!("F-16 schedules: shared vs old interpolation, worst {worst} eps of the gains");
}
