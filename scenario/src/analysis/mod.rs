//! Validation of a resolved scenario: graph reports (eigenvalues of `H`, spanning tree),
//! the union over a switching schedule's period, the sliding-mode gains against the
//! leader's rates over the run, and warnings that say why something will not work.
//!
//! Nothing here rejects a scenario: negative controls (a graph without a spanning tree,
//! a sign gain below the leader's rate) are legitimate experiments. The warnings make
//! sure nobody runs one by accident. `cohort validate` prints [`Analysis`] as text.

mod checks;
mod describe;

use cohort_topology::GraphReport;

use crate::resolve::Resolved;

/// A run of more ticks than this gets the `long-run` warning: at the tens of thousands
/// of ticks per second a lockstep run of a few vehicles makes (BENCHMARKS.md), hours.
pub const LONG_RUN_TICKS: u64 = 100_000_000;

/// A run whose `trajectory.csv` would be larger than this many bytes (estimated) gets
/// the `large-recording` warning.
pub const LARGE_RECORDING_BYTES: u64 = 10_000_000_000;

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
/// `fault-after-end`, `long-run`, `large-recording`, `turn-below-car-radius`,
/// `safety-formation`, `safety-car-body`.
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

/// The findings so far, in the order they are made.
#[derive(Default)]
struct Findings(Vec<Warning>);

impl Findings {
    fn warn(&mut self, code: &'static str, severity: Severity, message: String) {
        self.0.push(Warning {
            code,
            severity,
            message,
        });
    }
}

/// Analyses a resolved scenario. Cost: one eigen-decomposition per graph and one
/// leader sample per tick (a million at most: longer runs are sampled more coarsely).
pub fn validate(r: &Resolved) -> Analysis {
    let mut found = Findings::default();
    checks::fleet_size(r, &mut found);
    checks::run_size(r, &mut found);
    checks::settle_time(r, &mut found);
    let graphs = checks::Graphs::new(r);
    checks::unused_graphs(r, &graphs, &mut found);
    checks::connectivity(r, &graphs, &mut found);
    checks::leader_links(r, &graphs, &mut found);
    checks::leader_turning(r, &mut found);
    checks::car_turning_radius(r, &mut found);
    checks::safety(r, &mut found);
    checks::faults(r, &graphs.used, &mut found);
    // Sign gains against the leader's rates.
    let gains = checks::gain_reports(r);
    checks::gains(&gains, &mut found);

    let description = describe::describe_schedule(&r.schedule, &|i| graphs.name_of(i));
    let used = graphs.used.iter().map(|&i| graphs.name_of(i)).collect();
    let checks::Graphs { reports, union, .. } = graphs;
    Analysis {
        name: r.name.clone(),
        overview: describe::overview(r),
        graphs: reports,
        schedule: ScheduleReport {
            description,
            period: r.schedule.period(),
            used,
            union,
        },
        gains,
        warnings: found.0,
    }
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
