//! The sweep figure: damping ratio and frequency against the swept parameter, the
//! identified least damped mode of each run (time domain, circles) over every
//! linearized oscillatory eigenvalue (frequency domain, dots), with the boundaries
//! marked. PNG or SVG by the file extension; text in the embedded DejaVu Sans.

use crate::sweep::Sweep;
use crate::StabilityError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

fn font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font did not load".to_owned())
        })
        .clone()
}

/// Draws `sweep` to `out` (`.png` or `.svg`).
pub fn plot(sweep: &Sweep, title: &str, out: &Path) -> Result<(), StabilityError> {
    let err = |message: String| StabilityError::Plot {
        path: out.to_owned(),
        message,
    };
    font().map_err(err)?;
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
    }
    let size = (1000, 800);
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => draw(
            sweep,
            title,
            BitMapBackend::new(out, size).into_drawing_area(),
        ),
        Some("svg") => draw(sweep, title, SVGBackend::new(out, size).into_drawing_area()),
        _ => Err("the figure must be a .png or .svg file".to_owned()),
    }
    .map_err(err)
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (a, b) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !(a.is_finite() && b.is_finite()) {
        return (-1.0, 1.0);
    }
    let pad = if b > a {
        0.05 * (b - a)
    } else {
        0.5 * a.abs().max(1e-3)
    };
    (a - pad, b + pad)
}

fn draw<DB: DrawingBackend>(
    sweep: &Sweep,
    title: &str,
    root: DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    let (x0, x1) = range(sweep.points.iter().map(|p| p.value));
    let ident: Vec<(f64, f64, f64)> = sweep
        .points
        .iter()
        .filter_map(|p| {
            p.identified
                .as_ref()
                .map(|m| (p.value, m.damping_ratio, m.freq_hz))
        })
        .collect();
    let lin: Vec<(f64, f64, f64)> = sweep
        .points
        .iter()
        .flat_map(|p| {
            p.eigen
                .iter()
                .filter(|e| e.is_oscillatory())
                .map(move |e| (p.value, e.damping_ratio, e.freq_hz))
        })
        .collect();
    let areas = body.split_evenly((2, 1));
    let blue = RGBColor(40, 90, 200);
    let red = RGBColor(210, 40, 40);
    for (k, area) in areas.iter().enumerate() {
        let pick = |t: &(f64, f64, f64)| if k == 0 { t.1 } else { t.2 };
        // Damping: keep the axis on the range where the modes of interest live.
        let (mut y0, mut y1) = range(ident.iter().chain(&lin).map(pick));
        if k == 0 {
            y0 = y0.clamp(-1.0, 0.0);
            y1 = y1.clamp(0.0, 1.0);
        }
        let mut chart = ChartBuilder::on(area)
            .margin_left(10)
            .margin_right(20)
            .margin_top(8)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(sweep.path.as_str())
            .y_desc(if k == 0 {
                "damping ratio"
            } else {
                "frequency [Hz]"
            })
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(
                lin.iter()
                    .map(|t| Circle::new((t.0, pick(t)), 3, blue.filled())),
            )
            .map_err(e)?
            .label("linearized eigenvalues")
            .legend(move |(x, y)| Circle::new((x + 9, y), 3, blue.filled()));
        chart
            .draw_series(
                ident
                    .iter()
                    .map(|t| Circle::new((t.0, pick(t)), 6, red.stroke_width(2))),
            )
            .map_err(e)?
            .label("identified from the run (least damped)")
            .legend(move |(x, y)| Circle::new((x + 9, y), 6, red.stroke_width(2)));
        if k == 0 {
            chart
                .draw_series(LineSeries::new(vec![(x0, 0.0), (x1, 0.0)], BLACK.mix(0.5)))
                .map_err(e)?;
        }
        if let Some(b) = &sweep.boundary {
            chart
                .draw_series(LineSeries::new(
                    vec![(b.value, y0), (b.value, y1)],
                    red.mix(0.6),
                ))
                .map_err(e)?
                .label(format!("boundary (time domain) {:.5}", b.value))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red));
        }
        if let Some(v) = sweep.linear_boundary {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(v, y0), (v, y1)],
                    6,
                    4,
                    blue.into(),
                ))
                .map_err(e)?
                .label(format!("boundary (eigenvalues) {v:.5}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], blue));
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

/// Draws the Bode plot of a broken loop (`|L|` in dB and phase in deg against frequency,
/// log axis) to `out` (`.png` or `.svg`), the crossovers and margins marked.
pub fn bode(ol: &crate::openloop::OpenLoop, title: &str, out: &Path) -> Result<(), StabilityError> {
    let err = |message: String| StabilityError::Plot {
        path: out.to_owned(),
        message,
    };
    font().map_err(err)?;
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
    }
    let size = (1000, 800);
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => draw_bode(ol, title, BitMapBackend::new(out, size).into_drawing_area()),
        Some("svg") => draw_bode(ol, title, SVGBackend::new(out, size).into_drawing_area()),
        _ => Err("the figure must be a .png or .svg file".to_owned()),
    }
    .map_err(err)
}

fn draw_bode<DB: DrawingBackend>(
    ol: &crate::openloop::OpenLoop,
    title: &str,
    root: DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    // A smooth curve: the printed grid may be coarse.
    let n = 600.max(ol.response.len());
    let f0 = ol.grid.f0_hz;
    let f1 = ol.grid.f1_hz;
    let freqs: Vec<f64> = (0..n)
        .map(|i| (f0.ln() + (f1.ln() - f0.ln()) * i as f64 / (n - 1) as f64).exp())
        .collect();
    let pts = ol.response_over(&freqs).map_err(|x| x.to_string())?;
    let blue = RGBColor(40, 90, 200);
    let red = RGBColor(210, 40, 40);
    let areas = body.split_evenly((2, 1));
    for (k, area) in areas.iter().enumerate() {
        let val = |p: &crate::openloop::FreqPoint| if k == 0 { p.mag_db } else { p.phase_deg };
        let (y0, y1) = range(
            pts.iter()
                .map(val)
                .chain([if k == 0 { 0.0 } else { -180.0 }]),
        );
        let mut chart = ChartBuilder::on(area)
            .margin_left(10)
            .margin_right(20)
            .margin_top(8)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d((f0..f1).log_scale(), y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc(if k == 0 {
                "|L| [dB]"
            } else {
                "phase of L [deg]"
            })
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.freq_hz, val(p))),
                blue.stroke_width(2),
            ))
            .map_err(e)?
            .label(format!("L at {}", ol.signal))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], blue));
        let level = if k == 0 { 0.0 } else { -180.0 };
        chart
            .draw_series(LineSeries::new(
                vec![(f0, level), (f1, level)],
                BLACK.mix(0.5),
            ))
            .map_err(e)?;
        if let Some(c) = ol.gain_margin() {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(c.freq_hz, y0), (c.freq_hz, y1)],
                    6,
                    4,
                    red.into(),
                ))
                .map_err(e)?
                .label(format!(
                    "phase crossover {:.4} Hz, gain margin {:.2} dB",
                    c.freq_hz, c.margin
                ))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red));
        }
        if let Some(c) = ol.phase_margin() {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(c.freq_hz, y0), (c.freq_hz, y1)],
                    3,
                    3,
                    BLACK.into(),
                ))
                .map_err(e)?
                .label(format!(
                    "gain crossover {:.4} Hz, phase margin {:.2} deg",
                    c.freq_hz, c.margin
                ))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::LowerLeft)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
