//! Drawing a [`Figure`] with plotters, once as PNG and once as SVG, each written whole
//! or not at all.
//!
//! The drawing code is generic over the plotters backend, so the two files show the
//! same thing. Markers and arrows are drawn in pixel space (their size must not depend
//! on the data's scale); everything else is drawn in data coordinates.

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use image::ImageEncoder;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::figure::{Arrow, Figure, LegendKey, MarkerShape, Panel, Rgb, Scale, Stroke};
use super::font;

/// Turns any plotters error (whose types are generic over the backend) into anyhow.
trait Plot<T> {
    fn plot(self) -> Result<T>;
}

impl<T, E: std::fmt::Display> Plot<T> for std::result::Result<T, E> {
    fn plot(self) -> Result<T> {
        self.map_err(|e| anyhow!("drawing failed: {e}"))
    }
}

fn colour(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn style(stroke: Stroke, s: f64) -> ShapeStyle {
    colour(stroke.colour).stroke_width(px(f64::from(stroke.width), s))
}

fn px(v: f64, s: f64) -> u32 {
    (v * s).round().max(1.0) as u32
}

fn text_style(size: f64, s: f64) -> TextStyle<'static> {
    TextStyle::from((font::FAMILY, size * s).into_font()).color(&BLACK)
}

/// PNG pixels per SVG pixel.
pub const PNG_SCALE: u32 = 2;

/// Writes `DIR/STEM.png` and `DIR/STEM.svg`. Each is drawn in memory and written with
/// [`cohort_runfolder::write_atomic`] (a temporary file in `DIR`, renamed over the
/// figure once whole), so a full disk never leaves a truncated figure behind.
pub fn render(fig: &Figure, dir: &Path) -> Result<Vec<PathBuf>> {
    font::ensure()?;
    let png = dir.join(format!("{}.png", fig.stem));
    let svg = dir.join(format!("{}.svg", fig.stem));
    // Twice the pixels: plotters' bitmap lines are not anti-aliased, and a figure for a
    // paper wants the resolution (fonts and strokes scale with the width).
    let (w, h) = (fig.size.0 * PNG_SCALE, fig.size.1 * PNG_SCALE);
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(fig, &root, Joins::Apart)?;
        root.present().plot()?;
    }
    let mut encoded = Vec::new();
    image::codecs::png::PngEncoder::new(&mut encoded)
        .write_image(&rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| anyhow!("cannot encode {}: {e}", png.display()))?;
    save(&png, &encoded)?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, fig.size).into_drawing_area();
        draw(fig, &root, Joins::Polyline)?;
        root.present().plot()?;
    }
    save(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

/// Writes a report file whole or not at all ([`cohort_runfolder::write_atomic`]).
pub(crate) fn save(path: &Path, bytes: &[u8]) -> Result<()> {
    cohort_runfolder::write_atomic(path, bytes)
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

/// How a polyline of data is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Joins {
    /// One path (SVG: the viewer joins segments with a miter limit).
    Polyline,
    /// Each segment its own path: plotters' bitmap rasterizer joins thick segments
    /// with unlimited miters, so a zig-zag (a chattering error, decimated to its
    /// min/max envelope) would throw spikes far outside the plot.
    Apart,
}

fn draw<DB: DrawingBackend>(
    fig: &Figure,
    root: &DrawingArea<DB, Shift>,
    joins: Joins,
) -> Result<()> {
    root.fill(&WHITE).plot()?;
    let (w, _) = root.dim_in_pixel();
    // Sizes below are for a 1200 px wide figure and scale with the width.
    let s = (f64::from(w) / 1200.0).clamp(0.5, 3.0);
    let body = titled(root, &fig.title, 26.0, s)?;
    let legend = fig.legend();
    let (plots, legend_area) = if legend.is_empty() {
        (body.clone(), None)
    } else {
        let widest = legend
            .iter()
            .map(|(t, _)| {
                body.estimate_text_size(t, &text_style(16.0, s))
                    .map_or(0, |d| d.0)
            })
            .max()
            .unwrap_or(0);
        // Generous: the estimate runs a little short of the drawn width.
        let lw = (f64::from(widest) * 1.08 + 85.0 * s).min(f64::from(w) * 0.34) as u32;
        let (p, l) = body.split_horizontally(w.saturating_sub(lw));
        (p, Some(l))
    };
    let columns = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(columns).max(1);
    let cells = plots.split_evenly((rows, columns));
    // One label-area width for all panels, so that stacked time axes line up.
    let y_area = if fig.panels.iter().any(|p| p.y_categories.is_some()) {
        115.0
    } else {
        90.0
    };
    for (panel, cell) in fig.panels.iter().zip(&cells) {
        draw_panel(root, cell, panel, y_area, s, joins)?;
    }
    if let Some(area) = legend_area {
        draw_legend(&area, &legend, s)?;
    }
    Ok(())
}

/// Writes a title centred in a strip at the top of `area` and returns the rest.
/// (plotters' own `titled` leaves 5 px above the text, and the `ab_glyph` renderer
/// draws top-anchored text a little high, which clips the title of a large figure.)
fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    size: f64,
    s: f64,
) -> Result<DrawingArea<DB, Shift>> {
    let strip = (size * s * 1.7).round() as u32;
    let (top, rest) = area.split_vertically(strip);
    let (w, h) = top.dim_in_pixel();
    let style = text_style(size, s).pos(Pos::new(HPos::Center, VPos::Center));
    top.draw(&Text::new(
        text.to_string(),
        ((w / 2) as i32, (h / 2) as i32),
        style,
    ))
    .plot()?;
    Ok(rest)
}

/// `(lo, hi)` of some values, if any was finite.
type Extent = Option<(f64, f64)>;

/// Finite data bounds of everything drawn in data coordinates.
fn bounds(panel: &Panel) -> (Extent, Extent) {
    let mut xs = Bounds::default();
    let mut ys = Bounds::default();
    for l in &panel.lines {
        for &(x, y) in &l.points {
            xs.add(x);
            ys.add(y);
        }
    }
    for p in &panel.polygons {
        for &(x, y) in &p.points {
            xs.add(x);
            ys.add(y);
        }
    }
    for m in &panel.markers {
        xs.add(m.at.0);
        ys.add(m.at.1);
    }
    for a in &panel.arrows {
        for (x, y) in [a.from, a.to] {
            xs.add(x);
            ys.add(y);
        }
    }
    for r in &panel.rects {
        for (x, y) in [r.from, r.to] {
            xs.add(x);
            ys.add(y);
        }
    }
    for h in &panel.hlines {
        ys.add(h.value);
    }
    for v in &panel.vlines {
        xs.add(v.value);
    }
    (xs.get(), ys.get())
}

#[derive(Default)]
struct Bounds(Extent);

impl Bounds {
    fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.0 = Some(match self.0 {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }

    fn get(&self) -> Extent {
        self.0
    }
}

/// The largest magnitude a linear axis shows.
const LIMIT: f64 = 1e100;

/// Pads a linear range by 5 % and gives an empty one some width.
fn pad(range: Extent) -> (f64, f64) {
    let (lo, hi) = range.unwrap_or((0.0, 1.0));
    // A diverged run reaches 1e308, where `hi - lo` overflows and plotters would
    // look for ticks forever: such an axis stops at 1e100 and the data is clamped.
    let (lo, hi) = (lo.clamp(-LIMIT, LIMIT), hi.clamp(-LIMIT, LIMIT));
    let span = hi - lo;
    if span <= f64::EPSILON * lo.abs().max(hi.abs()).max(1.0) {
        let d = (lo.abs() * 0.1).max(1e-3);
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// The decades that hold the positive data (an exact zero is not positive: it is drawn
/// on the floor of the axis).
fn log_range(panel: &Panel) -> (f64, f64) {
    let mut b = Bounds::default();
    for l in &panel.lines {
        for &(_, y) in &l.points {
            if y > 0.0 {
                b.add(y);
            }
        }
    }
    for h in &panel.hlines {
        if h.value > 0.0 {
            b.add(h.value);
        }
    }
    let Some((lo, hi)) = b.get() else {
        return (1e-6, 1.0);
    };
    let hi = 10f64.powf(hi.log10().ceil()).min(1e300);
    // Below 1e-15 an error is rounding noise; a floor keeps a denormal from
    // stretching the axis over hundreds of empty decades.
    let lo = 10f64.powf(lo.log10().floor()).max(1e-15);
    if hi / lo < 10.0 {
        (hi / 100.0, hi)
    } else {
        (lo, hi)
    }
}

/// Tick labels: short and exact enough for a paper.
pub fn tick(v: f64) -> String {
    if v == 0.0 || v.abs() < 1e-300 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        return format!("{mantissa}e{exp}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn draw_panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cell: &DrawingArea<DB, Shift>,
    panel: &Panel,
    y_area: f64,
    s: f64,
    joins: Joins,
) -> Result<()> {
    let area = if panel.title.is_empty() {
        cell.clone()
    } else {
        titled(cell, &panel.title, 19.0, s)?
    };
    let margin = 14.0 * s;
    let (x_area, y_area) = if panel.bare {
        (0.0, 0.0)
    } else {
        (60.0 * s, y_area * s)
    };
    let (aw, ah) = area.dim_in_pixel();
    let plot_w = (f64::from(aw) - 2.0 * margin - y_area).max(10.0);
    let plot_h = (f64::from(ah) - 2.0 * margin - x_area).max(10.0);

    let (xb, yb) = bounds(panel);
    let mut xr = panel.x_range.unwrap_or_else(|| pad(xb));
    let mut yr = match panel.y_scale {
        Scale::Linear => panel.y_range.unwrap_or_else(|| pad(yb)),
        Scale::Log => panel.y_range.unwrap_or_else(|| log_range(panel)),
    };
    if panel.equal_aspect && panel.y_scale == Scale::Linear {
        // Widen the shorter side so that a metre is as long along x as along y.
        let (dx, dy) = (xr.1 - xr.0, yr.1 - yr.0);
        let want = plot_w / plot_h;
        if dx / dy < want {
            let extra = (dy * want - dx) / 2.0;
            xr = (xr.0 - extra, xr.1 + extra);
        } else {
            let extra = (dx / want - dy) / 2.0;
            yr = (yr.0 - extra, yr.1 + extra);
        }
    }

    let mut builder = ChartBuilder::on(&area);
    builder
        .margin(margin as u32)
        .x_label_area_size(x_area as u32)
        .y_label_area_size(y_area as u32);
    match panel.y_scale {
        Scale::Linear => {
            let chart = builder.build_cartesian_2d(xr.0..xr.1, yr.0..yr.1).plot()?;
            fill(root, chart, panel, xr, yr, s, joins)
        }
        Scale::Log => {
            let chart = builder
                .build_cartesian_2d(xr.0..xr.1, (yr.0..yr.1).log_scale())
                .plot()?;
            fill(root, chart, panel, xr, yr, s, joins)
        }
    }
}

fn fill<DB, Y>(
    root: &DrawingArea<DB, Shift>,
    mut chart: ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    panel: &Panel,
    xr: (f64, f64),
    yr: (f64, f64),
    s: f64,
    joins: Joins,
) -> Result<()>
where
    DB: DrawingBackend,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    // Points beyond the axes are clamped onto them: plotters does not clip, and a log
    // axis has an exact zero below its floor.
    let (ylo, yhi) = (yr.0.min(yr.1), yr.0.max(yr.1));
    let clamp = |y: f64| y.clamp(ylo, yhi);
    let clamp_x = |x: f64| x.clamp(xr.0.min(xr.1), xr.0.max(xr.1));
    // A tick at "zero" of a linear axis comes out as 1e-17: call it 0.
    let x_zero = (xr.1 - xr.0).abs() * 1e-9;
    let y_zero = if panel.y_scale == Scale::Linear {
        (yr.1 - yr.0).abs() * 1e-9
    } else {
        0.0
    };
    let x_formatter = |v: &f64| tick(if v.abs() < x_zero { 0.0 } else { *v });
    let y_formatter = |v: &f64| tick(if v.abs() < y_zero { 0.0 } else { *v });
    if !panel.bare {
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .axis_desc_style(text_style(18.0, s))
            .label_style(text_style(15.0, s))
            .x_label_formatter(&x_formatter)
            .y_label_formatter(&y_formatter)
            .bold_line_style(RGBColor(220, 220, 220).stroke_width(px(1.0, s)))
            .light_line_style(TRANSPARENT)
            .axis_style(BLACK.stroke_width(px(1.0, s)))
            .x_labels(8)
            .y_labels(if panel.y_categories.is_some() { 0 } else { 8 });
        if panel.y_categories.is_some() {
            mesh.disable_y_mesh();
        }
        mesh.draw().plot()?;
    }

    for span in &panel.spans {
        let c = colour(span.colour).mix(span.opacity.clamp(0.0, 1.0));
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(span.from.max(xr.0), yr.0), (span.to.min(xr.1), yr.1)],
                c.filled(),
            )))
            .plot()?;
    }
    for r in &panel.rects {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(r.from.0, clamp(r.from.1)), (r.to.0, clamp(r.to.1))],
                colour(r.colour).filled(),
            )))
            .plot()?;
    }
    for l in &panel.lines {
        let pts: Vec<(f64, f64)> = l
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (clamp_x(x), clamp(y)))
            .collect();
        draw_line(&mut chart, pts, l.stroke, s, joins)?;
    }
    for p in &panel.polygons {
        let mut pts: Vec<(f64, f64)> = p
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (clamp_x(x), clamp(y)))
            .collect();
        if let Some(&first) = pts.first() {
            pts.push(first);
        }
        draw_line(&mut chart, pts, p.stroke, s, joins)?;
    }

    // Reference lines over the data: a tolerance or a true value must stay visible
    // where the curves converge onto it.
    for h in &panel.hlines {
        let pts = vec![(xr.0, clamp(h.value)), (xr.1, clamp(h.value))];
        draw_line(&mut chart, pts, h.stroke, s, Joins::Polyline)?;
    }
    for v in &panel.vlines {
        let pts = vec![(v.value, yr.0), (v.value, yr.1)];
        draw_line(&mut chart, pts, v.stroke, s, Joins::Polyline)?;
    }
    // Pixel-space elements, on the root area in absolute backend coordinates.
    for a in &panel.arrows {
        let from = chart.backend_coord(&(a.from.0, clamp(a.from.1)));
        let to = chart.backend_coord(&(a.to.0, clamp(a.to.1)));
        draw_arrow(root, a, from, to, s)?;
    }
    for m in &panel.markers {
        let inside =
            (xr.0.min(xr.1)..=xr.0.max(xr.1)).contains(&m.at.0) && (ylo..=yhi).contains(&m.at.1);
        if !inside {
            continue;
        }
        let at = chart.backend_coord(&(m.at.0, m.at.1));
        draw_marker(root, m.shape, at, m.size * s, colour(m.colour), m.filled, s)?;
        if let Some(text) = &m.inner_text {
            let style = text_style(15.0, s)
                .color(if m.filled { &WHITE } else { &BLACK })
                .pos(Pos::new(HPos::Center, VPos::Center));
            root.draw(&Text::new(text.clone(), at, style)).plot()?;
        }
        if let Some(text) = &m.side_text {
            let d = (m.size * s + 4.0 * s) as i32;
            let style = text_style(15.0, s).pos(Pos::new(HPos::Left, VPos::Bottom));
            root.draw(&Text::new(text.clone(), (at.0 + d, at.1 - d / 2), style))
                .plot()?;
        }
    }
    if let Some(categories) = &panel.y_categories {
        for (value, text) in categories {
            let (x, y) = chart.backend_coord(&(xr.0, *value));
            let style = text_style(15.0, s).pos(Pos::new(HPos::Right, VPos::Center));
            root.draw(&Text::new(text.clone(), (x - (8.0 * s) as i32, y), style))
                .plot()?;
        }
    }
    Ok(())
}

fn draw_line<DB, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    points: Vec<(f64, f64)>,
    stroke: Stroke,
    s: f64,
    joins: Joins,
) -> Result<()>
where
    DB: DrawingBackend,
    Y: Ranged<ValueType = f64>,
{
    if points.len() < 2 {
        return Ok(());
    }
    let st = style(stroke, s);
    if stroke.dashed {
        let dash = (9.0 * s) as i32;
        let gap = (6.0 * s) as i32;
        chart
            .draw_series(DashedLineSeries::new(points, dash, gap, st))
            .plot()?;
    } else if joins == Joins::Apart && st.stroke_width > 1 {
        chart
            .draw_series(
                points
                    .windows(2)
                    .map(|w| PathElement::new(vec![w[0], w[1]], st)),
            )
            .plot()?;
    } else {
        chart.draw_series(LineSeries::new(points, st)).plot()?;
    }
    Ok(())
}

fn draw_arrow<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    a: &Arrow,
    from: (i32, i32),
    to: (i32, i32),
    s: f64,
) -> Result<()> {
    let (x0, y0) = (f64::from(from.0), f64::from(from.1));
    let (x1, y1) = (f64::from(to.0), f64::from(to.1));
    let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    let short = a.shorten_px * s;
    if len <= 2.0 * short + 1.0 {
        return Ok(());
    }
    let (dx, dy) = ((x1 - x0) / len, (y1 - y0) / len);
    // The normal to the left of the direction on screen; i->j and j->i get opposite
    // normals, so a shift separates the two arrows of a mutual link.
    let (nx, ny) = (dy, -dx);
    let shift = a.shift_px * s;
    let start = (x0 + dx * short + nx * shift, y0 + dy * short + ny * shift);
    let tip = (x1 - dx * short + nx * shift, y1 - dy * short + ny * shift);
    let head = 14.0 * s;
    let half = 5.5 * s;
    let base = (tip.0 - dx * head, tip.1 - dy * head);
    let p = |(x, y): (f64, f64)| (x.round() as i32, y.round() as i32);
    let st = style(a.stroke, s);
    root.draw(&PathElement::new(vec![p(start), p(base)], st))
        .plot()?;
    let triangle = vec![
        p(tip),
        p((base.0 + nx * half, base.1 + ny * half)),
        p((base.0 - nx * half, base.1 - ny * half)),
    ];
    root.draw(&plotters::element::Polygon::new(
        triangle,
        colour(a.stroke.colour).filled(),
    ))
    .plot()?;
    if let Some(text) = &a.text {
        let mid = (
            (start.0 + tip.0) / 2.0 + nx * 12.0 * s,
            (start.1 + tip.1) / 2.0 + ny * 12.0 * s,
        );
        let style = text_style(14.0, s).pos(Pos::new(HPos::Center, VPos::Center));
        root.draw(&Text::new(text.clone(), p(mid), style)).plot()?;
    }
    Ok(())
}

fn draw_marker<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    shape: MarkerShape,
    at: (i32, i32),
    r: f64,
    c: RGBColor,
    filled: bool,
    s: f64,
) -> Result<()> {
    let st = if filled {
        c.filled()
    } else {
        c.stroke_width(px(2.0, s))
    };
    let (cx, cy) = (f64::from(at.0), f64::from(at.1));
    let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
    let outline = |points: Vec<(i32, i32)>| -> Result<()> {
        if filled {
            root.draw(&plotters::element::Polygon::new(points.clone(), st))
                .plot()?;
            // A thin dark rim keeps light fills visible on white.
            let mut closed = points;
            closed.push(closed[0]);
            root.draw(&PathElement::new(closed, BLACK.stroke_width(1)))
                .plot()
        } else {
            let mut closed = points;
            closed.push(closed[0]);
            root.draw(&PathElement::new(closed, st)).plot()
        }
    };
    match shape {
        MarkerShape::Circle => {
            root.draw(&Circle::new(at, r.round() as i32, st)).plot()?;
            if filled {
                root.draw(&Circle::new(at, r.round() as i32, BLACK.stroke_width(1)))
                    .plot()?;
            }
            Ok(())
        }
        MarkerShape::Square => outline(vec![
            p(cx - r, cy - r),
            p(cx + r, cy - r),
            p(cx + r, cy + r),
            p(cx - r, cy + r),
        ]),
        MarkerShape::Star => {
            let pts = (0..10)
                .map(|k| {
                    let a = std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 5.0;
                    let rr = if k % 2 == 0 { r * 1.3 } else { r * 0.55 };
                    p(cx + rr * a.cos(), cy - rr * a.sin())
                })
                .collect();
            outline(pts)
        }
        MarkerShape::Heading(theta) => {
            // Screen y points down, hence the minus on sin.
            let (ux, uy) = (theta.cos(), -theta.sin());
            let (nx, ny) = (-uy, ux);
            let tip = p(cx + 1.6 * r * ux, cy + 1.6 * r * uy);
            let l = p(cx - r * ux + 0.8 * r * nx, cy - r * uy + 0.8 * r * ny);
            let rr = p(cx - r * ux - 0.8 * r * nx, cy - r * uy - 0.8 * r * ny);
            outline(vec![tip, l, rr])
        }
    }
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, LegendKey)],
    s: f64,
) -> Result<()> {
    let (_, h) = area.dim_in_pixel();
    let (ox, oy) = area.get_base_pixel();
    let row = (26.0 * s).min(f64::from(h) / entries.len().max(1) as f64);
    let top = f64::from(oy) + 40.0 * s;
    let key_w = 40.0 * s;
    let x0 = f64::from(ox) + 8.0 * s;
    // A `Shift` area draws in its own coordinates: remove its offset.
    let rel = |x: f64, y: f64| {
        (
            (x - f64::from(ox)).round() as i32,
            (y - f64::from(oy)).round() as i32,
        )
    };
    for (k, (text, key)) in entries.iter().enumerate() {
        let y = top + row * k as f64;
        match key {
            LegendKey::Stroke(st) => {
                let shape = style(*st, s);
                if st.dashed {
                    let seg = key_w / 3.0;
                    for d in 0..2 {
                        let a = x0 + seg * 1.25 * f64::from(d);
                        area.draw(&PathElement::new(vec![rel(a, y), rel(a + seg, y)], shape))
                            .plot()?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        vec![rel(x0, y), rel(x0 + key_w, y)],
                        shape,
                    ))
                    .plot()?;
                }
            }
            LegendKey::Patch(c, opacity) => {
                let rect = Rectangle::new(
                    [rel(x0, y - 8.0 * s), rel(x0 + key_w, y + 8.0 * s)],
                    colour(*c).mix(opacity.clamp(0.15, 1.0)).filled(),
                );
                area.draw(&rect).plot()?;
            }
            LegendKey::Marker(shape, c, filled) => {
                let at = rel(x0 + key_w / 2.0, y);
                draw_marker(area, *shape, at, 7.0 * s, colour(*c), *filled, s)?;
            }
        }
        let style = text_style(16.0, s).pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(
            text.clone(),
            rel(x0 + key_w + 10.0 * s, y),
            style,
        ))
        .plot()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(0.5), "0.5");
        assert_eq!(tick(-2.0), "-2");
        assert_eq!(tick(0.001), "0.001");
        assert_eq!(tick(1e-4), "1e-4");
        assert_eq!(tick(2.5e-7), "2.5e-7");
        assert_eq!(tick(0.123456), "0.1235");
        assert_eq!(tick(-0.00001), "-1e-5");
        assert_eq!(tick(1e6), "1e6");
    }
}
