//! `asesim fcs bode`: the printed frequency response of a path of the F-16 roll law
//! against its transfer function, and the plot it draws.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, root, run_with_timeout, scratch};
use std::f64::consts::PI;
use std::process::Command;
use std::time::Duration;

/// The roll-command path of configs/aircraft/f16/fcs/f16_fcs.toml from the pilot's
/// command (deg/s) to the aileron (deg): prefilter 10/(s+10) (R3), -K_p (R6, R7: 0.12
/// at any qbar with the default gains), the flaperon actuators 20.2/(s+20.2) (R11)
/// and the mixing (right - left)/2 of +-da_cmd (fcs_and_modes.md section 2):
/// G(s) = -0.12 * 10/(s+10) * 20.2/(s+20.2).
fn g(f_hz: f64) -> (f64, f64) {
    let w = 2.0 * PI * f_hz;
    let mag = 0.12 * 10.0 / (w * w + 100.0).sqrt() * 20.2 / (w * w + 20.2 * 20.2).sqrt();
    // Phase of the negative gain taken as +180 deg at low frequency (the table's phase
    // is unwrapped from its first frequency, where it is near +180).
    let ph = 180.0 - (w / 10.0).atan().to_degrees() - (w / 20.2).atan().to_degrees();
    (20.0 * mag.log10(), ph)
}

#[test]
fn bode_of_the_roll_command_path_matches_its_transfer_function() {
    let d = scratch("fcs_bode");
    let png = d.join("roll.png");
    let mut c = Command::new(bin("asesim"));
    c.args(["fcs", "bode"])
        .arg(root().join("configs/aircraft/f16/fcs/f16_fcs.toml"))
        .args([
            "--from",
            "p_cmd_deg",
            "--to",
            "roll.da",
            "--at",
            "qbar=38440",
        ])
        .args(["--f0", "0.5", "--f1", "5", "--n", "2", "--plot"])
        .arg(&png);
    let r = run_with_timeout(c, Duration::from_secs(60));
    assert!(
        r.status.success(),
        "asesim fcs bode failed: {}\n{}",
        r.stdout,
        r.stderr
    );
    print!("{}", r.stdout);
    let rows: Vec<Vec<f64>> = r
        .stdout
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2);
    for (row, f) in rows.iter().zip([0.5, 5.0]) {
        let (mag_db, ph) = g(f);
        // The table prints 6 significant digits of f, 4 decimals of dB and 3 of deg:
        // tolerances 1e-6 relative, 1e-4 dB, 1e-3 deg (a rounding of the last digit).
        eprintln!(
            "{f} Hz: printed {} dB {} deg, transfer function {mag_db:.6} dB {ph:.5} deg",
            row[1], row[2]
        );
        assert!((row[0] - f).abs() < 1e-6 * f);
        assert!(
            (row[1] - mag_db).abs() < 1e-4,
            "{f} Hz: {} dB vs {mag_db}",
            row[1]
        );
        assert!((row[2] - ph).abs() < 1e-3, "{f} Hz: {} deg vs {ph}", row[2]);
    }
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "the plot is not a PNG"
    );

    // A signal that is not in the diagram is an error naming it.
    let mut c = Command::new(bin("asesim"));
    c.args(["fcs", "bode"])
        .arg(root().join("configs/aircraft/f16/fcs/f16_fcs.toml"))
        .args(["--from", "p_cmd_deg", "--to", "no_such_signal"]);
    let r = run_with_timeout(c, Duration::from_secs(60));
    assert!(!r.status.success());
    assert!(r.stderr.contains("no_such_signal"), "{}", r.stderr);
}
