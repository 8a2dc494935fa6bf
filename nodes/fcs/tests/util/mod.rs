//! Test helpers: write a diagram to a file, run it under the lockstep's staged RK4.
#![allow(dead_code)]

use fcs::FcsModule;
use lockstep::{Participant, Progress};
use msgs::Payload;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

static N: AtomicUsize = AtomicUsize::new(0);

/// Writes `text` to a fresh file `name` in a fresh temporary folder; returns its path.
pub fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "fcs-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

pub fn library_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/fcs/library.toml")
}

/// Loads a diagram from text.
pub fn load(text: &str) -> Result<FcsModule, fcs::FcsError> {
    let p = write("diagram.toml", text);
    FcsModule::load(&p, &Default::default())
}

/// Runs a diagram with no input ports from t = 0 in steps of `dt` for `steps` steps
/// through lockstep::Participant (the real RK4 stages); returns, for each step
/// boundary, the values of its first output (an FcsSignals port).
pub fn run(text: &str, dt: f64, steps: u64) -> Vec<Vec<f64>> {
    let m = load(text).unwrap_or_else(|e| panic!("{e}"));
    run_module(m, dt, steps)
}

pub fn run_module(m: FcsModule, dt: f64, steps: u64) -> Vec<Vec<f64>> {
    let mut p = Participant::new("fcs", Box::new(m), 0.0, dt, steps).unwrap();
    let mut out = Vec::new();
    assert_eq!(p.advance(&mut out).unwrap(), Progress::Finished);
    out.iter()
        .filter(|o| o.stage == 1 && o.port == 0)
        .map(|o| match &o.payload {
            Payload::FcsSignals(s) => s.values.clone(),
            other => panic!("expected FcsSignals, got {other:?}"),
        })
        .collect()
}

/// The error text of loading `text`.
pub fn load_err(text: &str) -> String {
    match load(text) {
        Ok(_) => panic!("the diagram loaded, but an error was expected"),
        Err(e) => e.to_string(),
    }
}
