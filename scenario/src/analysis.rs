//! Validation of a resolved scenario: graph reports (eigenvalues of `H`, spanning tree),
//! the union over a switching schedule's period, the sliding-mode gains against the
//! leader's rates over the run, and warnings that say why something will not work.
//!
//! Nothing here rejects a scenario: negative controls (a graph without a spanning tree,
//! a sign gain below the leader's rate) are legitimate experiments. The warnings make
//! sure nobody runs one by accident. `cohort validate` prints [`Analysis`] as text.

use std::fmt;

use cohort_agents::{LawSpec, TorqueLaw, rate_demands};
use cohort_leader::Trajectory;
use cohort_topology::{
    FaultPlan, FaultTarget, Graph, GraphReport, MAX_VEHICLES, OnDisable, OnVehicleLoss, Schedule,
    unreachable_in_masks,
};

use crate::error::number;
use crate::resolve::Resolved;
use crate::schema::Expect;

/// Leader-rate sampling stops refining beyond this many samples (a long run is
/// sampled more coarsely than `dt`, keeping `validate` fast).
const MAX_RATE_SAMPLES: u64 = 1_000_000;

/// A run of more ticks than this gets the `long-run` warning: at the tens of thousands
/// of ticks per second a lockstep run of a few vehicles makes (BENCHMARKS.md), hours.
pub const LONG_RUN_TICKS: u64 = 100_000_000;

/// A run whose `trajectory.csv` would be larger than this many bytes (estimated) gets
/// the `large-recording` warning.
pub const LARGE_RECORDING_BYTES: u64 = 10_000_000_000;

/// Estimated bytes of one float column of `trajectory.csv` (shortest round-trip form,
/// e.g. `-0.12345678901234567`, and a comma).
const FLOAT_COLUMN_BYTES: f64 = 25.0;

/// Estimated bytes of one integer column (`tick`, `vehicle`, `lost`).
const INT_COLUMN_BYTES: f64 = 10.0;

/// How serious a [`Warning`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Worth knowing; the scenario works as the theory says.
    Note,
    /// The run will probably not do what a reader expects.
    Warning,
}

/// One finding, with a stable `code` for tools and tests and a message saying why.
///
/// Codes: `no-spanning-tree`, `union-spanning-tree-only`, `final-graph-no-spanning-tree`,
/// `gain-below-rate`, `leader-not-turning`, `too-many-vehicles`, `settle-after-end`,
/// `unused-graph`, `no-leader-link`, `switch-faster-than-dt`, `vehicle-loss-cuts-off`,
/// `fault-after-end`, `long-run`, `large-recording`.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub code: &'static str,
    pub severity: Severity,
    pub message: String,
}

/// [`GraphReport`] of one named graph.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedGraphReport {
    pub name: String,
    pub report: GraphReport,
}

/// The schedule in words and, for a switching schedule, the union of its graphs.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleReport {
    /// E.g. `round-rule: G1 when t - round(t) < 0, else G2`.
    pub description: String,
    /// The period over which the schedule repeats, if periodic.
    pub period: Option<f64>,
    /// Names of the graphs the schedule uses.
    pub used: Vec<String>,
    /// Union of the graphs used (weight = max), when more than one is used.
    pub union: Option<GraphReport>,
}

/// One sliding-mode gain against the leader rate it must exceed.
#[derive(Debug, Clone, PartialEq)]
pub struct GainReport {
    /// Dotted key, e.g. `law.rho1`.
    pub key: String,
    pub value: f64,
    /// `sup` of the rate over `[0, duration]`, sampled every `dt`.
    pub demand: f64,
    /// When the sup was reached (s).
    pub at: f64,
    /// Which rate, with the thesis equation.
    pub why: &'static str,
    /// `value > demand`, or nothing to beat (`demand = 0`).
    pub ok: bool,
}

/// Everything `cohort validate` reports. `Display` prints an aligned text report.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    /// The scenario's name.
    pub name: String,
    /// Label/text lines describing the run (agents, law, timing, leader, check).
    pub overview: Vec<(String, String)>,
    pub graphs: Vec<NamedGraphReport>,
    pub schedule: ScheduleReport,
    pub gains: Vec<GainReport>,
    pub warnings: Vec<Warning>,
}

impl Analysis {
    /// Whether a finding with this code was made.
    pub fn has(&self, code: &str) -> bool {
        self.warnings.iter().any(|w| w.code == code)
    }

    /// Findings of severity [`Severity::Warning`] (not notes).
    pub fn serious(&self) -> impl Iterator<Item = &Warning> {
        self.warnings
            .iter()
            .filter(|w| w.severity == Severity::Warning)
    }
}

fn ids(v: &[usize]) -> String {
    let s: Vec<String> = v.iter().map(usize::to_string).collect();
    s.join(", ")
}

fn vehicles_phrase(v: &[usize]) -> String {
    if v.len() == 1 {
        format!("vehicle {}", v[0])
    } else {
        format!("vehicles {}", ids(v))
    }
}

/// Analyses a resolved scenario. Cost: one eigen-decomposition per graph and one
/// leader sample per tick (a million at most: longer runs are sampled more coarsely).
pub fn validate(r: &Resolved) -> Analysis {
    let mut warnings = Vec::new();
    let mut warn = |code, severity, message: String| {
        warnings.push(Warning {
            code,
            severity,
            message,
        });
    };

    if r.vehicles > MAX_VEHICLES {
        warn(
            "too-many-vehicles",
            Severity::Warning,
            format!(
                "{} vehicles, but the IPC messages hold at most {MAX_VEHICLES}: the \
                 multi-process engine cannot run this scenario",
                r.vehicles
            ),
        );
    }
    size_warnings(r, &mut warn);
    if let Some(settle) = r.settle_time
        && settle > r.duration
    {
        warn(
            "settle-after-end",
            Severity::Warning,
            format!(
                "check.settle_time = {settle} s is after the end of the run \
                     (duration = {} s): the bound cannot be checked",
                r.duration
            ),
        );
    }

    // Graphs.
    let graphs: Vec<NamedGraphReport> = r
        .graphs
        .iter()
        .map(|(name, g)| NamedGraphReport {
            name: name.clone(),
            report: g.report(),
        })
        .collect();
    let name_of = |i: usize| {
        r.graphs
            .get(i)
            .map_or_else(|| format!("#{i}"), |(n, _)| n.clone())
    };
    let used_ids = r.schedule.graphs_used();
    let used: Vec<String> = used_ids.iter().map(|&i| name_of(i)).collect();
    for (i, (name, _)) in r.graphs.iter().enumerate() {
        if !used_ids.contains(&i) {
            warn(
                "unused-graph",
                Severity::Note,
                format!("graph {name} is defined but the schedule never selects it"),
            );
        }
    }
    let used_graphs: Vec<&Graph> = used_ids
        .iter()
        .filter_map(|&i| r.graphs.get(i).map(|(_, g)| g))
        .collect();
    let union = if used_graphs.len() > 1 {
        Graph::union(&used_graphs).ok().map(|g| g.report())
    } else {
        None
    };
    let report_of = |i: usize| graphs.get(i).map(|g| &g.report);
    let missing = |i: usize| -> String {
        let rep = report_of(i);
        format!(
            "{} misses {}",
            name_of(i),
            rep.map_or_else(String::new, |rep| ids(&rep.unreachable))
        )
    };
    match &r.schedule {
        Schedule::Fixed(g) => {
            if let Some(rep) = report_of(*g).filter(|rep| !rep.spanning_tree) {
                warn(
                    "no-spanning-tree",
                    Severity::Warning,
                    format!(
                        "graph {} has no spanning tree rooted at the leader: {} never hear \
                         from it, directly or through others, so tracking is impossible",
                        name_of(*g),
                        vehicles_phrase(&rep.unreachable)
                    ),
                );
            }
        }
        Schedule::RoundRule { .. } | Schedule::Periodic { .. } => {
            let period = r.schedule.period().unwrap_or(f64::NAN);
            let lacking: Vec<usize> = used_ids
                .iter()
                .copied()
                .filter(|&i| report_of(i).is_some_and(|rep| !rep.spanning_tree))
                .collect();
            // A schedule that uses one graph only is its own union.
            let combined = union
                .clone()
                .or_else(|| used_ids.first().and_then(|&i| report_of(i).cloned()));
            let union_ok = combined.as_ref().is_none_or(|u| u.spanning_tree);
            if !union_ok {
                let unreachable = combined.map_or_else(Vec::new, |u| u.unreachable);
                warn(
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
                let which: Vec<String> = lacking.iter().map(|&i| missing(i)).collect();
                let lead = if lacking.len() == used_ids.len() {
                    "no single graph has a spanning tree rooted at the leader"
                } else {
                    "not every graph has a spanning tree rooted at the leader"
                };
                warn(
                    "union-spanning-tree-only",
                    Severity::Note,
                    format!(
                        "{lead} ({}), but their union over each {period} s period does: \
                         Thm 5.4 still applies (jointly connected switching graphs)",
                        which.join("; ")
                    ),
                );
            }
            if let Schedule::Periodic { period, sequence } = &r.schedule {
                let slot = period / sequence.len().max(1) as f64;
                if slot < r.dt {
                    warn(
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
        Schedule::Intervals {
            intervals,
            otherwise,
        } => {
            // After the last interval ends, `otherwise` holds for the rest of the run:
            // that graph decides convergence.
            let end = intervals.iter().map(|i| i.to).fold(0.0, f64::max);
            let last = if end < r.duration {
                *otherwise
            } else {
                r.schedule.graph_at(r.duration)
            };
            match report_of(last) {
                Some(rep) if !rep.spanning_tree => warn(
                    "final-graph-no-spanning-tree",
                    Severity::Warning,
                    format!(
                        "graph {} is in force at the end of the run and has no spanning tree \
                         rooted at the leader: {} cannot track",
                        name_of(last),
                        vehicles_phrase(&rep.unreachable)
                    ),
                ),
                _ => {
                    let lacking: Vec<String> = used_ids
                        .iter()
                        .filter(|&&i| report_of(i).is_some_and(|rep| !rep.spanning_tree))
                        .map(|&i| missing(i))
                        .collect();
                    if !lacking.is_empty() {
                        warn(
                            "union-spanning-tree-only",
                            Severity::Note,
                            format!(
                                "some graphs have no spanning tree rooted at the leader ({}); \
                                 while they are in force the cut-off vehicles drift, and \
                                 tracking resumes under graph {}",
                                lacking.join("; "),
                                name_of(last)
                            ),
                        );
                    }
                }
            }
        }
    }

    // The single-vehicle law (Thm 4.4) uses the leader's full reference directly.
    if matches!(r.law, LawSpec::SingleVehicle { .. }) {
        for &i in &used_ids {
            let Some((name, g)) = r.graphs.get(i) else {
                continue;
            };
            let cut: Vec<usize> = (1..=g.followers())
                .filter(|&j| g.leader_weight(j) <= 0.0)
                .collect();
            if !cut.is_empty() {
                warn(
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

    // Leader turning (chained-form laws).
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
        warn(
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

    // A car cannot turn tighter than l / tan(phi_max).
    if let cohort_plant::Model::CarLike(car) = &r.model {
        let (radius, at) = tightest_turn(r);
        let min = car.min_turning_radius();
        if radius < min {
            warn(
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

    fault_warnings(r, &used_ids, &mut warn);

    // Sign gains against the leader's rates.
    let gains = gain_reports(r);
    for g in gains.iter().filter(|g| !g.ok) {
        let relation = if g.value < g.demand {
            "below"
        } else {
            "only equal to"
        };
        warn(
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

    let schedule = ScheduleReport {
        description: describe_schedule(&r.schedule, &name_of),
        period: r.schedule.period(),
        used,
        union,
    };
    Analysis {
        name: r.name.clone(),
        overview: overview(r),
        graphs,
        schedule,
        gains,
        warnings,
    }
}

/// Findings about the size of the run: its tick count and the recorded
/// `trajectory.csv`. Sizes are in f64: `ticks * rows` may not fit a u64.
fn size_warnings(r: &Resolved, warn: &mut dyn FnMut(&'static str, Severity, String)) {
    if r.ticks > LONG_RUN_TICKS {
        warn(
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
        warn(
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

/// Findings about `[faults]`: survivors the disabled vehicles cut off from the leader,
/// and events that never happen.
fn fault_warnings(
    r: &Resolved,
    used: &[usize],
    warn: &mut dyn FnMut(&'static str, Severity, String),
) {
    let plan = &r.faults;
    for (i, e) in plan.events.iter().enumerate() {
        if e.at >= r.duration {
            warn(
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
            warn(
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

fn describe_faults(plan: &FaultPlan, window: f64) -> Option<String> {
    if plan.is_empty() && !plan.can_lose_vehicles() {
        return None;
    }
    let mut parts: Vec<String> = Vec::new();
    for e in &plan.events {
        parts.push(match (e.target, e.duration) {
            (FaultTarget::Link(l), Some(d)) => {
                format!("link {l} down on [{}, {}) s", e.at, e.at + d)
            }
            (FaultTarget::Link(l), None) => format!("link {l} down from {} s", e.at),
            (FaultTarget::Vehicle(j), _) => format!("vehicle {j} disabled from {} s", e.at),
        });
    }
    if let Some(rf) = &plan.random {
        let which = match &rf.links {
            None => "every link".to_owned(),
            Some(l) => {
                let l: Vec<String> = l.iter().map(ToString::to_string).collect();
                format!("links {}", l.join(", "))
            }
        };
        parts.push(format!(
            "random failures of {which}: mean up {} s, mean down {} s (each up {:.1}% of the time)",
            rf.mean_up,
            rf.mean_down,
            100.0 * rf.availability()
        ));
    }
    if !plan.loss.is_lossless() {
        let d = plan.loss.default;
        let mut text = format!("loss: drop {}, delay {} ticks", d.drop, d.delay);
        for (l, x) in &plan.loss.links {
            text.push_str(&format!("; {l}: drop {}, delay {}", x.drop, x.delay));
        }
        parts.push(text);
    }
    let on_disable = match plan.on_disable {
        OnDisable::Hold => "hold",
        OnDisable::Brake => "brake",
    };
    let on_loss = match plan.on_vehicle_loss {
        OnVehicleLoss::Abort => "abort",
        OnVehicleLoss::Continue => "continue",
    };
    parts.push(format!(
        "disabled vehicles {on_disable}, on vehicle loss {on_loss}, connectivity window {window} s"
    ));
    Some(parts.join("; "))
}

/// Rounds to 6 significant digits for messages (the sampled sup carries noise like
/// `1.0000000000000002`); below 1e-12 it is rounding noise of a constant, shown as 0.
fn round_sig(x: f64) -> f64 {
    if x.abs() < 1e-12 || !x.is_finite() {
        return if x.is_finite() { 0.0 } else { x };
    }
    let digits = 6 - x.abs().log10().ceil() as i32;
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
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

fn gain_reports(r: &Resolved) -> Vec<GainReport> {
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

fn describe_schedule(s: &Schedule, name_of: &dyn Fn(usize) -> String) -> String {
    match s {
        Schedule::Fixed(g) => format!("fixed: {}", name_of(*g)),
        Schedule::RoundRule {
            negative,
            otherwise,
        } => format!(
            "round-rule: {} when t - round(t) < 0, else {} (a switch every 0.5 s)",
            name_of(*negative),
            name_of(*otherwise)
        ),
        Schedule::Periodic { period, sequence } => {
            let names: Vec<String> = sequence.iter().map(|&g| name_of(g)).collect();
            format!(
                "periodic: {} every {period} s, each for {} s",
                names.join(", "),
                period / sequence.len().max(1) as f64
            )
        }
        Schedule::Intervals {
            intervals,
            otherwise,
        } => {
            let parts: Vec<String> = intervals
                .iter()
                .map(|i| format!("{} on [{}, {})", name_of(i.graph), i.from, i.to))
                .collect();
            format!(
                "intervals: {}; otherwise {}",
                parts.join(", "),
                name_of(*otherwise)
            )
        }
    }
}

fn describe_leader(t: &Trajectory) -> String {
    match t {
        Trajectory::Circle {
            center,
            radius,
            omega,
        } => format!(
            "circle: center ({}, {}), radius {radius} m, omega {omega} rad/s",
            center[0], center[1]
        ),
        Trajectory::Line {
            start,
            heading,
            speed,
        } => format!(
            "line: from ({}, {}), heading {heading} rad, speed {speed} m/s",
            start[0], start[1]
        ),
        Trajectory::FigureEight {
            center,
            a,
            b,
            omega,
        } => format!(
            "figure-eight: center ({}, {}), a = {a} m, b = {b} m, omega {omega} rad/s",
            center[0], center[1]
        ),
        Trajectory::Sinusoid {
            start,
            speed,
            amplitude,
            omega,
        } => format!(
            "sinusoid: from ({}, {}), speed {speed} m/s, amplitude {amplitude} m, \
             omega {omega} rad/s",
            start[0], start[1]
        ),
        Trajectory::Harmonic {
            a_sin,
            a_cos,
            omega,
        } => format!("harmonic: s0 = {a_sin} sin({omega} t) + {a_cos} cos({omega} t)"),
    }
}

fn describe_law(law: &LawSpec) -> String {
    let gains = match law {
        LawSpec::FirstOrder { p } => format!("p = {p}"),
        LawSpec::DoubleIntegrator { k1, p } => format!("k1 = {k1}, p = {p}"),
        LawSpec::SingleVehicle { k1, k2, k3 } => format!("k1 = {k1}, k2 = {k2}, k3 = {k3}"),
        LawSpec::Cascade { k2, k3, p1, p2, .. } => {
            format!("k2 = {k2}, k3 = {k3}, p1 = {p1}, p2 = {p2}")
        }
        LawSpec::Novel {
            alpha1,
            ku,
            rho1,
            rho2,
            boundary_layer,
            ..
        } => {
            let layer = if *boundary_layer > 0.0 {
                format!(", boundary layer {boundary_layer}")
            } else {
                String::new()
            };
            format!("alpha1 = {alpha1}, ku = {ku}, rho1 = {rho1}, rho2 = {rho2}{layer}")
        }
        LawSpec::LookAhead {
            distance,
            gain,
            turn_radius,
        } => {
            let floor = if *turn_radius > 0.0 {
                format!(", turning radius {turn_radius:.3} m")
            } else {
                String::new()
            };
            format!("L = {distance} m, gamma = {gain}{floor}")
        }
    };
    let mut out = format!("{} ({gains})", law.name());
    if let Some(t) = law.torque() {
        let kind = match t.law {
            TorqueLaw::Exact => "exact".to_owned(),
            TorqueLaw::Robust {
                beta,
                boundary_layer,
            } => format!(
                "robust, beta = ({}, {}), boundary layer {boundary_layer}",
                beta[0], beta[1]
            ),
            TorqueLaw::Adaptive { gamma, projection } => format!(
                "adaptive, gamma = ({}, {}), projection [{}, {}]",
                gamma[0], gamma[1], projection[0], projection[1]
            ),
        };
        let eta = match t.eta_derivative {
            cohort_agents::EtaDerivative::Analytic => "analytic eta'".to_owned(),
            cohort_agents::EtaDerivative::Filter { wf } => format!("command filter wf = {wf}"),
        };
        out.push_str(&format!(
            " + torque {kind}, k = {}, nominal m = {}, I = {}, {eta}",
            t.k, t.nominal.m, t.nominal.inertia
        ));
    }
    out
}

fn overview(r: &Resolved) -> Vec<(String, String)> {
    let mut lines = vec![(
        "scenario".to_owned(),
        if r.description.is_empty() {
            r.name.clone()
        } else {
            format!("{}: {}", r.name, r.description)
        },
    )];
    if let Some(t) = &r.thesis {
        lines.push(("thesis".to_owned(), t.clone()));
    }
    let model = r.model.name().replace('_', "-");
    let mut agents = format!(
        "{} {model}{}",
        r.vehicles,
        if r.vehicles == 1 { "" } else { "s" }
    );
    if let cohort_plant::Model::DynamicUnicycle(p) = &r.model {
        agents.push_str(&format!(
            " (m = {}, I = {}, r1 = {}, r2 = {}, b = {})",
            p.m, p.inertia, p.r1, p.r2, p.b
        ));
    }
    if let cohort_plant::Model::CarLike(c) = &r.model {
        agents.push_str(&format!(
            " (l = {}, |phi| <= {}, |phi'| <= {}, steering lag {} s)",
            c.wheelbase, c.phi_max, c.phi_rate_max, c.steer_lag
        ));
    }
    if let Some(l) = r.torque_limit {
        agents.push_str(&format!(", |tau| <= {l}"));
    }
    if let Some(l) = r.speed_limit {
        for (what, max) in [("v", l.v_max), ("w", l.w_max)] {
            if max.is_finite() {
                agents.push_str(&format!(", |{what}| <= {max}"));
            }
        }
    }
    lines.push(("agents".to_owned(), agents));
    lines.push(("law".to_owned(), describe_law(&r.law)));
    lines.push((
        "timing".to_owned(),
        format!(
            "dt = {} s, duration = {} s ({} ticks), record every {}",
            r.dt,
            r.duration,
            r.ticks,
            if r.record_every == 1 {
                "tick".to_owned()
            } else {
                format!("{} ticks", r.record_every)
            }
        ),
    ));
    lines.push(("leader".to_owned(), describe_leader(&r.trajectory)));
    let mut check = format!("position error {} {} m", comparison(r.expect), r.tolerance);
    if let Some(h) = r.heading_tolerance {
        check.push_str(&format!(", heading error {} {h} rad", comparison(r.expect)));
    }
    match r.settle_time {
        Some(t) if t >= r.duration => check.push_str(&format!(" at t = {t} s")),
        Some(t) => check.push_str(&format!(" from t = {t} s on")),
        None => check.push_str(" (reported, not required)"),
    }
    if r.expect == Expect::NoConvergence {
        check.push_str(" (negative control)");
    }
    lines.push(("check".to_owned(), check));
    if let Some(f) = describe_faults(&r.faults, r.connectivity_window()) {
        lines.push(("faults".to_owned(), f));
    }
    lines
}

fn comparison(e: Expect) -> &'static str {
    match e {
        Expect::Converge => "<",
        Expect::NoConvergence => ">",
    }
}

const LABEL: usize = 10;

fn eig_text(rep: &GraphReport) -> String {
    let eig: Vec<String> = rep
        .eigenvalues
        .iter()
        .map(|z| {
            // Defective eigenvalues come out with imaginary noise; print what is real
            // to the shown precision as real.
            if z.im.abs() < 5e-5 {
                format!("{:.4}", z.re)
            } else {
                format!("{:.4}{:+.4}i", z.re, z.im)
            }
        })
        .collect();
    eig.join(", ")
}

fn tree_text(rep: &GraphReport) -> String {
    if rep.spanning_tree {
        "yes, rooted at the leader".to_owned()
    } else {
        format!("no: unreachable from the leader: {}", ids(&rep.unreachable))
    }
}

fn write_graph(f: &mut fmt::Formatter<'_>, label: &str, rep: &GraphReport) -> fmt::Result {
    let edges: Vec<String> = rep.edges.iter().map(ToString::to_string).collect();
    let rows = [
        ("edges", edges.join(", ")),
        ("eig(H)", eig_text(rep)),
        ("min Re", format!("{:.4}", rep.min_real_eig)),
        ("tree", tree_text(rep)),
    ];
    for (i, (k, v)) in rows.iter().enumerate() {
        let first = if i == 0 { label } else { "" };
        writeln!(f, "{first:<LABEL$} {k:<8} {v}")?;
    }
    Ok(())
}

impl fmt::Display for Analysis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, v) in &self.overview {
            writeln!(f, "{k:<LABEL$} {v}")?;
        }
        writeln!(f)?;
        for g in &self.graphs {
            write_graph(f, &format!("graph {}", g.name), &g.report)?;
        }
        writeln!(f, "{:<LABEL$} {}", "schedule", self.schedule.description)?;
        if let Some(u) = &self.schedule.union {
            let label = format!("union of {}", self.schedule.used.join(", "));
            writeln!(f)?;
            writeln!(f, "{label}")?;
            write_graph(f, "", u)?;
        }
        if !self.gains.is_empty() {
            writeln!(f)?;
            let width = self
                .gains
                .iter()
                .map(|g| format!("{} = {}", g.key, g.value).len())
                .max()
                .unwrap_or(0);
            for (i, g) in self.gains.iter().enumerate() {
                let label = if i == 0 { "gains" } else { "" };
                let gain = format!("{} = {}", g.key, g.value);
                let verdict = if g.ok { "ok" } else { "TOO SMALL" };
                writeln!(
                    f,
                    "{label:<LABEL$} {gain:<width$}  vs sup {} = {}  {verdict}",
                    g.why,
                    round_sig(g.demand)
                )?;
            }
        }
        writeln!(f)?;
        if self.warnings.is_empty() {
            writeln!(f, "no warnings")?;
        }
        for w in &self.warnings {
            let sev = match w.severity {
                Severity::Note => "note",
                Severity::Warning => "warning",
            };
            writeln!(f, "{sev:<8} [{}] {}", w.code, w.message)?;
        }
        Ok(())
    }
}
