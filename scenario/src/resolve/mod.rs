//! Resolution: from the file as written ([`Scenario`]) to the read-only model the engine
//! runs ([`Resolved`]), with every semantic check on the way. Each section is resolved
//! in its own file; [`Scenario::resolve`] here calls them in the order the errors are
//! reported in. The reverse direction, for the run folder (every default written out),
//! is in `normalize`.

mod agents;
mod check;
mod faults;
mod graphs;
mod law;
mod leader;
mod normalize;
mod sections;

use cohort_agents::LawSpec;
use cohort_leader::Trajectory;
use cohort_plant::{Model, SpeedLimit, State};
use cohort_topology::{Graph, Schedule};

use crate::error::ScenarioError;
use crate::schema::{Expect, OutputFormat, OutputPrecision, Scenario};
use check::Result;

pub use agents::polygon;
pub use law::DEFAULT_PROJECTION;
pub use sections::{Realtime, Safety};

/// Everything the engine needs, checked and with defaults filled in. Vehicle `j` is
/// index `j - 1` of every per-vehicle vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    pub name: String,
    pub description: String,
    pub thesis: Option<String>,
    pub seed: u64,
    /// Plant step and control period (s).
    pub dt: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// `round(duration / dt)`; ticks are `0..=ticks`, tick `k` at `t_k = k * dt`.
    pub ticks: u64,
    /// Record every n-th tick.
    pub record_every: u64,
    /// Position error bound (m).
    pub tolerance: f64,
    /// Heading error bound (rad).
    pub heading_tolerance: Option<f64>,
    /// From when the bounds must hold (s).
    pub settle_time: Option<f64>,
    pub trajectory: Trajectory,
    pub model: Model,
    /// Symmetric wheel-torque limit (N m), dynamic vehicles only.
    pub torque_limit: Option<f64>,
    /// Plant-side `(v, w)` limit (`agents.v_max`, `agents.w_max`), unicycle and car only;
    /// a missing component is `INFINITY`.
    pub speed_limit: Option<SpeedLimit>,
    pub vehicles: usize,
    /// Start states, zero-padded.
    pub initial: Vec<State>,
    /// Formation offsets; zeros for scalar models.
    pub offsets: Vec<[f64; 2]>,
    pub law: LawSpec,
    /// Named graphs; a single `[graph]` is named `"G"`.
    pub graphs: Vec<(String, Graph)>,
    /// Which graph (index into `graphs`) is in force when; `Fixed(0)` for one graph.
    pub schedule: Schedule,
    /// Whether the run should converge or, for a negative control, must not.
    pub expect: Expect,
    /// Position error (m) above which the run counts as diverged.
    pub divergence_bound: Option<f64>,
    /// `[faults]`: link outages, vehicle loss, random failures, lossy links; empty
    /// when the section is absent.
    pub faults: cohort_topology::FaultPlan,
    /// `[realtime]`, defaults filled in (used only by `--mode realtime`).
    pub realtime: Realtime,
    /// `[output] format`: what the trajectory is written as.
    pub output_format: OutputFormat,
    /// `[output] precision`: how a Parquet trajectory stores its data columns.
    pub output_precision: OutputPrecision,
    /// `[safety]`, defaults filled in (off without the section).
    pub safety: Safety,
}

impl Resolved {
    /// Every link of the scenario's graphs, sorted by receiver then sender: the links a
    /// fault can act on.
    pub fn links(&self) -> Vec<cohort_topology::Link> {
        faults::graph_links(&self.graphs)
    }

    /// The window (s) of the connectivity monitor: `faults.window`, else the
    /// schedule's period, else 1 s.
    pub fn connectivity_window(&self) -> f64 {
        self.faults
            .window
            .unwrap_or_else(|| faults::default_window(&self.schedule))
    }
}

impl Scenario {
    /// Checks the scenario and builds the engine's model. Errors name the key and,
    /// for a scenario from [`crate::load`] / [`crate::parse`], the file and
    /// `line:column`.
    pub fn resolve(&self) -> Result<Resolved> {
        self.resolve_unlocated().map_err(|e| self.locate(e))
    }

    pub(crate) fn locate(&self, e: ScenarioError) -> ScenarioError {
        match &self.source.0 {
            Some(s) => e.locate(&s.0, &s.1),
            None => e,
        }
    }

    fn resolve_unlocated(&self) -> Result<Resolved> {
        let steps = self.steps()?;
        let bounds = self.bounds()?;
        let trajectory = self.trajectory()?;
        let (model, torque_limit) = self.model()?;
        let speed_limit = self.speed_limit(&model)?;
        self.check_leader_fits(&trajectory)?;
        let vehicles = agents::vehicle_count(&self.agents)?;
        let initial = agents::initial_states(&self.agents, vehicles)?;
        self.check_steering(&model, &initial)?;
        let offsets = agents::offsets(&self.agents, vehicles)?;
        let law = self.law_spec()?;
        let (graphs, schedule) = self.graphs_and_schedule(vehicles)?;
        let dt = steps.dt;
        let faults = faults::fault_plan(
            self.faults.as_ref(),
            &faults::Context {
                vehicles,
                graphs: &graphs,
                dt,
            },
        )?;
        Ok(Resolved {
            name: self.name.clone(),
            description: self.description.clone(),
            thesis: self.thesis.clone(),
            seed: self.seed,
            dt,
            duration: steps.duration,
            ticks: steps.ticks,
            record_every: steps.record_every,
            tolerance: bounds.tolerance,
            heading_tolerance: bounds.heading_tolerance,
            settle_time: bounds.settle_time,
            trajectory,
            model,
            torque_limit,
            speed_limit,
            vehicles,
            initial,
            offsets,
            law,
            graphs,
            schedule,
            expect: self.check.expect,
            divergence_bound: bounds.divergence_bound,
            faults,
            realtime: sections::realtime(self.realtime.as_ref(), dt)?,
            output_format: self.output_format(),
            output_precision: self.output_precision()?,
            safety: sections::safety(self.safety.as_ref(), dt, model)?,
        })
    }
}
