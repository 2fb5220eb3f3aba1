//! Switching schedules: which graph (an index into the scenario's list of graphs) is
//! in force at time `t` (thesis Thm 5.4 and section 5.5).

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A time span `[from, to)` during which `graph` is in force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub from: f64,
    pub to: f64,
    pub graph: usize,
}

/// Which graph is in force when. Graph ids index the scenario's list of graphs (from 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Schedule {
    /// One graph all the time.
    Fixed(usize),
    /// Thesis section 5.5: `negative` when `t - round(t) < 0`, else `otherwise`.
    /// `f64::round` rounds half away from zero (as MATLAB's `round`), so for `t >= 0`
    /// `negative` holds on `[k + 0.5, k + 1)` and `otherwise` on `[k, k + 0.5)`. For
    /// `t < 0` the same formula gives `negative` on `(k + 0.5, k + 1)` only: at `-0.5`,
    /// `round` goes to `-1` and `t - round(t) = 0.5`.
    RoundRule { negative: usize, otherwise: usize },
    /// `sequence` repeated with the given period, each graph in force for
    /// `period / sequence.len()`: graph `sequence[floor((t mod period) / (period / len))]`.
    Periodic { period: f64, sequence: Vec<usize> },
    /// The first interval `[from, to)` containing `t` decides; `otherwise` outside all.
    Intervals {
        intervals: Vec<Interval>,
        otherwise: usize,
    },
}

/// Why a schedule is unusable.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScheduleError {
    #[error(
        "the schedule uses graph {graph}, but only {n_graphs} graphs are defined (ids 0..{n_graphs})"
    )]
    GraphOutOfRange { graph: usize, n_graphs: usize },
    #[error("periodic schedule: period {period} must be positive and finite")]
    BadPeriod { period: f64 },
    #[error("periodic schedule: the graph sequence is empty")]
    EmptySequence,
    #[error("interval {index} [{from}, {to}): needs from < to and no NaN")]
    BadInterval { index: usize, from: f64, to: f64 },
    #[error("intervals {first} and {second} overlap")]
    OverlappingIntervals { first: usize, second: usize },
}

impl Schedule {
    /// The id of the graph in force at `t`.
    ///
    /// Total for every schedule, even one that fails [`Schedule::validate`]: an empty
    /// periodic sequence gives graph 0. Validate first.
    pub fn graph_at(&self, t: f64) -> usize {
        match self {
            Schedule::Fixed(g) => *g,
            // Thesis section 5.5, literally.
            Schedule::RoundRule {
                negative,
                otherwise,
            } => {
                if t - t.round() < 0.0 {
                    *negative
                } else {
                    *otherwise
                }
            }
            Schedule::Periodic { period, sequence } => {
                let Some(last) = sequence.len().checked_sub(1) else {
                    return 0;
                };
                let slot = period / sequence.len() as f64;
                let phase = t.rem_euclid(*period);
                // `as usize` saturates (NaN gives 0); `min` guards against a phase that
                // rounds up to exactly `period`.
                let k = ((phase / slot).floor() as usize).min(last);
                sequence[k]
            }
            Schedule::Intervals {
                intervals,
                otherwise,
            } => intervals
                .iter()
                .find(|i| i.from <= t && t < i.to)
                .map_or(*otherwise, |i| i.graph),
        }
    }

    /// The period after which the schedule repeats, if it is periodic.
    pub fn period(&self) -> Option<f64> {
        match self {
            Schedule::Fixed(_) | Schedule::Intervals { .. } => None,
            Schedule::RoundRule { .. } => Some(1.0),
            Schedule::Periodic { period, .. } => Some(*period),
        }
    }

    /// Every graph id the schedule can select, ascending, without repeats.
    pub fn graphs_used(&self) -> Vec<usize> {
        let mut ids = match self {
            Schedule::Fixed(g) => vec![*g],
            Schedule::RoundRule {
                negative,
                otherwise,
            } => vec![*negative, *otherwise],
            Schedule::Periodic { sequence, .. } => sequence.clone(),
            Schedule::Intervals {
                intervals,
                otherwise,
            } => intervals
                .iter()
                .map(|i| i.graph)
                .chain([*otherwise])
                .collect(),
        };
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Checks the schedule against the number of graphs defined: every id in
    /// `0..n_graphs`, a positive finite period, a non-empty sequence, intervals with
    /// `from < to` that do not overlap.
    pub fn validate(&self, n_graphs: usize) -> Result<(), ScheduleError> {
        match self {
            Schedule::Periodic { period, sequence } => {
                if !(period.is_finite() && *period > 0.0) {
                    return Err(ScheduleError::BadPeriod { period: *period });
                }
                if sequence.is_empty() {
                    return Err(ScheduleError::EmptySequence);
                }
            }
            Schedule::Intervals { intervals, .. } => {
                for (index, i) in intervals.iter().enumerate() {
                    // `!(a < b)` is also true for NaN.
                    if i.from.is_nan() || i.to.is_nan() || i.from >= i.to {
                        return Err(ScheduleError::BadInterval {
                            index,
                            from: i.from,
                            to: i.to,
                        });
                    }
                }
                let mut order: Vec<usize> = (0..intervals.len()).collect();
                order.sort_by(|&x, &y| intervals[x].from.total_cmp(&intervals[y].from));
                for pair in order.windows(2) {
                    let (x, y) = (pair[0], pair[1]);
                    if intervals[y].from < intervals[x].to {
                        return Err(ScheduleError::OverlappingIntervals {
                            first: x.min(y),
                            second: x.max(y),
                        });
                    }
                }
            }
            Schedule::Fixed(_) | Schedule::RoundRule { .. } => {}
        }
        match self.graphs_used().into_iter().find(|&g| g >= n_graphs) {
            Some(graph) => Err(ScheduleError::GraphOutOfRange { graph, n_graphs }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_rule_of_section_5_5() {
        let s = Schedule::RoundRule {
            negative: 1,
            otherwise: 2,
        };
        // Positive times: `otherwise` on [k, k + 0.5), `negative` on [k + 0.5, k + 1).
        for (t, g) in [
            (0.0, 2),
            (0.25, 2),
            (0.499, 2),
            (0.5, 1),
            (0.75, 1),
            (0.999, 1),
            (1.0, 2),
            (1.25, 2),
            (1.5, 1),
            (1.6, 1),
            (2.0, 2),
            (29.75, 1),
        ] {
            assert_eq!(s.graph_at(t), g, "t = {t}");
        }
        // Negative times: -0.25 - round(-0.25) = -0.25 < 0; round(-0.5) = -1, so
        // -0.5 itself and -0.75 give `otherwise`.
        for (t, g) in [
            (-0.25, 1),
            (-0.5, 2),
            (-0.75, 2),
            (-1.0, 2),
            (-1.25, 1),
            (-1.5, 2),
        ] {
            assert_eq!(s.graph_at(t), g, "t = {t}");
        }
        assert_eq!(s.period(), Some(1.0));
        assert_eq!(s.graphs_used(), vec![1, 2]);
        assert!(s.validate(3).is_ok());
        assert_eq!(
            s.validate(2),
            Err(ScheduleError::GraphOutOfRange {
                graph: 2,
                n_graphs: 2
            })
        );
    }

    #[test]
    fn round_rule_on_the_engine_time_grid() {
        // t_k = k dt with dt = 1 ms: 500 ticks of each graph per second.
        let s = Schedule::RoundRule {
            negative: 0,
            otherwise: 1,
        };
        let n0 = (0..1000)
            .filter(|&k| s.graph_at(k as f64 * 1e-3) == 0)
            .count();
        assert_eq!(n0, 500);
        assert_eq!(s.graph_at(499.0 * 1e-3), 1);
        assert_eq!(s.graph_at(500.0 * 1e-3), 0);
    }

    #[test]
    fn fixed() {
        let s = Schedule::Fixed(3);
        assert_eq!(s.graph_at(-5.0), 3);
        assert_eq!(s.graph_at(1e9), 3);
        assert_eq!(s.period(), None);
        assert_eq!(s.graphs_used(), vec![3]);
        assert!(s.validate(4).is_ok());
        assert!(s.validate(3).is_err());
    }

    #[test]
    fn periodic() {
        let s = Schedule::Periodic {
            period: 3.0,
            sequence: vec![2, 0, 2],
        };
        for (t, g) in [
            (0.0, 2),
            (0.99, 2),
            (1.0, 0),
            (1.5, 0),
            (2.0, 2),
            (2.999, 2),
            (3.0, 2),
            (4.2, 0),
            (-0.5, 2),
            (-1.5, 0),
        ] {
            assert_eq!(s.graph_at(t), g, "t = {t}");
        }
        assert_eq!(s.period(), Some(3.0));
        assert_eq!(s.graphs_used(), vec![0, 2]);
        assert!(s.validate(3).is_ok());
        let bad =
            |period: f64, sequence: Vec<usize>| Schedule::Periodic { period, sequence }.validate(5);
        assert_eq!(
            bad(0.0, vec![1]),
            Err(ScheduleError::BadPeriod { period: 0.0 })
        );
        assert!(matches!(
            bad(-1.0, vec![1]),
            Err(ScheduleError::BadPeriod { .. })
        ));
        assert!(matches!(
            bad(f64::NAN, vec![1]),
            Err(ScheduleError::BadPeriod { .. })
        ));
        assert!(matches!(
            bad(f64::INFINITY, vec![1]),
            Err(ScheduleError::BadPeriod { .. })
        ));
        assert_eq!(bad(1.0, vec![]), Err(ScheduleError::EmptySequence));
        assert!(bad(1.0, vec![7]).is_err());
        let empty = Schedule::Periodic {
            period: 1.0,
            sequence: vec![],
        };
        assert_eq!(empty.graph_at(0.3), 0);
    }

    #[test]
    fn intervals() {
        let s = Schedule::Intervals {
            intervals: vec![
                Interval {
                    from: 5.0,
                    to: 10.0,
                    graph: 1,
                },
                Interval {
                    from: 0.0,
                    to: 2.0,
                    graph: 2,
                },
            ],
            otherwise: 0,
        };
        for (t, g) in [
            (-1.0, 0),
            (0.0, 2),
            (1.9, 2),
            (2.0, 0),
            (4.9, 0),
            (5.0, 1),
            (9.99, 1),
            (10.0, 0),
        ] {
            assert_eq!(s.graph_at(t), g, "t = {t}");
        }
        assert_eq!(s.period(), None);
        assert_eq!(s.graphs_used(), vec![0, 1, 2]);
        assert!(s.validate(3).is_ok());
        assert!(s.validate(2).is_err());

        let with = |intervals: Vec<(f64, f64)>| Schedule::Intervals {
            intervals: intervals
                .into_iter()
                .map(|(from, to)| Interval { from, to, graph: 0 })
                .collect(),
            otherwise: 0,
        };
        // Touching intervals are fine, an open end too.
        assert!(
            with(vec![(0.0, 1.0), (1.0, 2.0), (2.0, f64::INFINITY)])
                .validate(1)
                .is_ok()
        );
        assert!(matches!(
            with(vec![(2.0, 1.0)]).validate(1),
            Err(ScheduleError::BadInterval { index: 0, .. })
        ));
        assert!(matches!(
            with(vec![(0.0, 1.0), (1.0, 1.0)]).validate(1),
            Err(ScheduleError::BadInterval { index: 1, .. })
        ));
        assert!(matches!(
            with(vec![(0.0, f64::NAN)]).validate(1),
            Err(ScheduleError::BadInterval { .. })
        ));
        let overlap = with(vec![(3.0, 6.0), (0.0, 1.0), (5.0, 8.0)]).validate(1);
        assert_eq!(
            overlap,
            Err(ScheduleError::OverlappingIntervals {
                first: 0,
                second: 2
            })
        );
        assert_eq!(
            overlap.unwrap_err().to_string(),
            "intervals 0 and 2 overlap"
        );
    }
}
