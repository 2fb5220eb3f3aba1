//! The figures of a campaign, built as `cohort_report::figure::Figure`s and drawn by
//! the report's renderer (PNG + SVG), and the campaign's `index.html`.
//!
//! For each swept key: the convergence time and the final error against the value
//! (median line, interquartile bar, every run as a faint dot), and the fraction of seeds
//! that met the bound with its 95 % Wilson interval. With other swept keys, one series
//! per combination of their values (up to [`MAX_SERIES`], else pooled). For a scenario
//! with faults: the final error against the fraction of time connected, every run a dot.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cohort_report::escape;
use cohort_report::figure::{
    Figure, Marker, MarkerShape, Panel, RED, Scale, Stroke, lighten, vehicle_colour,
};

use crate::campaign::{FIGURES, INDEX, Plan, SWEEP_CSV, SWEEP_JSON, TIMING_CSV};
use crate::error::{Result, SweepError};
use crate::grid::{Grid, number};
use crate::rows::{PointStats, Row};
use crate::stats::{Spread, Z95, wilson};

/// At most this many series per figure; more combinations of the other keys are pooled.
pub const MAX_SERIES: usize = 6;

const SIZE: (u32, u32) = (1000, 560);

/// One series of a figure against one key: the rows of each of the key's values.
struct Series {
    label: Option<String>,
    /// Per value of the key: its x and the rows.
    cells: Vec<(f64, Vec<Row>)>,
}

/// The x of every value of axis `i`: the number, or the value's position.
fn xs(grid: &Grid, i: usize) -> Vec<f64> {
    let axis = &grid.axes[i];
    if axis.numeric() {
        axis.values
            .iter()
            .map(|v| number(v).unwrap_or(f64::NAN))
            .collect()
    } else {
        (0..axis.values.len()).map(|j| j as f64).collect()
    }
}

fn x_label(grid: &Grid, i: usize) -> String {
    let axis = &grid.axes[i];
    if axis.numeric() {
        axis.key.to_string()
    } else {
        let names: Vec<String> = (0..axis.values.len())
            .map(|j| format!("{j} = {}", axis.text(j)))
            .collect();
        let mut text = format!("{} ({})", axis.key, names.join(", "));
        if text.len() > 110 {
            text.truncate(107);
            text.push_str("...");
        }
        text
    }
}

/// The rows split by the value of axis `i`, one series per combination of the other
/// swept axes.
fn series(grid: &Grid, i: usize, rows: &[Row]) -> Vec<Series> {
    let others: Vec<usize> = grid.swept().into_iter().filter(|&k| k != i).collect();
    let combos: usize = others.iter().map(|&k| grid.axes[k].values.len()).product();
    let x = xs(grid, i);
    let choices: Vec<Vec<usize>> = rows.iter().map(|r| grid.choice(r.point)).collect();
    let cells_for = |keep: &dyn Fn(&[usize]) -> bool| -> Vec<(f64, Vec<Row>)> {
        (0..grid.axes[i].values.len())
            .map(|j| {
                let of = rows
                    .iter()
                    .zip(&choices)
                    .filter(|(_, c)| c[i] == j && keep(c))
                    .map(|(r, _)| r.clone())
                    .collect();
                (x[j], of)
            })
            .collect()
    };
    if others.is_empty() || combos > MAX_SERIES {
        return vec![Series {
            label: (!others.is_empty()).then(|| "all other values pooled".to_string()),
            cells: cells_for(&|_| true),
        }];
    }
    (0..combos)
        .map(|combo| {
            // The value index of each other axis in this combination (first slowest).
            let mut rest = combo;
            let mut want = vec![0; others.len()];
            for (slot, &k) in want.iter_mut().zip(&others).rev() {
                *slot = rest % grid.axes[k].values.len();
                rest /= grid.axes[k].values.len();
            }
            let label = others
                .iter()
                .zip(&want)
                .map(|(&k, &v)| format!("{}={}", grid.axes[k].key, grid.axes[k].text(v)))
                .collect::<Vec<_>>()
                .join(", ");
            let keep = |c: &[usize]| others.iter().zip(&want).all(|(&k, &v)| c[k] == v);
            Series {
                label: Some(label),
                cells: cells_for(&keep),
            }
        })
        .collect()
}

fn dot(
    at: (f64, f64),
    colour: (u8, u8, u8),
    size: f64,
    filled: bool,
    label: Option<String>,
) -> Marker {
    Marker {
        at,
        shape: MarkerShape::Circle,
        size,
        colour,
        filled,
        label,
        inner_text: None,
        side_text: None,
    }
}

/// A figure of `metric` against axis `i`: the median over seeds, the interquartile bar,
/// every run as a faint dot.
fn spread_figure(
    grid: &Grid,
    i: usize,
    rows: &[Row],
    metric: &dyn Fn(&Row) -> Option<f64>,
    what: (&str, &str, &str),
    log: bool,
    tolerance: Option<f64>,
) -> Option<Figure> {
    let (stem, title, y_label) = what;
    let key = grid.axes[i].key.to_string();
    let mut panel = Panel::new("", x_label(grid, i), y_label);
    let mut drawn = 0;
    let mut positive: Vec<f64> = Vec::new();
    let all = series(grid, i, rows);
    for (n, s) in all.iter().enumerate() {
        let colour = vehicle_colour(n + 1);
        let mut medians = Vec::new();
        for (x, cell) in &s.cells {
            let values: Vec<f64> = cell
                .iter()
                .filter_map(metric)
                .filter(|v| v.is_finite())
                .collect();
            for &v in &values {
                panel
                    .markers
                    .push(dot((*x, v), lighten(colour, 0.55), 3.0, false, None));
                positive.extend((v > 0.0).then_some(v));
            }
            if let Some(sp) = Spread::of(&values) {
                medians.push((*x, sp.median));
                panel.line(
                    None,
                    vec![(*x, sp.q1), (*x, sp.q3)],
                    Stroke::solid(colour, 5),
                );
                drawn += values.len();
            }
        }
        let label = match &s.label {
            Some(l) => format!("median ({l})"),
            None => "median over seeds".to_string(),
        };
        for &m in &medians {
            panel.markers.push(dot(m, colour, 6.0, true, None));
        }
        panel.line(Some(label), medians, Stroke::solid(colour, 3));
    }
    if drawn == 0 {
        return None;
    }
    // Legend entries for the bar and the dots (drawn with no label above).
    panel.markers.push(dot(
        (f64::NAN, f64::NAN),
        lighten(vehicle_colour(1), 0.55),
        3.0,
        false,
        Some("one run".into()),
    ));
    if let Some(t) = tolerance {
        panel.hlines.push(cohort_report::figure::RefLine {
            value: t,
            label: Some(format!("tolerance {t} m")),
            stroke: Stroke::dashed(RED, 2),
        });
        positive.push(t);
    }
    if log {
        panel.y_scale = Scale::Log;
        panel.y_range = log_range(&positive);
    }
    let n_runs = rows.len();
    let caption = format!(
        "{title} against {key}: the line joins the medians over the seeds, the thick bar \
         spans the interquartile range, each faint circle is one run ({drawn} of {n_runs} \
         runs drawn; a run without a value, e.g. one that never converged, is left out)."
    );
    Some(Figure {
        stem: stem.to_string(),
        title: format!("{title} against {key}"),
        caption,
        size: SIZE,
        columns: 1,
        panels: vec![panel],
    })
}

/// Decades holding `values` (positive), for a log axis over markers (the renderer's own
/// range looks at lines only).
fn log_range(values: &[f64]) -> Option<(f64, f64)> {
    let lo = values
        .iter()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let hi = values
        .iter()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold(0.0, f64::max);
    if !lo.is_finite() || hi <= 0.0 {
        return None;
    }
    // A little room past the data: a value on a decade is not drawn on the axis.
    let lo = 10f64.powf((lo.log10() - 0.05).floor()).max(1e-15);
    let hi = 10f64.powf((hi.log10() + 0.05).ceil()).min(1e300);
    Some(if hi / lo < 10.0 {
        (lo, lo * 10.0)
    } else {
        (lo, hi)
    })
}

/// The fraction of seeds meeting the bound against axis `i`, with the Wilson interval.
fn bound_figure(grid: &Grid, i: usize, rows: &[Row], stem: &str) -> Figure {
    let key = grid.axes[i].key.to_string();
    let mut panel = Panel::new("", x_label(grid, i), "fraction of seeds meeting the bound");
    panel.y_range = Some((-0.03, 1.03));
    let x = xs(grid, i);
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let span = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - finite.iter().copied().fold(f64::INFINITY, f64::min);
    let cap = if span > 0.0 { span * 0.012 } else { 0.02 };
    for (n, s) in series(grid, i, rows).iter().enumerate() {
        let colour = vehicle_colour(n + 1);
        let mut points = Vec::new();
        for (x, cell) in &s.cells {
            if cell.is_empty() {
                continue;
            }
            let met = cell.iter().filter(|r| r.bound_met).count();
            let (lo, hi) = wilson(met, cell.len(), Z95);
            let p = met as f64 / cell.len() as f64;
            points.push((*x, p));
            panel.line(None, vec![(*x, lo), (*x, hi)], Stroke::solid(colour, 2));
            panel.line(
                None,
                vec![(x - cap, lo), (x + cap, lo)],
                Stroke::solid(colour, 2),
            );
            panel.line(
                None,
                vec![(x - cap, hi), (x + cap, hi)],
                Stroke::solid(colour, 2),
            );
            panel.markers.push(dot((*x, p), colour, 6.0, true, None));
        }
        let label = match &s.label {
            Some(l) => format!("met / runs ({l})"),
            None => "met / runs, 95% Wilson interval".to_string(),
        };
        panel.line(Some(label), points, Stroke::solid(colour, 3));
    }
    Figure {
        stem: stem.to_string(),
        title: format!("Bound met against {key}"),
        caption: format!(
            "The fraction of runs (seeds) at each value of {key} that met the scenario's \
             bound, with its 95% Wilson score interval (the bars): an honest interval even \
             at 0 or 1 with few seeds."
        ),
        size: SIZE,
        columns: 1,
        panels: vec![panel],
    }
}

/// The final error against the fraction of time connected, every run a dot coloured by
/// the first swept key's value.
fn connected_figure(grid: &Grid, rows: &[Row], tolerance: f64) -> Option<Figure> {
    let first = grid.swept().first().copied();
    let mut panel = Panel::new(
        "",
        "fraction of time the graph had a spanning tree from the leader",
        "final max position error [m]",
    );
    let mut ys = vec![tolerance];
    let mut labelled = Vec::new();
    for r in rows {
        let (Some(fc), e) = (r.fraction_connected, r.final_max_position_error) else {
            continue;
        };
        if !e.is_finite() {
            continue;
        }
        let (slot, label) = match first {
            Some(i) => {
                let c = grid.choice(r.point)[i];
                (c, format!("{}={}", grid.axes[i].key, grid.axes[i].text(c)))
            }
            None => (0, "one run".to_string()),
        };
        let label = (!labelled.contains(&slot)).then(|| {
            labelled.push(slot);
            label
        });
        panel
            .markers
            .push(dot((fc, e), vehicle_colour(slot + 1), 4.0, true, label));
        ys.push(e);
    }
    if ys.len() < 2 {
        return None;
    }
    panel.hlines.push(cohort_report::figure::RefLine {
        value: tolerance,
        label: Some(format!("tolerance {tolerance} m")),
        stroke: Stroke::dashed(RED, 2),
    });
    panel.y_scale = Scale::Log;
    panel.y_range = log_range(&ys);
    let fcs: Vec<f64> = rows.iter().filter_map(|r| r.fraction_connected).collect();
    if let Some(s) = Spread::of(&fcs) {
        let pad = ((s.max - s.min) * 0.05).max(0.005);
        panel.x_range = Some((s.min - pad, (s.max + pad).min(1.0 + pad)));
    }
    Some(Figure {
        stem: "error-vs-connected".to_string(),
        title: "Final error against the time connected".to_string(),
        caption: "Each run's final max position error against the fraction of its ticks at \
                  which the graph in force (after faults) had a spanning tree rooted at the \
                  leader (summary.json's fraction_connected)."
            .to_string(),
        size: SIZE,
        columns: 1,
        panels: vec![panel],
    })
}

/// Every figure of a campaign, and notes on those not drawn.
pub fn build(plan: &Plan, rows: &[Row]) -> (Vec<Figure>, Vec<String>) {
    let grid = &plan.grid;
    let tolerance = plan.point_model(0).r.tolerance;
    let mut figures = Vec::new();
    let mut notes = Vec::new();
    if rows.is_empty() {
        notes.push("no run has finished yet".into());
        return (figures, notes);
    }
    for i in grid.swept() {
        let safe = grid.axes[i].key.file_safe();
        let conv = spread_figure(
            grid,
            i,
            rows,
            &|r| r.convergence_time_s,
            (
                &format!("{safe}-convergence"),
                "Convergence time",
                "convergence time [s]",
            ),
            false,
            None,
        );
        match conv {
            Some(f) => figures.push(f),
            None => notes.push(format!(
                "convergence time against {}: no run converged",
                grid.axes[i].key
            )),
        }
        if let Some(f) = spread_figure(
            grid,
            i,
            rows,
            &|r| Some(r.final_max_position_error),
            (
                &format!("{safe}-final-error"),
                "Final error",
                "final max position error [m]",
            ),
            true,
            Some(tolerance),
        ) {
            figures.push(f);
        }
        figures.push(bound_figure(grid, i, rows, &format!("{safe}-bound-met")));
    }
    if grid.swept().is_empty() {
        notes.push("no key is swept over more than one value: no figure against a value".into());
    }
    // A fault sweep: the scenario has a fault plan, or the grid gives it one.
    let faults = plan.base.has_table("faults")
        || grid
            .axes
            .iter()
            .any(|a| a.key.as_str().starts_with("faults."));
    if faults && let Some(f) = connected_figure(grid, rows, tolerance) {
        figures.push(f);
    }
    (figures, notes)
}

/// Draws the figures into `DIR/figures/` and writes `DIR/index.html`.
pub fn write(
    plan: &Plan,
    rows: &[Row],
    points: &[PointStats],
    dir: &Path,
) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let (figures, notes) = build(plan, rows);
    let out = dir.join(FIGURES);
    std::fs::create_dir_all(&out).map_err(|e| SweepError::io(&out, e))?;
    let mut files = Vec::new();
    for f in &figures {
        files.extend(
            cohort_report::draw_figure(f, &out)
                .map_err(|e| SweepError::Campaign(format!("figure {}: {e:#}", f.stem)))?,
        );
    }
    let page = cohort_report::figure_page(
        &format!("cohort sweep: {}", plan.point_model(0).r.name),
        &body(plan, rows, points, &notes),
        &figures,
        "figures/",
    );
    let index = dir.join(INDEX);
    cohort_runfolder::write_atomic(&index, page.as_bytes())
        .map_err(|e| SweepError::io(&index, e))?;
    files.push(index);
    Ok((files, notes))
}

fn fmt_spread(s: &Option<Spread>) -> String {
    match s {
        Some(s) => format!("{} [{} .. {}]", short(s.median), short(s.q1), short(s.q3)),
        None => "-".into(),
    }
}

/// Four significant digits.
pub fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.3e}")
    }
}

fn body(plan: &Plan, rows: &[Row], points: &[PointStats], notes: &[String]) -> String {
    let c = &plan.campaign;
    let m = plan.point_model(0);
    let mut out = String::new();
    let _ = writeln!(out, "<h1>Campaign: {}</h1>", escape(&m.r.name));
    let _ = writeln!(out, "<p class=\"sub\">{}</p>", escape(&m.r.description));
    out.push_str("<table>\n");
    let mut row = |k: &str, v: String| {
        let _ = writeln!(
            out,
            "<tr><th>{}</th><td class=\"num\">{}</td></tr>",
            escape(k),
            escape(&v)
        );
    };
    row("scenario", format!("{} ({})", c.scenario, c.origin));
    for a in &plan.grid.axes {
        let values: Vec<String> = (0..a.values.len()).map(|j| a.text(j)).collect();
        row(&format!("--set {}", a.key), values.join(", "));
    }
    row(
        "seeds",
        match &c.seeds_text {
            Some(t) => format!("{t} ({} seeds)", c.seeds.len()),
            None => format!("{} (the scenario's)", c.seeds.first().copied().unwrap_or(0)),
        },
    );
    row("engine", c.engine.name().to_string());
    if let Some(s) = c.shard {
        row("shard", s.to_string());
    }
    let total = plan.runs().len();
    row("runs", format!("{} of {total} done", rows.len()));
    row(
        "tolerance",
        format!("{} m (settle time {:?} s)", m.r.tolerance, m.r.settle_time),
    );
    out.push_str("</table>\n");
    let _ = writeln!(
        out,
        "<p>Files: <a href=\"{SWEEP_CSV}\">{SWEEP_CSV}</a> (one row per run), \
         <a href=\"{TIMING_CSV}\">{TIMING_CSV}</a> (wall times), \
         <a href=\"{SWEEP_JSON}\">{SWEEP_JSON}</a> (rows, statistics, the campaign). \
         Each run's folder is <code>runs/&lt;run&gt;/</code>; \
         <code>cohort run runs/&lt;run&gt;/scenario.toml --engine in-process</code> repeats it alone.</p>"
    );
    out.push_str("<h2>Per grid point, over the seeds</h2>\n<table>\n<tr>");
    for a in &plan.grid.axes {
        let _ = write!(out, "<th>{}</th>", escape(a.key.as_str()));
    }
    out.push_str(
        "<th>runs</th><th>bound met</th><th>95% Wilson</th><th>convergence time [s] median [q1 .. q3]</th>\
         <th>final error [m] median [q1 .. q3]</th><th>fraction connected median</th><th>diverged</th><th>failed</th></tr>\n",
    );
    for p in points {
        out.push_str("<tr>");
        for v in &p.values {
            let _ = write!(out, "<td class=\"num\">{}</td>", escape(v));
        }
        let _ = writeln!(
            out,
            "<td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{:.3} .. {:.3}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            p.runs,
            p.bound_met,
            p.wilson95.0,
            p.wilson95.1,
            escape(&fmt_spread(&p.convergence_time_s)),
            escape(&fmt_spread(&p.final_max_position_error)),
            p.fraction_connected.map_or("-".into(), |s| short(s.median)),
            p.diverged,
            p.failed,
        );
    }
    out.push_str("</table>\n");
    if !notes.is_empty() {
        out.push_str("<h2>Not drawn</h2>\n<ul>\n");
        for n in notes {
            let _ = writeln!(out, "<li>{}</li>", escape(n));
        }
        out.push_str("</ul>\n");
    }
    out
}
