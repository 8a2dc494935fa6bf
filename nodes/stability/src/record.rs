//! Numeric channels of an asesim recording (MCAP, JSON messages), on the step grid.
//!
//! Every numeric field of every topic becomes one channel named `/node/port:field`
//! (array elements `field[i]`, nested fields `a.b`). Only step-boundary samples are
//! kept (the last message at each `t0 + k dt`, which is stage 1 of step k when RK4
//! stages were recorded too). A file still being written, or cut short, is read up to
//! its last complete record, so a run in progress can be assessed.

use crate::StabilityError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Sampled channels of one recording, all of one length on one time grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub path: PathBuf,
    /// Time of sample 0, s.
    pub t0_s: f64,
    /// Sample spacing (the run's step), s.
    pub dt_s: f64,
    /// Channel names, `/node/port:field`, sorted.
    pub names: Vec<String>,
    /// data[c][k]: channel c at sample k.
    pub data: Vec<Vec<f64>>,
    /// Set when the file ended early (a run in progress or cut short).
    pub truncated: Option<String>,
}

impl Series {
    /// Number of samples per channel.
    pub fn len(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Time of sample `k`, s.
    pub fn time(&self, k: usize) -> f64 {
        self.t0_s + k as f64 * self.dt_s
    }

    /// Channels matching `spec`: `/node/port:field` exactly, or `/node/port` for every
    /// field of that topic (the leading slash optional). The error lists the channels.
    pub fn select(&self, spec: &str) -> Result<Vec<usize>, StabilityError> {
        let s = if spec.starts_with('/') {
            spec.to_owned()
        } else {
            format!("/{spec}")
        };
        let hits: Vec<usize> = if s.contains(':') {
            self.names
                .iter()
                .position(|n| *n == s)
                .into_iter()
                .collect()
        } else {
            let prefix = format!("{s}:");
            (0..self.names.len())
                .filter(|&i| self.names[i].starts_with(&prefix))
                .collect()
        };
        if hits.is_empty() {
            return Err(StabilityError::UnknownChannel {
                channel: spec.to_owned(),
                path: self.path.clone(),
                known: self.names.clone(),
            });
        }
        Ok(hits)
    }
}

/// Reads the numeric channels of the recording at `path` (through mcaptools' bounded
/// reader: sizes checked, CRCs verified, every message checked against its payload kind).
pub fn read(path: &Path) -> Result<Series, StabilityError> {
    let rec = mcaptools::Recording::open(path).map_err(|e| recording_error(path, &e))?;
    from_recording(&rec)
}

/// Reads numeric channels from a recording held in memory.
pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Series, StabilityError> {
    let rec =
        mcaptools::Recording::from_bytes(path, bytes).map_err(|e| recording_error(path, &e))?;
    from_recording(&rec)
}

fn recording_error(path: &Path, e: &mcaptools::Error) -> StabilityError {
    // mcaptools' errors start with the path already.
    let text = e.to_string();
    let prefix = format!("{}: ", path.display());
    StabilityError::Recording {
        path: path.to_owned(),
        message: text.strip_prefix(&prefix).unwrap_or(&text).to_owned(),
    }
}

/// Numeric channels of a recording already read.
pub fn from_recording(rec: &mcaptools::Recording) -> Result<Series, StabilityError> {
    let path = rec.path.as_path();
    let bad = |message: String| StabilityError::Recording {
        path: path.to_owned(),
        message,
    };
    let meta: BTreeMap<String, String> = rec.metadata.get("asesim").cloned().unwrap_or_default();
    let mut msgs: BTreeMap<String, BTreeMap<u64, Vec<u8>>> = BTreeMap::new();
    for m in &rec.messages {
        // The derived Foxglove channels (every recording has them by default) are no
        // signals of the run, and their sparse times (the scene every 0.1 s, the log)
        // would cut every series to their length.
        if rec.channels[m.channel].is_foxglove() {
            continue;
        }
        // The last message at a time wins: stage 1 of step k comes after stage 4 of
        // step k - 1, which has the same time.
        msgs.entry(rec.channels[m.channel].topic.clone())
            .or_default()
            .insert(m.log_time_ns, m.data.clone());
    }
    let truncated = rec.truncated.clone();
    let num = |k: &str| meta.get(k).and_then(|v| v.parse::<f64>().ok());
    let (t0_s, dt_s) = match (num("t0_s"), num("dt_s")) {
        (Some(t0), Some(dt)) if dt > 0.0 => (t0, dt),
        _ => {
            return Err(bad(
                "no 'asesim' metadata with t0_s and dt_s: not an asesim recording".into(),
            ))
        }
    };
    let mut names = Vec::new();
    let mut data: Vec<Vec<f64>> = Vec::new();
    let mut len = usize::MAX;
    for (topic, by_time) in &msgs {
        let mut fields: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut k_expected = 0usize;
        for (&t_ns, bytes) in by_time {
            let t_s = t_ns as f64 * 1e-9;
            let kf = (t_s - t0_s.max(0.0)) / dt_s;
            let k = kf.round();
            // Off-grid times are intermediate RK4 stages.
            if (kf - k).abs() > 1e-3 || k < 0.0 {
                continue;
            }
            if k as usize != k_expected {
                break;
            }
            let v: serde_json::Value = serde_json::from_slice(bytes)
                .map_err(|e| bad(format!("{topic} at t = {t_s} s: bad JSON: {e}")))?;
            let mut flat = Vec::new();
            msgs::flatten_numbers("", &v, &mut flat);
            for (f, x) in flat {
                let col = fields.entry(f).or_default();
                if col.len() == k_expected {
                    col.push(x);
                }
            }
            k_expected += 1;
        }
        for (f, col) in fields {
            if col.len() != k_expected {
                continue;
            }
            len = len.min(col.len());
            names.push(format!("{topic}:{f}"));
            data.push(col);
        }
    }
    if names.is_empty() {
        return Err(bad("the recording has no numeric channel".into()));
    }
    for c in &mut data {
        c.truncate(len);
    }
    Ok(Series {
        path: path.to_owned(),
        t0_s,
        dt_s,
        names,
        data,
        truncated,
    })
}
