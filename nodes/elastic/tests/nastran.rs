//! The NASTRAN importer on the shipped example (configs/modal/nastran/): a 10-element
//! stick model of the Goland wing in NASTRAN punch / f06 / bulk-data format. The example
//! files were written by elastic's beam generator in NASTRAN's layout (they are not the
//! output of a NASTRAN run); ASESIM_REGENERATE=1 rewrites them.
#![allow(clippy::unwrap_used, clippy::panic, clippy::needless_range_loop)]

use elastic::nastran::{import, import_files, read_f06_eigenvalues, read_grids, read_punch, Units};
use elastic::{BeamModel, BeamSet, Elastic, ModalData};
use std::fmt::Write;
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/modal/nastran")
}

/// NASTRAN's E-format: 1.234568E+03.
fn e(v: f64, digits: usize) -> String {
    if v == 0.0 {
        return format!("{:.*}E+00", digits, 0.0);
    }
    let s = format!("{:.*e}", digits, v);
    let (m, x) = s.split_once('e').unwrap();
    let x: i32 = x.parse().unwrap();
    format!("{m}E{}{:02}", if x < 0 { '-' } else { '+' }, x.abs())
}

fn card(line: &str, n: usize) -> String {
    format!("{line:<72}{n:>8}\n")
}

fn regenerate() {
    let mut b = BeamModel::load(&dir().join("../../beams/goland_wing.toml")).unwrap();
    b.segments[0].elements = 10;
    b.strips = None;
    b.sensors.clear();
    b.modes = 4;
    b.normalization = elastic::beam::Normalization::Mass;
    let d = b.modes(BeamSet::Symmetric).unwrap();
    let ids: Vec<u64> = (0..=10).map(|i| 101 + i).collect();
    let mut bdf = String::from(
        "$ Goland wing stick model (10 CBAR elements on the elastic axis), SI units.\n\
         $ Written by elastic's beam generator in NASTRAN's layout, as an importer example.\n\
         SOL 103\nCEND\nTITLE = GOLAND WING STICK MODEL\nMETHOD = 1\nDISPLACEMENT(PUNCH) = ALL\nBEGIN BULK\n\
         EIGRL   1                       4\n",
    );
    for (i, id) in ids.iter().enumerate() {
        let p = d.grids[i].position_m;
        writeln!(
            bdf,
            "GRID    {:<8}        {:<8}{:<8}{:<8}",
            id,
            format!("{:.6}", p[0]),
            format!("{:.5}", p[1]),
            "0.0"
        )
        .unwrap();
    }
    writeln!(bdf, "SPC1    1       123456  101").unwrap();
    bdf.push_str("ENDDATA\n");
    let mut pch = String::new();
    let mut n = 0;
    let mut put = |s: &mut String, l: &str| {
        n += 1;
        s.push_str(&card(l, n));
    };
    for (l, h) in [
        ("$TITLE   = GOLAND WING STICK MODEL", 0),
        ("$SUBTITLE=", 0),
        ("$LABEL   =", 0),
    ] {
        let _ = h;
        put(&mut pch, l);
    }
    for (k, m) in d.modes.iter().enumerate() {
        put(&mut pch, "$EIGENVECTOR");
        put(&mut pch, "$REAL OUTPUT");
        put(&mut pch, &format!("$SUBCASE ID = {:>11}", 1));
        put(
            &mut pch,
            &format!(
                "$EIGENVALUE = {:>14}  MODE = {:>5}",
                e(m.omega_rad_s().powi(2), 7),
                k + 1
            ),
        );
        for (i, id) in ids.iter().enumerate() {
            let s = m.shape[&d.grids[i].name];
            put(
                &mut pch,
                &format!(
                    "{:>10}{:>8}{:>18}{:>18}{:>18}",
                    id,
                    "G",
                    e(s[0], 6),
                    e(s[1], 6),
                    e(s[2], 6)
                ),
            );
            put(
                &mut pch,
                &format!(
                    "-CONT-{:>30}{:>18}{:>18}",
                    e(s[3], 6),
                    e(s[4], 6),
                    e(s[5], 6)
                ),
            );
        }
    }
    let mut f06 = String::from(
        "1    GOLAND WING STICK MODEL                                              DECEMBER  14, 2026  ASESIM EXAMPLE       PAGE     7\n\
         0                                                                                                            SUBCASE 1\n \n\
         \x20                                             R E A L   E I G E N V A L U E S\n\
         \x20  MODE    EXTRACTION      EIGENVALUE            RADIANS             CYCLES            GENERALIZED         GENERALIZED\n\
         \x20   NO.       ORDER                                                                       MASS              STIFFNESS\n",
    );
    for (k, m) in d.modes.iter().enumerate() {
        let w = m.omega_rad_s();
        writeln!(
            f06,
            "{:>9}{:>10}{:>20}{:>20}{:>20}{:>20}{:>20}",
            k + 1,
            k + 1,
            e(w * w, 6),
            e(w, 6),
            e(m.frequency_hz, 6),
            e(m.generalized_mass_kg, 6),
            e(w * w * m.generalized_mass_kg, 6)
        )
        .unwrap();
    }
    f06.push_str("1    GOLAND WING STICK MODEL                                              DECEMBER  14, 2026  ASESIM EXAMPLE       PAGE     8\n");
    std::fs::write(dir().join("goland_stick.bdf"), bdf).unwrap();
    std::fs::write(dir().join("goland_stick.pch"), pch).unwrap();
    std::fs::write(dir().join("goland_stick.f06"), f06).unwrap();
}

fn example() -> ModalData {
    if std::env::var_os("ASESIM_REGENERATE").is_some() {
        regenerate();
    }
    import_files(
        &dir().join("goland_stick.pch"),
        &dir().join("goland_stick.f06"),
        &dir().join("goland_stick.bdf"),
        Units::default(),
    )
    .unwrap()
}

#[test]
fn imports_the_goland_stick_model() {
    let d = example();
    assert_eq!(d.modes.len(), 4);
    assert_eq!(d.grids.len(), 11);
    // Source: reference/aeroelastic/goland_wing.toml, exact 48.155 and 95.718 rad/s.
    // Tolerance 2e-3: the discretization error of 10 linear torsion elements,
    // (pi/2/10)^2/24 = 1e-3, plus 7-digit printing.
    for (n, exact) in [(0, 48.155), (1, 95.718)] {
        let w = d.modes[n].omega_rad_s();
        assert!((w / exact - 1.0).abs() < 2e-3, "mode {}: {w}", n + 1);
    }
    // Values as printed in the files: mass-normalized modes, root clamped.
    assert_eq!(d.modes[0].generalized_mass_kg, 1.0);
    assert_eq!(d.modes[0].shape["101"], [0.0; 6]);
    let pch = std::fs::read_to_string(dir().join("goland_stick.pch")).unwrap();
    let tip = pch
        .lines()
        .position(|l| l.starts_with("       111"))
        .unwrap();
    let t3: f64 = pch.lines().nth(tip).unwrap()[54..72]
        .trim()
        .parse()
        .unwrap();
    assert_eq!(d.modes[0].shape["111"][2], t3);
    assert_eq!(d.grids[10].position_m[1], 6.096);
    // The imported modes drive the module (with strips added by hand).
    Elastic::from_data(&d, false, vec![0.01]).unwrap();
}

#[test]
fn units_scale_translations_and_generalized_mass() {
    let d = example();
    let [p, f, b] = ["pch", "f06", "bdf"].map(|x| dir().join(format!("goland_stick.{x}")));
    let txt = |p: &Path| std::fs::read_to_string(p).unwrap();
    // Pretend the model is in inches and lbf (in-lbf-s units).
    let u = Units {
        length_m: 0.0254,
        force_n: 4.448_221_615_260_5,
    };
    let s = import((&p, &txt(&p)), (&f, &txt(&f)), (&b, &txt(&b)), u).unwrap();
    assert_eq!(s.modes[0].frequency_hz, d.modes[0].frequency_hz);
    assert_eq!(
        s.modes[0].shape["111"][2],
        d.modes[0].shape["111"][2] * 0.0254
    );
    assert_eq!(s.modes[0].shape["111"][4], d.modes[0].shape["111"][4]);
    assert_eq!(s.modes[0].generalized_mass_kg, 0.0254 * 4.448_221_615_260_5);
    assert_eq!(s.grids[10].position_m[1], 6.096 * 0.0254);
}

#[test]
fn bad_nastran_files_name_the_line() {
    let pf = Path::new("model.pch");
    let good = std::fs::read_to_string(dir().join("goland_stick.pch")).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let with = |i: usize, l: &str| {
        let mut v = lines.clone();
        v[i] = l;
        v.join("\n")
    };
    // line 5 is "$REAL OUTPUT"
    let e = read_punch(pf, &with(4, "$COMPLEX OUTPUT")).unwrap_err();
    assert!(
        e.to_string().starts_with("model.pch: line 5") && e.to_string().contains("complex"),
        "{e}"
    );
    // line 8 is grid 101's translations, line 9 its -CONT- rotations
    let e = read_punch(
        pf,
        &with(
            7,
            "       101       S      0.000000E+00      0.000000E+00      0.000000E+00",
        ),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("line 8") && e.to_string().contains("scalar"),
        "{e}"
    );
    let e = read_punch(
        pf,
        &with(
            8,
            "       102       G      0.000000E+00      0.000000E+00      0.000000E+00",
        ),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("line 8") && e.to_string().contains("grid 101 has no -CONT-"),
        "{e}"
    );
    let e = read_punch(
        pf,
        &with(
            7,
            "       101       G      0.0000x0E+00      0.000000E+00      0.000000E+00",
        ),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("line 8") && e.to_string().contains("0.0000x0E+00"),
        "{e}"
    );
    let e = read_punch(pf, "$TITLE = nothing\n").unwrap_err();
    assert!(e.to_string().contains("EIGENVALUE"), "{e}");

    let ff = Path::new("model.f06");
    let f06 = std::fs::read_to_string(dir().join("goland_stick.f06")).unwrap();
    let e = read_f06_eigenvalues(ff, "no table here\n").unwrap_err();
    assert!(e.to_string().contains("R E A L"), "{e}");
    let bad = f06.replacen("        1         1", "        1         1   7.7", 1);
    let e = read_f06_eigenvalues(ff, &bad).unwrap_err();
    assert!(
        e.to_string().starts_with("model.f06: line 7") && e.to_string().contains("7 columns"),
        "{e}"
    );
    assert_eq!(read_f06_eigenvalues(ff, &f06).unwrap().len(), 4);

    let bf = Path::new("model.bdf");
    let e = read_grids(bf, "GRID    1       3       0.0     0.0     0.0\n").unwrap_err();
    assert!(
        e.to_string().starts_with("model.bdf: line 1") && e.to_string().contains("CP = 3"),
        "{e}"
    );
    let e = read_grids(bf, "$ c\nGRID*   1\n").unwrap_err();
    assert!(
        e.to_string().contains("line 2") && e.to_string().contains("GRID*"),
        "{e}"
    );
    let g = read_grids(bf, "GRID,7,,1.0,2.5-1,3.\n").unwrap();
    assert_eq!(
        g[&7],
        [1.0, 0.25, 3.0],
        "free field and NASTRAN's 2.5-1 = 0.25"
    );

    // A punch mode the f06 table does not hold / a grid no GRID card defines.
    let bdf = std::fs::read_to_string(dir().join("goland_stick.bdf")).unwrap();
    let short_f06: String = f06
        .lines()
        .filter(|l| !l.starts_with("        4"))
        .map(|l| format!("{l}\n"))
        .collect();
    let e = import((pf, &good), (ff, &short_f06), (bf, &bdf), Units::default()).unwrap_err();
    assert!(
        e.to_string().contains("model.f06") && e.to_string().contains("no mode 4"),
        "{e}"
    );
    let no_tip: String = bdf
        .lines()
        .filter(|l| !l.starts_with("GRID    111"))
        .map(|l| format!("{l}\n"))
        .collect();
    let e = import((pf, &good), (ff, &f06), (bf, &no_tip), Units::default()).unwrap_err();
    assert!(e.to_string().contains("grid 111"), "{e}");
}

#[test]
fn a_modal_file_can_take_its_modes_from_nastran() {
    // The modal file with a [nastran] table gives the same modes as the importer, plus
    // its own strips and sensor, and runs in the module (cached on the NASTRAN files).
    let path = dir().join("../goland_stick_nastran.toml");
    let d = ModalData::load(&path).unwrap();
    let direct = example();
    assert_eq!(d.modes.len(), direct.modes.len());
    for (a, b) in d.modes.iter().zip(&direct.modes) {
        assert_eq!(
            (a.frequency_hz, a.generalized_mass_kg, &a.shape),
            (b.frequency_hz, b.generalized_mass_kg, &b.shape)
        );
        assert_eq!(a.zeta(), 0.0);
    }
    assert_eq!(d.strips.len(), 3);
    let p: elastic::ModalParams = toml::from_str(
        "modal_file = \"goland_stick_nastran.toml\"\nmodes = [1, 2]\ncache = false\n",
    )
    .unwrap();
    let m = Elastic::from_params(&p, &dir().join("..")).unwrap();
    // Tip strip halfway between grids 110 and 111: plunge per q is their mean T3.
    let mean = 0.5 * (d.modes[0].shape["110"][2] + d.modes[0].shape["111"][2]);
    assert!((m.prepared().strip_plunge[2][0] - mean).abs() < 1e-15);
    let bad = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"110\", \"111\"", "\"110\", \"999\"");
    let e = ModalData::parse(&path, &bad).unwrap_err();
    assert!(
        e.to_string().contains("strip[2] ('S10').interpolate") && e.to_string().contains("999"),
        "{e}"
    );
}
