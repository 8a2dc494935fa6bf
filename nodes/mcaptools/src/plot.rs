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
        // A variation far below the value's size (a trimmed state drifting by 1e-13)
        // is drawn about an offset named in the caption, as a plot of the deviation.
        let offset = if y1 > y0 && y1 - y0 < 1e-6 * y0.abs().max(y1.abs()) {
            0.5 * (y0 + y1)
        } else {
            0.0
        };
        let (y0, y1) = (y0 - offset, y1 - offset);
        // Very small or large numbers are drawn scaled by a power of ten named on the
        // axis (plotters' tick search, and labels, work best on ordinary magnitudes).
        let mag = y0.abs().max(y1.abs());
        let exp = if mag > 0.0 {
            mag.log10().floor() as i32
        } else {
            0
        };
        let exp = if (-3..=5).contains(&exp) { 0 } else { exp };
        let gain = 10f64.powi(-exp);
        let (y0, y1) = (y0 * gain, y1 * gain);
        let caption = if offset == 0.0 {
            topic.clone()
        } else {
            format!("{topic}   (values - {offset})")
        };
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
        let y_desc = if exp == 0 {
            y_desc
        } else {
            format!("{y_desc} x 1e{exp}")
        };
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 16))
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
                .draw_series(LineSeries::new(
                    pts.iter().map(|&(t, v)| (t, (v - offset) * gain)),
                    color.stroke_width(2),
                ))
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
    if decimals > 5 {
        // Past 5 decimals a label no longer fits: 3 significant digits, scientific.
        return if v == 0.0 {
            "0".into()
        } else {
            format!("{v:.2e}")
        };
    }
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(r) if r.chars().all(|c| c == '0' || c == '.') => r.to_owned(),
        _ => s,
    }
}

/// Side (north, altitude) and top (north, east) view of the flight path, with the
/// aircraft's outline drawn `silhouettes` times at equal time intervals in its
/// attitude (as the paper's Fig. 9). Both views are to scale (equal axes); the outline
/// is enlarged to an 8th of the larger extent of the path so that it stays visible.
/// Reads the first `asesim.RigidBodyState` channel. Returns the figure's size.
pub fn flight_path(
    rec: &Recording,
    out: &Path,
    silhouettes: usize,
    opt: &PlotOptions,
) -> Result<(u32, u32), Error> {
    let err = |message: String| Error::Plot {
        path: out.to_owned(),
        message,
    };
    let Some(ch) = rec
        .channels
        .iter()
        .position(|c| c.schema_name == "asesim.RigidBodyState")
    else {
        return Err(Error::Usage(format!(
            "{}: no rigid-body channel (asesim.RigidBodyState) for a flight path; channels: {}",
            rec.path.display(),
            rec.channels
                .iter()
                .map(|c| c.topic.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    let table = rec.table(ch);
    let col = |n: &str| table.column(n).ok_or_else(|| err(format!("no field {n}")));
    let cols = [
        col("position_ned_m[0]")?,
        col("position_ned_m[1]")?,
        col("position_ned_m[2]")?,
        col("body_from_ned[0]")?,
        col("body_from_ned[1]")?,
        col("body_from_ned[2]")?,
        col("body_from_ned[3]")?,
    ];
    let mut states: Vec<(f64, [f64; 7])> = Vec::new();
    for (t, row) in table.t_ns.iter().zip(&table.rows) {
        let mut v = [0.0; 7];
        let mut ok = true;
        for (k, &c) in cols.iter().enumerate() {
            match row[c].as_ref().and_then(crate::Cell::as_f64) {
                Some(x) if x.is_finite() => v[k] = x,
                _ => ok = false,
            }
        }
        if ok {
            states.push((*t as f64 * 1e-9, v));
        }
    }
    if states.is_empty() {
        return Err(err("the rigid-body channel has no finite state".into()));
    }
    font().map_err(err)?;
    let size = (opt.width, TITLE_PX + 2 * opt.subplot_height.max(200));
    let title = opt
        .title
        .clone()
        .unwrap_or_else(|| format!("flight path  ({})", rec.path.display()));
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw_path(&states, silhouettes, &title, root).map_err(err)?;
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw_path(&states, silhouettes, &title, root).map_err(err)?;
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

/// Outline of a fighter in body axes (x forward, y right, z down), m: polylines.
fn outline() -> Vec<Vec<[f64; 3]>> {
    vec![
        // Fuselage (side profile) and canopy.
        vec![
            [7.5, 0.0, 0.0],
            [3.0, 0.0, -0.9],
            [-7.5, 0.0, -0.5],
            [-7.5, 0.0, 0.5],
            [3.0, 0.0, 0.6],
            [7.5, 0.0, 0.0],
        ],
        // Wing planform.
        vec![
            [2.5, 0.0, 0.0],
            [-1.5, 4.6, 0.0],
            [-3.0, 4.6, 0.0],
            [-3.0, -4.6, 0.0],
            [-1.5, -4.6, 0.0],
            [2.5, 0.0, 0.0],
        ],
        // Horizontal tail.
        vec![
            [-5.0, 0.0, 0.0],
            [-7.0, 2.8, 0.0],
            [-7.6, 2.8, 0.0],
            [-7.6, -2.8, 0.0],
            [-7.0, -2.8, 0.0],
            [-5.0, 0.0, 0.0],
        ],
        // Fin.
        vec![
            [-4.0, 0.0, -0.5],
            [-7.0, 0.0, -3.5],
            [-7.8, 0.0, -3.5],
            [-7.5, 0.0, -0.5],
        ],
    ]
}

/// Body -> NED of a body point through the quaternion [w, x, y, z] whose DCM maps NED
/// to body components (the transpose of that DCM).
fn to_ned(q: [f64; 4], p: [f64; 3]) -> [f64; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (a, b, c, d) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    let m = [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c + a * d),
            2.0 * (b * d - a * c),
        ],
        [
            2.0 * (b * c - a * d),
            a * a - b * b + c * c - d * d,
            2.0 * (c * d + a * b),
        ],
        [
            2.0 * (b * d + a * c),
            2.0 * (c * d - a * b),
            a * a - b * b - c * c + d * d,
        ],
    ];
    [0, 1, 2].map(|i| m[0][i] * p[0] + m[1][i] * p[1] + m[2][i] * p[2])
}

/// A view: NED point -> (horizontal, vertical).
type Projection = fn([f64; 3]) -> (f64, f64);

fn draw_path<DB: DrawingBackend>(
    states: &[(f64, [f64; 7])],
    silhouettes: usize,
    title: &str,
    root: DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(TITLE_PX);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    let areas = body.split_evenly((2, 1));
    let (t0, t1) = (states[0].0, states[states.len() - 1].0);
    // (horizontal, vertical) of a NED point in each view.
    let side: Projection = |p| (p[0], -p[2]);
    let plan: Projection = |p| (p[0], p[1]);
    let views: [(&str, &str, Projection); 2] = [
        ("side view", "altitude [m]", side),
        ("top view", "east [m]", plan),
    ];
    // One scale for both views, from the larger extent.
    let pos = |s: &[f64; 7]| [s[0], s[1], s[2]];
    let extent = |f: Projection| {
        let pts: Vec<(f64, f64)> = states.iter().map(|s| f(pos(&s.1))).collect();
        let lo = pts.iter().fold((f64::INFINITY, f64::INFINITY), |a, p| {
            (a.0.min(p.0), a.1.min(p.1))
        });
        let hi = pts
            .iter()
            .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |a, p| {
                (a.0.max(p.0), a.1.max(p.1))
            });
        (lo, hi)
    };
    let span = views
        .iter()
        .map(|v| {
            let (lo, hi) = extent(v.2);
            (hi.0 - lo.0).max(hi.1 - lo.1)
        })
        .fold(0.0, f64::max)
        .max(30.0);
    let scale = (span / 8.0 / 15.0).max(1.0);
    let n = silhouettes.max(1);
    let picks: Vec<usize> = (0..n)
        .map(|k| {
            let t = t0 + (t1 - t0) * k as f64 / (n.max(2) - 1) as f64;
            states.partition_point(|s| s.0 < t).min(states.len() - 1)
        })
        .collect();
    for (&(name, ylabel, f), area) in views.iter().zip(&areas) {
        let (lo, hi) = extent(f);
        let pad = 0.08 * span + 15.0 * scale;
        let (w, h) = area.dim_in_pixel();
        // Equal axes: widen the narrower range to the area's aspect.
        let aspect =
            f64::from(h.saturating_sub(70).max(1)) / f64::from(w.saturating_sub(110).max(1));
        let (mut x0, mut x1) = (lo.0 - pad, hi.0 + pad);
        let (mut y0, mut y1) = (lo.1 - pad, hi.1 + pad);
        let (dx, dy) = (x1 - x0, y1 - y0);
        if dy / dx < aspect {
            let grow = 0.5 * (dx * aspect - dy);
            y0 -= grow;
            y1 += grow;
        } else {
            let grow = 0.5 * (dy / aspect - dx);
            x0 -= grow;
            x1 += grow;
        }
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{name} (outline x{scale:.0}, every {:.3} s)",
                    (t1 - t0) / (n.max(2) - 1) as f64
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        let (dx, dy) = (tick_decimals(x1 - x0), tick_decimals(y1 - y0));
        let fx = move |v: &f64| tick(*v, dx);
        let fy = move |v: &f64| tick(*v, dy);
        chart
            .configure_mesh()
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_desc("north [m]")
            .y_desc(ylabel)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                states.iter().map(|s| f(pos(&s.1))),
                RGBColor(30, 150, 60).stroke_width(2),
            ))
            .map_err(e)?;
        for &i in &picks {
            let s = &states[i].1;
            let q = [s[3], s[4], s[5], s[6]];
            for line in outline() {
                let pts: Vec<(f64, f64)> = line
                    .iter()
                    .map(|p| {
                        let r = to_ned(q, [p[0] * scale, p[1] * scale, p[2] * scale]);
                        f([s[0] + r[0], s[1] + r[1], s[2] + r[2]])
                    })
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(pts, BLUE.stroke_width(1))))
                    .map_err(e)?;
            }
        }
    }
    root.present().map_err(e)?;
    Ok(())
}
