//! `asesim recover`: an indexed, finalized MCAP from the sound part of a recording
//! that was cut (its recorder killed, a copy interrupted) or damaged.
//!
//! Chunks are self-contained, so everything before the first cut or damaged record is
//! kept (read with the bounded parser of [`crate::read`]), up to the last step that
//! every recorded channel reached: the copy ends at a step boundary, as an aborted
//! recording does. Schemas, channels, metadata and attachments are kept in file order
//! with their ids; the copy gets a summary, indexes and a footer, an `asesim.end`
//! record if the original had none (status `aborted`), and an `asesim.recovered`
//! record saying what was kept and where the original stopped.

use crate::read::{self, Item};
use crate::{Error, Recording};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// What [`recover`] kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    pub out: PathBuf,
    /// Complete steps kept (steps 0..steps).
    pub steps: u64,
    pub messages: u64,
    /// First and last log time kept, ns.
    pub time_ns: Option<(u64, u64)>,
    /// Where and why reading the original stopped (None: it was whole).
    pub stop: Option<read::Stop>,
}

impl Recovered {
    /// The report `asesim recover` prints.
    pub fn report(&self, input: &Path) -> String {
        let mut s = format!(
            "kept {} complete steps{}, {} messages",
            self.steps,
            if self.steps > 0 {
                format!(" (0..={})", self.steps - 1)
            } else {
                String::new()
            },
            self.messages
        );
        if let Some((a, b)) = self.time_ns {
            s += &format!(", t = {} s to {} s", a as f64 * 1e-9, b as f64 * 1e-9);
        }
        match &self.stop {
            Some(st) => {
                s += &format!(
                    "\n{} stopped at offset {}: {}",
                    input.display(),
                    st.offset,
                    st.what
                )
            }
            None => s += &format!("\n{} was whole", input.display()),
        }
        s += &format!("\nwritten: {}", self.out.display());
        s
    }
}

/// The default output of `asesim recover FILE`: `FILE` with `.recovered.mcap` for its
/// extension.
pub fn default_out(input: &Path) -> PathBuf {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".into());
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Writes to `out` an indexed MCAP of the sound part of `input`.
pub fn recover(input: &Path, out: &Path) -> Result<Recovered, Error> {
    let same = match (std::fs::canonicalize(input), std::fs::canonicalize(out)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same || input == out {
        return Err(Error::Usage(format!(
            "recover: --out {} is the input itself; the original is never overwritten",
            out.display()
        )));
    }
    let bytes = read::read_file(input).map_err(|message| Error::Io {
        path: input.to_owned(),
        message,
    })?;
    let parsed = read::parse(&bytes).map_err(|e| match e {
        read::ParseError::NotMcap => Error::NotMcap {
            path: input.to_owned(),
        },
        read::ParseError::Empty => Error::Unreadable {
            path: input.to_owned(),
            message: "the file is empty (0 bytes): nothing to recover".into(),
        },
    })?;
    // The same checks as every reader: asesim's, every message its channel's payload.
    let rec = Recording::from_parsed(input, &parsed)?;
    let meta = rec.metadata.get("asesim").cloned().unwrap_or_default();
    let num = |k: &str| meta.get(k).and_then(|v| v.parse::<f64>().ok());
    let (t0_s, dt_s) = match (num("t0_s"), num("dt_s")) {
        (Some(t0), Some(dt)) if dt > 0.0 && t0.is_finite() => (t0, dt),
        _ => {
            return Err(Error::Unreadable {
                path: input.to_owned(),
                message: "its 'asesim' metadata has no valid t0_s and dt_s".into(),
            })
        }
    };
    let per_step: u64 = if meta.get("record_stages").is_some_and(|v| v == "true") {
        4
    } else {
        1
    };
    // The recorded outputs (not the derived Foxglove channels): a step is complete
    // when each has its stage-1 message (the 1st of every `per_step`).
    let raw: BTreeSet<usize> = (0..rec.channels.len())
        .filter(|&c| rec.channels[c].schema_name.starts_with("asesim."))
        .collect();
    let mut counts = vec![0u64; rec.channels.len()];
    for m in &rec.messages {
        counts[m.channel] += 1;
    }
    let steps = raw
        .iter()
        .map(|&c| counts[c].div_ceil(per_step))
        .min()
        .unwrap_or(0);
    // As the recorder stamps a step (recorder::Recorder::write_slot).
    let t_last_ns = (steps > 0).then(|| {
        let t_s = t0_s + ((steps - 1) as f64 + 0.0) * dt_s;
        (t_s * 1e9).round().max(0.0) as u64
    });
    let keep = |log_time: u64| t_last_ns.is_some_and(|t| log_time <= t);

    let io = |e: std::io::Error| Error::Io {
        path: out.to_owned(),
        message: e.to_string(),
    };
    let mc = |e: mcap::McapError| Error::Io {
        path: out.to_owned(),
        message: format!("MCAP: {e}"),
    };
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
    }
    let file = std::fs::File::create(out).map_err(io)?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(1)
        .compression_threads(0)
        .profile("")
        .library(format!("asesim {} (recover)", env!("CARGO_PKG_VERSION")))
        .create(std::io::BufWriter::new(file))
        .map_err(mc)?;
    let (mut schemas, mut channels) = (BTreeSet::new(), BTreeSet::new());
    let (mut messages, mut first, mut last) = (0u64, u64::MAX, 0u64);
    let mut has_end = false;
    for item in &parsed.items {
        match item {
            Item::Schema(s) => {
                if schemas.insert(s.id) {
                    w.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)
                        .map_err(mc)?;
                }
            }
            Item::Channel(c) => {
                if (c.schema_id == 0 || schemas.contains(&c.schema_id)) && channels.insert(c.id) {
                    w.add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(mc)?;
                }
            }
            Item::Message(m) => {
                if keep(m.log_time) && channels.contains(&m.channel_id) {
                    w.write_to_known_channel(
                        &MessageHeader {
                            channel_id: m.channel_id,
                            sequence: m.sequence,
                            log_time: m.log_time,
                            publish_time: m.publish_time,
                        },
                        &m.data,
                    )
                    .map_err(mc)?;
                    messages += 1;
                    first = first.min(m.log_time);
                    last = last.max(m.log_time);
                }
            }
            Item::Metadata { name, metadata } => {
                has_end |= name == "asesim.end";
                w.write_metadata(&Metadata {
                    name: name.clone(),
                    metadata: metadata.clone(),
                })
                .map_err(mc)?;
            }
            Item::Attachment(a) => {
                w.attach(&mcap::Attachment {
                    log_time: a.log_time,
                    create_time: a.create_time,
                    name: a.name.clone(),
                    media_type: a.media_type.clone(),
                    data: std::borrow::Cow::Borrowed(&a.data[..]),
                })
                .map_err(mc)?;
            }
        }
    }
    let stopped = match &parsed.stop {
        Some(s) => format!(
            "{} stopped at offset {}: {}",
            input.display(),
            s.offset,
            s.what
        ),
        None => format!("{} was whole", input.display()),
    };
    if !has_end {
        let mut md = BTreeMap::new();
        md.insert("status".to_owned(), "aborted".to_owned());
        md.insert(
            "reason".to_owned(),
            format!("the recording was not finalized ({stopped}); recovered by `asesim recover`"),
        );
        md.insert("complete_steps".to_owned(), steps.to_string());
        md.insert("messages".to_owned(), messages.to_string());
        w.write_metadata(&Metadata {
            name: "asesim.end".to_owned(),
            metadata: md,
        })
        .map_err(mc)?;
    }
    let mut md = BTreeMap::new();
    md.insert("source".to_owned(), input.display().to_string());
    md.insert("source_bytes".to_owned(), bytes.len().to_string());
    md.insert("stopped".to_owned(), stopped);
    md.insert("complete_steps".to_owned(), steps.to_string());
    md.insert("messages".to_owned(), messages.to_string());
    w.write_metadata(&Metadata {
        name: "asesim.recovered".to_owned(),
        metadata: md,
    })
    .map_err(mc)?;
    w.finish().map_err(mc)?;
    Ok(Recovered {
        out: out.to_owned(),
        steps,
        messages,
        time_ns: (messages > 0).then_some((first, last)),
        stop: parsed.stop.clone(),
    })
}
