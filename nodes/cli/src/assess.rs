//! `asesim assess`: the modes of recorded channels (frequency, damping, amplitude,
//! channels, stable or not, time to double or halve). The analysis is in crate `stability`.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct AssessArgs {
    /// The recording (MCAP; a file still being written is read up to its last record).
    pub recording: PathBuf,
    /// Channels to fit together, `/node/port:field` or `/node/port` (every field);
    /// repeatable. Default: every channel that varies.
    #[arg(long, value_name = "/node/port[:field]")]
    pub channel: Vec<String>,
    /// Time window, s.
    #[arg(long, value_name = "t0..t1")]
    pub window: Option<String>,
    /// Relative singular-value threshold of the model-order selection.
    #[arg(long, default_value_t = 1e-7)]
    pub threshold: f64,
    /// A fixed model order (poles: two per oscillatory mode) instead of the automatic one.
    #[arg(long)]
    pub order: Option<usize>,
    /// The largest automatic model order.
    #[arg(long, default_value_t = 16)]
    pub max_order: usize,
    /// Decimate to at most this many samples per channel.
    #[arg(long, default_value_t = 600)]
    pub max_samples: usize,
}

/// `t0..t1` in seconds.
pub fn parse_window(s: &str) -> Result<(f64, f64)> {
    let Some((a, b)) = s.split_once("..") else {
        bail!("--window '{s}': expected t0..t1 in seconds");
    };
    let a: f64 = a
        .trim()
        .parse()
        .with_context(|| format!("--window '{s}': t0"))?;
    let b: f64 = b
        .trim()
        .parse()
        .with_context(|| format!("--window '{s}': t1"))?;
    Ok((a, b))
}

pub fn run(a: &AssessArgs) -> Result<()> {
    let series = stability::record::read(&a.recording)?;
    if let Some(t) = &series.truncated {
        eprintln!(
            "asesim: note: {}: {t}; assessing what is there",
            a.recording.display()
        );
    }
    let chans: Vec<usize> = if a.channel.is_empty() {
        (0..series.names.len())
            .filter(|&c| {
                let d = &series.data[c];
                let (lo, hi) = d
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                        (l.min(*x), h.max(*x))
                    });
                hi - lo > 1e-12 * hi.abs().max(lo.abs())
            })
            .collect()
    } else {
        let mut v = Vec::new();
        for c in &a.channel {
            for i in series.select(c)? {
                if !v.contains(&i) {
                    v.push(i);
                }
            }
        }
        v
    };
    if chans.is_empty() {
        bail!(
            "no channel of {} varies: nothing to assess",
            a.recording.display()
        );
    }
    let opts = stability::assess::AssessOptions {
        window: a.window.as_deref().map(parse_window).transpose()?,
        threshold: a.threshold,
        max_order: a.max_order,
        order: a.order,
        max_samples: a.max_samples,
        ..Default::default()
    };
    let r = stability::assess::assess_series(&series, &chans, &opts)?;
    println!("{}", a.recording.display());
    print!("{}", r.table());
    Ok(())
}
