//! The figures of scalar agents (Ch. 3): states, errors and inputs over time.

use super::{add_per_vehicle, d, leader_line, skip, time_panel, title};
use crate::figure::{Figure, Stroke, lighten, vehicle_colour};
use crate::run::{ModelKind, Run};
use crate::series::{self};

pub(super) fn scalar_states(run: &Run) -> Result<Figure, String> {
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

pub(super) fn scalar_errors(run: &Run) -> Result<Figure, String> {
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

pub(super) fn scalar_inputs(run: &Run) -> Result<Figure, String> {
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
