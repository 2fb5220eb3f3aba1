//! The jointly-connected condition of Thm 5.4: over every time window of a given
//! length, the union of the graphs in force has a spanning tree rooted at the leader.

use std::collections::HashMap;

use thiserror::Error;

use crate::{Graph, GraphError, Schedule, ScheduleError};

/// Most schedule samples one check may take (`horizon / dt + 1`), to bound memory.
pub const MAX_SAMPLES: usize = 100_000_000;

/// Why the windowed check could not run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConnectivityError {
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error("no graphs given")]
    NoGraphs,
    #[error(
        "window {window}, horizon {horizon} and step {dt}: need window > 0, horizon >= 0, dt > 0, all finite"
    )]
    BadSampling { window: f64, horizon: f64, dt: f64 },
    #[error("horizon / dt needs {samples} samples, more than {MAX_SAMPLES}")]
    TooManySamples { samples: f64 },
}

/// The first window whose union graph has no spanning tree.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowFailure {
    /// Time of the window's first sample.
    pub from: f64,
    /// Time just past its last sample (`from + samples * dt`).
    pub to: f64,
    /// Ids of the graphs in force somewhere in the window, ascending.
    pub graphs: Vec<usize>,
    /// Followers the leader does not reach in their union.
    pub unreachable: Vec<usize>,
}

/// Whether, for every window of length `window` inside `[0, horizon]`, the union of the
/// graphs in force has a spanning tree rooted at the leader (Thm 5.4,
/// docs/control-laws.md §9).
///
/// Sampled, not exact: the schedule is read at `t_k = k dt` (the engine's tick times)
/// for `t_k <= horizon`, and a window is `round(window / dt)` consecutive samples (at
/// least one), starting at every sample; if the horizon is shorter than one window the
/// whole horizon is one window. A graph in force for less than `dt` may be missed.
pub fn union_has_spanning_tree(
    graphs: &[Graph],
    schedule: &Schedule,
    window: f64,
    horizon: f64,
    dt: f64,
) -> Result<bool, ConnectivityError> {
    first_window_without_spanning_tree(graphs, schedule, window, horizon, dt).map(|f| f.is_none())
}

/// As [`union_has_spanning_tree`], but tells which window fails first, if any.
pub fn first_window_without_spanning_tree(
    graphs: &[Graph],
    schedule: &Schedule,
    window: f64,
    horizon: f64,
    dt: f64,
) -> Result<Option<WindowFailure>, ConnectivityError> {
    let first = graphs.first().ok_or(ConnectivityError::NoGraphs)?;
    schedule.validate(graphs.len())?;
    if let Some(g) = graphs.iter().find(|g| g.followers() != first.followers()) {
        return Err(GraphError::FollowerMismatch {
            first: first.followers(),
            other: g.followers(),
        }
        .into());
    }
    let finite = window.is_finite() && horizon.is_finite() && dt.is_finite();
    if !(finite && window > 0.0 && horizon >= 0.0 && dt > 0.0) {
        return Err(ConnectivityError::BadSampling {
            window,
            horizon,
            dt,
        });
    }
    // A tolerance so that horizon = 30, dt = 1e-3 includes the sample at 30.
    let samples = (horizon / dt * (1.0 + 1e-12)).floor() + 1.0;
    if samples > MAX_SAMPLES as f64 {
        return Err(ConnectivityError::TooManySamples { samples });
    }
    let samples = samples as usize;
    let ids: Vec<usize> = (0..samples)
        .map(|k| schedule.graph_at(k as f64 * dt))
        .collect();
    let width = ((window / dt).round() as usize).clamp(1, samples);

    // Slide the window one sample at a time, counting how often each graph occurs;
    // only a change in the set of graphs present needs a new union, and unions are
    // cached by that set (a schedule has few distinct sets).
    let mut count = vec![0usize; graphs.len()];
    for &g in &ids[..width] {
        count[g] += 1;
    }
    let mut cache: HashMap<Vec<usize>, Vec<usize>> = HashMap::new();
    for start in 0..=(samples - width) {
        if start > 0 {
            count[ids[start - 1]] -= 1;
            count[ids[start + width - 1]] += 1;
        }
        let present: Vec<usize> = (0..graphs.len()).filter(|&g| count[g] > 0).collect();
        let unreachable = match cache.get(&present) {
            Some(u) => u.clone(),
            None => {
                let refs: Vec<&Graph> = present.iter().map(|&g| &graphs[g]).collect();
                let u = Graph::union(&refs)?.unreachable_from_leader();
                cache.insert(present.clone(), u.clone());
                u
            }
        };
        if !unreachable.is_empty() {
            return Ok(Some(WindowFailure {
                from: start as f64 * dt,
                to: (start + width) as f64 * dt,
                graphs: present,
                unreachable,
            }));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn switching_graphs() -> Vec<Graph> {
        vec![
            Graph::parse(4, &["1<-0", "2<-1", "4<-3"]).unwrap(),
            Graph::parse(4, &["1<-0", "3<-2", "4<-1"]).unwrap(),
        ]
    }

    const ROUND: Schedule = Schedule::RoundRule {
        negative: 0,
        otherwise: 1,
    };

    #[test]
    fn sim3_switching_is_jointly_connected_over_one_second() {
        let g = switching_graphs();
        assert!(union_has_spanning_tree(&g, &ROUND, 1.0, 30.0, 1e-3).unwrap());
        // A window just longer than one dwell (0.5 s) always sees both graphs.
        assert!(union_has_spanning_tree(&g, &ROUND, 0.501, 30.0, 1e-3).unwrap());
        // A window of one dwell can sit inside one graph's half second.
        let fail = first_window_without_spanning_tree(&g, &ROUND, 0.5, 30.0, 1e-3)
            .unwrap()
            .unwrap();
        assert_eq!(fail.from, 0.0);
        assert!((fail.to - 0.5).abs() < 1e-12);
        assert_eq!(fail.graphs, vec![1]);
        assert_eq!(fail.unreachable, vec![2, 3]);
    }

    #[test]
    fn g1_alone_never_connects() {
        let g = switching_graphs();
        let fail = first_window_without_spanning_tree(&g, &Schedule::Fixed(0), 5.0, 30.0, 1e-2)
            .unwrap()
            .unwrap();
        assert_eq!(fail.graphs, vec![0]);
        assert_eq!(fail.unreachable, vec![3, 4]);
        // A window longer than the horizon is the whole horizon.
        assert!(!union_has_spanning_tree(&g, &Schedule::Fixed(0), 100.0, 1.0, 0.1).unwrap());
    }

    #[test]
    fn intervals_with_a_late_gap() {
        let g = switching_graphs();
        // Round-rule-like alternation up to t = 4, then only G2 from 4 on.
        let intervals = (0..4)
            .map(|k| crate::Interval {
                from: k as f64 + 0.5,
                to: k as f64 + 1.0,
                graph: 0,
            })
            .collect();
        let s = Schedule::Intervals {
            intervals,
            otherwise: 1,
        };
        let fail = first_window_without_spanning_tree(&g, &s, 1.0, 10.0, 1e-3)
            .unwrap()
            .unwrap();
        // The first window with no G1 sample starts just after G1's last sample at 3.999.
        assert!((fail.from - 4.0).abs() < 1e-9, "{}", fail.from);
        assert!(union_has_spanning_tree(&g, &s, 1.0, 4.0, 1e-3).unwrap());
    }

    #[test]
    fn errors() {
        let g = switching_graphs();
        assert_eq!(
            union_has_spanning_tree(&[], &ROUND, 1.0, 1.0, 0.1),
            Err(ConnectivityError::NoGraphs)
        );
        assert!(matches!(
            union_has_spanning_tree(&g, &Schedule::Fixed(2), 1.0, 1.0, 0.1),
            Err(ConnectivityError::Schedule(_))
        ));
        for (w, h, dt) in [
            (0.0, 1.0, 0.1),
            (1.0, -1.0, 0.1),
            (1.0, 1.0, 0.0),
            (f64::NAN, 1.0, 0.1),
        ] {
            assert!(matches!(
                union_has_spanning_tree(&g, &ROUND, w, h, dt),
                Err(ConnectivityError::BadSampling { .. })
            ));
        }
        assert!(matches!(
            union_has_spanning_tree(&g, &ROUND, 1.0, 1e9, 1e-3),
            Err(ConnectivityError::TooManySamples { .. })
        ));
        let mixed = vec![g[0].clone(), Graph::parse(3, &["1<-0"]).unwrap()];
        assert!(matches!(
            union_has_spanning_tree(&mixed, &ROUND, 1.0, 1.0, 0.1),
            Err(ConnectivityError::Graph(
                GraphError::FollowerMismatch { .. }
            ))
        ));
    }
}
