//! `[graph]`, `[graphs.NAME]` and `[schedule]`: the communication graphs (edges within
//! the fleet, none repeated) and which of them is in force when.

use cohort_topology::{Edge, Graph, GraphError, Interval, Schedule, ScheduleError};
use serde_spanned::Spanned;

use super::check::{Result, err, finite, only_keys_of, positive, required};
use crate::error::suggest;
use crate::schema::{GraphSection, Scenario, ScheduleKind, ScheduleSection};

impl Scenario {
    /// The named graphs (a single `[graph]` is `G`) and the schedule over them.
    pub(super) fn graphs_and_schedule(&self, m: usize) -> Result<(Vec<(String, Graph)>, Schedule)> {
        match (&self.graph, &self.graphs) {
            (None, None) => Err(err(
                "graph",
                None,
                "no communication graph: add [graph] edges = [\"1<-0\", ...], or named \
                 [graphs.NAME] tables and a [schedule]",
            )),
            (Some(_), Some(_)) => Err(err(
                "graphs",
                None,
                "both [graph] and [graphs.*]: use [graph] for one fixed graph, or \
                 [graphs.NAME] with a [schedule] to switch between several",
            )),
            (Some(g), None) => {
                if self.schedule.is_some() {
                    return Err(err(
                        "schedule",
                        None,
                        "a schedule switches between named graphs: define them as \
                         [graphs.NAME] instead of [graph]",
                    ));
                }
                Ok((
                    vec![("G".to_owned(), build_graph("graph", g, m)?)],
                    Schedule::Fixed(0),
                ))
            }
            (None, Some(named)) => {
                if named.0.is_empty() {
                    return Err(err("graphs", None, "no graphs defined under [graphs]"));
                }
                let mut graphs = Vec::with_capacity(named.0.len());
                for (name, g) in &named.0 {
                    let key = format!("graphs.{}", crate::locate::key_segment(name));
                    graphs.push((name.clone(), build_graph(&key, g, m)?));
                }
                let names: Vec<&str> = graphs.iter().map(|(n, _)| n.as_str()).collect();
                let schedule = match &self.schedule {
                    Some(s) => schedule(s, &names)?,
                    None if names.len() == 1 => Schedule::Fixed(0),
                    None => {
                        return Err(err(
                            "schedule",
                            None,
                            format!(
                                "{} graphs are defined ({}) but no [schedule] says which is \
                                 in force when",
                                names.len(),
                                names.join(", ")
                            ),
                        ));
                    }
                };
                Ok((graphs, schedule))
            }
        }
    }
}

fn build_graph(key: &str, g: &GraphSection, m: usize) -> Result<Graph> {
    let mut edges: Vec<Edge> = Vec::with_capacity(g.edges.get_ref().len());
    for (i, text) in g.edges.get_ref().iter().enumerate() {
        let ekey = format!("{key}.edges[{i}]");
        let edge = cohort_topology::parse_edge(text.get_ref())
            .map_err(|e| err(&ekey, Some(text.span()), e.to_string()))?;
        for (role, v) in [("receiver", edge.receiver), ("sender", edge.sender)] {
            if v > m {
                return Err(err(
                    &ekey,
                    Some(text.span()),
                    format!(
                        "edge \"{}\" names vehicle {v} as {role}, but there are only {m} \
                         (agents.count = {m}; 0 is the leader)",
                        text.get_ref()
                    ),
                ));
            }
        }
        // Point at the second occurrence of a duplicate, not at the whole list.
        if let Some(j) = edges
            .iter()
            .position(|e| e.receiver == edge.receiver && e.sender == edge.sender)
        {
            return Err(err(
                &ekey,
                Some(text.span()),
                format!(
                    "edge \"{}\" repeats edges[{j}] (\"{}\")",
                    text.get_ref(),
                    g.edges.get_ref()[j].get_ref()
                ),
            ));
        }
        edges.push(edge);
    }
    Graph::from_edges(m, &edges).map_err(|e| {
        let span = match &e {
            GraphError::NoFollowers | GraphError::TooManyFollowers { .. } => None,
            _ => Some(g.edges.span()),
        };
        err(format!("{key}.edges"), span, e.to_string())
    })
}

fn schedule(s: &ScheduleSection, names: &[&str]) -> Result<Schedule> {
    let kind = s.kind.get_ref().as_str();
    let kspan = s.kind.span();
    only_keys_of("schedule", kind, &s.present())?;
    let index = |key: &str, v: &Spanned<String>| -> Result<usize> {
        let name = v.get_ref();
        names.iter().position(|n| n == name).ok_or_else(|| {
            let mut message = format!(
                "unknown graph `{name}`; the graphs defined are {}",
                names.join(", ")
            );
            if let Some(s) = suggest(name, names) {
                message.push_str(&format!(" (did you mean `{s}`?)"));
            }
            err(key, Some(v.span()), message)
        })
    };
    let named = |name: &str, v: &Option<Spanned<String>>| -> Result<usize> {
        index(
            &format!("schedule.{name}"),
            required("schedule", name, v, kind, &kspan)?,
        )
    };
    let schedule = match s.kind.get_ref() {
        ScheduleKind::Fixed => Schedule::Fixed(named("graph", &s.graph)?),
        ScheduleKind::RoundRule => Schedule::RoundRule {
            negative: named("negative", &s.negative)?,
            otherwise: named("otherwise", &s.otherwise)?,
        },
        ScheduleKind::Periodic => {
            let period = positive(
                "schedule.period",
                required("schedule", "period", &s.period, kind, &kspan)?,
            )?;
            let seq = required("schedule", "sequence", &s.sequence, kind, &kspan)?;
            if seq.get_ref().is_empty() {
                return Err(err(
                    "schedule.sequence",
                    Some(seq.span()),
                    "the sequence of graphs is empty",
                ));
            }
            let sequence = seq
                .get_ref()
                .iter()
                .enumerate()
                .map(|(i, v)| index(&format!("schedule.sequence[{i}]"), v))
                .collect::<Result<Vec<_>>>()?;
            Schedule::Periodic { period, sequence }
        }
        ScheduleKind::Intervals => {
            let list = required("schedule", "intervals", &s.intervals, kind, &kspan)?;
            let mut intervals = Vec::with_capacity(list.get_ref().len());
            for (i, iv) in list.get_ref().iter().enumerate() {
                let key = format!("schedule.intervals[{i}]");
                intervals.push(Interval {
                    from: finite(&format!("{key}.from"), &iv.from)?,
                    to: finite(&format!("{key}.to"), &iv.to)?,
                    graph: index(&format!("{key}.graph"), &iv.graph)?,
                });
            }
            Schedule::Intervals {
                intervals,
                otherwise: named("otherwise", &s.otherwise)?,
            }
        }
    };
    schedule.validate(names.len()).map_err(|e| {
        let key = match &e {
            ScheduleError::BadInterval { index, .. } => format!("schedule.intervals[{index}]"),
            ScheduleError::OverlappingIntervals { second, .. } => {
                format!("schedule.intervals[{second}]")
            }
            ScheduleError::BadPeriod { .. } => "schedule.period".to_owned(),
            ScheduleError::EmptySequence => "schedule.sequence".to_owned(),
            ScheduleError::GraphOutOfRange { .. } => "schedule".to_owned(),
        };
        err(key, None, e.to_string())
    })?;
    Ok(schedule)
}
