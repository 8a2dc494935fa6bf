//! Reading asesim recordings (MCAP, JSON messages): what a flight-test or robotics
//! engineer does with a bag after a run.
//!
//! - [`Recording::open`] reads a file whole (every channel, message and metadata
//!   record); a truncated file is read up to the last complete record and
//!   [`Recording::truncated`] says so.
//! - [`info`] summarises it (channels, counts, time range, scenario and versions).
//! - [`export::export_csv`] writes one CSV per channel, one column per field (arrays as
//!   `field[i]`), units from the field-name suffix in the header (`alpha_rad [rad]`).
//! - [`compare::compare`] gives per channel and field the largest difference between
//!   two recordings and where it happens.
//! - [`foxglove::add_foxglove`] adds the derived Foxglove channels to a recording
//!   made without them.
//! - [`recover::recover`] writes an indexed copy of the sound part of a recording
//!   that was cut (its recorder killed) or damaged.
//! - [`plot::plot`] draws time histories (PNG or SVG), one subplot per channel
//!   selection, all on one time axis.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let rec = mcaptools::Recording::open("recordings/oscillator.mcap".as_ref())?;
//! print!("{}", mcaptools::info(&rec));
//! let sel = rec.select(&["/mass_a/state:position_m".to_owned()])?;
//! mcaptools::plot::plot(&rec, &sel, "fig.png".as_ref(), &Default::default())?;
//! # Ok(()) }
//! ```

pub mod compare;
pub mod export;
pub mod foxglove;
pub mod plot;
pub mod read;
pub mod recover;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a recording could not be read or used.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap { path: PathBuf },
    #[error("{path}: no complete record could be read: {message}")]
    Unreadable { path: PathBuf, message: String },
    #[error("{path}: no channel {wanted:?}; channels: {}", .available.join(", "))]
    UnknownChannel {
        path: PathBuf,
        wanted: String,
        available: Vec<String>,
    },
    #[error("{path}: channel {topic} has no field {wanted:?}; fields: {}", .available.join(", "))]
    UnknownField {
        path: PathBuf,
        topic: String,
        wanted: String,
        available: Vec<String>,
    },
    #[error("{path}: not an asesim recording: it has no 'asesim' metadata record{detail}")]
    Foreign { path: PathBuf, detail: String },
    #[error("{path}: message {index} of channel {topic}: {message}")]
    BadMessage {
        path: PathBuf,
        topic: String,
        index: usize,
        message: String,
    },
    #[error("{0}")]
    Usage(String),
    #[error("plot {path}: {message}")]
    Plot { path: PathBuf, message: String },
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub id: u16,
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

impl Channel {
    /// Channels derived for Foxglove (`foxglove.*` schemas) rather than recorded outputs.
    pub fn is_foxglove(&self) -> bool {
        self.schema_name.starts_with("foxglove.")
    }
}

/// One message: its channel (index into [`Recording::channels`]), time and JSON bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub channel: usize,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// A recording read into memory, in file order.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub channels: Vec<Channel>,
    pub messages: Vec<Message>,
    /// Metadata records by name (`asesim`, `asesim.end`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Why the file is incomplete, if it is (cut off, or damaged), and how far it was read.
    pub truncated: Option<String>,
    /// Where reading stopped, if it stopped before the end of a finalized file.
    pub stop: Option<read::Stop>,
    /// The attachments, in file order.
    pub attachments: Vec<read::Attachment>,
}

impl Recording {
    /// Reads `path` whole (through the bounded parser of [`read`]). A file cut short (a
    /// crashed run, a copy interrupted) or damaged is read up to its last sound record,
    /// with [`Recording::truncated`] set; a file that is not MCAP, holds no sound
    /// record, is not an asesim recording or holds a message that is not its channel's
    /// payload is an error.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let bytes = read::read_file(path).map_err(|message| Error::Io {
            path: path.to_owned(),
            message,
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Reads a recording held in memory (`path` names it in messages).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, Error> {
        let parsed = read::parse(bytes).map_err(|e| match e {
            read::ParseError::NotMcap => Error::NotMcap {
                path: path.to_owned(),
            },
            read::ParseError::Empty => Error::Unreadable {
                path: path.to_owned(),
                message: "the file is empty (0 bytes)".into(),
            },
        })?;
        Self::from_parsed(path, &parsed)
    }

    /// A recording from what [`read::parse`] read: checks that it is asesim's and that
    /// every message is valid JSON of its channel's payload kind.
    pub fn from_parsed(path: &Path, p: &read::Parsed) -> Result<Self, Error> {
        let mut rec = Recording {
            path: path.to_owned(),
            channels: Vec::new(),
            messages: Vec::new(),
            metadata: p.metadata(),
            truncated: None,
            stop: p.stop.clone(),
            attachments: Vec::new(),
        };
        let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
        let mut by_id: BTreeMap<u16, usize> = BTreeMap::new();
        for item in &p.items {
            match item {
                read::Item::Schema(s) => {
                    schemas.insert(s.id, (s.name.clone(), s.encoding.clone()));
                }
                read::Item::Channel(c) => {
                    if by_id.contains_key(&c.id) {
                        continue;
                    }
                    let (schema_name, schema_encoding) =
                        schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    by_id.insert(c.id, rec.channels.len());
                    rec.channels.push(Channel {
                        id: c.id,
                        topic: c.topic.clone(),
                        schema_name,
                        schema_encoding,
                        message_encoding: c.message_encoding.clone(),
                        metadata: c.metadata.clone(),
                    });
                }
                read::Item::Message(m) => {
                    // The parser checked that the channel came first.
                    if let Some(&channel) = by_id.get(&m.channel_id) {
                        rec.messages.push(Message {
                            channel,
                            sequence: m.sequence,
                            log_time_ns: m.log_time,
                            data: m.data.clone(),
                        });
                    }
                }
                read::Item::Attachment(a) => rec.attachments.push(a.clone()),
                read::Item::Metadata { .. } => {}
            }
        }
        let at = |s: &read::Stop| match s.kind {
            read::StopKind::Cut => {
                format!("the file is truncated at offset {}: {}", s.offset, s.what)
            }
            read::StopKind::Damaged => {
                format!("the file is damaged at offset {}: {}", s.offset, s.what)
            }
        };
        if p.items.is_empty() {
            return Err(Error::Unreadable {
                path: path.to_owned(),
                message: p
                    .stop
                    .as_ref()
                    .map_or_else(|| "the file holds no record".into(), at),
            });
        }
        if !rec.metadata.contains_key("asesim") {
            return Err(Error::Foreign {
                path: path.to_owned(),
                detail: match &p.stop {
                    Some(s) => format!(
                        " (or {} before it)",
                        at(s).replacen("the file is ", "it is ", 1)
                    ),
                    None => String::new(),
                },
            });
        }
        rec.validate()?;
        if let Some(s) = &p.stop {
            rec.truncated = Some(format!(
                "{}; read up to offset {}, {} messages{}",
                at(s),
                p.sound_end,
                rec.messages.len(),
                if p.data_end {
                    ""
                } else {
                    " (`asesim recover` writes an indexed copy of what is sound)"
                }
            ));
        }
        Ok(rec)
    }

    /// Checks every message against its channel's payload kind (schema `asesim.KIND`;
    /// other schemas, the derived Foxglove ones, are checked as JSON only).
    fn validate(&self) -> Result<(), Error> {
        let mut index = vec![0usize; self.channels.len()];
        for m in &self.messages {
            let c = &self.channels[m.channel];
            let i = index[m.channel];
            index[m.channel] += 1;
            let bad = |message: String| Error::BadMessage {
                path: self.path.clone(),
                topic: c.topic.clone(),
                index: i,
                message,
            };
            match c.schema_name.strip_prefix("asesim.") {
                Some(kind) => {
                    let Some(kind) = msgs::PayloadKind::from_name(kind) else {
                        return Err(bad(format!(
                            "schema {} is no payload kind of this asesim",
                            c.schema_name
                        )));
                    };
                    msgs::Payload::from_json(kind, &m.data)
                        .map_err(|e| bad(format!("not a valid {}: {e}", kind.name())))?;
                }
                None => {
                    serde_json::from_slice::<serde::de::IgnoredAny>(&m.data)
                        .map_err(|e| bad(format!("not valid JSON: {e}")))?;
                }
            }
        }
        Ok(())
    }

    /// The index of the channel named `name` (`/node/port`, the leading slash optional).
    pub fn channel(&self, name: &str) -> Result<usize, Error> {
        let want = if name.starts_with('/') {
            name.to_owned()
        } else {
            format!("/{name}")
        };
        self.channels
            .iter()
            .position(|c| c.topic == want)
            .ok_or_else(|| Error::UnknownChannel {
                path: self.path.clone(),
                wanted: name.to_owned(),
                available: self.channels.iter().map(|c| c.topic.clone()).collect(),
            })
    }

    /// The messages of channel `channel`, in file (time) order.
    pub fn messages_of(&self, channel: usize) -> impl Iterator<Item = &Message> {
        self.messages.iter().filter(move |m| m.channel == channel)
    }

    /// The table of channel `channel`: time and every field, flattened.
    pub fn table(&self, channel: usize) -> Table {
        Table::from_messages(self.messages_of(channel))
    }

    /// Parses `/node/port[:field[,field...]]` selections (as `plot --channel` takes
    /// them) into channels and fields; no field means every numeric field. A field
    /// also selects its elements (`velocity_body_m_s` selects `velocity_body_m_s[0]`..).
    pub fn select(&self, specs: &[String]) -> Result<Vec<Selection>, Error> {
        let mut out = Vec::new();
        for s in specs {
            let (name, fields) = match s.split_once(':') {
                Some((n, f)) => (n, Some(f)),
                None => (s.as_str(), None),
            };
            let channel = self.channel(name)?;
            let table = self.table(channel);
            let numeric: Vec<usize> = (0..table.columns.len())
                .filter(|&i| table.is_numeric(i))
                .collect();
            let columns = match fields {
                None => numeric,
                Some(f) => {
                    let mut cols = Vec::new();
                    for want in f.split(',').map(str::trim).filter(|w| !w.is_empty()) {
                        let hit: Vec<usize> = numeric
                            .iter()
                            .copied()
                            .filter(|&i| {
                                let c = &table.columns[i];
                                c == want
                                    || c.strip_prefix(want).is_some_and(|r| r.starts_with('['))
                            })
                            .collect();
                        if hit.is_empty() {
                            return Err(Error::UnknownField {
                                path: self.path.clone(),
                                topic: self.channels[channel].topic.clone(),
                                wanted: want.to_owned(),
                                available: numeric
                                    .iter()
                                    .map(|&i| table.columns[i].clone())
                                    .collect(),
                            });
                        }
                        cols.extend(hit);
                    }
                    cols
                }
            };
            out.push(Selection {
                channel,
                columns: columns
                    .into_iter()
                    .map(|i| table.columns[i].clone())
                    .collect(),
            });
        }
        Ok(out)
    }

    /// Start and end log time, ns, of the messages.
    pub fn time_range_ns(&self) -> Option<(u64, u64)> {
        let first = self.messages.iter().map(|m| m.log_time_ns).min()?;
        let last = self.messages.iter().map(|m| m.log_time_ns).max()?;
        Some((first, last))
    }
}

/// Chosen fields of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub channel: usize,
    /// Flattened field names (as [`Table::columns`]).
    pub columns: Vec<String>,
}

/// One cell of a [`Table`].
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Number(f64),
    Text(String),
    Bool(bool),
    /// serde_json writes a non-finite float as `null`.
    Null,
}

impl Cell {
    /// The number in the cell (`null` is NaN), if it is one.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Cell::Number(x) => Some(*x),
            Cell::Null => Some(f64::NAN),
            _ => None,
        }
    }
}

/// A channel as rows: time and flattened fields. Columns are in order of first
/// appearance; a message without a column (a shorter Vec) leaves the cell empty.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub columns: Vec<String>,
    pub t_ns: Vec<u64>,
    pub rows: Vec<Vec<Option<Cell>>>,
    /// Messages that were not JSON objects (named by row index).
    pub unparsed: Vec<usize>,
}

impl Table {
    fn from_messages<'a>(msgs: impl Iterator<Item = &'a Message>) -> Self {
        let mut t = Table::default();
        let mut index: BTreeMap<String, usize> = BTreeMap::new();
        for m in msgs {
            let mut fields = Vec::new();
            if flatten_json(&m.data, &mut fields).is_err() {
                t.unparsed.push(t.rows.len());
            }
            let mut row = vec![None; t.columns.len()];
            for (name, cell) in fields {
                let i = *index.entry(name.clone()).or_insert_with(|| {
                    t.columns.push(name);
                    t.columns.len() - 1
                });
                if row.len() <= i {
                    row.resize(i + 1, None);
                }
                row[i] = Some(cell);
            }
            t.t_ns.push(m.log_time_ns);
            t.rows.push(row);
        }
        for r in &mut t.rows {
            r.resize(t.columns.len(), None);
        }
        t
    }

    /// Whether every present cell of column `i` is a number (or null).
    pub fn is_numeric(&self, i: usize) -> bool {
        self.rows
            .iter()
            .filter_map(|r| r.get(i).and_then(Option::as_ref))
            .all(|c| c.as_f64().is_some())
    }

    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Time (s) and value of column `i`, where it is a number.
    pub fn series(&self, i: usize) -> Vec<(f64, f64)> {
        self.t_ns
            .iter()
            .zip(&self.rows)
            .filter_map(|(&t, r)| {
                r.get(i)
                    .and_then(Option::as_ref)
                    .and_then(Cell::as_f64)
                    .map(|v| (t as f64 * 1e-9, v))
            })
            .collect()
    }
}

/// Flattens one JSON document into (name, cell) in document order (serde_json's
/// `Value` would sort object keys; a struct's fields are read in declaration order).
fn flatten_json(bytes: &[u8], out: &mut Vec<(String, Cell)>) -> Result<(), serde_json::Error> {
    use serde::de::DeserializeSeed;
    let mut de = serde_json::Deserializer::from_slice(bytes);
    Flat {
        prefix: String::new(),
        out,
    }
    .deserialize(&mut de)?;
    de.end()
}

struct Flat<'a> {
    prefix: String,
    out: &'a mut Vec<(String, Cell)>,
}

impl<'de> serde::de::DeserializeSeed<'de> for Flat<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for Flat<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<(), E> {
        self.out.push((self.prefix, Cell::Bool(v)));
        Ok(())
    }
    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<(), E> {
        self.visit_f64(v as f64)
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<(), E> {
        self.visit_f64(v as f64)
    }
    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<(), E> {
        self.out.push((self.prefix, Cell::Number(v)));
        Ok(())
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<(), E> {
        self.out.push((self.prefix, Cell::Text(v.to_owned())));
        Ok(())
    }
    fn visit_unit<E: serde::de::Error>(self) -> Result<(), E> {
        self.out.push((self.prefix, Cell::Null));
        Ok(())
    }
    fn visit_none<E: serde::de::Error>(self) -> Result<(), E> {
        self.visit_unit()
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<(), A::Error> {
        let mut i = 0usize;
        loop {
            let seed = Flat {
                prefix: format!("{}[{i}]", self.prefix),
                out: &mut *self.out,
            };
            if a.next_element_seed(seed)?.is_none() {
                return Ok(());
            }
            i += 1;
        }
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<(), A::Error> {
        while let Some(k) = a.next_key::<String>()? {
            let prefix = if self.prefix.is_empty() {
                k
            } else {
                format!("{}.{k}", self.prefix)
            };
            a.next_value_seed(Flat {
                prefix,
                out: &mut *self.out,
            })?;
        }
        Ok(())
    }
}

/// Unit suffixes of asesim field names (underscore-separated, longest first) and how
/// they are written in a header.
const UNITS: &[(&str, &str)] = &[
    ("kg_m2_s", "kg m^2/s"),
    ("n_m_s", "N m s"),
    ("rad_s2", "rad/s^2"),
    ("per_s2", "1/s^2"),
    ("kg_m2", "kg m^2"),
    ("kg_m3", "kg/m^3"),
    ("m_s2", "m/s^2"),
    ("rad_s", "rad/s"),
    ("deg_s", "deg/s"),
    ("per_s", "1/s"),
    ("n_s_m", "N s/m"),
    ("n_m", "N m"),
    ("n_s", "N s"),
    ("kg_m", "kg m"),
    ("m_s", "m/s"),
    ("rad", "rad"),
    ("deg", "deg"),
    ("kg", "kg"),
    ("pa", "Pa"),
    ("pct", "%"),
    ("hz", "Hz"),
    ("ns", "ns"),
    ("m", "m"),
    ("s", "s"),
    ("n", "N"),
    ("g", "g"),
    ("k", "K"),
];

/// The unit of a (flattened) field from its name's suffix: `alpha_rad` -> `rad`,
/// `velocity_body_m_s[2]` -> `m/s`, `n_z` -> none (a load factor's `n` is the quantity,
/// so a suffix must follow at least one other word).
pub fn unit_of(field: &str) -> Option<&'static str> {
    let last = field.rsplit('.').next().unwrap_or(field);
    let base = last.split('[').next().unwrap_or(last);
    UNITS.iter().find_map(|(suffix, unit)| {
        let stem = base.strip_suffix(suffix)?.strip_suffix('_')?;
        (!stem.is_empty()).then_some(*unit)
    })
}

/// Column header of a field: its name and, if it has one, its unit in brackets.
pub fn header(field: &str) -> String {
    match unit_of(field) {
        Some(u) => format!("{field} [{u}]"),
        None => field.to_owned(),
    }
}

/// A summary of a recording, as `asesim info` prints it.
pub fn info(rec: &Recording) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "file:      {}", rec.path.display());
    if let Some(t) = &rec.truncated {
        let _ = writeln!(s, "WARNING:   {t}");
    }
    let meta = rec.metadata.get("asesim");
    let get = |k: &str| meta.and_then(|m| m.get(k)).map(String::as_str);
    if let Some(id) = get("run_id") {
        let _ = writeln!(s, "run:       {id}");
    }
    if let Some(p) = get("scenario_path") {
        let _ = writeln!(s, "scenario:  {p}");
    }
    if let Some(v) = get("asesim_version") {
        let _ = writeln!(
            s,
            "version:   asesim {v}, git {}",
            get("git_revision").unwrap_or("?")
        );
    }
    if let (Some(dt), Some(last)) = (get("dt_s"), get("last_step")) {
        let _ = writeln!(
            s,
            "steps:     dt {dt} s, last step {last}, stages recorded: {}",
            get("record_stages").unwrap_or("?")
        );
    }
    match rec.metadata.get("asesim.end") {
        Some(end) => {
            let g = |k: &str| end.get(k).map(String::as_str).unwrap_or("?");
            let reason = g("reason");
            let _ = writeln!(
                s,
                "ended:     {}{} ({} complete steps, {} messages)",
                g("status"),
                if reason.is_empty() || reason == "?" {
                    String::new()
                } else {
                    format!(": {reason}")
                },
                g("complete_steps"),
                g("messages")
            );
        }
        None => {
            let _ = writeln!(s, "ended:     unknown (no asesim.end metadata)");
        }
    }
    match rec.time_range_ns() {
        Some((a, b)) => {
            let _ = writeln!(
                s,
                "time:      {} s to {} s ({} s), {} messages",
                a as f64 * 1e-9,
                b as f64 * 1e-9,
                (b - a) as f64 * 1e-9,
                rec.messages.len()
            );
        }
        None => {
            let _ = writeln!(s, "time:      no messages");
        }
    }
    let mut counts = vec![(0usize, u64::MAX, 0u64); rec.channels.len()];
    for m in &rec.messages {
        let c = &mut counts[m.channel];
        c.0 += 1;
        c.1 = c.1.min(m.log_time_ns);
        c.2 = c.2.max(m.log_time_ns);
    }
    let w = rec
        .channels
        .iter()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(0)
        .max(7);
    let _ = writeln!(s, "channels:  {}", rec.channels.len());
    let _ = writeln!(
        s,
        "  {:<w$}  {:>8}  {:>10}  {:>10}  schema",
        "channel", "messages", "first s", "last s"
    );
    for (c, (n, a, b)) in rec.channels.iter().zip(counts) {
        let (a, b) = if n == 0 {
            ("-".to_owned(), "-".to_owned())
        } else {
            (
                format!("{}", a as f64 * 1e-9),
                format!("{}", b as f64 * 1e-9),
            )
        };
        let _ = writeln!(
            s,
            "  {:<w$}  {:>8}  {:>10}  {:>10}  {} ({})",
            c.topic, n, a, b, c.schema_name, c.message_encoding
        );
    }
    s
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_recover;
