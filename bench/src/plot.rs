//! The CDF figure of `cohort bench latency`: one panel per payload, one curve per
//! transport, one-way latency on a log axis (the transports differ by orders of
//! magnitude, and the tail is the point), written as PNG and SVG like the report's figures.

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use cohort_report::font::{FAMILY, ensure as ensure_font};

/// One transport's curve: `(one-way latency in us, fraction of round trips at most that)`.
#[derive(Debug, Clone)]
pub struct Curve {
    pub label: String,
    pub colour: (u8, u8, u8),
    pub points: Vec<(f64, f64)>,
}

/// One payload's panel.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub curves: Vec<Curve>,
}

/// PNG pixels per SVG pixel, as in the report (plotters' bitmap lines are not
/// anti-aliased).
const PNG_SCALE: u32 = 2;

/// Writes `DIR/STEM.png` and `DIR/STEM.svg`.
pub fn write(panels: &[Panel], title: &str, dir: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    ensure_font()?;
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("cannot create {}: {e}", dir.display()))?;
    let size = (100 + 520 * panels.len().max(1) as u32, 560);
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root =
            BitMapBackend::new(&png, (size.0 * PNG_SCALE, size.1 * PNG_SCALE)).into_drawing_area();
        draw(&root, panels, title, f64::from(PNG_SCALE))?;
        root.present()
            .map_err(|e| anyhow!("cannot write {}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw(&root, panels, title, 1.0)?;
        root.present()
            .map_err(|e| anyhow!("cannot write {}: {e}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

fn plot<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("drawing failed: {e}"))
}

fn text(size: f64, s: f64) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size * s).into_font()).color(&BLACK)
}

fn px(v: f64, s: f64) -> u32 {
    (v * s).round().max(1.0) as u32
}

/// Tick labels of the log axis: no trailing zeros on round values.
fn us_label(v: &f64) -> String {
    if *v >= 10.0 {
        format!("{v:.0}")
    } else if *v >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    title: &str,
    s: f64,
) -> Result<()> {
    plot(root.fill(&WHITE))?;
    let (top, body) = root.split_vertically(px(44.0, s));
    let (w, h) = top.dim_in_pixel();
    plot(top.draw(&Text::new(
        title.to_string(),
        ((w / 2) as i32, (h / 2) as i32),
        text(20.0, s).pos(Pos::new(HPos::Center, VPos::Center)),
    )))?;
    let cells = body.split_evenly((1, panels.len().max(1)));
    for (panel, cell) in panels.iter().zip(&cells) {
        draw_panel(cell, panel, s)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    s: f64,
) -> Result<()> {
    let xs = || {
        panel
            .curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.0))
    };
    let lo = xs().filter(|x| *x > 0.0).fold(f64::INFINITY, f64::min);
    let hi = xs().fold(0.0, f64::max);
    // Whole decades: plotters labels a log axis at powers of ten (and their multiples
    // within a decade), so a range inside one decade would get almost no labels.
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (
            10f64.powf(lo.log10().floor()),
            10f64.powf((hi * 1.05).log10().ceil()),
        )
    } else {
        (0.1, 1000.0)
    };
    let mut chart = plot(
        ChartBuilder::on(area)
            .caption(&panel.title, text(16.0, s))
            .margin(px(12.0, s))
            .x_label_area_size(px(48.0, s))
            .y_label_area_size(px(58.0, s))
            .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0),
    )?;
    plot(
        chart
            .configure_mesh()
            .x_desc("one-way latency = RTT/2 (us)")
            .y_desc("fraction of round trips")
            .x_label_formatter(&us_label)
            .y_label_formatter(&|v| format!("{v:.1}"))
            .label_style(text(12.0, s))
            .axis_desc_style(text(13.0, s))
            .light_line_style(RGBColor(244, 244, 244).stroke_width(px(1.0, s)))
            .bold_line_style(RGBColor(205, 205, 205).stroke_width(px(1.0, s)))
            .draw(),
    )?;
    for curve in &panel.curves {
        let colour = RGBColor(curve.colour.0, curve.colour.1, curve.colour.2);
        let stroke = colour.stroke_width(px(2.0, s));
        let points: Vec<(f64, f64)> = curve.points.iter().copied().filter(|p| p.0 > 0.0).collect();
        let key = px(20.0, s) as i32;
        plot(chart.draw_series(LineSeries::new(points, stroke)))?
            .label(curve.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + key, y)], stroke));
    }
    plot(
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(text(12.0, s))
            // Room for the key line before the text (plotters' default is 30 px at any
            // scale, which the doubled PNG overdraws).
            .legend_area_size(px(30.0, s))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .margin(px(8.0, s))
            .draw(),
    )?;
    Ok(())
}
