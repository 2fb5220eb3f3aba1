//! The checks of [`validate`](super::validate), one function per concern, each adding
//! its findings in the order `cohort validate` prints them.

use cohort_agents::{LawSpec, rate_demands};
use cohort_leader::Trajectory;
use cohort_topology::{
    FaultTarget, Graph, GraphReport, Interval, MAX_VEHICLES, Schedule, unreachable_in_masks,
};

use super::{
    Findings, GainReport, LARGE_RECORDING_BYTES, LONG_RUN_TICKS, NamedGraphReport, Severity,
};
use super::{ids, round_sig, vehicles_phrase};
use crate::error::number;
use crate::resolve::Resolved;

/// Leader-rate sampling stops refining beyond this many samples (a long run is
/// sampled more coarsely than `dt`, keeping `validate` fast).
const MAX_RATE_SAMPLES: u64 = 1_000_000;

/// Estimated bytes of one float column of `trajectory.csv` (shortest round-trip form,
/// e.g. `-0.12345678901234567`, and a comma).
const FLOAT_COLUMN_BYTES: f64 = 25.0;

/// Estimated bytes of one integer column (`tick`, `vehicle`, `lost`).
const INT_COLUMN_BYTES: f64 = 10.0;

/// The scenario's graphs as the graph checks see them: each one's report, the ones the
/// schedule uses and, for more than one, their union.
pub(super) struct Graphs<'a> {
    r: &'a Resolved,
    pub reports: Vec<NamedGraphReport>,
    /// Ids of the graphs the schedule selects.
    pub used: Vec<usize>,
    /// Union of the used graphs (weight = max), when more than one is used.
    pub union: Option<GraphReport>,
}

impl<'a> Graphs<'a> {
    pub(super) fn new(r: &'a Resolved) -> Self {
        let reports: Vec<NamedGraphReport> = r
            .graphs
            .iter()
            .map(|(name, g)| NamedGraphReport {
                name: name.clone(),
                report: g.report(),
            })
            .collect();
        let used = r.schedule.graphs_used();
        let used_graphs: Vec<&Graph> = used
            .iter()
            .filter_map(|&i| r.graphs.get(i).map(|(_, g)| g))
            .collect();
        let union = if used_graphs.len() > 1 {
            Graph::union(&used_graphs).ok().map(|g| g.report())
        } else {
            None
        };
        Graphs {
            r,
            reports,
            used,
            union,
        }
    }

    /// The graph's name, or `#i` for an id the scenario does not define.
    pub(super) fn name_of(&self, i: usize) -> String {
        self.r
            .graphs
            .get(i)
            .map_or_else(|| format!("#{i}"), |(n, _)| n.clone())
    }

    fn report_of(&self, i: usize) -> Option<&GraphReport> {
        self.reports.get(i).map(|g| &g.report)
    }

    /// `G misses 2, 3`: the vehicles graph `i` cuts off from the leader.
    fn missing(&self, i: usize) -> String {
        let rep = self.report_of(i);
        format!(
            "{} misses {}",
            self.name_of(i),
            rep.map_or_else(String::new, |rep| ids(&rep.unreachable))
        )
    }
}

/// `too-many-vehicles`: more vehicles than the IPC messages hold.
pub(super) fn fleet_size(r: &Resolved, found: &mut Findings) {
    if r.vehicles > MAX_VEHICLES {
        found.warn(
            "too-many-vehicles",
            Severity::Warning,
            format!(
                "{} vehicles, but the IPC messages hold at most {MAX_VEHICLES}: the \
                 multi-process engine cannot run this scenario",
                r.vehicles
            ),
        );
    }
}

/// Findings about the size of the run: its tick count and the recorded
/// `trajectory.csv`. Sizes are in f64: `ticks * rows` may not fit a u64.
pub(super) fn run_size(r: &Resolved, found: &mut Findings) {
    if r.ticks > LONG_RUN_TICKS {
        found.warn(
            "long-run",
            Severity::Warning,
            format!(
                "timing.duration / timing.dt = {} / {} = {} ticks, more than {LONG_RUN_TICKS}: \
                 at the tens of thousands of ticks per second a lockstep run makes, that is \
                 hours or more; use a shorter duration (timing.duration or --duration) or a \
                 longer timing.dt",
                number(r.duration),
                number(r.dt),
                r.ticks
            ),
        );
    }
    let per_tick = (r.vehicles + 1) as f64;
    let row = row_bytes(r);
    let bytes = recorded_rows(r.ticks, r.record_every) * per_tick * row;
    if bytes > LARGE_RECORDING_BYTES as f64 {
        // The smallest record_every that brings the estimate under the threshold.
        let rows_allowed = LARGE_RECORDING_BYTES as f64 / (per_tick * row) - 1.0;
        let every = (r.ticks as f64 / rows_allowed.max(1.0)).ceil().max(1.0);
        found.warn(
            "large-recording",
            Severity::Warning,
            format!(
                "trajectory.csv would be about {} GB, more than {} GB: {} rows of about \
                 {row} bytes ({} recorded ticks = ticks / record_every + 1 = {} / {} + 1, \
                 times {} vehicles and the leader); record fewer ticks with \
                 timing.record_every (or --record-every; {} or more stays under {} GB), \
                 use a shorter duration, or write [output] format = \"parquet\" (about 4x \
                 smaller)",
                approx(bytes / 1e9),
                LARGE_RECORDING_BYTES / 1_000_000_000,
                approx(recorded_rows(r.ticks, r.record_every) * per_tick),
                approx(recorded_rows(r.ticks, r.record_every)),
                r.ticks,
                r.record_every,
                r.vehicles,
                every as u64,
                LARGE_RECORDING_BYTES / 1_000_000_000,
            ),
        );
    }
}

/// Rows per vehicle of `trajectory.csv`: every `record_every`-th tick and the last.
fn recorded_rows(ticks: u64, record_every: u64) -> f64 {
    (ticks / record_every.max(1)) as f64 + 1.0
}

/// Estimated bytes of one `trajectory.csv` row, from the model's columns (see
/// `cohort-engine`'s recorder), the `lost` column and the law's extra columns.
fn row_bytes(r: &Resolved) -> f64 {
    // `t`, the state, input(s), reference and both errors.
    let floats = match r.model {
        cohort_plant::Model::SingleIntegrator => 6,
        cohort_plant::Model::DoubleIntegrator => 8,
        cohort_plant::Model::Unicycle => 11,
        cohort_plant::Model::DynamicUnicycle(_) => 13,
        cohort_plant::Model::CarLike(_) => 12,
    } + cohort_agents::Agent::extra_columns(&r.law).len();
    let ints = if r.faults.can_lose_vehicles() { 3 } else { 2 };
    floats as f64 * FLOAT_COLUMN_BYTES + ints as f64 * INT_COLUMN_BYTES
}

/// `settle-after-end`: the bounds are to hold from after the end of the run.
pub(super) fn settle_time(r: &Resolved, found: &mut Findings) {
    if let Some(settle) = r.settle_time
        && settle > r.duration
    {
        found.warn(
            "settle-after-end",
            Severity::Warning,
            format!(
                "check.settle_time = {settle} s is after the end of the run \
                     (duration = {} s): the bound cannot be checked",
                r.duration
            ),
        );
    }
}

/// `unused-graph`: a graph the schedule never selects.
pub(super) fn unused_graphs(r: &Resolved, cx: &Graphs, found: &mut Findings) {
    for (i, (name, _)) in r.graphs.iter().enumerate() {
        if !cx.used.contains(&i) {
            found.warn(
                "unused-graph",
                Severity::Note,
                format!("graph {name} is defined but the schedule never selects it"),
            );
        }
    }
}

/// Whether the leader reaches every vehicle: through the one graph, through the union
/// over a switching schedule's period, or through the graph in force at the end.
pub(super) fn connectivity(r: &Resolved, cx: &Graphs, found: &mut Findings) {
    match &r.schedule {
        Schedule::Fixed(g) => fixed_graph(cx, *g, found),
        Schedule::RoundRule { .. } | Schedule::Periodic { .. } => {
            switching_union(r, cx, found);
            switch_rate(r, found);
        }
        Schedule::Intervals {
            intervals,
            otherwise,
        } => final_graph(r, cx, intervals, *otherwise, found),
    }
}

/// `no-spanning-tree` of a fixed graph.
fn fixed_graph(cx: &Graphs, g: usize, found: &mut Findings) {
    if let Some(rep) = cx.report_of(g).filter(|rep| !rep.spanning_tree) {
        found.warn(
            "no-spanning-tree",
            Severity::Warning,
            format!(
                "graph {} has no spanning tree rooted at the leader: {} never hear \
                 from it, directly or through others, so tracking is impossible",
                cx.name_of(g),
                vehicles_phrase(&rep.unreachable)
            ),
        );
    }
}

/// `no-spanning-tree` of a switching schedule's union, else `union-spanning-tree-only`
/// when some of its graphs lack a spanning tree that the union has.
fn switching_union(r: &Resolved, cx: &Graphs, found: &mut Findings) {
    let period = r.schedule.period().unwrap_or(f64::NAN);
    let lacking: Vec<usize> = cx
        .used
        .iter()
        .copied()
        .filter(|&i| cx.report_of(i).is_some_and(|rep| !rep.spanning_tree))
        .collect();
    // A schedule that uses one graph only is its own union.
    let combined = cx
        .union
        .clone()
        .or_else(|| cx.used.first().and_then(|&i| cx.report_of(i).cloned()));
    let union_ok = combined.as_ref().is_none_or(|u| u.spanning_tree);
    if !union_ok {
        let unreachable = combined.map_or_else(Vec::new, |u| u.unreachable);
        found.warn(
            "no-spanning-tree",
            Severity::Warning,
            format!(
                "no graph of the schedule has a spanning tree rooted at the leader, \
                 and even their union over each {period} s period has none: {} \
                 never hear from it, so tracking is impossible",
                vehicles_phrase(&unreachable)
            ),
        );
    } else if !lacking.is_empty() {
        let which: Vec<String> = lacking.iter().map(|&i| cx.missing(i)).collect();
        let lead = if lacking.len() == cx.used.len() {
            "no single graph has a spanning tree rooted at the leader"
        } else {
            "not every graph has a spanning tree rooted at the leader"
        };
        found.warn(
            "union-spanning-tree-only",
            Severity::Note,
            format!(
                "{lead} ({}), but their union over each {period} s period does: \
                 Thm 5.4 still applies (jointly connected switching graphs)",
                which.join("; ")
            ),
        );
    }
}

/// `switch-faster-than-dt`: a periodic schedule's slot shorter than one step.
fn switch_rate(r: &Resolved, found: &mut Findings) {
    if let Schedule::Periodic { period, sequence } = &r.schedule {
        let slot = period / sequence.len().max(1) as f64;
        if slot < r.dt {
            found.warn(
                "switch-faster-than-dt",
                Severity::Warning,
                format!(
                    "each graph is in force for {slot} s, less than one step \
                     (dt = {} s): the run samples the schedule and skips graphs",
                    r.dt
                ),
            );
        }
    }
}

/// `final-graph-no-spanning-tree` of the graph in force at the end of an intervals
/// schedule, else `union-spanning-tree-only` when some graph cuts vehicles off for a
/// while.
fn final_graph(
    r: &Resolved,
    cx: &Graphs,
    intervals: &[Interval],
    otherwise: usize,
    found: &mut Findings,
) {
    // After the last interval ends, `otherwise` holds for the rest of the run:
    // that graph decides convergence.
    let end = intervals.iter().map(|i| i.to).fold(0.0, f64::max);
    let last = if end < r.duration {
        otherwise
    } else {
        r.schedule.graph_at(r.duration)
    };
    match cx.report_of(last) {
        Some(rep) if !rep.spanning_tree => found.warn(
            "final-graph-no-spanning-tree",
            Severity::Warning,
            format!(
                "graph {} is in force at the end of the run and has no spanning tree \
                 rooted at the leader: {} cannot track",
                cx.name_of(last),
                vehicles_phrase(&rep.unreachable)
            ),
        ),
        _ => {
            let lacking: Vec<String> = cx
                .used
                .iter()
                .filter(|&&i| cx.report_of(i).is_some_and(|rep| !rep.spanning_tree))
                .map(|&i| cx.missing(i))
                .collect();
            if !lacking.is_empty() {
                found.warn(
                    "union-spanning-tree-only",
                    Severity::Note,
                    format!(
                        "some graphs have no spanning tree rooted at the leader ({}); \
                         while they are in force the cut-off vehicles drift, and \
                         tracking resumes under graph {}",
                        lacking.join("; "),
                        cx.name_of(last)
                    ),
                );
            }
        }
    }
}

/// `no-leader-link`: the single-vehicle law (Thm 4.4) uses the leader's full
/// reference directly, so every vehicle needs a link from the leader.
pub(super) fn leader_links(r: &Resolved, cx: &Graphs, found: &mut Findings) {
    if matches!(r.law, LawSpec::SingleVehicle { .. }) {
        for &i in &cx.used {
            let Some((name, g)) = r.graphs.get(i) else {
                continue;
            };
            let cut: Vec<usize> = (1..=g.followers())
                .filter(|&j| g.leader_weight(j) <= 0.0)
                .collect();
            if !cut.is_empty() {
                found.warn(
                    "no-leader-link",
                    Severity::Warning,
                    format!(
                        "the single-vehicle law (Thm 4.4) needs the leader's reference, but \
                         in graph {name} {} receive nothing from the leader (add \"j<-0\")",
                        vehicles_phrase(&cut)
                    ),
                );
            }
        }
    }
}

/// `leader-not-turning`: the chained-form laws need a persistently turning leader.
pub(super) fn leader_turning(r: &Resolved, found: &mut Findings) {
    let chained = matches!(
        r.law,
        LawSpec::SingleVehicle { .. } | LawSpec::Cascade { .. } | LawSpec::Novel { .. }
    );
    if chained && !r.trajectory.is_scalar() && !r.trajectory.persistently_turning(r.duration) {
        let what = if matches!(r.trajectory, Trajectory::Line { .. }) {
            "the leader drives a straight line (w0 = 0)"
        } else {
            "the leader does not turn over the run (w0 ~ 0)"
        };
        found.warn(
            "leader-not-turning",
            Severity::Warning,
            format!(
                "{what}: with u10 = w0 = 0 the chained-form coordinate q3 is not steerable, \
                 so the {} law cannot remove the lateral error (Ch. 4 needs a persistently \
                 turning leader)",
                r.law.name()
            ),
        );
    }
}

/// `turn-below-car-radius`: a car cannot turn tighter than l / tan(phi_max).
pub(super) fn car_turning_radius(r: &Resolved, found: &mut Findings) {
    if let cohort_plant::Model::CarLike(car) = &r.model {
        let (radius, at) = tightest_turn(r);
        let min = car.min_turning_radius();
        if radius < min {
            found.warn(
                "turn-below-car-radius",
                Severity::Warning,
                format!(
                    "the leader's path turns with radius {} m (at t = {} s), below the \
                     cars' smallest turning radius l / tan(phi_max) = {} m (car.wheelbase = \
                     {}, car.phi_max = {}): the followers' references, the leader's path \
                     shifted by the formation offsets, have the same radius, so the steering \
                     limit bites and the formation cannot be tracked; expect a persistent error",
                    round_sig(radius),
                    round_sig(at),
                    round_sig(min),
                    car.wheelbase,
                    car.phi_max
                ),
            );
        }
    }
}

/// Findings about `[safety]` with the filter on. `safety-formation`: two formation slots
/// closer than `D + 2 l`, the distance the filter keeps between look-ahead points (in
/// formation every vehicle has the leader's heading, so the points are as far apart as
/// the slots): the filter holds the vehicles off their slots. `safety-car-body`: a car's
/// body reaches a wheelbase ahead of the rear axle the filter keeps `D` around, so with
/// `D` below the wheelbase two cars' fronts can touch while the axles are `D` apart.
pub(super) fn safety(r: &Resolved, found: &mut Findings) {
    let Some(spec) = &r.safety.filter else {
        return;
    };
    let ds = spec.lookahead_distance();
    let nearest = r
        .offsets
        .iter()
        .enumerate()
        .flat_map(|(i, a)| {
            r.offsets[i + 1..]
                .iter()
                .enumerate()
                .map(move |(k, b)| ((a[0] - b[0]).hypot(a[1] - b[1]), i + 1, i + k + 2))
        })
        .min_by(|x, y| x.0.total_cmp(&y.0));
    if let Some((d, i, j)) = nearest.filter(|&(d, _, _)| d < ds) {
        found.warn(
            "safety-formation",
            Severity::Warning,
            format!(
                "the slots of vehicles {i} and {j} are {} m apart, less than the {} m \
                 (safety.distance + 2 safety.lookahead) the safety filter keeps between \
                 look-ahead points: the filter holds them off the formation; expect a \
                 persistent error",
                round_sig(d),
                round_sig(ds)
            ),
        );
    }
    if let cohort_plant::Model::CarLike(car) = &r.model
        && spec.distance < car.wheelbase
    {
        found.warn(
            "safety-car-body",
            Severity::Note,
            format!(
                "safety.distance = {} m is below car.wheelbase = {} m: the filter keeps the \
                 rear axles that far apart, but a car's body reaches a wheelbase ahead of \
                 its rear axle, so two cars' fronts can touch",
                spec.distance, car.wheelbase
            ),
        );
    }
}

/// Findings about `[faults]`: survivors the disabled vehicles cut off from the leader,
/// and events that never happen.
pub(super) fn faults(r: &Resolved, used: &[usize], found: &mut Findings) {
    let plan = &r.faults;
    for (i, e) in plan.events.iter().enumerate() {
        if e.at >= r.duration {
            found.warn(
                "fault-after-end",
                Severity::Note,
                format!(
                    "faults.events[{i}] starts at t = {} s, not before the end of the run \
                     (duration = {} s): it never happens",
                    e.at, r.duration
                ),
            );
        }
    }
    let disabled: Vec<usize> = plan
        .events
        .iter()
        .filter(|e| e.at < r.duration)
        .filter_map(|e| match e.target {
            FaultTarget::Vehicle(j) => Some(j),
            FaultTarget::Link(_) => None,
        })
        .collect();
    if disabled.is_empty() {
        return;
    }
    let all = if r.vehicles >= 64 {
        u64::MAX
    } else {
        (1u64 << r.vehicles) - 1
    };
    let alive = disabled.iter().fold(all, |m, &j| m & !(1u64 << (j - 1)));
    for &g in used {
        let Some((name, graph)) = r.graphs.get(g) else {
            continue;
        };
        let mut links = vec![0u64; r.vehicles];
        let mut leader = 0u64;
        for e in graph.edges() {
            if e.sender == 0 {
                leader |= 1 << (e.receiver - 1);
            } else {
                links[e.receiver - 1] |= 1 << (e.sender - 1);
            }
        }
        let cut = unreachable_in_masks(&links, leader, alive);
        if cut != 0 {
            let cut: Vec<usize> = (1..=r.vehicles)
                .filter(|j| cut >> (j - 1) & 1 == 1)
                .collect();
            found.warn(
                "vehicle-loss-cuts-off",
                Severity::Warning,
                format!(
                    "once {} {} disabled, graph {name} has no spanning tree over the \
                     survivors: {} no longer hear from the leader",
                    vehicles_phrase(&disabled),
                    if disabled.len() == 1 { "is" } else { "are" },
                    vehicles_phrase(&cut)
                ),
            );
        }
    }
}

/// `gain-below-rate`: a sign gain that does not beat the leader's rate it must exceed.
pub(super) fn gains(gains: &[GainReport], found: &mut Findings) {
    for g in gains.iter().filter(|g| !g.ok) {
        let relation = if g.value < g.demand {
            "below"
        } else {
            "only equal to"
        };
        found.warn(
            "gain-below-rate",
            Severity::Warning,
            format!(
                "{} = {} is {relation} sup {} = {} over the run (reached at t = {} s): the \
                 sliding-mode estimator cannot follow the leader, expect a persistent error",
                g.key,
                g.value,
                g.why,
                round_sig(g.demand),
                round_sig(g.at)
            ),
        );
    }
}

/// Three significant digits, in exponent form past a million (a size estimate, not a
/// measurement).
fn approx(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        format!("{x}")
    } else if x.abs() < 1e6 {
        let digits = (2 - x.abs().log10().floor() as i32).max(0);
        let scale = 10f64.powi(digits);
        format!("{}", (x * scale).round() / scale)
    } else {
        format!("{x:.2e}")
    }
}

/// Calls `f` on the leader's sample at every `stride`-th tick of the run and at the last
/// one, at most about [`MAX_RATE_SAMPLES`] of them.
fn for_each_leader_sample(r: &Resolved, mut f: impl FnMut(f64, &cohort_leader::LeaderSample)) {
    let stride = r.ticks.div_ceil(MAX_RATE_SAMPLES).max(1);
    let mut k = 0;
    loop {
        let t = k as f64 * r.dt;
        f(t, &r.trajectory.sample(t));
        if k >= r.ticks {
            break;
        }
        k = (k + stride).min(r.ticks);
    }
}

/// The tightest turn of the leader's path over the run, `(radius, t)`: `|v0 / w0|`, 0
/// where it turns on the spot. A follower's reference is the leader's path shifted by
/// its constant offset (docs/control-laws.md §1), so it has the same radius.
fn tightest_turn(r: &Resolved) -> (f64, f64) {
    let mut tightest = (f64::INFINITY, 0.0);
    for_each_leader_sample(r, |t, s| {
        let [v, w] = s.vel;
        if w.abs() > 1e-12 {
            let radius = (v / w).abs();
            if radius < tightest.0 {
                tightest = (radius, t);
            }
        }
    });
    tightest
}

pub(super) fn gain_reports(r: &Resolved) -> Vec<GainReport> {
    let mut out: Vec<GainReport> = Vec::new();
    for_each_leader_sample(r, |t, sample| {
        for d in rate_demands(&r.law, sample) {
            let key = format!("law.{}", d.gain);
            match out.iter_mut().find(|g| g.key == key) {
                Some(g) => {
                    if d.demand > g.demand {
                        g.demand = d.demand;
                        g.at = t;
                    }
                }
                None => out.push(GainReport {
                    key,
                    value: d.value,
                    demand: if d.demand.is_nan() { 0.0 } else { d.demand },
                    at: t,
                    why: d.why,
                    ok: true,
                }),
            }
        }
    });
    for g in &mut out {
        // Rates below 1e-12 are rounding noise of a constant leader value: nothing to
        // beat, even for a zero gain.
        g.ok = g.demand <= 1e-12 || g.value > g.demand;
    }
    out
}
