//! `asesim bench --recording`: what recording costs an in-process run, and what each
//! encoding would cost (issue 14, item 3; BENCHMARKS.md "Recording cost").
//!
//! Side by side, alternating, each repeated until `--min-wall-s` has passed:
//! - the run with nothing recorded ([`NullSink`]);
//! - recorded as `asesim run --in-process` records (the writer on its own thread);
//! - recorded with the writer in the run's thread (the recorder before issue 14 did
//!   this work there: the same bytes, see `nodes/recorder/tests/same_bytes.rs`).
//!
//! For each: wall time per step, the run thread's CPU time per step and the process's
//! (every thread). The recording's share of the step is (recorded - bare) / recorded.
//!
//! Then, over every stage-1 message of the run (captured once), the cost per message
//! and the size of each encoding: JSON as recorded (`Payload::to_json`, a fresh vector,
//! and into a reused buffer), the recorder's wire copy (bincode into a reused buffer,
//! what the run thread now does per message), and protobuf (proto3 wire format with
//! the fields numbered in declaration order, doubles as `fixed64`, vectors packed,
//! `[f64; 3]` elements flattened: what a `.proto` of these messages would give; the
//! descriptors, a constant few kB per file, are not counted); and the whole write of
//! each through the MCAP writer as the recorder sets it up (zstd level 1, no zstd
//! threads; level 3 and no compression beside), into memory: cost per message and
//! bytes per simulated second.

use anyhow::{anyhow, Context, Result};
use lockstep::{InProcess, NullSink, Scenario, Sink};
use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use msgs::Payload;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Every stage-1 message of a run: (channel index, step, payload).
struct Capture {
    node_offset: Vec<usize>,
    messages: Vec<(usize, u64, Payload)>,
}

impl Sink for Capture {
    fn message(
        &mut self,
        node: usize,
        port: usize,
        step: u64,
        stage: u8,
        payload: &Payload,
    ) -> Result<(), String> {
        if stage == 1 {
            let off = self.node_offset.get(node).copied().unwrap_or(0);
            self.messages.push((off + port, step, payload.clone()));
        }
        Ok(())
    }
}

/// CPU time (user + system) of the calling thread, s (`/proc/thread-self/stat`, ticks
/// of 1/100 s).
fn thread_cpu_s() -> Result<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/stat")?;
    let rest = text
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow!("/proc/thread-self/stat: no command name"))?;
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .map(|x| x.parse::<f64>().unwrap_or(0.0))
        .collect();
    Ok(f.iter().sum::<f64>() * 0.01)
}

#[derive(Default, Clone, Copy)]
struct Tally {
    wall_s: f64,
    thread_cpu_s: f64,
    process_cpu_s: f64,
    steps: u64,
}

impl Tally {
    fn per_step_us(&self, x: f64) -> f64 {
        x / self.steps.max(1) as f64 * 1e6
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Case {
    Bare,
    Threaded,
    Inline,
}

fn run_case(s: &Scenario, case: Case, out: &Path) -> Result<Tally> {
    let mut ip = InProcess::new(s)?;
    let mut rec = match case {
        Case::Bare => None,
        Case::Threaded | Case::Inline => {
            let mut r = recorder::Recorder::create(out, s, &recorder::RunMeta::default())
                .map_err(|e| anyhow!("{e}"))?;
            r.set_writer_thread(case == Case::Threaded);
            Some(r)
        }
    };
    let (c0, p0) = (thread_cpu_s()?, super::cpu_times()?.0);
    let t = Instant::now();
    match rec.as_mut() {
        None => ip.run(&mut NullSink)?,
        Some(r) => ip.run(r)?,
    }
    if let Some(r) = rec.as_mut() {
        r.finish(recorder::Ending::Complete)
            .map_err(|e| anyhow!("{e}"))?;
    }
    let wall_s = t.elapsed().as_secs_f64();
    let (c1, p1) = (thread_cpu_s()?, super::cpu_times()?.0);
    Ok(Tally {
        wall_s,
        thread_cpu_s: c1 - c0,
        process_cpu_s: p1 - p0,
        steps: s.last_step.max(1),
    })
}

pub fn run(scenario: &Path, steps: u64, min_wall_s: f64) -> Result<()> {
    let (s, _tmp) = super::with_steps(scenario, steps, "rec")?;
    let dir = std::env::temp_dir().join(format!("asesim-bench-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let _clean = super::TempDir(dir.clone());
    let out = dir.join("bench.mcap");
    let sim_s = steps as f64 * s.run().dt_s;
    println!(
        "== asesim bench --recording: {} ({} nodes, {} channels, dt = {} s, {} steps = {} s simulated) ==",
        scenario.display(),
        s.nodes.len(),
        s.nodes.iter().map(|n| n.outputs.len()).sum::<usize>(),
        s.run().dt_s,
        steps,
        sim_s
    );

    // 1. The run with and without recording, alternating.
    let cases = [Case::Bare, Case::Threaded, Case::Inline];
    let mut tally = [Tally::default(); 3];
    let t = Instant::now();
    let mut file_bytes = 0;
    while t.elapsed().as_secs_f64() < 3.0 * min_wall_s || tally[0].steps == 0 {
        for (i, &c) in cases.iter().enumerate() {
            let r = run_case(&s, c, &out)?;
            tally[i].wall_s += r.wall_s;
            tally[i].thread_cpu_s += r.thread_cpu_s;
            tally[i].process_cpu_s += r.process_cpu_s;
            tally[i].steps += r.steps;
            if c == Case::Threaded {
                file_bytes = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
            }
        }
    }
    println!();
    println!(
        "{:<44} {:>10} {:>14} {:>15} {:>11}",
        "in-process run", "us/step", "run thread cpu", "process cpu", "recording"
    );
    let bare = tally[0].per_step_us(tally[0].wall_s);
    for (i, name) in [
        "nothing recorded",
        "recorded (writer thread: asesim run)",
        "recorded (writer in the run thread)",
    ]
    .iter()
    .enumerate()
    {
        let x = &tally[i];
        let wall = x.per_step_us(x.wall_s);
        let share = if i == 0 {
            "-".to_owned()
        } else {
            format!("{:.1} %", 100.0 * (wall - bare) / wall)
        };
        println!(
            "{:<44} {:>10.2} {:>11.2} us {:>12.2} us {:>11}",
            name,
            wall,
            x.per_step_us(x.thread_cpu_s),
            x.per_step_us(x.process_cpu_s),
            share
        );
    }
    println!(
        "recording = (recorded - nothing recorded) / recorded, wall time per step; {} runs of each; the file: {:.0} bytes per simulated second",
        tally[0].steps / s.last_step.max(1),
        file_bytes as f64 / sim_s
    );

    // 2. The encodings, per message.
    let node_offset = s
        .nodes
        .iter()
        .scan(0, |acc, n| {
            let o = *acc;
            *acc += n.outputs.len();
            Some(o)
        })
        .collect();
    let mut cap = Capture {
        node_offset,
        messages: Vec::new(),
    };
    InProcess::new(&s)?.run(&mut cap)?;
    let msgs = cap.messages;
    let n = msgs.len().max(1) as f64;
    let reps = (200_000 / msgs.len().max(1)).max(5);
    // The fastest pass: the least disturbed by the other work of a shared machine.
    let time = |f: &mut dyn FnMut(&Payload, &mut Vec<u8>) -> usize| -> (f64, f64) {
        let mut buf = Vec::new();
        let (mut bytes, mut best) = (0, f64::INFINITY);
        for _ in 0..reps {
            bytes = 0;
            let t = Instant::now();
            for (_, _, p) in &msgs {
                bytes += f(p, &mut buf);
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        (best / n * 1e9, bytes as f64 / n)
    };
    let json_fresh = time(&mut |p, _| p.to_json().map(|v| v.len()).unwrap_or(0));
    let json_reused = time(&mut |p, b| {
        let _ = recorder::payload_json_into(p, b);
        b.len()
    });
    let wire = time(&mut |p, b| {
        msgs::encode_into("", 0, 1, p, b);
        b.len()
    });
    let proto = time(&mut |p, b| {
        b.clear();
        let _ = proto_encode(p, b);
        b.len()
    });
    println!();
    println!(
        "{} messages a run ({:.1} a step); encoding cost per message (the mean over every message, fastest of {reps} passes):",
        msgs.len(),
        n / steps.max(1) as f64
    );
    println!("{:<58} {:>10} {:>12}", "encoding", "ns/msg", "bytes/msg");
    for (name, (ns, b)) in [
        ("JSON, Payload::to_json (a new vector each)", json_fresh),
        (
            "JSON, into a reused buffer (the recorder's writer)",
            json_reused,
        ),
        ("bincode into a reused buffer (the run thread's copy)", wire),
        ("protobuf (proto3 wire format)", proto),
    ] {
        println!("{name:<58} {ns:>10.1} {b:>12.1}");
    }

    // 3. The whole write through MCAP, per message, into memory.
    println!();
    println!(
        "{:<34} {:>14} {:>16} {:>18}",
        "MCAP write (encode + frame + compress)", "ns/msg", "bytes/msg", "bytes/sim. second"
    );
    for (enc, level) in [
        ("json", Some(1)),
        ("json", Some(3)),
        ("json", None),
        ("protobuf", Some(1)),
        ("protobuf", Some(3)),
        ("protobuf", None),
    ] {
        let (ns, bytes) = mcap_write(&msgs, &s, enc, level)?;
        println!(
            "{:<34} {:>14.1} {:>16.1} {:>18.0}",
            format!(
                "{enc}, {}",
                level.map_or("uncompressed".to_owned(), |l| format!("zstd {l}"))
            ),
            ns,
            bytes / n,
            bytes / sim_s
        );
    }
    Ok(())
}

/// Writes every message through an MCAP writer set up as the recorder's (chunks closed
/// every `recorder::chunk_steps`), encoding each as `enc`, into memory; the fastest
/// of 5: (ns per message, bytes written).
fn mcap_write(
    msgs: &[(usize, u64, Payload)],
    s: &Scenario,
    enc: &str,
    level: Option<u32>,
) -> Result<(f64, f64)> {
    let mut best = f64::INFINITY;
    let mut bytes = 0.0;
    for _ in 0..5 {
        let mut cur = std::io::Cursor::new(Vec::new());
        let t = Instant::now();
        write_once(msgs, s, enc, level, &mut cur)?;
        best = best.min(t.elapsed().as_secs_f64() / msgs.len().max(1) as f64 * 1e9);
        bytes = cur.get_ref().len() as f64;
    }
    Ok((best, bytes))
}

fn write_once(
    msgs: &[(usize, u64, Payload)],
    s: &Scenario,
    enc: &str,
    level: Option<u32>,
    cur: &mut std::io::Cursor<Vec<u8>>,
) -> Result<()> {
    let mc = |e: mcap::McapError| anyhow!("MCAP: {e}");
    let per_chunk = recorder::chunk_steps(s.run().dt_s);
    let mut w = WriteOptions::new()
        .compression(level.map(|_| Compression::Zstd))
        .compression_level(level.unwrap_or(0))
        .compression_threads(0)
        .profile("")
        .create(cur)
        .map_err(mc)?;
    let schema_encoding = if enc == "json" {
        "jsonschema"
    } else {
        "protobuf"
    };
    let mut ids = BTreeMap::new();
    let channels = msgs.iter().map(|m| m.0).max().map_or(0, |x| x + 1);
    for c in 0..channels {
        let sid = w
            .add_schema(&format!("s{c}"), schema_encoding, b"")
            .map_err(mc)?;
        let id = w
            .add_channel(sid, &format!("/c{c}"), enc, &BTreeMap::new())
            .map_err(mc)?;
        ids.insert(c, id);
    }
    let mut buf = Vec::new();
    let mut last_step = 0;
    for (seq, (c, step, p)) in msgs.iter().enumerate() {
        if *step != last_step && step % per_chunk == 0 {
            w.flush().map_err(mc)?;
        }
        last_step = *step;
        if enc == "json" {
            recorder::payload_json_into(p, &mut buf).map_err(|e| anyhow!("{e}"))?;
        } else {
            buf.clear();
            proto_encode(p, &mut buf)?;
        }
        let t_ns = step * 1_000_000;
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: ids.get(c).copied().unwrap_or(0),
                sequence: seq as u32,
                log_time: t_ns,
                publish_time: t_ns,
            },
            &buf,
        )
        .map_err(mc)?;
    }
    w.finish().map_err(mc)?;
    Ok(())
}

// ---- protobuf (proto3 wire format) through serde, for the measurement ----

/// The proto3 encoding of the payload's inner struct (fields numbered from 1 in
/// declaration order).
fn proto_encode(p: &Payload, out: &mut Vec<u8>) -> Result<()> {
    p.serialize_inner(out)
}

trait Inner {
    fn serialize_inner(&self, out: &mut Vec<u8>) -> Result<()>;
}

impl Inner for Payload {
    fn serialize_inner(&self, out: &mut Vec<u8>) -> Result<()> {
        use serde::Serialize;
        self.serialize(Top { out })
            .map_err(|e| anyhow!("protobuf: {e}"))
    }
}

#[derive(Debug)]
struct PErr(String);
impl std::fmt::Display for PErr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for PErr {}
impl serde::ser::Error for PErr {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        PErr(msg.to_string())
    }
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn tag(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, (u64::from(field) << 3) | u64::from(wire));
}

/// Inserts the varint length of `out[start..]` before it (a length-delimited field
/// whose tag is already written).
fn close_len(out: &mut Vec<u8>, start: usize) {
    let len = (out.len() - start) as u64;
    let mut v = Vec::with_capacity(2);
    varint(&mut v, len);
    let n = v.len();
    out.extend_from_slice(&v);
    out[start..].rotate_right(n);
}

macro_rules! unsupported {
    ($($f:ident($($t:ty),*)),* $(,)?) => {
        $(fn $f(self, $(_: $t),*) -> Result<Self::Ok, PErr> {
            Err(PErr(concat!("protobuf: ", stringify!($f), " is not used by the payloads").into()))
        })*
    };
}

/// The payload enum: its newtype variant is the message.
struct Top<'a> {
    out: &'a mut Vec<u8>,
}

impl<'a> serde::Serializer for Top<'a> {
    type Ok = ();
    type Error = PErr;
    type SerializeSeq = serde::ser::Impossible<(), PErr>;
    type SerializeTuple = serde::ser::Impossible<(), PErr>;
    type SerializeTupleStruct = serde::ser::Impossible<(), PErr>;
    type SerializeTupleVariant = serde::ser::Impossible<(), PErr>;
    type SerializeMap = serde::ser::Impossible<(), PErr>;
    type SerializeStruct = Msg<'a>;
    type SerializeStructVariant = serde::ser::Impossible<(), PErr>;
    fn serialize_newtype_variant<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        value: &T,
    ) -> Result<(), PErr> {
        value.serialize(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Msg<'a>, PErr> {
        Ok(Msg {
            out: self.out,
            field: 0,
        })
    }
    unsupported!(
        serialize_bool(bool),
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_u64(u64),
        serialize_f32(f32),
        serialize_f64(f64),
        serialize_char(char),
        serialize_str(&str),
        serialize_bytes(&[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(&'static str),
        serialize_unit_variant(&'static str, u32, &'static str),
    );
    fn serialize_some<T: ?Sized + serde::Serialize>(self, v: &T) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_newtype_struct<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, PErr> {
        Err(PErr("protobuf: a payload is a struct".into()))
    }
}

/// A message: its fields numbered from 1.
struct Msg<'a> {
    out: &'a mut Vec<u8>,
    field: u32,
}

impl serde::ser::SerializeStruct for Msg<'_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_field<T: ?Sized + serde::Serialize>(
        &mut self,
        _: &'static str,
        value: &T,
    ) -> Result<(), PErr> {
        self.field += 1;
        value.serialize(Field {
            out: self.out,
            field: self.field,
        })
    }
    fn end(self) -> Result<(), PErr> {
        Ok(())
    }
}

/// One field's value.
struct Field<'a> {
    out: &'a mut Vec<u8>,
    field: u32,
}

impl<'a> Field<'a> {
    fn int(self, v: u64) -> Result<(), PErr> {
        if v != 0 {
            tag(self.out, self.field, 0);
            varint(self.out, v);
        }
        Ok(())
    }
}

impl<'a> serde::Serializer for Field<'a> {
    type Ok = ();
    type Error = PErr;
    type SerializeSeq = Repeated<'a>;
    type SerializeTuple = Repeated<'a>;
    type SerializeTupleStruct = serde::ser::Impossible<(), PErr>;
    type SerializeTupleVariant = serde::ser::Impossible<(), PErr>;
    type SerializeMap = serde::ser::Impossible<(), PErr>;
    type SerializeStruct = Nested<'a>;
    type SerializeStructVariant = serde::ser::Impossible<(), PErr>;
    fn serialize_bool(self, v: bool) -> Result<(), PErr> {
        self.int(u64::from(v))
    }
    fn serialize_u8(self, v: u8) -> Result<(), PErr> {
        self.int(u64::from(v))
    }
    fn serialize_u16(self, v: u16) -> Result<(), PErr> {
        self.int(u64::from(v))
    }
    fn serialize_u32(self, v: u32) -> Result<(), PErr> {
        self.int(u64::from(v))
    }
    fn serialize_u64(self, v: u64) -> Result<(), PErr> {
        self.int(v)
    }
    fn serialize_i64(self, v: i64) -> Result<(), PErr> {
        self.int(v as u64)
    }
    fn serialize_i32(self, v: i32) -> Result<(), PErr> {
        self.int(v as i64 as u64)
    }
    fn serialize_f64(self, v: f64) -> Result<(), PErr> {
        // proto3 leaves a zero scalar out.
        if v.to_bits() != 0 {
            tag(self.out, self.field, 1);
            self.out.extend_from_slice(&v.to_le_bytes());
        }
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), PErr> {
        tag(self.out, self.field, 2);
        varint(self.out, v.len() as u64);
        self.out.extend_from_slice(v.as_bytes());
        Ok(())
    }
    fn serialize_none(self) -> Result<(), PErr> {
        Ok(())
    }
    fn serialize_some<T: ?Sized + serde::Serialize>(self, v: &T) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_unit_variant(self, _: &'static str, i: u32, _: &'static str) -> Result<(), PErr> {
        self.int(u64::from(i))
    }
    fn serialize_newtype_struct<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Repeated<'a>, PErr> {
        Ok(Repeated::new(self.out, self.field))
    }
    fn serialize_tuple(self, _: usize) -> Result<Repeated<'a>, PErr> {
        Ok(Repeated::new(self.out, self.field))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Nested<'a>, PErr> {
        tag(self.out, self.field, 2);
        let start = self.out.len();
        Ok(Nested {
            msg: Msg {
                out: self.out,
                field: 0,
            },
            start,
        })
    }
    unsupported!(
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_f32(f32),
        serialize_char(char),
        serialize_bytes(&[u8]),
        serialize_unit(),
        serialize_unit_struct(&'static str),
    );
    fn serialize_newtype_variant<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        v: &T,
    ) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, PErr> {
        Err(PErr(
            "protobuf: tuple structs are not used by the payloads".into(),
        ))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, PErr> {
        Err(PErr(
            "protobuf: tuple variants are not used by the payloads".into(),
        ))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, PErr> {
        Err(PErr("protobuf: maps are not used by the payloads".into()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, PErr> {
        Err(PErr(
            "protobuf: struct variants are not used by the payloads".into(),
        ))
    }
}

/// A nested message field (length-delimited).
struct Nested<'a> {
    msg: Msg<'a>,
    start: usize,
}

impl serde::ser::SerializeStruct for Nested<'_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_field<T: ?Sized + serde::Serialize>(
        &mut self,
        k: &'static str,
        v: &T,
    ) -> Result<(), PErr> {
        self.msg.serialize_field(k, v)
    }
    fn end(self) -> Result<(), PErr> {
        close_len(self.msg.out, self.start);
        Ok(())
    }
}

/// A repeated field: numbers packed (one length-delimited run; nested arrays
/// flattened into it), strings and messages one field each.
struct Repeated<'a> {
    out: &'a mut Vec<u8>,
    field: u32,
    packed: Option<usize>,
}

impl<'a> Repeated<'a> {
    fn new(out: &'a mut Vec<u8>, field: u32) -> Self {
        Self {
            out,
            field,
            packed: None,
        }
    }
    fn element<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), PErr> {
        v.serialize(Element { r: self })
    }
    fn number(&mut self, bytes: &[u8]) {
        if self.packed.is_none() {
            tag(self.out, self.field, 2);
            self.packed = Some(self.out.len());
        }
        self.out.extend_from_slice(bytes);
    }
    fn close(self) {
        if let Some(start) = self.packed {
            close_len(self.out, start);
        }
    }
}

impl serde::ser::SerializeSeq for Repeated<'_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_element<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), PErr> {
        self.element(v)
    }
    fn end(self) -> Result<(), PErr> {
        self.close();
        Ok(())
    }
}

impl serde::ser::SerializeTuple for Repeated<'_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_element<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), PErr> {
        self.element(v)
    }
    fn end(self) -> Result<(), PErr> {
        self.close();
        Ok(())
    }
}

/// One element of a repeated field.
struct Element<'r, 'a> {
    r: &'r mut Repeated<'a>,
}

/// The elements of a nested array, written into the enclosing packed run.
struct Flat<'r, 'a> {
    r: &'r mut Repeated<'a>,
}

impl serde::ser::SerializeTuple for Flat<'_, '_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_element<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), PErr> {
        self.r.element(v)
    }
    fn end(self) -> Result<(), PErr> {
        Ok(())
    }
}

impl serde::ser::SerializeSeq for Flat<'_, '_> {
    type Ok = ();
    type Error = PErr;
    fn serialize_element<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), PErr> {
        self.r.element(v)
    }
    fn end(self) -> Result<(), PErr> {
        Ok(())
    }
}

impl<'r, 'a> serde::Serializer for Element<'r, 'a> {
    type Ok = ();
    type Error = PErr;
    type SerializeSeq = Flat<'r, 'a>;
    type SerializeTuple = Flat<'r, 'a>;
    type SerializeTupleStruct = serde::ser::Impossible<(), PErr>;
    type SerializeTupleVariant = serde::ser::Impossible<(), PErr>;
    type SerializeMap = serde::ser::Impossible<(), PErr>;
    type SerializeStruct = serde::ser::Impossible<(), PErr>;
    type SerializeStructVariant = serde::ser::Impossible<(), PErr>;
    fn serialize_f64(self, v: f64) -> Result<(), PErr> {
        self.r.number(&v.to_le_bytes());
        Ok(())
    }
    fn serialize_u64(self, v: u64) -> Result<(), PErr> {
        let mut b = Vec::with_capacity(10);
        varint(&mut b, v);
        self.r.number(&b);
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), PErr> {
        tag(self.r.out, self.r.field, 2);
        varint(self.r.out, v.len() as u64);
        self.r.out.extend_from_slice(v.as_bytes());
        Ok(())
    }
    fn serialize_tuple(self, _: usize) -> Result<Flat<'r, 'a>, PErr> {
        Ok(Flat { r: self.r })
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Flat<'r, 'a>, PErr> {
        Ok(Flat { r: self.r })
    }
    unsupported!(
        serialize_bool(bool),
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_f32(f32),
        serialize_char(char),
        serialize_bytes(&[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(&'static str),
        serialize_unit_variant(&'static str, u32, &'static str),
    );
    fn serialize_some<T: ?Sized + serde::Serialize>(self, v: &T) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_newtype_struct<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), PErr> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), PErr> {
        Err(PErr(
            "protobuf: enums in vectors are not used by the payloads".into(),
        ))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, PErr> {
        Err(PErr(
            "protobuf: tuple structs are not used by the payloads".into(),
        ))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, PErr> {
        Err(PErr(
            "protobuf: tuple variants are not used by the payloads".into(),
        ))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, PErr> {
        Err(PErr("protobuf: maps are not used by the payloads".into()))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeStruct, PErr> {
        Err(PErr(
            "protobuf: messages in vectors are not used by the recorded payloads".into(),
        ))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, PErr> {
        Err(PErr(
            "protobuf: struct variants are not used by the payloads".into(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed from the proto3 encoding rules
    /// (https://protobuf.dev/programming-guides/encoding/): field 1 double 1.5 is tag
    /// 0x09 + 8 bytes LE; field 2 double 0.0 is left out.
    #[test]
    fn proto_of_a_mass_state_is_the_wire_format() {
        let p = Payload::MassState(msgs::MassState {
            position_m: 1.5,
            velocity_m_s: 0.0,
        });
        let mut out = Vec::new();
        proto_encode(&p, &mut out).unwrap();
        let mut want = vec![0x09];
        want.extend_from_slice(&1.5f64.to_le_bytes());
        assert_eq!(out, want);
    }

    /// A packed repeated double (field 2: tag 0x12, length 16) and repeated strings
    /// (field 1: tag 0x0a each), as the encoding guide gives them.
    #[test]
    fn proto_of_fcs_signals_packs_the_values() {
        let p = Payload::FcsSignals(msgs::FcsSignals {
            names: vec!["a".into(), "bc".into()],
            values: vec![1.0, -2.0],
        });
        let mut out = Vec::new();
        proto_encode(&p, &mut out).unwrap();
        let mut want = vec![0x0a, 1, b'a', 0x0a, 2, b'b', b'c', 0x12, 16];
        want.extend_from_slice(&1.0f64.to_le_bytes());
        want.extend_from_slice(&(-2.0f64).to_le_bytes());
        assert_eq!(out, want);
    }
}
