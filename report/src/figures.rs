//! The figures of a run (and of a comparison of two runs), built as [`Figure`] data.
//!
//! Each builder takes the exact series from `series` and decimates only what it hands
//! to the drawing, so the extraction stays testable and exact while drawing stays fast.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::f64::consts::{FRAC_PI_2, PI};

use super::figure::{
    Arrow, BLACK, Figure, GREY, Marker, MarkerShape, Panel, Polygon, RED, Rect, RefLine, Scale,
    Span, Stroke, lighten, vehicle_colour,
};
use super::run::{Link, ModelKind, Run};
use super::series::{self, Axis, Series};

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

// ---------------------------------------------------------------------------------
// Vehicles in the plane (Ch. 4 and 5)

/// Marks the run's closest approach (from `summary.json`): a ring at the two vehicles'
/// positions at that time, labelled with the distance and the body size.
fn closest_approach(run: &Run, p: &mut Panel) {
    let Some((d, pair, t)) = run.summary.closest() else {
        return;
    };
    let Some(snap) = series::snapshot(&run.trajectory, t) else {
        return;
    };
    let at = |j: usize| snap.vehicles.iter().find(|v| v.0 == j).map(|v| v.1);
    let (Some(a), Some(b)) = (at(pair[0]), at(pair[1])) else {
        return;
    };
    let body = run
        .summary
        .body_size()
        .map(|b| format!(" (D {b})"))
        .unwrap_or_default();
    p.markers.push(Marker {
        at: ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0),
        shape: MarkerShape::Circle,
        size: 16.0,
        colour: (220, 30, 30),
        filled: false,
        label: Some(format!(
            "closest {:.3} m{body}: {}-{}, {:.2} s",
            d, pair[0], pair[1], t
        )),
        inner_text: None,
        side_text: None,
    });
}

fn plane(run: &Run) -> Result<Figure, String> {
    let traj = &run.trajectory;
    let mut p = Panel::new("", "x [m]", "y [m]");
    p.equal_aspect = true;
    if let Some(leader) = traj.leader()
        && let Some(path) = series::path(traj, leader)
    {
        p.line(
            Some("leader path".into()),
            series::decimate_path(&path, MAX_POINTS),
            Stroke::dashed(BLACK, 2),
        );
    }
    for (j, track) in traj.followers() {
        let path = series::path(traj, track).ok_or_else(|| skip("plane", "no x, y columns"))?;
        p.line(
            Some(vehicle_label(run, j)),
            series::decimate_path(&path, MAX_POINTS),
            Stroke::solid(vehicle_colour(j), 2),
        );
    }
    let (t0, _) = traj.time_span();
    let times = series::snapshot_times(t0, run.end_time());
    let mut snaps: Vec<series::Snapshot> = times
        .iter()
        .filter_map(|&t| series::snapshot(traj, t))
        .collect();
    snaps.dedup_by(|a, b| a.t == b.t);
    // The formation's order around its centre, from the offsets of the first snapshot
    // (or the scenario's offsets when the run has no leader rows).
    let offsets: Vec<(usize, [f64; 2])> = match snaps.first() {
        Some(s) if s.vehicles.iter().all(|v| v.2[0].is_finite()) => {
            s.vehicles.iter().map(|v| (v.0, v.2)).collect()
        }
        _ => run
            .scenario
            .as_ref()
            .and_then(|s| s.offsets.as_ref())
            .map(|o| o.iter().enumerate().map(|(k, p)| (k + 1, *p)).collect())
            .unwrap_or_default(),
    };
    let order = series::polygon_order(&offsets);
    let k_last = snaps.len().saturating_sub(1).max(1) as f64;
    for (k, snap) in snaps.iter().enumerate() {
        // Early instants light, late ones dark: convergence reads as darkening.
        let shade = lighten(BLACK, 0.7 * (1.0 - k as f64 / k_last));
        let pose = |j: usize| snap.vehicles.iter().find(|v| v.0 == j).map(|v| v.1);
        let points: Vec<(f64, f64)> = if order.len() == snap.vehicles.len() {
            order
                .iter()
                .filter_map(|&j| pose(j))
                .map(|q| (q[0], q[1]))
                .collect()
        } else {
            snap.vehicles.iter().map(|v| (v.1[0], v.1[1])).collect()
        };
        if points.len() >= 2 {
            p.polygons.push(Polygon {
                label: Some(format!("formation at t = {} s", super::draw::tick(snap.t))),
                points,
                stroke: Stroke::solid(shade, 2),
            });
        }
        for (j, q, _) in &snap.vehicles {
            p.markers.push(Marker {
                at: (q[0], q[1]),
                shape: MarkerShape::Heading(q[2]),
                size: 7.0,
                colour: vehicle_colour(*j),
                filled: true,
                label: None,
                inner_text: None,
                side_text: None,
            });
        }
        if let Some(l) = snap.leader {
            p.markers.push(Marker {
                at: (l[0], l[1]),
                shape: MarkerShape::Star,
                size: 8.0,
                colour: (255, 215, 0),
                filled: true,
                label: Some("leader (virtual)".into()),
                inner_text: None,
                side_text: None,
            });
        }
    }
    closest_approach(run, &mut p);
    Ok(Figure {
        stem: "plane".into(),
        title: title(run, "Paths in the plane"),
        caption: "The leader's path, each vehicle's path, and the formation polygon \
                  (vehicles joined in formation order, triangles pointing along each \
                  heading) at several instants, light to dark with time; the red ring \
                  marks the closest approach of two vehicles (summary.json `closest`)."
            .into(),
        size: (1200, 900),
        columns: 1,
        panels: vec![p],
    })
}

fn centroid(run: &Run) -> Result<Figure, String> {
    let offsets = run.scenario.as_ref().and_then(|s| s.offsets.as_deref());
    let mut panels = Vec::new();
    for (axis, name) in [(Axis::X, "x"), (Axis::Y, "y")] {
        let c = series::centroid(&run.trajectory, axis, offsets)
            .filter(|c| !c.centroid.is_empty())
            .ok_or_else(|| {
                skip(
                    "centroid",
                    "needs the leader's rows (vehicle 0) or the formation offsets",
                )
            })?;
        let mut p = time_panel(
            run,
            &format!("mean of {name}_j − p{name}_j and {name}0"),
            &format!("{name} [m]"),
        );
        p.line(
            Some("formation centroid, offsets removed".into()),
            d(&c.centroid),
            Stroke::solid(vehicle_colour(1), 3),
        );
        leader_line(&mut p, "leader", &c.leader);
        panels.push(p);
    }
    Ok(Figure {
        stem: "centroid".into(),
        title: title(run, "Centroid tracking"),
        caption: "The centroid of the followers' positions with their formation offsets \
                  removed, (1/n) Σ (x_j − px_j) and (1/n) Σ (y_j − py_j), against the \
                  leader's x0 and y0."
            .into(),
        size: (1200, 900),
        columns: 1,
        panels,
    })
}

fn heading(run: &Run) -> Result<Figure, String> {
    let data = series::heading_differences(&run.trajectory);
    if data.is_empty() {
        return Err(skip("heading", "no heading columns"));
    }
    let mut p = time_panel(run, "", "θ0 − θj [rad]");
    p.hlines.push(RefLine {
        value: 0.0,
        label: None,
        stroke: Stroke::solid(GREY, 1),
    });
    add_per_vehicle(run, &mut p, &data);
    Ok(Figure {
        stem: "heading".into(),
        title: title(run, "Heading difference to the leader"),
        caption: "θ0 − θj for every vehicle (signed, not wrapped).".into(),
        size: (1200, 700),
        columns: 1,
        panels: vec![p],
    })
}

fn position_error(run: &Run) -> Result<Figure, String> {
    let data = series::per_follower(&run.trajectory, "position_error");
    if data.is_empty() {
        return Err(skip("position_error", "no position_error column"));
    }
    let scalar = run.trajectory.model.is_scalar();
    let (y_label, unit) = if scalar {
        ("|s_j − s_ref,j|", "")
    } else {
        ("position error ‖(x_j, y_j) − (x_ref, y_ref)‖ [m]", " m")
    };
    let mut p = time_panel(run, "", y_label);
    p.y_scale = Scale::Log;
    add_per_vehicle(run, &mut p, &data);
    mark_errors(run, &mut p, run.summary.tolerance(), unit);
    Ok(Figure {
        stem: "position_error".into(),
        title: title(
            run,
            if scalar {
                "Tracking error (log scale)"
            } else {
                "Position error (log scale)"
            },
        ),
        caption: "The error of every follower on a log scale, with the tolerance, the \
                  settle time and the time after which the error stayed below the \
                  tolerance (convergence time, from summary.json)."
            .into(),
        size: (1200, 700),
        columns: 1,
        panels: vec![p],
    })
}

fn heading_error(run: &Run) -> Result<Figure, String> {
    let data = series::absolute(&series::heading_differences(&run.trajectory));
    if data.is_empty() {
        return Err(skip("heading_error", "no heading columns"));
    }
    let mut p = time_panel(run, "", "|θ0 − θj| [rad]");
    p.y_scale = Scale::Log;
    add_per_vehicle(run, &mut p, &data);
    if let Some(tol) = run.summary.heading_tolerance().filter(|t| *t > 0.0) {
        p.hlines.push(RefLine {
            value: tol,
            label: Some(format!("heading tolerance {} rad", super::draw::tick(tol))),
            stroke: Stroke::dashed(RED, 2),
        });
    }
    Ok(Figure {
        stem: "heading_error".into(),
        title: title(run, "Heading error (log scale)"),
        caption: "|θ0 − θj| for every vehicle on a log scale, with the heading tolerance.".into(),
        size: (1200, 700),
        columns: 1,
        panels: vec![p],
    })
}

fn velocities(run: &Run) -> Result<Figure, String> {
    let traj = &run.trajectory;
    let mut panels = Vec::new();
    for (column, label, leader_label) in [
        ("v", "forward speed v [m/s]", "leader v0"),
        ("w", "turn rate ω [rad/s]", "leader ω0"),
    ] {
        let data = series::per_follower(traj, column);
        if data.is_empty() {
            continue;
        }
        let mut p = time_panel(run, "", label);
        add_per_vehicle(run, &mut p, &data);
        if let Some(l) = series::leader_column(traj, column) {
            leader_line(&mut p, leader_label, &l);
        }
        panels.push(p);
    }
    if panels.is_empty() {
        return Err(skip("velocities", "no v, w columns"));
    }
    Ok(Figure {
        stem: "velocities".into(),
        title: title(run, "Velocities"),
        caption: "Forward speed and turn rate of every vehicle with the leader's (v0, ω0).".into(),
        size: (1200, 900),
        columns: 1,
        panels,
    })
}

fn torques(run: &Run) -> Result<Figure, String> {
    let mut panels = Vec::new();
    for (column, label) in [
        ("tau1", "right wheel torque τ1 [N m]"),
        ("tau2", "left wheel torque τ2 [N m]"),
    ] {
        let data = series::per_follower(&run.trajectory, column);
        if data.is_empty() {
            continue;
        }
        let mut p = time_panel(run, "", label);
        add_per_vehicle(run, &mut p, &data);
        panels.push(p);
    }
    if panels.is_empty() {
        return Err(skip("torques", "no tau1, tau2 columns"));
    }
    Ok(Figure {
        stem: "torques".into(),
        title: title(run, "Wheel torques"),
        caption: "The torques (τ1, τ2) applied to every vehicle's wheels.".into(),
        size: (1200, 900),
        columns: 1,
        panels,
    })
}

fn has_parameter_estimates(run: &Run) -> bool {
    run.trajectory
        .extras
        .iter()
        .any(|c| c == "m_hat" || c == "I_hat")
}

fn parameters(run: &Run) -> Result<Figure, String> {
    let truth = run
        .scenario
        .as_ref()
        .and_then(|s| s.truth)
        .unwrap_or((None, None));
    let mut panels = Vec::new();
    let mut missing_truth = false;
    for (column, label, truth, symbol, unit) in [
        ("m_hat", "mass estimate m_hat [kg]", truth.0, "m", "kg"),
        (
            "I_hat",
            "inertia estimate I_hat [kg m²]",
            truth.1,
            "I",
            "kg m²",
        ),
    ] {
        let data = series::per_follower(&run.trajectory, column);
        if data.is_empty() {
            continue;
        }
        let mut p = time_panel(run, "", label);
        add_per_vehicle(run, &mut p, &data);
        match truth {
            Some(v) => p.hlines.push(RefLine {
                value: v,
                label: Some(format!("true {symbol} = {} {unit}", super::draw::tick(v))),
                stroke: Stroke::dashed(BLACK, 3),
            }),
            None => missing_truth = true,
        }
        panels.push(p);
    }
    if panels.is_empty() {
        return Err(skip("parameters", "no m_hat, I_hat columns"));
    }
    let mut caption = String::from(
        "The adaptive law's estimates m_hat and I_hat of every vehicle against the true plant values.",
    );
    if missing_truth {
        caption.push_str(" (scenario.toml states no true value for some of them.)");
    }
    Ok(Figure {
        stem: "parameters".into(),
        title: title(run, "Parameter estimates"),
        caption,
        size: (1200, 900),
        columns: 1,
        panels,
    })
}

/// Extras that no dedicated figure shows: estimator and filter states of the law.
fn internal_states(run: &Run) -> Result<Figure, String> {
    let shown = ["m_hat", "I_hat"];
    let extras: Vec<&String> = run
        .trajectory
        .extras
        .iter()
        .filter(|c| !shown.contains(&c.as_str()))
        .collect();
    if extras.is_empty() {
        return Err(skip("internal_states", "the law records no extra columns"));
    }
    let mut panels = Vec::new();
    for column in &extras {
        let mut p = time_panel(run, column, column);
        add_per_vehicle(run, &mut p, &series::per_follower(&run.trajectory, column));
        panels.push(p);
    }
    let columns = if panels.len() > 1 { 2 } else { 1 };
    let rows = panels.len().div_ceil(columns) as u32;
    Ok(Figure {
        stem: "internal_states".into(),
        title: title(run, "Internal states of the law"),
        caption: format!(
            "The law's own states recorded in trajectory.csv ({}), per vehicle.",
            extras
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        size: (1400, (120 + 380 * rows).min(3000)),
        columns,
        panels,
    })
}

// ---------------------------------------------------------------------------------
// Scalar agents (Ch. 3)

fn scalar_states(run: &Run) -> Result<Figure, String> {
    let traj = &run.trajectory;
    let mut panels = Vec::new();
    let double = traj.model == ModelKind::DoubleIntegrator;
    let parts: &[(&str, &str, &str)] = if double {
        &[
            ("state", "reference", "position σ_j"),
            ("d", "d_ref", "velocity d_j"),
        ]
    } else {
        &[("state", "reference", "state s_j")]
    };
    for &(column, reference, label) in parts {
        let data = series::per_follower(traj, column);
        let mut p = time_panel(run, "", label);
        add_per_vehicle(run, &mut p, &data);
        match series::leader_column(traj, column) {
            Some(l) => leader_line(&mut p, "reference (leader)", &l),
            None => {
                if let Some((_, r)) = series::per_follower(traj, reference).first() {
                    leader_line(&mut p, "reference (leader)", r);
                }
            }
        }
        // A reference of its own per agent (an offset formation on the line) is shown
        // when it differs from the leader's.
        if let Some(l) = series::leader_column(traj, column) {
            for (j, r) in series::per_follower(traj, reference) {
                let differs = r.iter().zip(&l).any(|(a, b)| (a.1 - b.1).abs() > 1e-12);
                if differs {
                    p.line(
                        Some(format!("reference of agent {j}")),
                        d(&r),
                        Stroke::dashed(lighten(vehicle_colour(j), 0.3), 1),
                    );
                }
            }
        }
        panels.push(p);
    }
    Ok(Figure {
        stem: "states".into(),
        title: title(run, "States and reference"),
        caption: "Every agent's state with the reference it tracks.".into(),
        size: (1200, if double { 900 } else { 700 }),
        columns: 1,
        panels,
    })
}

fn scalar_errors(run: &Run) -> Result<Figure, String> {
    let traj = &run.trajectory;
    let double = traj.model == ModelKind::DoubleIntegrator;
    let mut panels = Vec::new();
    let mut p = time_panel(run, "", "state − reference");
    add_per_vehicle(run, &mut p, &series::difference(traj, "state", "reference"));
    panels.push(p);
    if double {
        let mut p = time_panel(run, "", "d − d_ref");
        add_per_vehicle(run, &mut p, &series::difference(traj, "d", "d_ref"));
        panels.push(p);
    }
    Ok(Figure {
        stem: "errors".into(),
        title: title(run, "Tracking errors"),
        caption: "The signed tracking error of every agent (for double integrators also \
                  the velocity error)."
            .into(),
        size: (1200, if double { 900 } else { 700 }),
        columns: 1,
        panels,
    })
}

fn scalar_inputs(run: &Run) -> Result<Figure, String> {
    let data = series::per_follower(&run.trajectory, "u");
    if data.is_empty() {
        return Err(skip("inputs", "no u column"));
    }
    let mut p = time_panel(run, "", "control input u_j");
    add_per_vehicle(run, &mut p, &data);
    Ok(Figure {
        stem: "inputs".into(),
        title: title(run, "Control inputs"),
        caption: "The control input of every agent.".into(),
        size: (1200, 700),
        columns: 1,
        panels: vec![p],
    })
}

// ---------------------------------------------------------------------------------
// Formation and graph, topology over time

/// Followers that the leader does not reach along the links (empty iff a spanning
/// tree rooted at the leader exists).
pub fn unreachable(links: &[Link], m: usize) -> Vec<usize> {
    let mut seen = BTreeSet::from([0usize]);
    let mut queue = VecDeque::from([0usize]);
    while let Some(i) = queue.pop_front() {
        for l in links.iter().filter(|l| l.sender == i && l.weight > 0.0) {
            if seen.insert(l.receiver) {
                queue.push_back(l.receiver);
            }
        }
    }
    (1..=m).filter(|j| !seen.contains(j)).collect()
}

fn node(at: (f64, f64), j: usize) -> Marker {
    let leader = j == 0;
    Marker {
        at,
        shape: if leader {
            MarkerShape::Square
        } else {
            MarkerShape::Circle
        },
        size: 17.0,
        colour: if leader { BLACK } else { vehicle_colour(j) },
        filled: true,
        label: None,
        inner_text: Some(j.to_string()),
        side_text: None,
    }
}

fn graph_figure(run: &Run) -> Result<Figure, String> {
    let scalar = run.trajectory.model.is_scalar();
    let stem = if scalar { "graph" } else { "formation_graph" };
    let scenario = run
        .scenario
        .as_ref()
        .ok_or_else(|| skip(stem, "scenario.toml is missing"))?;
    let m = run.trajectory.follower_count();
    let offsets: Option<&Vec<[f64; 2]>> = scenario
        .offsets
        .as_ref()
        .filter(|o| !scalar && o.len() >= m && o.iter().any(|p| p[0] != 0.0 || p[1] != 0.0));
    let mut panels = Vec::new();
    // Node positions: the formation itself where there is one (so the graph reads on
    // top of the shape), else a circle.
    let position = |j: usize| -> (f64, f64) {
        if j == 0 {
            return (0.0, 0.0);
        }
        match offsets {
            Some(o) => (o[j - 1][0], o[j - 1][1]),
            None => {
                let a = FRAC_PI_2 - 2.0 * PI * (j - 1) as f64 / m.max(1) as f64;
                (a.cos(), a.sin())
            }
        }
    };
    if let Some(o) = offsets {
        let mut p = Panel::new("desired formation", "px [m]", "py [m]");
        p.equal_aspect = true;
        let pairs: Vec<(usize, [f64; 2])> = o
            .iter()
            .take(m)
            .enumerate()
            .map(|(k, q)| (k + 1, *q))
            .collect();
        let order = series::polygon_order(&pairs);
        p.polygons.push(Polygon {
            label: Some("formation shape".into()),
            points: order.iter().map(|&j| position(j)).collect(),
            stroke: Stroke::solid(GREY, 2),
        });
        for j in 1..=m {
            p.line(
                None,
                vec![(0.0, 0.0), position(j)],
                Stroke::dashed(lighten(GREY, 0.4), 1),
            );
            p.markers.push(node(position(j), j));
        }
        let mut l = node((0.0, 0.0), 0);
        l.label = Some("virtual leader (0)".into());
        p.markers.push(l);
        panels.push(p);
    }
    for (name, links) in &scenario.graphs {
        let lost = unreachable(links, m);
        let verdict = if lost.is_empty() {
            "spanning tree".to_string()
        } else {
            format!(
                "{} not reached",
                lost.iter()
                    .map(|j| j.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        let mut p = Panel::new(format!("graph {name} ({verdict})"), "", "");
        p.bare = true;
        p.equal_aspect = true;
        for l in links {
            let mutual = links
                .iter()
                .any(|r| r.sender == l.receiver && r.receiver == l.sender);
            p.arrows.push(Arrow {
                from: position(l.sender),
                to: position(l.receiver),
                stroke: Stroke::solid(if l.sender == 0 { BLACK } else { GREY }, 2),
                shorten_px: 20.0,
                shift_px: if mutual { 7.0 } else { 0.0 },
                text: (l.weight != 1.0).then(|| super::draw::tick(l.weight)),
            });
        }
        let nodes: BTreeSet<usize> = (0..=m)
            .chain(links.iter().flat_map(|l| [l.sender, l.receiver]))
            .filter(|&j| j <= m)
            .collect();
        for j in nodes {
            let mut n = node(position(j), j);
            if j == 0 {
                n.label = Some("virtual leader (0)".into());
            }
            p.markers.push(n);
        }
        // Room around the nodes so that no node sits on the panel's edge.
        let r = (0..=m)
            .map(|j| {
                let q = position(j);
                q.0.abs().max(q.1.abs())
            })
            .fold(0.0f64, f64::max)
            .max(0.1)
            * 1.3;
        p.x_range = Some((-r, r));
        p.y_range = Some((-r, r));
        panels.push(p);
    }
    if panels.is_empty() {
        return Err(skip(
            stem,
            "scenario.toml has no formation offsets and no graph edges",
        ));
    }
    let columns = panels.len().min(3);
    let rows = panels.len().div_ceil(columns) as u32;
    Ok(Figure {
        stem: stem.into(),
        title: title(
            run,
            if offsets.is_some() {
                "Desired formation and communication graph"
            } else {
                "Communication graph"
            },
        ),
        caption: "The desired formation: the offsets (px_j, py_j) of the followers from \
                  the virtual leader. The communication graph(s): arrows point from sender \
                  to receiver (edge `receiver <- sender` of the scenario), the square is \
                  the virtual leader 0, and each graph's title says whether it has a \
                  spanning tree rooted at the leader, else which followers it does not reach."
            .into(),
        size: ((500 * columns as u32 + 250).max(900), 80 + 520 * rows),
        columns,
        panels,
    })
}

fn topology(run: &Run) -> Result<Figure, String> {
    let end = run.end_time();
    let raw = series::switch_timeline(&run.events, end);
    if raw.is_empty() {
        return Err(skip("topology", "events.csv has no switch events"));
    }
    // Consecutive intervals of the same graph are one bar.
    let mut segments: Vec<series::Segment> = Vec::new();
    for s in raw {
        match segments.last_mut() {
            Some(last) if last.label == s.label && last.spanning_tree == s.spanning_tree => {
                last.to = s.to;
            }
            _ => segments.push(s),
        }
    }
    if segments.len() < 2 {
        // One graph throughout (a fixed topology): the graph figure says it all.
        return Err(skip(
            "topology",
            &format!(
                "the graph never switched ({} throughout)",
                segments[0].label
            ),
        ));
    }
    let mut rows: BTreeMap<String, usize> = BTreeMap::new();
    let mut first_seen: Vec<String> = Vec::new();
    for s in &segments {
        if !rows.contains_key(&s.label) {
            rows.insert(s.label.clone(), first_seen.len());
            first_seen.push(s.label.clone());
        }
    }
    let k = first_seen.len();
    let mut timeline = time_panel(run, "graph in force", "");
    timeline.y_range = Some((-0.6, k as f64 - 0.4));
    timeline.y_categories = Some(
        first_seen
            .iter()
            .enumerate()
            .map(|(i, n)| ((k - 1 - i) as f64, n.clone()))
            .collect(),
    );
    let spans: Vec<Span> = series::no_spanning_tree_spans(&segments)
        .into_iter()
        .map(|(from, to)| Span {
            from,
            to,
            label: Some("no spanning tree rooted at the leader".into()),
            colour: RED,
            opacity: 0.15,
        })
        .collect();
    timeline.spans = spans.clone();
    for s in &segments {
        let row = rows[&s.label];
        let y = (k - 1 - row) as f64;
        timeline.rects.push(Rect {
            from: (s.from, y - 0.35),
            to: (s.to, y + 0.35),
            label: Some(format!("graph {}", s.label)),
            colour: lighten(vehicle_colour(row + 1), 0.15),
        });
    }
    let mut panels = vec![timeline];
    let errors = series::per_follower(&run.trajectory, "position_error");
    if !errors.is_empty() {
        let mut p = time_panel(
            run,
            "largest position error over the followers",
            "max position error [m]",
        );
        p.y_scale = Scale::Log;
        p.spans = spans;
        p.line(
            Some("max over followers".into()),
            d(&series::max_over(&errors)),
            Stroke::solid(BLACK, 2),
        );
        if let Some(tol) = run.summary.tolerance().filter(|t| *t > 0.0) {
            p.hlines.push(RefLine {
                value: tol,
                label: Some(format!("tolerance {}", super::draw::tick(tol))),
                stroke: Stroke::dashed(RED, 2),
            });
        }
        panels.push(p);
    }
    Ok(Figure {
        stem: "topology".into(),
        title: title(run, "Topology over time"),
        caption: "Which graph was in force (from the switch events of events.csv), shaded \
                  where no spanning tree rooted at the leader existed, above the largest \
                  position error."
            .into(),
        size: (1200, 500 + 60 * k.min(10) as u32),
        columns: 1,
        panels,
    })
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
    // Only the ranges whose layout is known (the issue names Figs 4.4-4.9, 4.14/4.15
    // and 5.1-5.6); the later Ch. 5 ranges may be laid out otherwise.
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

// ---------------------------------------------------------------------------------
// Comparison of two runs

/// The error figures of two runs overlaid: every vehicle thin, the maximum over the
/// vehicles thick; run A blue, run B red. (Solid both: a dashed line on a chattering
/// error turns into noise.)
pub fn compare(a: &Run, b: &Run, name_a: &str, name_b: &str) -> Vec<Figure> {
    let blue = (31, 119, 180);
    let red = (214, 39, 40);
    let mut figures = Vec::new();
    let both_vehicles = !a.trajectory.model.is_scalar() && !b.trajectory.model.is_scalar();
    let kinds: Vec<(&str, &str, &str)> = if both_vehicles {
        vec![
            ("position_error", "position error [m]", "Position error"),
            ("heading_error", "|θ0 − θj| [rad]", "Heading error"),
        ]
    } else {
        vec![("position_error", "tracking error", "Tracking error")]
    };
    for (column, y_label, what) in kinds {
        let (t0a, _) = a.trajectory.time_span();
        let (t0b, _) = b.trajectory.time_span();
        let mut p = Panel::new("", TIME, y_label);
        p.y_scale = Scale::Log;
        p.x_range = Some((t0a.min(t0b), a.end_time().max(b.end_time())));
        let mut tolerances = Vec::new();
        let same_tolerance = if column == "heading_error" {
            a.summary.heading_tolerance() == b.summary.heading_tolerance()
        } else {
            a.summary.tolerance() == b.summary.tolerance()
        };
        for (run, name, colour) in [(a, name_a, blue), (b, name_b, red)] {
            let data = series::absolute(&series::per_follower(&run.trajectory, column));
            if data.is_empty() {
                continue;
            }
            for (_, s) in &data {
                p.line(
                    Some(format!("{name}: each vehicle")),
                    d(s),
                    Stroke {
                        colour: lighten(colour, 0.6),
                        width: 1,
                        dashed: false,
                    },
                );
            }
            p.line(
                Some(format!("{name}: max over vehicles")),
                d(&series::max_over(&data)),
                Stroke::solid(colour, 3),
            );
            let tol = if column == "heading_error" {
                run.summary.heading_tolerance()
            } else {
                run.summary.tolerance()
            };
            if let Some(t) = tol.filter(|t| *t > 0.0)
                && !tolerances.contains(&t)
            {
                tolerances.push(t);
                // One grey line for a shared tolerance, else one per run in its colour.
                let (label, stroke) = if same_tolerance {
                    (
                        format!("tolerance {}", super::draw::tick(t)),
                        Stroke::dashed(GREY, 2),
                    )
                } else {
                    (
                        format!("{name}: tolerance {}", super::draw::tick(t)),
                        Stroke::dashed(colour, 2),
                    )
                };
                p.hlines.push(RefLine {
                    value: t,
                    label: Some(label),
                    stroke,
                });
            }
            if let Some(t) = run.summary.convergence_time() {
                p.vlines.push(RefLine {
                    value: t,
                    label: Some(format!("{name}: converged at {} s", super::draw::tick(t))),
                    stroke: Stroke {
                        colour,
                        width: 1,
                        dashed: true,
                    },
                });
            }
        }
        if p.lines.is_empty() {
            continue;
        }
        figures.push(Figure {
            stem: format!("compare_{column}"),
            title: format!(
                "{what}: A = {} ({}) vs B = {} ({})",
                a.scenario_name(),
                a.law_name(),
                b.scenario_name(),
                b.law_name()
            ),
            caption: format!(
                "{what} of run A ({name_a}) and run B ({name_b}) on a log scale: every \
                 vehicle thin, the maximum over the vehicles thick."
            ),
            size: (1300, 750),
            columns: 1,
            panels: vec![p],
        });
    }
    figures
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link(receiver: usize, sender: usize) -> Link {
        Link {
            receiver,
            sender,
            weight: 1.0,
        }
    }

    #[test]
    fn reachability_from_the_leader() {
        // sim3-switching: neither graph alone has a spanning tree, the union does.
        let g1 = [link(1, 0), link(2, 1), link(4, 3)];
        let g2 = [link(1, 0), link(3, 2), link(4, 1)];
        assert_eq!(unreachable(&g1, 4), vec![3, 4]);
        assert_eq!(unreachable(&g2, 4), vec![2, 3]);
        let union: Vec<Link> = g1.iter().chain(&g2).copied().collect();
        assert!(unreachable(&union, 4).is_empty());
    }
}
