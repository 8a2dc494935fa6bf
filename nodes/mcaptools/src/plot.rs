//! Time-history figures (as the paper's): one subplot per selection, stacked, all on
//! the same time axis, written as PNG or SVG by the file extension.
//!
//! Text uses DejaVu Sans embedded in the binary (through ab_glyph), so plotting needs
//! no system font library.

use crate::{unit_of, Error, Recording, Selection};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Figure options.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// Width of the figure, px.
    pub width: u32,
    /// Height of each subplot, px.
    pub subplot_height: u32,
    /// Title over the figure (default: the file and run).
    pub title: Option<String>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width: 1000,
            subplot_height: 260,
            title: None,
        }
    }
}

impl PlotOptions {
    /// The figure's size, px, for `n` subplots (plus the title band).
    pub fn size(&self, n: usize) -> (u32, u32) {
        (
            self.width,
            TITLE_PX + self.subplot_height * u32::try_from(n.max(1)).unwrap_or(1),
        )
    }
}

const TITLE_PX: u32 = 40;

fn font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font did not load".to_owned())
        })
        .clone()
}

/// Draws `sel` of `rec` to `out` (`.png` or `.svg`) and returns the figure's size.
pub fn plot(
    rec: &Recording,
    sel: &[Selection],
    out: &Path,
    opt: &PlotOptions,
) -> Result<(u32, u32), Error> {
    let err = |message: String| Error::Plot {
        path: out.to_owned(),
        message,
    };
    if sel.is_empty() {
        return Err(Error::Usage(
            "nothing to plot: name at least one --channel /node/port[:field]".into(),
        ));
    }
    for s in sel {
        if s.columns.is_empty() {
            return Err(Error::Usage(format!(
                "channel {} has no numeric field to plot",
                rec.channels[s.channel].topic
            )));
        }
    }
    font().map_err(err)?;
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| Error::Io {
                path: dir.to_owned(),
                message: e.to_string(),
            })?;
        }
    }
    let size = opt.size(sel.len());
    let title = opt.title.clone().unwrap_or_else(|| {
        let run = rec
            .metadata
            .get("asesim")
            .and_then(|m| m.get("run_id"))
            .cloned()
            .unwrap_or_default();
        format!("{run}  ({})", rec.path.display())
    });
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(rec, sel, &title, root).map_err(err)?;
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(rec, sel, &title, root).map_err(err)?;
        }
        _ => {
            return Err(Error::Usage(format!(
                "{}: the figure must be a .png or .svg file",
                out.display()
            )))
        }
    }
    Ok(size)
}

fn draw<DB: DrawingBackend>(
    rec: &Recording,
    sel: &[Selection],
    title: &str,
    root: DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(TITLE_PX);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    // Series first, so that every subplot shares one time range.
    let mut panels = Vec::new();
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in sel {
        let table = rec.table(s.channel);
        let mut lines = Vec::new();
        for c in &s.columns {
            let Some(i) = table.column(c) else { continue };
            let pts: Vec<(f64, f64)> = table
                .series(i)
                .into_iter()
                .filter(|p| p.1.is_finite())
                .collect();
            for p in &pts {
                t0 = t0.min(p.0);
                t1 = t1.max(p.0);
            }
            lines.push((c.clone(), pts));
        }
        panels.push((rec.channels[s.channel].topic.clone(), lines));
    }
    if !(t0.is_finite() && t1.is_finite()) {
        return Err("the selected fields have no finite values".into());
    }
    if t1 <= t0 {
        t1 = t0 + 1.0;
    }
    let areas = body.split_evenly((panels.len(), 1));
    let last = panels.len() - 1;
    for (k, ((topic, lines), area)) in panels.iter().zip(&areas).enumerate() {
        let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, pts) in lines {
            for p in pts {
                y0 = y0.min(p.1);
                y1 = y1.max(p.1);
            }
        }
        if !(y0.is_finite() && y1.is_finite()) {
            (y0, y1) = (-1.0, 1.0);
        }
        // A constant signal still gets a visible band; otherwise 5 % headroom.
        let pad = if y1 > y0 {
            0.05 * (y1 - y0)
        } else {
            0.5 * y0.abs().max(1e-9)
        };
        let (y0, y1) = (y0 - pad, y1 + pad);
        let units: Vec<&str> = lines.iter().filter_map(|(c, _)| unit_of(c)).collect();
        let y_desc = match units.first() {
            Some(u) if units.iter().all(|x| x == u) && units.len() == lines.len() => {
                format!("[{u}]")
            }
            _ => String::new(),
        };
        let mut chart = ChartBuilder::on(area)
            .caption(topic, ("sans-serif", 16))
            .margin_left(10)
            .margin_right(20)
            .margin_top(4)
            .margin_bottom(4)
            .x_label_area_size(if k == last { 40 } else { 20 })
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(e)?;
        let decimals = tick_decimals(y1 - y0);
        let y_fmt = move |v: &f64| tick(*v, decimals);
        let t_fmt = {
            let d = tick_decimals(t1 - t0);
            move |v: &f64| tick(*v, d)
        };
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(y_desc.as_str())
            .y_label_formatter(&y_fmt)
            .x_label_formatter(&t_fmt)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235));
        if k == last {
            mesh.x_desc("t [s]");
        } else {
            // Shared time axis: tick values only under the last subplot.
            mesh.x_label_formatter(&|_| String::new());
        }
        mesh.draw().map_err(e)?;
        for (n, (c, pts)) in lines.iter().enumerate() {
            let color = Palette99::pick(n).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(e)?
                .label(crate::header(c))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Decimals enough to tell ticks apart over `range` (about 10 ticks).
fn tick_decimals(range: f64) -> usize {
    let d = 1.0 - range.abs().max(1e-300).log10().floor();
    d.clamp(0.0, 12.0) as usize
}

/// A tick label; `-0.00` (a value that rounds to zero from below) reads `0.00`.
fn tick(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(r) if r.chars().all(|c| c == '0' || c == '.') => r.to_owned(),
        _ => s,
    }
}
