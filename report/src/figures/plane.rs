//! The figures of vehicles in the plane (Ch. 4 and 5): the paths, the centroid, the
//! headings, the position and heading errors, the inputs, the torques, the parameter
//! estimates and the law's internal states.

use super::{
    MAX_POINTS, add_per_vehicle, d, leader_line, mark_errors, skip, time_panel, title,
    vehicle_label,
};
use crate::figure::{
    BLACK, Figure, GREY, Marker, MarkerShape, Panel, Polygon, RED, RefLine, Scale, Stroke, lighten,
    vehicle_colour,
};
use crate::run::Run;
use crate::series::Axis;
use crate::series::{self};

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

pub(super) fn plane(run: &Run) -> Result<Figure, String> {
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
                label: Some(format!("formation at t = {} s", crate::draw::tick(snap.t))),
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

pub(super) fn centroid(run: &Run) -> Result<Figure, String> {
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

pub(super) fn heading(run: &Run) -> Result<Figure, String> {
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

pub(super) fn position_error(run: &Run) -> Result<Figure, String> {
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

pub(super) fn heading_error(run: &Run) -> Result<Figure, String> {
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
            label: Some(format!("heading tolerance {} rad", crate::draw::tick(tol))),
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

pub(super) fn velocities(run: &Run) -> Result<Figure, String> {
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

pub(super) fn torques(run: &Run) -> Result<Figure, String> {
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

pub(super) fn has_parameter_estimates(run: &Run) -> bool {
    run.trajectory
        .extras
        .iter()
        .any(|c| c == "m_hat" || c == "I_hat")
}

pub(super) fn parameters(run: &Run) -> Result<Figure, String> {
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
                label: Some(format!("true {symbol} = {} {unit}", crate::draw::tick(v))),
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
pub(super) fn internal_states(run: &Run) -> Result<Figure, String> {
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
