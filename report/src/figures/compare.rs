//! The comparison of two runs: their error figures overlaid.

use super::{TIME, d};
use crate::figure::{Figure, GREY, Panel, RefLine, Scale, Stroke, lighten};
use crate::run::Run;
use crate::series::{self};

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
                        format!("tolerance {}", crate::draw::tick(t)),
                        Stroke::dashed(GREY, 2),
                    )
                } else {
                    (
                        format!("{name}: tolerance {}", crate::draw::tick(t)),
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
                    label: Some(format!("{name}: converged at {} s", crate::draw::tick(t))),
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
