//! `asesim fcs bode`: the frequency response of one path of a control law (the linear
//! form of every block between two signals, from `fcs::FcsModule::bode`), printed as a
//! table and optionally plotted, for the control engineer who wants to see the law
//! before flying it.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, clap::Args)]
pub struct FcsArgs {
    #[command(subcommand)]
    pub command: FcsCmd,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum FcsCmd {
    /// Bode table (frequency Hz, magnitude dB, unwrapped phase deg) of the path
    /// FROM -> TO of a diagram, every block on it in its linear form.
    Bode(BodeArgs),
}

#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Example:
  asesim fcs bode configs/aircraft/f16/fcs/f16_fcs.toml --from p_cmd_deg --to roll.da \\
      --at qbar=38440 --f0 0.1 --f1 20 --n 41 --plot /tmp/roll_cmd.png")]
pub struct BodeArgs {
    /// The diagram file (a control law, format in the `fcs` crate docs).
    pub diagram: PathBuf,
    /// The input signal of the path (block name, `instance.output`, `path/to/block`
    /// or a module-input signal); the diagram is opened there.
    #[arg(long)]
    pub from: String,
    /// The output signal of the path.
    #[arg(long)]
    pub to: String,
    /// Lowest frequency, Hz.
    #[arg(long, default_value_t = 0.01)]
    pub f0: f64,
    /// Highest frequency, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub f1: f64,
    /// Number of frequencies, log-spaced from f0 to f1.
    #[arg(long, default_value_t = 50)]
    pub n: usize,
    /// Operating value of a signal, NAME=VALUE (a schedule's variable such as qbar,
    /// a switch's control); repeatable.
    #[arg(long = "at", value_name = "NAME=VALUE")]
    pub at: Vec<String>,
    /// Overrides of the diagram's [params], NAME=VALUE; repeatable.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Also draw the Bode plot to this file (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

pub fn run(a: &FcsArgs) -> Result<()> {
    match &a.command {
        FcsCmd::Bode(b) => bode(b),
    }
}

fn pairs(what: &str, v: &[String]) -> Result<BTreeMap<String, f64>> {
    let mut m = BTreeMap::new();
    for s in v {
        let Some((k, x)) = s.split_once('=') else {
            bail!("--{what} {s}: expected NAME=VALUE");
        };
        let x: f64 = x
            .trim()
            .parse()
            .with_context(|| format!("--{what} {s}: '{x}' is not a number"))?;
        m.insert(k.trim().to_owned(), x);
    }
    Ok(m)
}

fn bode(a: &BodeArgs) -> Result<()> {
    if !(a.f0.is_finite() && a.f0 > 0.0 && a.f1.is_finite() && a.f1 > a.f0) {
        bail!("--f0 {} --f1 {}: need 0 < f0 < f1 (Hz, finite)", a.f0, a.f1);
    }
    if a.n < 2 {
        bail!("--n {}: need at least 2 frequencies", a.n);
    }
    let set = pairs("set", &a.set)?;
    let op = pairs("at", &a.at)?;
    let m = ::fcs::FcsModule::load(&a.diagram, &set)?;
    let freqs = ::fcs::linear::logspace(a.f0, a.f1, a.n);
    let points = m.bode(&a.from, &a.to, &op, &freqs)?;
    print!("{}", ::fcs::format_bode(&a.from, &a.to, &points));
    if let Some(out) = &a.plot {
        let title = format!(
            "{}: {} / {}",
            a.diagram.file_name().unwrap_or_default().to_string_lossy(),
            a.to,
            a.from
        );
        plot(&points, &title, out).with_context(|| format!("plot {}", out.display()))?;
        println!("# plot: {}", out.display());
    }
    Ok(())
}

fn plot(points: &[::fcs::BodePoint], title: &str, out: &Path) -> Result<()> {
    use plotters::prelude::*;
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| anyhow::anyhow!("the embedded DejaVu Sans font did not load"))?;
    let size = (900, 700);
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => draw(
            points,
            title,
            BitMapBackend::new(out, size).into_drawing_area(),
        ),
        Some("svg") => draw(
            points,
            title,
            SVGBackend::new(out, size).into_drawing_area(),
        ),
        _ => bail!("the plot must be a .png or .svg file"),
    }
}

fn draw<DB: plotters::prelude::DrawingBackend>(
    points: &[::fcs::BodePoint],
    title: &str,
    root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
) -> Result<()> {
    use plotters::prelude::*;
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{x}");
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    let areas = body.split_evenly((2, 1));
    let (f0, f1) = (points[0].freq_hz, points[points.len() - 1].freq_hz);
    for (k, area) in areas.iter().enumerate() {
        let y: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.freq_hz, if k == 0 { p.mag_db } else { p.phase_deg }))
            .filter(|(_, v)| v.is_finite())
            .collect();
        let (lo, hi) = y
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, v)| {
                (a.min(*v), b.max(*v))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        } else if lo.is_finite() {
            (lo - 1.0, lo + 1.0)
        } else {
            (-1.0, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .margin_left(10)
            .margin_right(20)
            .margin_top(8)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d((f0..f1).log_scale(), lo..hi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc(if k == 0 {
                "magnitude [dB]"
            } else {
                "phase [deg]"
            })
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(y, RGBColor(40, 90, 200).stroke_width(2)))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
