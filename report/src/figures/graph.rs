//! The formation and its communication graph, and the topology over time (which links
//! are up, when the leader reaches every follower).

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::f64::consts::{FRAC_PI_2, PI};

use super::{d, skip, time_panel, title};
use crate::figure::{
    Arrow, BLACK, Figure, GREY, Marker, MarkerShape, Panel, Polygon, RED, Rect, RefLine, Scale,
    Span, Stroke, lighten, vehicle_colour,
};
use crate::run::{Link, Run};
use crate::series::{self};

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

pub(super) fn graph_figure(run: &Run) -> Result<Figure, String> {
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
                text: (l.weight != 1.0).then(|| crate::draw::tick(l.weight)),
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

pub(super) fn topology(run: &Run) -> Result<Figure, String> {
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
                label: Some(format!("tolerance {}", crate::draw::tick(tol))),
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
