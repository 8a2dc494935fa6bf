//! A bounded, linear MCAP parser: every asesim command that reads a recording goes
//! through it instead of the mcap crate's readers.
//!
//! Why our own: the crate's readers trust the sizes in the file (one chunk whose
//! `uncompressed_size` is 8.5e18 aborts the process allocating it). Here every length,
//! count and size read from the file is checked before it is used:
//!
//! - a record's length against the bytes left in its file or chunk;
//! - a string, byte array or map length against the bytes left in its record;
//! - a chunk's `uncompressed_size` against [`MAX_CHUNK_BYTES`], and the decompressed
//!   bytes against that size (the decoder is never allowed to write more);
//! - the file's size against [`MAX_FILE_BYTES`] (files are read whole).
//!
//! Chunk CRCs, attachment CRCs and the data-section CRC are verified. Reading stops at
//! the first record that is cut off ([`StopKind::Cut`]: what a killed writer leaves) or
//! damaged ([`StopKind::Damaged`]); everything before it is kept, a chunk only whole.

use std::collections::BTreeMap;
use std::io::Read;

/// The first (and last) 8 bytes of every MCAP file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// The largest file read (files are read into memory whole): 4 GiB.
pub const MAX_FILE_BYTES: u64 = 4 << 30;
/// The largest uncompressed chunk accepted: 256 MiB (the recorder writes chunks of at
/// most about 1 MiB).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// A schema record.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel record.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// A message record.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// An attachment record (its CRC verified).
#[derive(Debug, Clone, PartialEq)]
pub struct Attachment {
    pub log_time: u64,
    pub create_time: u64,
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// One record of the data section, in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    Schema(Schema),
    Channel(Channel),
    Message(Message),
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
    Attachment(Attachment),
}

/// Why reading stopped before the end of a finalized file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    /// The file ends inside a record, or before its summary and footer (a writer that
    /// was killed, a copy cut short).
    Cut,
    /// A record is damaged (wrong CRC, a length that does not fit, bad content).
    Damaged,
}

/// Where and why reading stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Stop {
    pub kind: StopKind,
    /// Offset in the file of the record that could not be read.
    pub offset: u64,
    pub what: String,
}

/// What [`parse`] read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Parsed {
    /// The sound records of the data section, in file order.
    pub items: Vec<Item>,
    /// The data-end record was read.
    pub data_end: bool,
    /// The file is whole: data end, footer and closing magic all read, nothing damaged.
    pub finalized: bool,
    /// Set when reading stopped early.
    pub stop: Option<Stop>,
    /// Offset just after the last record kept.
    pub sound_end: u64,
}

impl Parsed {
    /// The messages, in file order.
    pub fn messages(&self) -> impl Iterator<Item = &Message> {
        self.items.iter().filter_map(|i| match i {
            Item::Message(m) => Some(m),
            _ => None,
        })
    }

    /// Metadata records by name (a later record of one name replaces an earlier one).
    pub fn metadata(&self) -> BTreeMap<String, BTreeMap<String, String>> {
        let mut out = BTreeMap::new();
        for i in &self.items {
            if let Item::Metadata { name, metadata } = i {
                out.insert(name.clone(), metadata.clone());
            }
        }
        out
    }
}

/// Why a file could not be parsed at all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("the file is empty")]
    Empty,
    #[error("not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap,
}

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const ATTACHMENT: u8 = 0x09;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

fn op_name(op: u8) -> &'static str {
    match op {
        0x01 => "header",
        0x02 => "footer",
        0x03 => "schema",
        0x04 => "channel",
        0x05 => "message",
        0x06 => "chunk",
        0x07 => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        0x0B => "statistics",
        0x0C => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        0x0F => "data end",
        _ => "unknown",
    }
}

/// A cursor over one record's bytes: every read is checked against what is left.
struct Cur<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cur<'a> {
    fn new(b: &'a [u8]) -> Self {
        Self { b, at: 0 }
    }

    fn left(&self) -> usize {
        self.b.len() - self.at
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        if n > self.left() as u64 {
            return Err(format!(
                "{what}: {n} bytes claimed, {} left in the record",
                self.left()
            ));
        }
        // n fits in usize: it is at most what is left.
        let s = &self.b[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(s)
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        let s = self.take(2, what)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)?;
        let s = self.take(u64::from(n), what)?;
        String::from_utf8(s.to_vec()).map_err(|_| format!("{what}: not UTF-8"))
    }

    fn bytes32(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u32(what)?;
        self.take(u64::from(n), what)
    }

    fn bytes64(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u64(what)?;
        self.take(n, what)
    }

    fn map(&mut self, what: &str) -> Result<BTreeMap<String, String>, String> {
        let n = self.u32(what)?;
        let mut m = Cur::new(self.take(u64::from(n), what)?);
        let mut out = BTreeMap::new();
        while m.left() > 0 {
            let k = m.string(what)?;
            let v = m.string(what)?;
            out.insert(k, v);
        }
        Ok(out)
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.at..];
        self.at = self.b.len();
        s
    }
}

/// Splits `b` at `pos` into (opcode, record body, next position), or says why not.
fn frame(b: &[u8], pos: usize) -> Result<(u8, &[u8], usize), (StopKind, String)> {
    let left = b.len() - pos;
    if left < 9 {
        return Err((
            StopKind::Cut,
            format!("the file ends {left} bytes into a record's opening"),
        ));
    }
    let op = b[pos];
    let mut l = [0u8; 8];
    l.copy_from_slice(&b[pos + 1..pos + 9]);
    let len = u64::from_le_bytes(l);
    if len > (left - 9) as u64 {
        return Err((
            StopKind::Cut,
            format!(
                "the record there (opcode {op:#04x}, {}) claims {len} bytes, {} are left",
                op_name(op),
                left - 9
            ),
        ));
    }
    let end = pos + 9 + len as usize;
    Ok((op, &b[pos + 9..end], end))
}

fn schema(body: &[u8]) -> Result<Schema, String> {
    let mut c = Cur::new(body);
    Ok(Schema {
        id: c.u16("schema id")?,
        name: c.string("schema name")?,
        encoding: c.string("schema encoding")?,
        data: c.bytes32("schema data")?.to_vec(),
    })
}

fn channel(body: &[u8]) -> Result<Channel, String> {
    let mut c = Cur::new(body);
    Ok(Channel {
        id: c.u16("channel id")?,
        schema_id: c.u16("channel schema id")?,
        topic: c.string("channel topic")?,
        message_encoding: c.string("channel message encoding")?,
        metadata: c.map("channel metadata")?,
    })
}

fn message(body: &[u8]) -> Result<Message, String> {
    let mut c = Cur::new(body);
    Ok(Message {
        channel_id: c.u16("message channel id")?,
        sequence: c.u32("message sequence")?,
        log_time: c.u64("message log time")?,
        publish_time: c.u64("message publish time")?,
        data: c.rest().to_vec(),
    })
}

fn attachment(body: &[u8]) -> Result<Attachment, String> {
    let mut c = Cur::new(body);
    let a = Attachment {
        log_time: c.u64("attachment log time")?,
        create_time: c.u64("attachment create time")?,
        name: c.string("attachment name")?,
        media_type: c.string("attachment media type")?,
        data: c.bytes64("attachment data")?.to_vec(),
    };
    let covered = c.at;
    let crc = c.u32("attachment CRC")?;
    if crc != 0 {
        let got = crc32fast::hash(&body[..covered]);
        if got != crc {
            return Err(format!(
                "attachment {:?}: CRC mismatch (stored {crc:#010x}, computed {got:#010x})",
                a.name
            ));
        }
    }
    Ok(a)
}

fn metadata(body: &[u8]) -> Result<Item, String> {
    let mut c = Cur::new(body);
    Ok(Item::Metadata {
        name: c.string("metadata name")?,
        metadata: c.map("metadata map")?,
    })
}

/// Checks a message's channel and a channel's schema against what came before.
fn check_refs(
    item: &Item,
    schemas: &BTreeMap<u16, ()>,
    channels: &BTreeMap<u16, ()>,
) -> Result<(), String> {
    match item {
        Item::Channel(c) if c.schema_id != 0 && !schemas.contains_key(&c.schema_id) => {
            Err(format!(
                "channel {} names schema {}, not defined before it",
                c.topic, c.schema_id
            ))
        }
        Item::Message(m) if !channels.contains_key(&m.channel_id) => Err(format!(
            "a message on channel id {}, not defined before it",
            m.channel_id
        )),
        _ => Ok(()),
    }
}

/// The records of a chunk's body, all or nothing.
fn chunk(
    body: &[u8],
    schemas: &mut BTreeMap<u16, ()>,
    channels: &mut BTreeMap<u16, ()>,
) -> Result<Vec<Item>, String> {
    let mut c = Cur::new(body);
    let _start = c.u64("chunk start time")?;
    let _end = c.u64("chunk end time")?;
    let size = c.u64("chunk uncompressed size")?;
    let crc = c.u32("chunk CRC")?;
    let compression = c.string("chunk compression")?;
    let data = c.bytes64("chunk records")?;
    if size > MAX_CHUNK_BYTES {
        return Err(format!(
            "its uncompressed_size is {size} bytes, above the limit of {MAX_CHUNK_BYTES}"
        ));
    }
    let raw: Vec<u8> = match compression.as_str() {
        "" => data.to_vec(),
        "zstd" => {
            let dec =
                zstd::stream::read::Decoder::new(data).map_err(|e| format!("zstd decoder: {e}"))?;
            // At most one byte more than declared: enough to see it lied.
            let mut out = Vec::new();
            dec.take(size + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("its zstd data does not decompress: {e}"))?;
            out
        }
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if raw.len() as u64 != size {
        return Err(if raw.len() as u64 > size {
            format!("it decompresses to more than its uncompressed_size of {size} bytes")
        } else {
            format!(
                "it decompresses to {} bytes, its uncompressed_size says {size}",
                raw.len()
            )
        });
    }
    if crc != 0 {
        let got = crc32fast::hash(&raw);
        if got != crc {
            return Err(format!(
                "CRC mismatch (stored {crc:#010x}, computed {got:#010x} over the uncompressed records)"
            ));
        }
    }
    let mut items = Vec::new();
    let mut pos = 0;
    // New ids are committed only if the whole chunk is sound.
    let (mut s2, mut c2) = (schemas.clone(), channels.clone());
    while pos < raw.len() {
        let at = pos;
        let (op, rb, next) = frame(&raw, pos).map_err(|(_, w)| format!("at {at} inside: {w}"))?;
        let item = match op {
            op::SCHEMA => Some(Item::Schema(schema(rb)?)),
            op::CHANNEL => Some(Item::Channel(channel(rb)?)),
            op::MESSAGE => Some(Item::Message(message(rb)?)),
            o if o >= 0x80 => None,
            o => {
                return Err(format!(
                    "the record at {at} inside is of opcode {o:#04x} ({}), where only schemas, channels and messages belong",
                    op_name(o)
                ))
            }
        };
        if let Some(item) = item {
            check_refs(&item, &s2, &c2).map_err(|e| format!("at {at} inside: {e}"))?;
            match &item {
                Item::Schema(s) => {
                    s2.insert(s.id, ());
                }
                Item::Channel(ch) => {
                    c2.insert(ch.id, ());
                }
                _ => {}
            }
            items.push(item);
        }
        pos = next;
    }
    *schemas = s2;
    *channels = c2;
    Ok(items)
}

/// Parses `b` (a whole file) as far as it is sound.
pub fn parse(b: &[u8]) -> Result<Parsed, ParseError> {
    if b.is_empty() {
        return Err(ParseError::Empty);
    }
    if !b.starts_with(MAGIC) {
        return Err(ParseError::NotMcap);
    }
    let mut p = Parsed {
        sound_end: MAGIC.len() as u64,
        ..Parsed::default()
    };
    let mut schemas = BTreeMap::new();
    let mut channels = BTreeMap::new();
    let mut pos = MAGIC.len();
    let stop = |p: &mut Parsed, kind, offset: usize, what: String| {
        p.stop = Some(Stop {
            kind,
            offset: offset as u64,
            what,
        });
    };
    loop {
        if pos == b.len() {
            let what = if p.data_end {
                "the file ends without its footer"
            } else {
                "the file ends without its data-end record, summary and footer"
            };
            stop(&mut p, StopKind::Cut, pos, what.into());
            break;
        }
        let (op, body, next) = match frame(b, pos) {
            Ok(f) => f,
            Err((kind, what)) => {
                stop(&mut p, kind, pos, what);
                break;
            }
        };
        let name = op_name(op);
        let bad = |e: String| format!("the {name} record is damaged: {e}");
        // After the data end comes the summary: it repeats the data section, so it is
        // only framed, not kept.
        let item = match op {
            op::FOOTER => {
                if &b[next..] == MAGIC {
                    p.finalized = p.data_end;
                    if !p.data_end {
                        stop(
                            &mut p,
                            StopKind::Damaged,
                            pos,
                            "a footer before any data-end record".into(),
                        );
                    }
                } else {
                    stop(
                        &mut p,
                        StopKind::Damaged,
                        next,
                        format!(
                            "{} bytes after the footer where only the closing magic belongs",
                            b.len() - next
                        ),
                    );
                }
                break;
            }
            op::DATA_END => {
                let mut c = Cur::new(body);
                match c.u32("data section CRC") {
                    Ok(crc) if crc != 0 && crc32fast::hash(&b[..pos]) != crc => {
                        stop(
                            &mut p,
                            StopKind::Damaged,
                            pos,
                            format!(
                                "the data section's CRC does not match (stored {crc:#010x}, computed {:#010x}): a record before this offset is damaged",
                                crc32fast::hash(&b[..pos])
                            ),
                        );
                        break;
                    }
                    Ok(_) => {}
                    Err(e) => {
                        stop(&mut p, StopKind::Damaged, pos, bad(e));
                        break;
                    }
                }
                p.data_end = true;
                p.sound_end = next as u64;
                pos = next;
                continue;
            }
            _ if p.data_end => None,
            op::HEADER => None,
            op::SCHEMA => Some(schema(body).map(|s| vec![Item::Schema(s)])),
            op::CHANNEL => Some(channel(body).map(|c| vec![Item::Channel(c)])),
            op::MESSAGE => Some(message(body).map(|m| vec![Item::Message(m)])),
            op::METADATA => Some(metadata(body).map(|m| vec![m])),
            op::ATTACHMENT => Some(attachment(body).map(|a| vec![Item::Attachment(a)])),
            op::CHUNK => Some(chunk(body, &mut schemas, &mut channels)),
            // Indexes and statistics in the data section, private records: nothing to keep.
            _ => None,
        };
        if let Some(r) = item {
            match r {
                Ok(items) => {
                    if op != op::CHUNK {
                        for i in &items {
                            if let Err(e) = check_refs(i, &schemas, &channels) {
                                stop(&mut p, StopKind::Damaged, pos, bad(e));
                                return Ok(p);
                            }
                            match i {
                                Item::Schema(s) => {
                                    schemas.insert(s.id, ());
                                }
                                Item::Channel(c) => {
                                    channels.insert(c.id, ());
                                }
                                _ => {}
                            }
                        }
                    }
                    p.items.extend(items);
                }
                Err(e) => {
                    stop(&mut p, StopKind::Damaged, pos, bad(e));
                    break;
                }
            }
        }
        if !p.data_end {
            p.sound_end = next as u64;
        }
        pos = next;
    }
    Ok(p)
}

/// Reads the file at `path` whole, refusing one above [`MAX_FILE_BYTES`].
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>, String> {
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    if len > MAX_FILE_BYTES {
        return Err(format!(
            "{len} bytes, above the limit of {MAX_FILE_BYTES} bytes a recording may have"
        ));
    }
    let mut out = Vec::new();
    f.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| e.to_string())?;
    if out.len() as u64 > MAX_FILE_BYTES {
        return Err(format!(
            "above the limit of {MAX_FILE_BYTES} bytes a recording may have"
        ));
    }
    Ok(out)
}
