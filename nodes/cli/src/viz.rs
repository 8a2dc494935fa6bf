//! `asesim info | export | compare | plot`: looking at recordings (logic in the
//! `mcaptools` crate).

use anyhow::{bail, Result};
use clap::Args;
use mcaptools::Recording;
use std::path::PathBuf;

/// Reads a recording, warning (on stderr) when it is truncated.
fn open(path: &std::path::Path) -> Result<Recording> {
    let rec = Recording::open(path)?;
    if let Some(t) = &rec.truncated {
        eprintln!(
            "asesim: warning: {}: {t}; using what is there",
            path.display()
        );
    }
    Ok(rec)
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording.
    pub mcap: PathBuf,
}

pub fn info(a: &InfoArgs) -> Result<()> {
    let rec = Recording::open(&a.mcap)?;
    print!("{}", mcaptools::info(&rec));
    print!("{}", crate::rerun::describe(&rec));
    Ok(())
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The recording.
    pub mcap: PathBuf,
    /// Folder for the CSV files (one per channel, `node.port.csv`).
    #[arg(long, value_name = "DIR")]
    pub csv: PathBuf,
    /// Only these channels (`/node/port`; repeat). Default: every recorded channel
    /// except the derived foxglove.* ones.
    #[arg(long, value_name = "/node/port")]
    pub channel: Vec<String>,
}

pub fn export(a: &ExportArgs) -> Result<()> {
    let files = crate::spinner::with_spinner(
        &format!("exporting {}", a.mcap.display()),
        || -> Result<_> {
            let rec = open(&a.mcap)?;
            Ok(mcaptools::export::export_csv(&rec, &a.csv, &a.channel)?)
        },
    )?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    /// Largest allowed absolute difference of any field.
    #[arg(long, value_name = "X", default_value_t = 0.0)]
    pub tol: f64,
    /// Only these channels (`/node/port`; repeat).
    #[arg(long, value_name = "/node/port")]
    pub channel: Vec<String>,
}

pub fn compare(a: &CompareArgs) -> Result<()> {
    if a.tol.is_nan() || a.tol < 0.0 {
        bail!("--tol must be a non-negative number, got {}", a.tol);
    }
    let (ra, rb) = (open(&a.a)?, open(&a.b)?);
    let c = mcaptools::compare::compare(&ra, &rb, &a.channel)?;
    print!("{}", c.report(a.tol));
    if !c.within(a.tol) {
        bail!(
            "{} and {} differ by more than {}",
            a.a.display(),
            a.b.display(),
            a.tol
        );
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The recording.
    pub mcap: PathBuf,
    /// A subplot: `/node/port` (every numeric field) or `/node/port:field[,field...]`
    /// (an array field selects all its elements). Repeat for more subplots.
    #[arg(
        long,
        value_name = "/node/port[:field]",
        required_unless_present = "flight_path"
    )]
    pub channel: Vec<String>,
    /// Instead: the flight path in side and top view with the aircraft's outline at
    /// equal time intervals (the paper's Fig. 9), from the rigid-body channel.
    #[arg(long, conflicts_with = "channel")]
    pub flight_path: bool,
    /// Outlines drawn along the flight path.
    #[arg(long, default_value_t = 8)]
    pub silhouettes: usize,
    /// The figure: .png or .svg.
    #[arg(long, value_name = "FIG.png|FIG.svg")]
    pub out: PathBuf,
    /// Figure width, px.
    #[arg(long, default_value_t = 1000)]
    pub width: u32,
    /// Height of each subplot, px.
    #[arg(long, default_value_t = 260)]
    pub subplot_height: u32,
    #[arg(long)]
    pub title: Option<String>,
}

pub fn plot(a: &PlotArgs) -> Result<()> {
    let rec = open(&a.mcap)?;
    let opt = mcaptools::plot::PlotOptions {
        width: a.width,
        subplot_height: a.subplot_height,
        title: a.title.clone(),
    };
    let (w, h) = if a.flight_path {
        mcaptools::plot::flight_path(&rec, &a.out, a.silhouettes, &opt)?
    } else {
        let sel = rec.select(&a.channel)?;
        mcaptools::plot::plot(&rec, &sel, &a.out, &opt)?
    };
    println!("{} ({w} x {h} px)", a.out.display());
    Ok(())
}

#[derive(Debug, Args)]
pub struct FoxgloveArgs {
    /// The recording.
    pub mcap: PathBuf,
    /// The recording with the Foxglove channels added (default: IN.foxglove.mcap).
    #[arg(long, value_name = "OUT.mcap")]
    pub out: Option<PathBuf>,
    /// Elastic deformation drawn this many times its size.
    #[arg(long, default_value_t = 10.0)]
    pub deform_scale: f64,
}

pub fn foxglove(a: &FoxgloveArgs) -> Result<()> {
    let rec = open(&a.mcap)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.mcap.with_extension("foxglove.mcap"));
    if out == a.mcap {
        bail!("--out must differ from the input recording");
    }
    let opt = recorder::foxglove::FoxgloveOptions {
        deform_scale: a.deform_scale,
        ..Default::default()
    };
    let n = mcaptools::foxglove::add_foxglove(&rec, &out, &opt)?;
    println!(
        "{} ({n} Foxglove messages; a layout for it: asesim layout {})",
        out.display(),
        out.display()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The recording that was cut or damaged (it is only read).
    pub mcap: PathBuf,
    /// The file to write (default: FILE.recovered.mcap beside it).
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
}

pub fn recover(a: &RecoverArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| mcaptools::recover::default_out(&a.mcap));
    let r = mcaptools::recover::recover(&a.mcap, &out)?;
    println!("{}", r.report(&a.mcap));
    Ok(())
}
