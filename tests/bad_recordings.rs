//! Hostile recordings: a corpus made here from a real recording (empty, truncated at
//! several offsets, random bytes, a flipped byte inside a chunk with its CRC left
//! wrong, a record shifted by a byte with the CRC recomputed, a chunk claiming an
//! uncompressed size of 8.5e18 bytes, a foreign MCAP with asesim's channel names but no
//! asesim metadata, bad JSON in a message, a string in a numeric field), fed to every
//! command that reads a recording (nodes/cli/src/main.rs: info, export, assess, plot,
//! compare both ways, foxglove, recover, rerun, and a replay node in `run`). Each must
//! exit 0 or 1 (never 101 = panic, 134 = abort, nor a signal), name the file, and exit
//! 0 only with a warning (reading the sound part of a cut or damaged file).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, root, run_with_timeout, scratch, Ran};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const T: Duration = Duration::from_secs(120);

/// Top-level records of an MCAP file: (offset, opcode, body range).
fn records(b: &[u8]) -> Vec<(usize, u8, std::ops::Range<usize>)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= b.len() {
        let op = b[pos];
        let len = u64::from_le_bytes(b[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let body = pos + 9..pos + 9 + len;
        out.push((pos, op, body.clone()));
        if op == 0x02 {
            break;
        }
        pos = body.end;
    }
    out
}

/// The n-th chunk record (opcode 6): (offset, body range).
fn chunk(b: &[u8], n: usize) -> (usize, std::ops::Range<usize>) {
    let (at, _, body) = records(b)
        .into_iter()
        .filter(|r| r.1 == 0x06)
        .nth(n)
        .unwrap();
    (at, body)
}

/// How a rewrite changes a message: (topic, index on its channel, data) -> new data.
type Edit = dyn Fn(&str, usize, &[u8]) -> Vec<u8>;

/// The recording rewritten with the mcap crate (uncompressed chunks of 4 KiB), its
/// messages passed through `edit(topic, index, data)`, with or without its metadata.
fn rewrite(good: &[u8], metadata: bool, edit: &Edit) -> Vec<u8> {
    let summary = mcap::Summary::read(good).unwrap().unwrap();
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(4096))
            .create(&mut buf)
            .unwrap();
        if metadata {
            for idx in &summary.metadata_indexes {
                w.write_metadata(&mcap::read::metadata(good, idx).unwrap())
                    .unwrap();
            }
            // The files the run read (for `asesim rerun`).
            for idx in &summary.attachment_indexes {
                w.attach(&mcap::read::attachment(good, idx).unwrap())
                    .unwrap();
            }
        }
        let mut index: BTreeMap<String, usize> = BTreeMap::new();
        let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
        for m in mcap::MessageStream::new(good).unwrap() {
            let m = m.unwrap();
            let id = match ids.get(&m.channel.id) {
                Some(&id) => id,
                None => {
                    let s = m.channel.schema.as_ref().unwrap();
                    let sid = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
                    let id = w
                        .add_channel(
                            sid,
                            &m.channel.topic,
                            &m.channel.message_encoding,
                            &m.channel.metadata,
                        )
                        .unwrap();
                    ids.insert(m.channel.id, id);
                    id
                }
            };
            let i = index.entry(m.channel.topic.clone()).or_default();
            let data = edit(&m.channel.topic, *i, &m.data);
            *i += 1;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                },
                &data,
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    buf.into_inner()
}

fn same(_: &str, _: usize, d: &[u8]) -> Vec<u8> {
    d.to_vec()
}

fn crc32(b: &[u8]) -> u32 {
    // CRC-32 (IEEE, reflected), as MCAP uses: bit by bit, a test needs no speed.
    let mut c = !0u32;
    for &x in b {
        c ^= u32::from(x);
        for _ in 0..8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// One case of the corpus: its name, the bytes, and a phrase the error or warning
/// of every command must contain (beside the file's name).
struct Case {
    name: &'static str,
    bytes: Vec<u8>,
    says: &'static str,
}

fn corpus(good: &[u8]) -> Vec<Case> {
    let mut v = Vec::new();
    v.push(Case {
        name: "empty",
        bytes: Vec::new(),
        says: "empty",
    });
    for (name, n) in [
        ("cut_in_magic", 5),
        ("cut_in_header", 20),
        ("cut_at_a_third", good.len() / 3),
        ("cut_at_half", good.len() / 2),
        ("cut_in_summary", good.len() - 40),
    ] {
        v.push(Case {
            name,
            bytes: good[..n].to_vec(),
            says: if n < 8 { "not an MCAP file" } else { "" },
        });
    }
    let mut x = 0x1357_9BDF_u64;
    let mut noise = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x >> 24) as u8
            })
            .collect()
    };
    v.push(Case {
        name: "random_bytes",
        bytes: noise(4096),
        says: "not an MCAP file",
    });
    let mut b = b"\x89MCAP0\r\n".to_vec();
    b.extend(noise(4096));
    v.push(Case {
        name: "magic_then_random_bytes",
        bytes: b,
        says: "",
    });
    // Uncompressed chunks, so one byte of a message can be changed in place.
    let plain = rewrite(good, true, &same);
    let (_, body) = chunk(&plain, 3);
    let mut b = plain.clone();
    // A digit in the middle of the chunk's records, its CRC left as it was.
    let mid = body.start + (body.end - body.start) / 2;
    let at = (mid..body.end).find(|&i| b[i].is_ascii_digit()).unwrap();
    b[at] = if b[at] == b'7' { b'3' } else { b'7' };
    v.push(Case {
        name: "flipped_byte_crc_wrong",
        bytes: b,
        says: "CRC mismatch",
    });
    // A zero byte inserted before the chunk's second record: every length that covers
    // it grows by one and the CRC is recomputed, so only the framing is wrong.
    let (at, body) = chunk(&plain, 3);
    let hdr = 8 + 8 + 8 + 4 + 4 + plain[body.start + 28] as usize + 8;
    let recs = body.start + hdr;
    let first_len = u64::from_le_bytes(plain[recs + 1..recs + 9].try_into().unwrap()) as usize;
    let second = recs + 9 + first_len;
    let mut b = plain[..second].to_vec();
    b.push(0);
    b.extend_from_slice(&plain[second..]);
    let bump = |b: &mut Vec<u8>, at: usize| {
        let v = u64::from_le_bytes(b[at..at + 8].try_into().unwrap()) + 1;
        b[at..at + 8].copy_from_slice(&v.to_le_bytes());
    };
    bump(&mut b, at + 1); // the chunk record's length
    bump(&mut b, body.start + 16); // uncompressed_size
    bump(&mut b, recs - 8); // the records' length
    let crc = crc32(&b[recs..body.end + 1]);
    b[body.start + 24..body.start + 28].copy_from_slice(&crc.to_le_bytes());
    v.push(Case {
        name: "record_shifted_crc_recomputed",
        bytes: b,
        says: "damaged",
    });
    // The zstd chunk of the real file claiming 8.5e18 bytes (the size of the issue).
    let (_, body) = chunk(good, 2);
    let mut b = good.to_vec();
    b[body.start + 16..body.start + 24]
        .copy_from_slice(&8_512_414_857_066_264_640u64.to_le_bytes());
    v.push(Case {
        name: "huge_uncompressed_size",
        bytes: b,
        says: "uncompressed_size",
    });
    v.push(Case {
        name: "foreign_no_asesim_metadata",
        bytes: rewrite(good, false, &same),
        says: "not an asesim recording",
    });
    v.push(Case {
        name: "bad_json",
        bytes: rewrite(good, true, &|t, i, d| {
            if t == "/mass_a/state" && i == 5 {
                br#"{"position_m": 1.0,"#.to_vec()
            } else {
                d.to_vec()
            }
        }),
        says: "message 5 of channel /mass_a/state",
    });
    v.push(Case {
        name: "string_in_numeric_field",
        bytes: rewrite(good, true, &|t, i, d| {
            if t == "/mass_a/state" && i == 5 {
                br#"{"position_m": "abc", "velocity_m_s": 0.0}"#.to_vec()
            } else {
                d.to_vec()
            }
        }),
        says: "message 5 of channel /mass_a/state",
    });
    v
}

/// Every command that reads a recording, on `f` (`good` the intact recording).
fn commands(f: &Path, good: &Path, dir: &Path, rerun: bool) -> Vec<(String, Command)> {
    let a = |args: &[&str], paths: &[&Path], tail: &[&str]| {
        let mut c = Command::new(bin("asesim"));
        c.args(args).args(paths).args(tail);
        c
    };
    let out = |n: &str| dir.join(n).display().to_string();
    let mut v = vec![
        ("info".to_owned(), a(&["info"], &[f], &[])),
        (
            "export".into(),
            a(&["export"], &[f], &["--csv", &out("csv")]),
        ),
        ("assess".into(), a(&["assess"], &[f], &[])),
        (
            "plot".into(),
            a(
                &["plot"],
                &[f],
                &[
                    "--channel",
                    "/mass_a/state:position_m",
                    "--out",
                    &out("p.png"),
                ],
            ),
        ),
        ("compare".into(), a(&["compare"], &[f, good], &[])),
        ("compare (second)".into(), a(&["compare"], &[good, f], &[])),
        (
            "foxglove".into(),
            a(&["foxglove"], &[f], &["--out", &out("fox.mcap")]),
        ),
        (
            "recover".into(),
            a(&["recover"], &[f], &["--out", &out("rec.mcap")]),
        ),
    ];
    if rerun {
        v.push((
            "rerun".into(),
            a(&["rerun"], &[f], &["--out", &out("rerun.mcap")]),
        ));
    }
    // A replay node standing in for mass_a, serving its recorded state from `f`.
    let text = std::fs::read_to_string(root().join("configs/scenarios/oscillator.toml"))
        .unwrap()
        .replace("t_end_s = 20.0", "t_end_s = 1.0");
    let start = text.find("[[node]]\nname = \"mass_a\"").unwrap();
    let end = text[start + 1..].find("[[node]]").unwrap() + start + 1;
    let replay = format!(
        "[[node]]\nname = \"mass_a\"\ndiscipline = \"replay\"\nmodule = \"channels\"\n[node.params]\nfile = {:?}\noutputs = {{ state = \"/mass_a/state\" }}\n\n",
        f.display().to_string()
    );
    let scen = dir.join("replay.toml");
    std::fs::write(
        &scen,
        format!("{}{}{}", &text[..start], replay, &text[end..]),
    )
    .unwrap();
    v.push((
        "run (replay node)".into(),
        a(
            &["run"],
            &[&scen],
            &["--in-process", "--out", &out("replayed.mcap")],
        ),
    ));
    v
}

#[test]
fn every_command_that_reads_a_recording_survives_the_bad_ones() {
    let d = scratch("badrec");
    let good = d.join("good.mcap");
    let mut c = Command::new(bin("asesim"));
    c.arg("run")
        .arg(root().join("configs/scenarios/oscillator.toml"))
        .args(["--in-process", "--out"])
        .arg(&good);
    let r = run_with_timeout(c, T);
    assert!(r.status.success(), "{}", r.stderr);
    let good_bytes = std::fs::read(&good).unwrap();
    // The intact file goes through every command (the replay too): the corpus's
    // failures are the damage's, not the commands'.
    let help = run_with_timeout(
        {
            let mut c = Command::new(bin("asesim"));
            c.arg("--help");
            c
        },
        T,
    );
    let rerun = help.stdout.contains("\n  rerun ");
    for (name, c) in commands(&good, &good, &d, rerun) {
        let r = run_with_timeout(c, T);
        assert!(r.status.success(), "{name} on the good file: {}", r.stderr);
    }
    let mut failures = Vec::new();
    let mut runs = 0;
    let (mut zero, mut nonzero) = (0, 0);
    for case in corpus(&good_bytes) {
        let dir = d.join(case.name);
        std::fs::create_dir_all(&dir).unwrap();
        let f: PathBuf = dir.join(format!("{}.mcap", case.name));
        std::fs::write(&f, &case.bytes).unwrap();
        let fname = f.file_name().unwrap().to_string_lossy().into_owned();
        for (cmd, c) in commands(&f, &good, &dir, rerun) {
            runs += 1;
            let r: Ran = run_with_timeout(c, T);
            let said = format!("{}{}", r.stdout, r.stderr);
            let why = match r.status.code() {
                None => Some(format!("killed by a signal ({:?})", r.status)),
                Some(0 | 1) if said.contains("panicked") || said.contains("memory allocation") => {
                    Some("a panic or allocation failure was printed".into())
                }
                Some(0) => {
                    zero += 1;
                    let warned = said.contains("warning")
                        || said.contains("WARNING")
                        || said.contains("note:")
                        || said.contains("stopped at offset");
                    (!warned).then(|| "exit 0 without a warning".to_owned())
                }
                Some(1) => {
                    nonzero += 1;
                    None
                }
                Some(n) => Some(format!("exit status {n}")),
            };
            let why = why
                .or_else(|| (!said.contains(&fname)).then(|| "the file is not named".to_owned()));
            let why = why.or_else(|| {
                (!said.contains(case.says)).then(|| format!("{:?} is not said", case.says))
            });
            if let Some(w) = why {
                failures.push(format!("{} / {cmd}: {w}:\n{said}", case.name));
            }
        }
    }
    eprintln!("{runs} runs: {zero} exited 0 with a warning, {nonzero} exited 1");
    assert!(
        failures.is_empty(),
        "{} of {runs} runs failed:\n{}",
        failures.len(),
        failures.join("\n---\n")
    );
    assert!(runs >= 14 * 10, "{runs} runs");
}
