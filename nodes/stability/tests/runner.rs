//! The sweep's in-process capture holds exactly what a recording of the same run holds
//! (names, order, samples, time grid), so that a distributed sweep point, identified
//! from its MCAP, gives the same damping as the in-process one.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::{InProcess, Scenario};
use stability::sweep::{identify, InProcessRunner, PointRunner};
use std::path::Path;

#[test]
fn in_process_capture_equals_the_recording() {
    // Exact equality: the recorder writes f64 as shortest round-trip JSON and the
    // reader parses it back (serde_json float_roundtrip), so the samples are the same bits.
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios/oscillator.toml");
    let s = Scenario::load(&path, &[oscillator::DISCIPLINE]).unwrap();
    let d = std::env::temp_dir().join(format!("asesim-runner-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let out = d.join("osc.mcap");
    let mut rec = recorder::Recorder::create(&out, &s, &recorder::RunMeta::default()).unwrap();
    InProcess::new(&s).unwrap().run(&mut rec).unwrap();
    rec.finish(recorder::Ending::Complete).unwrap();
    let from_file = stability::record::read(&out).unwrap();
    let captured = InProcessRunner.run(&s, &[]).unwrap();
    assert_eq!(captured.names, from_file.names);
    assert_eq!(captured.t0_s, from_file.t0_s);
    assert_eq!(captured.dt_s, from_file.dt_s);
    assert_eq!(captured.data.len(), from_file.data.len());
    for (a, b) in captured.data.iter().zip(&from_file.data) {
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
    // And so the same mode, bit for bit.
    let ch = vec!["/mass_a/state:position_m".to_owned()];
    let a = identify(&captured, &ch, &Default::default())
        .unwrap()
        .0
        .unwrap();
    let b = identify(&from_file, &ch, &Default::default())
        .unwrap()
        .0
        .unwrap();
    assert_eq!(a, b);
    // A capture of chosen topics only is the same channels as selecting them.
    let some = InProcessRunner
        .run(&s, &["/mass_b/state".to_owned()])
        .unwrap();
    let sel = from_file.select("/mass_b/state").unwrap();
    assert_eq!(
        some.names,
        sel.iter()
            .map(|&i| from_file.names[i].clone())
            .collect::<Vec<_>>()
    );
}
