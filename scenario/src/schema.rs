//! The scenario file as written: serde types mirroring the TOML tables one to one.
//!
//! Every table denies unknown keys, so a misspelt key is an error rather than a silently
//! ignored default. Sections whose keys depend on a `kind` (leader, law, torque,
//! schedule) are flat structs with every key optional: serde's internally tagged enums
//! would buffer the table and lose the spans, so an error could no longer point at the
//! offending line. Which keys a kind takes is checked in [`crate::resolve`], from the
//! tables in [`keys_for`]. Values that semantic checks look at are wrapped in
//! [`Spanned`] so that those errors can name `line:column` too.

use std::fmt;
use std::sync::Arc;

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_spanned::Spanned;

/// A scenario file (`scenarios/*.toml`, and the `scenario.toml` of every run folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. `sim2-novel`.
    pub name: String,
    /// One line: what the scenario runs.
    #[serde(default)]
    pub description: String,
    /// The thesis section and figures it reproduces, e.g. `Sim. II, Fig 4.10-4.15`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thesis: Option<String>,
    /// Seed of every random choice of the run (none yet in the built-ins).
    #[serde(default)]
    pub seed: u64,
    /// `[timing]`.
    pub timing: Timing,
    /// `[check]`: the bound the run must meet.
    pub check: Check,
    /// `[leader]`: the virtual leader's trajectory.
    pub leader: Leader,
    /// `[agents]`: the followers.
    pub agents: Agents,
    /// `[plant]`: physical parameters, dynamic vehicles only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantSection>,
    /// `[car]`: geometry and steering actuator, car-like vehicles only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub car: Option<CarSection>,
    /// `[law]`: the control law and its gains.
    pub law: Law,
    /// `[graph]`: one fixed graph ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<GraphSection>,
    /// ... or `[graphs.NAME]`: named graphs, switched by `[schedule]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graphs: Option<NamedGraphs>,
    /// `[schedule]`: which named graph is in force when.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleSection>,
    /// `[faults]`: link outages, vehicle loss, random link failures, lossy links.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<Faults>,
    /// `[realtime]`: the rates and link timeout of `cohort run --mode realtime`; ignored
    /// by the lockstep mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeSection>,
    /// `[output]`: the format of the run folder's trajectory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<OutputSection>,
    /// `[safety]`: the collision-avoidance filter and the body size the run measures
    /// close approaches against.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetySection>,
    /// Where the scenario was read from, for error locations. Never serialised and
    /// ignored by `==`.
    #[serde(skip)]
    pub(crate) source: SourceRef,
}

/// The origin and text a [`Scenario`] was parsed from (shared, cheap to clone).
#[derive(Clone, Default)]
pub(crate) struct SourceRef(pub(crate) Option<Arc<(String, String)>>);

impl PartialEq for SourceRef {
    /// Two scenarios with the same content are equal wherever they came from.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl fmt::Debug for SourceRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            Some(s) => write!(f, "{:?}", s.0),
            None => write!(f, "None"),
        }
    }
}

/// `[output]`: how the run folder is written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// The trajectory's format: `csv` (trajectory.csv, the default) or `parquet`
    /// (trajectory.parquet: columnar, zstd-compressed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<Spanned<OutputFormat>>,
    /// How trajectory.parquet stores the data columns: `float64` (exact, the default) or
    /// `float32` (each value rounded to the nearest f32: ~7 significant digits, about
    /// half the file). Parquet only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<Spanned<OutputPrecision>>,
}

/// `[output] precision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputPrecision {
    #[default]
    Float64,
    Float32,
}

/// `[output] format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    #[default]
    Csv,
    Parquet,
}

/// `[timing]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Plant step and control period (s), default 0.001.
    #[serde(default = "default_dt")]
    pub dt: Spanned<f64>,
    /// Simulated time (s); `duration / dt` must be (nearly) an integer.
    pub duration: Spanned<f64>,
    /// Write every n-th tick to `trajectory.csv`, default 1.
    #[serde(default = "default_record_every")]
    pub record_every: Spanned<u64>,
}

/// `[realtime]`: how `cohort run --mode realtime` paces each process. Every key is
/// optional; see [`crate::Realtime`] for the defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// Plant loop rate, Hz of wall-clock time [default: `speed / timing.dt`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_rate: Option<Spanned<f64>>,
    /// Every agent's control rate, Hz [default: 200].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent_rate: Option<Spanned<f64>>,
    /// The leader's publishing rate, Hz [default: `agent_rate`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader_rate: Option<Spanned<f64>>,
    /// Age (s of simulated time, ticks * dt) of the sample's state: a neighbour's
    /// broadcast computed from a state older than this counts as lost [default: 0.05].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link_timeout: Option<Spanned<f64>>,
    /// Simulated seconds per wall-clock second [default: `plant_rate * timing.dt`, else 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<Spanned<f64>>,
    /// Age (s of simulated time) past which the plant treats a vehicle's command as lost
    /// and applies `faults.on_disable` until a fresh one comes [default: 4 control
    /// periods, `4 * speed / agent_rate`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_timeout: Option<Spanned<f64>>,
    /// Position error bound (m) a realtime run is judged against [default: computed by
    /// the run].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<Spanned<f64>>,
    /// Heading error bound (rad) a realtime run is judged against [default: computed by
    /// the run].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_tolerance: Option<Spanned<f64>>,
    /// What starts an agent's control step: its own timer at `agent_rate`, or the
    /// plant's sensor sample [default: timer].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trigger: Option<Spanned<Trigger>>,
}

/// `[realtime] trigger`: what starts an agent's control step in a realtime run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trigger {
    /// Its own timer at `agent_rate`, reading the newest samples: what an embedded
    /// controller on a fixed-rate loop does. A command reaches the plant about two plant
    /// periods after the state it answers.
    #[default]
    Timer,
    /// The plant's sensor sample of each control tick wakes the agent, which computes
    /// as soon as that tick's inputs are in: a command reaches the plant at its next
    /// period.
    Sensor,
}

impl Trigger {
    /// The spelling in a scenario file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Trigger::Timer => "timer",
            Trigger::Sensor => "sensor",
        }
    }
}

/// `[safety]`: the decentralised collision-avoidance filter (`agents::safety`). Every key
/// is optional; see [`crate::Safety`] for the defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// Whether every agent filters its command [default: true when the section is there].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<Spanned<bool>>,
    /// `D` (m): the axle-to-axle distance kept, and the body size close approaches are
    /// counted against [default: 0.2].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance: Option<Spanned<f64>>,
    /// `gamma` (1/s) of `h(k+1) >= (1 - gamma dt) h(k)`; `gamma dt <= 1` [default: 0.5 / dt].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<Spanned<f64>>,
    /// Sensing radius (m) around the look-ahead point [default: 1.0].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<Spanned<f64>>,
    /// Look-ahead distance `l` (m) ahead of the axle [default: 0.05].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lookahead: Option<Spanned<f64>>,
}

/// `[check]`: the bound of `docs/scenarios.md` the run must meet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    /// Position error bound (m; for scalar agents `|state - reference|`).
    pub tolerance: Spanned<f64>,
    /// Heading error bound (rad), vehicles only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_tolerance: Option<Spanned<f64>>,
    /// Time (s) from which the bounds must hold; `duration` means "at the end".
    /// Absent: the bound is only reported (`convergence_time_s`), not required.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_time: Option<Spanned<f64>>,
    /// Position error (m) above which the run is stopped and reported as diverged
    /// (`diverged = true` in summary.json, exit status 3). Non-finite states and states
    /// above 1e6 always count as divergence.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divergence_bound: Option<Spanned<f64>>,
    /// `converge` (default) or `no-convergence` for a negative control: then the error
    /// must stay ABOVE `tolerance` from `settle_time` on.
    #[serde(default)]
    pub expect: Expect,
}

/// What the run is expected to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expect {
    /// The error settles below `tolerance`.
    #[default]
    Converge,
    /// A negative control: the error stays above `tolerance`.
    NoConvergence,
}

/// Leader trajectory kinds (`leader.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaderKind {
    /// `(cx + r sin wt, cy - r cos wt, wt)`.
    Circle,
    /// Straight line from `start` with `heading` and `speed`.
    Line,
    /// `x = a sin wt, y = b sin 2wt` around `center`.
    FigureEight,
    /// `x = v t, y = A sin wt` from `start`.
    Sinusoid,
    /// Scalar leader `s0 = a_sin sin wt + a_cos cos wt` (Ch. 3).
    Harmonic,
}

impl LeaderKind {
    /// The name as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            LeaderKind::Circle => "circle",
            LeaderKind::Line => "line",
            LeaderKind::FigureEight => "figure-eight",
            LeaderKind::Sinusoid => "sinusoid",
            LeaderKind::Harmonic => "harmonic",
        }
    }
}

/// `[leader]`: `kind` and that kind's parameters (see [`keys_for`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Leader {
    pub kind: Spanned<LeaderKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<Spanned<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Spanned<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_sin: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_cos: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<Spanned<f64>>,
}

/// Follower models (`agents.model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    /// `ds/dt = u`, state `[s]`.
    SingleIntegrator,
    /// `dsigma/dt = d, dd/dt = u`, state `[sigma, d]`.
    DoubleIntegrator,
    /// Kinematic unicycle, state `[x, y, th]`.
    Unicycle,
    /// Unicycle with torque dynamics, state `[x, y, th, v, w]`; needs `[plant]`.
    DynamicUnicycle,
    /// Car-like vehicle (4.2), state `[x, y, th, phi]`; needs `[car]`.
    CarLike,
}

impl ModelKind {
    /// The name as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            ModelKind::SingleIntegrator => "single-integrator",
            ModelKind::DoubleIntegrator => "double-integrator",
            ModelKind::Unicycle => "unicycle",
            ModelKind::DynamicUnicycle => "dynamic-unicycle",
            ModelKind::CarLike => "car-like",
        }
    }

    /// Names of the state slots, in order.
    pub fn state_names(self) -> &'static [&'static str] {
        match self {
            ModelKind::SingleIntegrator => &["s"],
            ModelKind::DoubleIntegrator => &["sigma", "d"],
            ModelKind::Unicycle => &["x", "y", "th"],
            ModelKind::DynamicUnicycle => &["x", "y", "th", "v", "w"],
            ModelKind::CarLike => &["x", "y", "th", "phi"],
        }
    }

    /// True for the planar vehicles (which take a formation).
    pub fn is_vehicle(self) -> bool {
        matches!(
            self,
            ModelKind::Unicycle | ModelKind::DynamicUnicycle | ModelKind::CarLike
        )
    }
}

/// `[agents]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Agents {
    pub model: Spanned<ModelKind>,
    /// Number of followers, `1..=64`.
    pub count: Spanned<usize>,
    /// One start state per vehicle (vehicle 1 first), zero-padded to the model's state.
    pub initial: Spanned<Vec<Spanned<Vec<f64>>>>,
    /// Formation offsets; vehicles only. Absent: every offset is `(0, 0)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation: Option<Formation>,
    /// Plant-side speed limit `|v| <= v_max` (m/s), unicycle and car only; absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_max: Option<Spanned<f64>>,
    /// Plant-side turn-rate limit `|w| <= w_max` (rad/s), unicycle and car only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w_max: Option<Spanned<f64>>,
}

/// `agents.formation`: `{ polygon = { radius, phase } }` or `{ offsets = [[px, py], ...] }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Formation {
    /// Regular polygon, vehicle `k + 1` at angle `phase + 2 pi k / count`.
    Polygon(Polygon),
    /// Explicit offsets, one per vehicle.
    Offsets(Spanned<Vec<Spanned<[f64; 2]>>>),
}

/// `formation.polygon`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Polygon {
    /// Circumradius (m).
    pub radius: Spanned<f64>,
    /// Angle of vehicle 1 (rad), default `pi/2`.
    #[serde(default = "default_phase")]
    pub phase: Spanned<f64>,
}

/// `[car]`: every car-like vehicle's geometry and steering actuator
/// (`cohort_plant::CarParams`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarSection {
    /// Wheelbase `l` (m).
    pub wheelbase: Spanned<f64>,
    /// Steering limit (rad), `0 < phi_max < pi/2`.
    pub phi_max: Spanned<f64>,
    /// Steering rate limit (rad/s).
    pub phi_rate_max: Spanned<f64>,
    /// Time constant of the steering lag (s).
    pub steer_lag: Spanned<f64>,
}

/// `[plant]`: the true physical parameters of every dynamic vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Mass (kg).
    pub m: Spanned<f64>,
    /// Yaw inertia (kg m^2).
    pub inertia: Spanned<f64>,
    /// Wheel radii (m).
    pub r1: Spanned<f64>,
    pub r2: Spanned<f64>,
    /// Half axle length (m).
    pub b: Spanned<f64>,
    /// Symmetric wheel-torque limit (N m); absent: unlimited.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_limit: Option<Spanned<f64>>,
}

/// Control laws (`law.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// (3.8) on single integrators.
    FirstOrder,
    /// (3.20) on double integrators.
    DoubleIntegrator,
    /// Thm 4.4: one vehicle with the full reference.
    SingleVehicle,
    /// Thm 4.5-4.7 (+ Ch. 5 torque stage).
    Cascade,
    /// Thm 4.8-4.10 (+ Ch. 5 torque stage).
    Novel,
    /// Beyond the thesis: consensus tracking of a look-ahead point (kinematic vehicles).
    LookAhead,
}

impl LawKind {
    /// The name as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            LawKind::FirstOrder => "first-order",
            LawKind::DoubleIntegrator => "double-integrator",
            LawKind::SingleVehicle => "single-vehicle",
            LawKind::Cascade => "cascade",
            LawKind::Novel => "novel",
            LawKind::LookAhead => "look-ahead",
        }
    }
}

/// `[law]`: `kind`, that kind's gains, and `[law.torque]` for dynamic vehicles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Law {
    pub kind: Spanned<LawKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k3: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p1: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha1: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ku: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho1: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho2: Option<Spanned<f64>>,
    /// Novel: boundary layer of both sign terms, default 0 (the thesis's pure sign).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary_layer: Option<Spanned<f64>>,
    /// Look-ahead: the distance `L` of the steered point ahead of the axle (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance: Option<Spanned<f64>>,
    /// Look-ahead: the consensus gain `gamma` (1/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque: Option<Torque>,
}

/// Torque laws (`law.torque.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TorqueKind {
    /// Thm 5.1, known parameters.
    Exact,
    /// Thm 5.2, sliding mode on nominal parameters.
    Robust,
    /// Thm 5.3, adapted parameters.
    Adaptive,
}

/// Source of `eta'` (`law.torque.eta_derivative`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EtaKind {
    /// The cascade law's exact derivative.
    Analytic,
    /// The critically damped command filter with bandwidth `filter_wf`.
    Filter,
}

impl TorqueKind {
    /// The name as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            TorqueKind::Exact => "exact",
            TorqueKind::Robust => "robust",
            TorqueKind::Adaptive => "adaptive",
        }
    }
}

/// `[law.torque]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Torque {
    pub kind: Spanned<TorqueKind>,
    /// Scalar damping gain `k > 0`.
    pub k: Spanned<f64>,
    /// What the controller believes `m`, `I` are (the initial estimate for adaptive);
    /// default for `exact`: the plant's truth. Geometry comes from `[plant]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<Nominal>,
    /// Robust: `beta_i >= |a_hat_i - a_i|`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<Spanned<[f64; 2]>>,
    /// Robust: boundary layer `phi` of the sign term, default 0 (pure sign).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary_layer: Option<Spanned<f64>>,
    /// Adaptive: `Gamma = diag(g1, g2)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<Spanned<[f64; 2]>>,
    /// Adaptive: projection interval of the estimates, default `[0.1, 10]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection: Option<Spanned<[f64; 2]>>,
    /// `analytic` (default for cascade) or `filter` (default, and only choice, for novel).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta_derivative: Option<Spanned<EtaKind>>,
    /// Command-filter bandwidth `wf` (rad/s), required with `filter`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter_wf: Option<Spanned<f64>>,
}

/// `law.torque.nominal = { m, inertia }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nominal {
    pub m: Spanned<f64>,
    pub inertia: Spanned<f64>,
}

/// `[graph]` or one `[graphs.NAME]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSection {
    /// Edges `"receiver<-sender"` or `"receiver<-sender:weight"`; `0` is the leader.
    pub edges: Spanned<Vec<Spanned<String>>>,
}

/// `[graphs.NAME]` tables, in file order (graph ids follow this order).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NamedGraphs(pub Vec<(String, GraphSection)>);

impl<'de> Deserialize<'de> for NamedGraphs {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = NamedGraphs;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("named graphs, e.g. [graphs.G1] edges = [\"1<-0\"]")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<NamedGraphs, A::Error> {
                let mut graphs = Vec::new();
                while let Some(entry) = map.next_entry::<String, GraphSection>()? {
                    graphs.push(entry);
                }
                Ok(NamedGraphs(graphs))
            }
        }
        deserializer.deserialize_map(V)
    }
}

impl Serialize for NamedGraphs {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, graph) in &self.0 {
            map.serialize_entry(name, graph)?;
        }
        map.end()
    }
}

/// Schedule kinds (`schedule.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScheduleKind {
    /// One graph throughout.
    Fixed,
    /// Thesis section 5.5: `negative` when `t - round(t) < 0`, else `otherwise`.
    RoundRule,
    /// `sequence` repeated every `period`, each graph for `period / len`.
    Periodic,
    /// Explicit `[from, to)` intervals, `otherwise` outside them.
    Intervals,
}

impl ScheduleKind {
    /// The name as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            ScheduleKind::Fixed => "fixed",
            ScheduleKind::RoundRule => "round-rule",
            ScheduleKind::Periodic => "periodic",
            ScheduleKind::Intervals => "intervals",
        }
    }
}

/// `[schedule]`: `kind` and that kind's keys; graphs are named as in `[graphs.NAME]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleSection {
    pub kind: Spanned<ScheduleKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<Spanned<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub negative: Option<Spanned<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub otherwise: Option<Spanned<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<Spanned<Vec<Spanned<String>>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervals: Option<Spanned<Vec<IntervalSection>>>,
}

/// One `schedule.intervals` entry: `{ from, to, graph }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntervalSection {
    pub from: Spanned<f64>,
    pub to: Spanned<f64>,
    pub graph: Spanned<String>,
}

/// `[faults]`: the fault plan (timed events, random link failures, lossy links) and
/// what happens to a vehicle that is disabled or whose process dies. Absent: no faults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Faults {
    /// What the plant does with a disabled vehicle: `brake` (default) or `hold`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on_disable: Option<Spanned<OnDisableKind>>,
    /// What the launcher does when a vehicle's process dies: `abort` (default) or
    /// `continue`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on_vehicle_loss: Option<Spanned<OnVehicleLossKind>>,
    /// Window (s) of the connectivity monitor's union graph; default: the schedule's
    /// period, or 1 s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Spanned<f64>>,
    /// `[faults.random]`: seeded random link failures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<RandomSection>,
    /// `[faults.loss]`: drop probability and delay of the links.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<LossSection>,
    /// `[[faults.events]]`: timed link outages and vehicle disabling.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<FaultEvent>,
}

/// `faults.on_disable`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnDisableKind {
    /// Keep applying the last command.
    Hold,
    /// Bring the vehicle to rest.
    Brake,
}

/// `faults.on_vehicle_loss`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnVehicleLossKind {
    /// Stop the run.
    Abort,
    /// Go on without the vehicle.
    Continue,
}

/// One `[[faults.events]]` entry: `{ at, duration, link }` or `{ at, vehicle }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEvent {
    /// Time (s) the fault starts.
    pub at: Spanned<f64>,
    /// How long a link stays down (s); absent: until the end. Links only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<Spanned<f64>>,
    /// The link that goes down, `"receiver<-sender"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<Spanned<String>>,
    /// The vehicle that is disabled, for the rest of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<Spanned<usize>>,
}

/// `[faults.random]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSection {
    /// Mean up time (s) of a link before it fails.
    pub mean_up: Spanned<f64>,
    /// Mean down time (s) of a failed link.
    pub mean_down: Spanned<f64>,
    /// The links that fail; absent: every link of the scenario's graphs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub links: Option<Spanned<Vec<Spanned<String>>>>,
}

/// `[faults.loss]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossSection {
    /// Drop probability of every link, default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop: Option<Spanned<f64>>,
    /// Delay of every link (ticks), default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<Spanned<u64>>,
    /// Per-link exceptions: `{ link, drop, delay }`, missing keys from the defaults.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub links: Vec<LinkLossSection>,
}

/// One `faults.loss.links` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkLossSection {
    pub link: Spanned<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<Spanned<u64>>,
}

/// The keys a kind-dependent section takes besides `kind`, and how to name the kind in
/// a message. `section` is the dotted table path (`law`, `law.torque`, `leader`,
/// `schedule`), `kind` the name as written.
pub fn keys_for(section: &str, kind: &str) -> Option<(&'static str, &'static [&'static str])> {
    let keys: &'static [&'static str] = match (section, kind) {
        ("leader", "circle") => &["center", "radius", "omega"],
        ("leader", "line") => &["start", "heading", "speed"],
        ("leader", "figure-eight") => &["center", "a", "b", "omega"],
        ("leader", "sinusoid") => &["start", "speed", "amplitude", "omega"],
        ("leader", "harmonic") => &["a_sin", "a_cos", "omega"],
        ("law", "first-order") => &["p"],
        ("law", "double-integrator") => &["k1", "p"],
        ("law", "single-vehicle") => &["k1", "k2", "k3"],
        ("law", "cascade") => &["k2", "k3", "p1", "p2", "torque"],
        ("law", "novel") => &["alpha1", "ku", "rho1", "rho2", "boundary_layer", "torque"],
        ("law", "look-ahead") => &["distance", "gain"],
        ("law.torque", "exact") => &["k", "nominal", "eta_derivative", "filter_wf"],
        ("law.torque", "robust") => &[
            "k",
            "nominal",
            "beta",
            "boundary_layer",
            "eta_derivative",
            "filter_wf",
        ],
        ("law.torque", "adaptive") => &[
            "k",
            "nominal",
            "gamma",
            "projection",
            "eta_derivative",
            "filter_wf",
        ],
        ("schedule", "fixed") => &["graph"],
        ("schedule", "round-rule") => &["negative", "otherwise"],
        ("schedule", "periodic") => &["period", "sequence"],
        ("schedule", "intervals") => &["intervals", "otherwise"],
        _ => return None,
    };
    let what = match section {
        "leader" => "leader kind",
        "law" => "law kind",
        "law.torque" => "torque law kind",
        _ => "schedule kind",
    };
    Some((what, keys))
}

/// Which optional keys of a section are present, with their spans (for the "not a
/// parameter of this kind" check).
pub(crate) type Present = Vec<(&'static str, Option<std::ops::Range<usize>>)>;

fn sp<T>(name: &'static str, v: &Option<Spanned<T>>, out: &mut Present) {
    if let Some(v) = v {
        out.push((name, Some(v.span())));
    }
}

impl Leader {
    pub(crate) fn present(&self) -> Present {
        let mut out = Vec::new();
        sp("center", &self.center, &mut out);
        sp("start", &self.start, &mut out);
        sp("radius", &self.radius, &mut out);
        sp("heading", &self.heading, &mut out);
        sp("speed", &self.speed, &mut out);
        sp("a", &self.a, &mut out);
        sp("b", &self.b, &mut out);
        sp("amplitude", &self.amplitude, &mut out);
        sp("a_sin", &self.a_sin, &mut out);
        sp("a_cos", &self.a_cos, &mut out);
        sp("omega", &self.omega, &mut out);
        out
    }
}

impl Law {
    pub(crate) fn present(&self) -> Present {
        let mut out = Vec::new();
        sp("p", &self.p, &mut out);
        sp("k1", &self.k1, &mut out);
        sp("k2", &self.k2, &mut out);
        sp("k3", &self.k3, &mut out);
        sp("p1", &self.p1, &mut out);
        sp("p2", &self.p2, &mut out);
        sp("alpha1", &self.alpha1, &mut out);
        sp("ku", &self.ku, &mut out);
        sp("rho1", &self.rho1, &mut out);
        sp("rho2", &self.rho2, &mut out);
        sp("boundary_layer", &self.boundary_layer, &mut out);
        sp("distance", &self.distance, &mut out);
        sp("gain", &self.gain, &mut out);
        if let Some(t) = &self.torque {
            out.push(("torque", Some(t.kind.span())));
        }
        out
    }
}

impl Torque {
    pub(crate) fn present(&self) -> Present {
        let mut out = vec![("k", Some(self.k.span()))];
        if let Some(n) = &self.nominal {
            out.push(("nominal", Some(n.m.span())));
        }
        sp("beta", &self.beta, &mut out);
        sp("boundary_layer", &self.boundary_layer, &mut out);
        sp("gamma", &self.gamma, &mut out);
        sp("projection", &self.projection, &mut out);
        sp("eta_derivative", &self.eta_derivative, &mut out);
        sp("filter_wf", &self.filter_wf, &mut out);
        out
    }
}

impl ScheduleSection {
    pub(crate) fn present(&self) -> Present {
        let mut out = Vec::new();
        sp("graph", &self.graph, &mut out);
        sp("negative", &self.negative, &mut out);
        sp("otherwise", &self.otherwise, &mut out);
        sp("period", &self.period, &mut out);
        sp("sequence", &self.sequence, &mut out);
        sp("intervals", &self.intervals, &mut out);
        out
    }
}

/// A filled-in default: a value with no place in the file.
pub(crate) fn unplaced<T>(value: T) -> Spanned<T> {
    Spanned::new(0..0, value)
}

fn default_dt() -> Spanned<f64> {
    unplaced(0.001)
}

fn default_record_every() -> Spanned<u64> {
    unplaced(1)
}

fn default_phase() -> Spanned<f64> {
    unplaced(std::f64::consts::FRAC_PI_2)
}
