//! The recorder's writing moved to a thread of its own and its JSON into reused buffers
//! (issue 14, item 3) without changing a recorded bit:
//! - threaded and inline writing give the same file, byte for byte;
//! - every message (topic, sequence, times, JSON bytes) and where every chunk closes
//!   are those the recorder of commit e3a6ca1 (before the change) wrote: an FNV-1a 64
//!   hash of them, computed with that commit's recorder on the same scenarios (held
//!   constants below; the metadata, which holds the scenario's path, is left out so
//!   that the hash does not depend on where the repository is). A change of a model's
//!   results on purpose changes them: recompute them then with the recorder of before
//!   (`eprintln` prints them);
//! - the reused-buffer JSON equals [`msgs::Payload::to_json`] for every payload kind
//!   recorded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario, Sink};
use recorder::foxglove::FoxgloveOptions;
use recorder::{Ending, Recorder, RunMeta};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("recorder-same-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(file: &str, t_end_s: f64) -> Scenario {
    let path = root().join("configs/scenarios").join(file);
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = t_end_s;
    let d = [
        rigid::DISCIPLINE,
        aero::DISCIPLINE,
        elastic::DISCIPLINE,
        strip::DISCIPLINE,
        oscillator::DISCIPLINE,
    ];
    Scenario::from_file(&path, text, f, &d).unwrap()
}

fn record(s: &Scenario, out: &Path, foxglove: bool, threaded: bool) {
    let opt = foxglove.then(FoxgloveOptions::default);
    let mut r = Recorder::create_with_foxglove(out, s, &RunMeta::default(), opt.as_ref()).unwrap();
    assert!(r.set_writer_thread(threaded) == threaded);
    InProcess::new(s).unwrap().run(&mut r).unwrap();
    r.finish(Ending::Complete).unwrap();
}

struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
        // The length too, so that concatenations differ.
        for &x in &(b.len() as u64).to_le_bytes() {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// Hash of every message and every chunk of `path` (see the module docs).
fn recorded_hash(path: &Path) -> (u64, usize) {
    let bytes = std::fs::read(path).unwrap();
    let mut h = Fnv::new();
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        h.bytes(m.channel.topic.as_bytes());
        h.bytes(&m.sequence.to_le_bytes());
        h.bytes(&m.log_time.to_le_bytes());
        h.bytes(&m.publish_time.to_le_bytes());
        h.bytes(&m.data);
        n += 1;
    }
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // Where the chunks close (the writer's flushes): with the same messages, the same
    // calls of the same writer, so the same compressed bytes (threaded and inline are
    // compared byte for byte above). Their sizes are left out: the first chunk holds
    // the schemas, which change with the message docs.
    for c in &summary.chunk_indexes {
        h.bytes(&c.message_start_time.to_le_bytes());
        h.bytes(&c.message_end_time.to_le_bytes());
        h.bytes(c.compression.as_bytes());
    }
    (h.0, n)
}

/// (scenario, t_end_s, hash and messages with commit e3a6ca1), without the Foxglove
/// channels (whose drawing changes on purpose from time to time).
const HELD: &[(&str, f64, u64, usize)] = &[
    ("oscillator.toml", 20.0, 0x559f_0b32_711c_ed40, 8004),
    ("f16_level.toml", 2.0, 0xa5b7_b8d9_56f5_d605, 1005),
    ("goland_flutter.toml", 0.5, 0x4a46_0fc5_d93f_ae16, 753),
];

#[test]
fn threaded_and_inline_give_the_same_file_and_the_bytes_of_before() {
    let dir = scratch("files");
    let mut fresh = Vec::new();
    for (i, &(file, t_end_s, hash, n)) in HELD.iter().enumerate() {
        let s = scenario(file, t_end_s);
        for fox in [false, true] {
            let a = dir.join(format!("{i}-{fox}-thread.mcap"));
            let b = dir.join(format!("{i}-{fox}-inline.mcap"));
            record(&s, &a, fox, true);
            record(&s, &b, fox, false);
            let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
            assert!(
                ba == bb,
                "{file} (Foxglove {fox}): threaded and inline files differ"
            );
            if !fox {
                let got = recorded_hash(&a);
                eprintln!("{file}: hash {:#018x}, {} messages", got.0, got.1);
                fresh.push((file, got, (hash, n)));
            }
        }
    }
    for (file, got, held) in fresh {
        assert_eq!(
            got, held,
            "{file}: recorded bytes changed from commit e3a6ca1's"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Checks the reused-buffer JSON of every payload a run records against `to_json`.
struct JsonCheck {
    buf: Vec<u8>,
    kinds: std::collections::BTreeSet<&'static str>,
    n: usize,
}

impl Sink for JsonCheck {
    fn message(
        &mut self,
        _node: usize,
        _port: usize,
        _step: u64,
        _stage: u8,
        payload: &msgs::Payload,
    ) -> Result<(), String> {
        recorder::payload_json_into(payload, &mut self.buf).map_err(|e| e.to_string())?;
        let want = payload.to_json().map_err(|e| e.to_string())?;
        if self.buf != want {
            return Err(format!(
                "{}: {} != {}",
                payload.kind().name(),
                String::from_utf8_lossy(&self.buf),
                String::from_utf8_lossy(&want)
            ));
        }
        self.kinds.insert(payload.kind().name());
        self.n += 1;
        Ok(())
    }
}

#[test]
fn reused_buffer_json_is_to_json_for_every_recorded_kind() {
    let mut check = JsonCheck {
        buf: Vec::new(),
        kinds: Default::default(),
        n: 0,
    };
    for (file, t) in [
        ("oscillator.toml", 1.0),
        ("f16_level.toml", 0.2),
        ("goland_flutter.toml", 0.1),
    ] {
        InProcess::new(&scenario(file, t))
            .unwrap()
            .run(&mut check)
            .unwrap();
    }
    // A non-finite value (serde_json writes null) and an empty vector too.
    for p in [
        msgs::Payload::MassState(msgs::MassState {
            position_m: f64::NAN,
            velocity_m_s: f64::INFINITY,
        }),
        msgs::Payload::FcsSignals(msgs::FcsSignals {
            names: vec!["a\"b\\c".into()],
            values: vec![],
        }),
    ] {
        check.message(0, 0, 0, 1, &p).unwrap();
    }
    assert!(check.n > 1000, "{} messages", check.n);
    assert!(check.kinds.len() >= 6, "{:?}", check.kinds);
}
