//! Comparing two recordings channel by channel and field by field.

use crate::{Cell, Error, Recording};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The largest difference of one field over a channel.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDiff {
    pub topic: String,
    pub field: String,
    /// max |a - b| over the messages at equal times (infinite where one is not a
    /// number or only one is NaN, or text differs).
    pub max_abs: f64,
    /// Where it happens: time, s, and the two values there.
    pub t_s: f64,
    pub a: f64,
    pub b: f64,
    /// Messages compared.
    pub compared: usize,
}

/// The result of [`compare`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Comparison {
    pub fields: Vec<FieldDiff>,
    /// Structural differences: a channel, field or message time in only one file.
    pub mismatches: Vec<String>,
}

impl Comparison {
    /// Whether the recordings agree: same channels, fields and times, and every
    /// difference at most `tol`.
    pub fn within(&self, tol: f64) -> bool {
        self.mismatches.is_empty() && self.fields.iter().all(|f| f.max_abs <= tol)
    }

    /// The report `asesim compare` prints: every field's largest difference, those
    /// above `tol` marked.
    pub fn report(&self, tol: f64) -> String {
        let mut s = String::new();
        let w = self
            .fields
            .iter()
            .map(|f| f.topic.len() + f.field.len() + 1)
            .max()
            .unwrap_or(10);
        let _ = writeln!(
            s,
            "  {:<w$}  {:>12}  {:>10}  {:>22}  {:>22}",
            "channel:field", "max |a-b|", "at t s", "a", "b"
        );
        for f in &self.fields {
            let name = format!("{}:{}", f.topic, f.field);
            let mark = if f.max_abs > tol { "  > tol" } else { "" };
            let _ = writeln!(
                s,
                "  {name:<w$}  {:>12.6e}  {:>10}  {:>22}  {:>22}{mark}",
                f.max_abs, f.t_s, f.a, f.b
            );
        }
        for m in &self.mismatches {
            let _ = writeln!(s, "  mismatch: {m}");
        }
        let over = self.fields.iter().filter(|f| f.max_abs > tol).count();
        let _ = writeln!(
            s,
            "{} fields compared, {} above tolerance {tol}, {} mismatches",
            self.fields.len(),
            over,
            self.mismatches.len()
        );
        s
    }
}

/// Compares the channels of `a` and `b` named in `channels` (empty: every recorded
/// channel of either file except the derived `foxglove.*` ones). Messages are paired
/// by log time (and order among equal times).
pub fn compare(a: &Recording, b: &Recording, channels: &[String]) -> Result<Comparison, Error> {
    let mut topics: Vec<String> = Vec::new();
    if channels.is_empty() {
        for c in a.channels.iter().chain(&b.channels) {
            if !c.is_foxglove() && !topics.contains(&c.topic) {
                topics.push(c.topic.clone());
            }
        }
    } else {
        for c in channels {
            // A channel named must exist in both.
            let i = a.channel(c)?;
            b.channel(c)?;
            topics.push(a.channels[i].topic.clone());
        }
    }
    let mut out = Comparison::default();
    for topic in topics {
        let (Ok(ia), Ok(ib)) = (a.channel(&topic), b.channel(&topic)) else {
            let only = if a.channel(&topic).is_ok() { "A" } else { "B" };
            out.mismatches
                .push(format!("channel {topic} is only in {only}"));
            continue;
        };
        let (ta, tb) = (a.table(ia), b.table(ib));
        // (time, occurrence at that time) -> row of b.
        let mut rows_b: BTreeMap<(u64, usize), usize> = BTreeMap::new();
        let mut seen: BTreeMap<u64, usize> = BTreeMap::new();
        for (i, &t) in tb.t_ns.iter().enumerate() {
            let k = seen.entry(t).or_default();
            rows_b.insert((t, *k), i);
            *k += 1;
        }
        let mut pairs = Vec::new();
        let mut seen: BTreeMap<u64, usize> = BTreeMap::new();
        let mut only_a = 0usize;
        for (i, &t) in ta.t_ns.iter().enumerate() {
            let k = seen.entry(t).or_default();
            match rows_b.remove(&(t, *k)) {
                Some(j) => pairs.push((i, j)),
                None => only_a += 1,
            }
            *k += 1;
        }
        if only_a > 0 || !rows_b.is_empty() {
            out.mismatches.push(format!(
                "{topic}: {only_a} messages only in A, {} only in B (by log time)",
                rows_b.len()
            ));
        }
        let mut fields: Vec<&String> = ta.columns.iter().collect();
        for c in &tb.columns {
            if !ta.columns.contains(c) {
                fields.push(c);
            }
        }
        for field in fields {
            let (Some(ca), Some(cb)) = (ta.column(field), tb.column(field)) else {
                let only = if ta.column(field).is_some() { "A" } else { "B" };
                out.mismatches
                    .push(format!("{topic}: field {field} is only in {only}"));
                continue;
            };
            let mut d = FieldDiff {
                topic: topic.clone(),
                field: field.clone(),
                max_abs: 0.0,
                t_s: f64::NAN,
                a: f64::NAN,
                b: f64::NAN,
                compared: 0,
            };
            for &(i, j) in &pairs {
                let (x, y) = (&ta.rows[i][ca], &tb.rows[j][cb]);
                let diff = cell_diff(x.as_ref(), y.as_ref());
                d.compared += 1;
                if diff > d.max_abs || d.t_s.is_nan() {
                    d.max_abs = diff;
                    d.t_s = ta.t_ns[i] as f64 * 1e-9;
                    d.a = x.as_ref().and_then(Cell::as_f64).unwrap_or(f64::NAN);
                    d.b = y.as_ref().and_then(Cell::as_f64).unwrap_or(f64::NAN);
                }
            }
            out.fields.push(d);
        }
    }
    Ok(out)
}

fn cell_diff(a: Option<&Cell>, b: Option<&Cell>) -> f64 {
    match (a, b) {
        (None, None) => 0.0,
        (Some(x), Some(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(p), Some(q)) if p.is_nan() && q.is_nan() => 0.0,
            (Some(p), Some(q)) if p == q => 0.0,
            // Infinite where only one is NaN (NaN - x would compare false everywhere).
            (Some(p), Some(q)) if p.is_nan() || q.is_nan() => f64::INFINITY,
            (Some(p), Some(q)) => (p - q).abs(),
            _ if x == y => 0.0,
            _ => f64::INFINITY,
        },
        _ => f64::INFINITY,
    }
}
