//! Crash safety: what a killed recorder leaves on disk, and `recover` on files cut
//! anywhere. The mcap crate's own reader (independent of ours) reads the results back.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::*;
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mcaptools-rc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn oscillator(t_end_s: f64) -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenarios/oscillator.toml");
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = t_end_s;
    Scenario::from_file(&path, text, f, &[oscillator::DISCIPLINE]).unwrap()
}

/// topic -> (log time, data) of every message, read with the mcap crate; panics unless
/// the file is finalized (summary and footer).
fn crate_read(bytes: &[u8]) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    assert!(
        mcap::Summary::read(bytes).unwrap().is_some(),
        "no summary: not finalized"
    );
    let mut out: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
    }
    out
}

/// A small deterministic generator (xorshift64*), so the offsets are the same each run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

#[test]
fn a_killed_recorder_loses_at_most_one_chunk_of_steps() {
    // kill -9 leaves on disk exactly what the recorder handed to the OS: the file's
    // bytes while the recorder is still alive, before it finalizes. Whatever step the
    // run is at, recover must keep every step but those of the open chunk:
    // recorder::chunk_steps(0.01 s) = 25 steps = CRASH_LOSS_S of simulated time.
    let s = oscillator(60.0);
    let per_chunk = recorder::chunk_steps(s.run().dt_s);
    assert_eq!(per_chunk, 25);
    let dir = scratch("kill");
    let mut rng = Rng(0x5EED_0013);
    let mut stops: Vec<u64> = (0..12).map(|_| 1 + rng.next() % s.last_step).collect();
    stops.extend([1, 24, 25, 26, 50, 51]);
    for stop in stops {
        let live = dir.join(format!("live{stop}.mcap"));
        let mut r = recorder::Recorder::create(&live, &s, &recorder::RunMeta::default()).unwrap();
        let mut ip = InProcess::new(&s).unwrap();
        ip.run_until(stop, &mut r).unwrap();
        let done = r.complete_steps();
        let on_disk = std::fs::read(&live).unwrap();
        let cut = dir.join(format!("cut{stop}.mcap"));
        std::fs::write(&cut, &on_disk).unwrap();
        drop(r);
        let out = dir.join(format!("rec{stop}.mcap"));
        let got = recover::recover(&cut, &out).unwrap();
        assert!(
            got.steps + per_chunk >= done && got.steps <= done,
            "stopped with {done} complete steps, recovered {}",
            got.steps
        );
        assert_eq!(
            got.steps % per_chunk,
            0,
            "chunks close every {per_chunk} steps"
        );
        let read = crate_read(&std::fs::read(&out).unwrap());
        if got.steps > 0 {
            assert_eq!(read.len(), 4);
        }
        for (topic, m) in &read {
            assert_eq!(m.len() as u64, got.steps, "{topic}");
        }
    }
}

#[test]
fn recover_on_a_file_cut_anywhere_keeps_an_exact_prefix_of_whole_steps() {
    let s = oscillator(20.0);
    let dir = scratch("cuts");
    let full = dir.join("full.mcap");
    let mut r = recorder::Recorder::create(&full, &s, &recorder::RunMeta::default()).unwrap();
    InProcess::new(&s).unwrap().run(&mut r).unwrap();
    r.finish(recorder::Ending::Complete).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let whole = crate_read(&bytes);
    let mut rng = Rng(0xC0FF_EE13);
    let mut offsets: Vec<usize> = (0..150)
        .map(|_| (rng.next() % bytes.len() as u64) as usize)
        .collect();
    offsets.extend([0, 1, 8, 9, 17, bytes.len() - 1, bytes.len()]);
    let (mut ok, mut refused) = (0, 0);
    let (mut first_ok, mut last_refused) = (usize::MAX, 0);
    for (i, &n) in offsets.iter().enumerate() {
        let cut = dir.join(format!("cut{i}.mcap"));
        std::fs::write(&cut, &bytes[..n]).unwrap();
        let out = dir.join(format!("rec{i}.mcap"));
        match recover::recover(&cut, &out) {
            Ok(got) => {
                ok += 1;
                first_ok = first_ok.min(n);
                let read = crate_read(&std::fs::read(&out).unwrap());
                for (topic, m) in &read {
                    assert_eq!(m.len() as u64, got.steps, "cut at {n}: {topic}");
                    assert_eq!(m[..], whole[topic][..m.len()], "cut at {n}: {topic}");
                }
                let rec = Recording::open(&out).unwrap();
                assert!(rec.truncated.is_none(), "cut at {n}: {:?}", rec.truncated);
                assert_eq!(
                    rec.metadata["asesim.end"]["complete_steps"],
                    got.steps.to_string()
                );
            }
            Err(e) => {
                refused += 1;
                last_refused = last_refused.max(n);
                assert!(e.to_string().contains(&cut.display().to_string()), "{e}");
            }
        }
    }
    assert!(ok > 100 && refused > 0, "{ok} recovered, {refused} refused");
    // Only a cut before the run's metadata (its first records) leaves nothing to recover.
    assert!(
        last_refused < first_ok && last_refused < 4096,
        "refused a cut at {last_refused}, recovered one at {first_ok}"
    );
}

#[test]
fn the_recorder_refuses_forged_messages_and_an_aborted_file_ends_at_its_last_complete_step() {
    // The attacks of issue 13 on the recorder: a payload of another kind on a channel,
    // a step beyond the run (time 999.99 s), a step already written, a second message
    // for one slot. Each is refused, and none reaches the file.
    let s = oscillator(2.0);
    let dir = scratch("forged");
    let out = dir.join("forged.mcap");
    let mut r = recorder::Recorder::create(&out, &s, &recorder::RunMeta::default()).unwrap();
    let mut ip = InProcess::new(&s).unwrap();
    ip.run_until(10, &mut r).unwrap();
    let done = r.complete_steps();
    let a = r.channel("mass_a", "state").unwrap();
    let f = r.channel("coupling", "force_on_a").unwrap();
    let state = msgs::Payload::MassState(msgs::MassState {
        position_m: 5.0,
        velocity_m_s: 0.0,
    });
    let e = r.record(f, done, 1, &state).unwrap_err().to_string();
    assert!(
        e.contains("MassState payload on a channel of Force1D"),
        "{e}"
    );
    let e = r.record(a, 99_999, 1, &state).unwrap_err().to_string();
    assert!(e.contains("outside the run"), "{e}");
    let e = r.record(a, 0, 1, &state).unwrap_err().to_string();
    assert!(e.contains("after it was recorded"), "{e}");
    // Part of the next step (one channel of four), then the same slot again.
    r.record(a, done, 1, &state).unwrap();
    let e = r.record(a, done, 1, &state).unwrap_err().to_string();
    assert!(e.contains("a second message"), "{e}");
    r.finish(recorder::Ending::Aborted("forged".into()))
        .unwrap();
    let read = crate_read(&std::fs::read(&out).unwrap());
    assert_eq!(read.len(), 4);
    for (topic, m) in &read {
        // Every complete step, nothing after it: not the part of step `done`.
        assert_eq!(m.len() as u64, done, "{topic}");
        assert_eq!(m.last().unwrap().0, (done - 1) * 10_000_000, "{topic}");
    }
}
