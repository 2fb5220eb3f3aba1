//! The figures of a run (and of a comparison of two runs), built as [`Figure`] data.
//!
//! Each builder takes the exact series from `series` and decimates only what it hands
//! to the drawing, so the extraction stays testable and exact while drawing stays fast.

mod compare;
mod graph;
mod plane;
mod scalar;

use std::collections::BTreeMap;

use super::figure::{BLACK, Figure, GREY, Panel, RED, RefLine, Stroke, vehicle_colour};
use super::run::{ModelKind, Run};
use super::series::{self, Series};

pub use compare::compare;
use graph::{graph_figure, topology};
use plane::{
    centroid, has_parameter_estimates, heading, heading_error, internal_states, parameters, plane,
    position_error, torques, velocities,
};
use scalar::{scalar_errors, scalar_inputs, scalar_states};

/// At most this many points per drawn series (the extraction itself is exact).
pub const MAX_POINTS: usize = 2000;

const TIME: &str = "time t [s]";
const GREEN: (u8, u8, u8) = (20, 140, 60);

/// What a run's report draws, and the reasons for what it does not.
pub struct Built {
    pub figures: Vec<Figure>,
    pub skipped: Vec<String>,
}

/// All figures of one run.
pub fn build(run: &Run) -> Built {
    let mut figures = Vec::new();
    let mut skipped = Vec::new();
    let mut add = |fig: Result<Figure, String>| match fig {
        Ok(f) => figures.push(f),
        Err(why) => skipped.push(why),
    };
    let model = run.trajectory.model;
    add(graph_figure(run));
    if model.is_scalar() {
        add(scalar_states(run));
        add(scalar_errors(run));
        add(position_error(run));
        add(scalar_inputs(run));
    } else {
        add(plane(run));
        add(centroid(run));
        add(heading(run));
        add(position_error(run));
        add(heading_error(run));
        add(velocities(run));
        if model == ModelKind::DynamicUnicycle {
            add(torques(run));
        }
        if has_parameter_estimates(run) {
            add(parameters(run));
        }
    }
    add(internal_states(run));
    add(topology(run));
    if let Some(l) = &run.latency {
        add(super::latency::figure(l, title(run, "Realtime latency")));
    }
    let thesis = thesis_numbers(run);
    for f in &mut figures {
        if let Some(n) = thesis.get(f.stem.as_str()) {
            f.caption.push_str(&format!(" Cf. thesis {n}."));
        }
    }
    Built { figures, skipped }
}

fn title(run: &Run, what: &str) -> String {
    format!("{what} — {}, law: {}", run.scenario_name(), run.law_name())
}

fn d(points: &[(f64, f64)]) -> Series {
    series::decimate(points, MAX_POINTS)
}

fn time_panel(run: &Run, title: &str, y_label: &str) -> Panel {
    let mut p = Panel::new(title, TIME, y_label);
    let (t0, _) = run.trajectory.time_span();
    p.x_range = Some((t0, run.end_time().max(t0 + 1e-9)));
    p
}

fn vehicle_label(run: &Run, j: usize) -> String {
    if run.trajectory.model.is_scalar() {
        format!("agent {j}")
    } else {
        format!("vehicle {j}")
    }
}

/// One line per follower, in the follower's colour.
fn add_per_vehicle(run: &Run, panel: &mut Panel, data: &[(usize, Series)]) {
    for (j, s) in data {
        panel.line(
            Some(vehicle_label(run, *j)),
            d(s),
            Stroke::solid(vehicle_colour(*j), 2),
        );
    }
}

fn leader_line(panel: &mut Panel, label: &str, s: &[(f64, f64)]) {
    panel.line(Some(label.to_string()), d(s), Stroke::dashed(BLACK, 3));
}

/// The tolerance, convergence time, settle time and fault/divergence marks of an
/// error plot.
fn mark_errors(run: &Run, panel: &mut Panel, tolerance: Option<f64>, unit: &str) {
    if let Some(tol) = tolerance.filter(|t| *t > 0.0) {
        panel.hlines.push(RefLine {
            value: tol,
            label: Some(format!("tolerance {}{unit}", super::draw::tick(tol))),
            stroke: Stroke::dashed(RED, 2),
        });
    }
    if let Some(settle) = run.summary.settle_time() {
        panel.vlines.push(RefLine {
            value: settle,
            label: Some(format!("settle time {} s", super::draw::tick(settle))),
            stroke: Stroke::dashed(GREY, 2),
        });
    }
    match run.summary.convergence_time() {
        Some(t) => panel.vlines.push(RefLine {
            value: t,
            label: Some(format!("converged at t = {} s", super::draw::tick(t))),
            stroke: Stroke::solid(GREEN, 3),
        }),
        None if !run.summary.json.is_null() => {
            if panel.title.is_empty() {
                panel.title = "never converged within the tolerance".into();
            } else {
                panel.title.push_str(" (never converged)");
            }
        }
        None => {}
    }
    for e in &run.events {
        let (colour, label) = match e.kind.as_str() {
            "fault" => ((200, 120, 0), "fault"),
            "diverged" => (RED, "diverged"),
            _ => continue,
        };
        panel.vlines.push(RefLine {
            value: e.t,
            label: Some(label.to_string()),
            stroke: Stroke::dashed(colour, 1),
        });
    }
}

fn skip(what: &str, why: &str) -> String {
    format!("{what}: {why}")
}

/// Thesis figure numbers per figure, when the scenario names a six-figure range laid
/// out as formation, graph, centroid x, centroid y, heading, plane (Sim. I Fig 4.4-4.9,
/// Sim. II Fig 4.10-4.15, Thm 5.1 Fig 5.1-5.6).
fn thesis_numbers(run: &Run) -> BTreeMap<&'static str, String> {
    let mut out = BTreeMap::new();
    let Some(text) = run.thesis() else {
        return out;
    };
    let Some(range) = text.split("Fig").nth(1) else {
        return out;
    };
    let range = range.trim_start_matches(['s', '.', ' ']);
    let parse = |s: &str| -> Option<(u32, u32)> {
        let (c, n) = s.trim().split_once('.')?;
        let n: String = n.chars().take_while(|c| c.is_ascii_digit()).collect();
        Some((c.trim().parse().ok()?, n.parse().ok()?))
    };
    let Some((a, b)) = range.split_once('-') else {
        return out;
    };
    let (Some((ch, first)), Some((ch2, last))) = (parse(a), parse(b)) else {
        return out;
    };
    // Only the ranges laid out as above (Figs 4.4-4.9, 4.10-4.15 and 5.1-5.6); the
    // later Ch. 5 ranges may be laid out otherwise.
    let known = [(4, 4), (4, 10), (5, 1)];
    if ch != ch2
        || last != first + 5
        || !known.contains(&(ch, first))
        || run.trajectory.model.is_scalar()
    {
        return out;
    }
    let f = |k: u32| format!("{ch}.{}", first + k);
    out.insert("formation_graph", format!("Figs {}/{}", f(0), f(1)));
    out.insert("centroid", format!("Figs {}/{}", f(2), f(3)));
    out.insert("heading", format!("Fig {}", f(4)));
    out.insert("plane", format!("Fig {}", f(5)));
    out
}
