//! Resolution: from the file as written ([`Scenario`]) to the read-only model the engine
//! runs ([`Resolved`]), with every semantic check on the way, and the reverse direction
//! for the run folder: [`Scenario::normalized`] / [`Scenario::to_toml`] fill in every
//! default so that the written `scenario.toml` repeats the run exactly.

use std::f64::consts::TAU;
use std::ops::Range;

use cohort_agents::{EtaDerivative, LawSpec, TorqueLaw, TorqueSpec};
use cohort_leader::Trajectory;
use cohort_plant::{CarParams, DynamicParams, Model, SpeedLimit, State};
use cohort_topology::{Edge, Graph, GraphError, Interval, MAX_VEHICLES, Schedule, ScheduleError};
use serde_spanned::Spanned;

use crate::error::{ScenarioError, number, suggest};
use crate::schema::{
    Agents, EtaKind, Expect, Formation, GraphSection, LawKind, Leader, LeaderKind, ModelKind,
    Nominal, OutputFormat, OutputPrecision, Present, Scenario, ScheduleKind, ScheduleSection,
    Torque, TorqueKind, keys_for, unplaced,
};

/// Default projection interval of the adaptive law's estimates (docs/control-laws.md
/// §8.5: projection must be on by default).
pub const DEFAULT_PROJECTION: [f64; 2] = [0.1, 10.0];

/// A tick count must be an integer to within this many ticks (`duration / dt` carries
/// floating-point noise: `20 / 0.001 = 20000.000000000004`).
const TICK_SLACK: f64 = 1e-6;

/// Largest tick count: tick times `k as f64 * dt` are exact up to 2^53.
const MAX_TICKS: f64 = 9_007_199_254_740_992.0;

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

/// `[safety]`, resolved: the filter (if on) and the body size every run measures close
/// approaches against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safety {
    /// `Some` iff the filter is on.
    pub filter: Option<cohort_agents::safety::SafetySpec>,
    /// `D` (m): pairs closer than this count as too close in `summary.json`.
    pub body_size: f64,
}

impl Safety {
    /// `D` without the section, m: about a small robot's body.
    pub const DEFAULT_DISTANCE: f64 = 0.2;
    /// Sensing radius without the key, m.
    pub const DEFAULT_RADIUS: f64 = 1.0;
    /// Look-ahead without the key, m.
    pub const DEFAULT_LOOKAHEAD: f64 = 0.05;
    /// `gamma dt` without the key: half of the largest safe value, 1.
    pub const DEFAULT_GAIN_DT: f64 = 0.5;
}

/// The pacing of `cohort run --mode realtime`, resolved. The plant integrates one
/// `timing.dt` per loop, so `speed = plant_rate * dt` by construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realtime {
    /// Plant loop rate (Hz, wall clock).
    pub plant_rate: f64,
    /// Control rate of every agent (Hz, wall clock).
    pub agent_rate: f64,
    /// Publishing rate of the leader (Hz, wall clock).
    pub leader_rate: f64,
    /// Age (s of simulated time, ticks * dt) of the sample's state past which a
    /// neighbour's broadcast counts as lost; equal to wall-clock age at speed 1.
    pub link_timeout: f64,
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// Age (s of simulated time) past which the plant treats a command as lost and
    /// applies `faults.on_disable` until a fresh one comes; at least one control period.
    pub command_timeout: f64,
    /// Position error bound (m) of a realtime run; `None`: the run computes it.
    pub tolerance: Option<f64>,
    /// Heading error bound (rad) of a realtime run; `None`: the run computes it.
    pub heading_tolerance: Option<f64>,
}

impl Realtime {
    /// Default agent control rate (Hz).
    pub const DEFAULT_AGENT_RATE: f64 = 200.0;
    /// Default link timeout (s).
    pub const DEFAULT_LINK_TIMEOUT: f64 = 0.05;
    /// Default command timeout, in control periods: a command may run up to three
    /// periods late (jitter, a descheduled agent) before the plant acts on its loss.
    pub const DEFAULT_COMMAND_TIMEOUT_PERIODS: f64 = 4.0;

    /// The control period of an agent in simulated seconds: the Euler step of its
    /// estimators.
    pub fn control_period(&self) -> f64 {
        self.speed / self.agent_rate
    }
}

impl Resolved {
    /// Every link of the scenario's graphs, sorted by receiver then sender: the links a
    /// fault can act on.
    pub fn links(&self) -> Vec<cohort_topology::Link> {
        crate::faults::graph_links(&self.graphs)
    }

    /// The window (s) of the connectivity monitor: `faults.window`, else the
    /// schedule's period, else 1 s.
    pub fn connectivity_window(&self) -> f64 {
        self.faults
            .window
            .unwrap_or_else(|| crate::faults::default_window(&self.schedule))
    }
}

/// `polygon(n, r, phase)` of docs/scenarios.md: `r (cos(phase + 2 pi k/n), sin(phase + 2 pi
/// k/n))` for `k = 0..n-1`, vehicle `k + 1` at index `k`.
pub fn polygon(n: usize, radius: f64, phase: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = phase + TAU * k as f64 / n as f64;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect()
}

type Result<T> = std::result::Result<T, ScenarioError>;

fn err(
    key: impl Into<String>,
    span: Option<Range<usize>>,
    message: impl Into<String>,
) -> ScenarioError {
    ScenarioError::invalid(key, span, message)
}

fn finite(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = *v.get_ref();
    if x.is_finite() {
        Ok(x)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!("{x} is not a finite number"),
        ))
    }
}

/// `[realtime]` with its defaults. `plant_rate` and `speed` are tied by `speed =
/// plant_rate * dt` (the plant integrates one `dt` per loop): give either, or both if
/// they agree.
fn realtime(section: Option<&crate::schema::RealtimeSection>, dt: f64) -> Result<Realtime> {
    let empty = crate::schema::RealtimeSection::default();
    let s = section.unwrap_or(&empty);
    let opt =
        |key: &str, v: &Option<Spanned<f64>>| v.as_ref().map(|v| positive(key, v)).transpose();
    let plant_rate = opt("realtime.plant_rate", &s.plant_rate)?;
    let speed = opt("realtime.speed", &s.speed)?;
    let (plant_rate, speed) = match (plant_rate, speed) {
        (None, None) => (1.0 / dt, 1.0),
        (Some(r), None) => (r, r * dt),
        (None, Some(v)) => (v / dt, v),
        (Some(r), Some(v)) => {
            if ((r * dt) / v - 1.0).abs() > 1e-9 {
                let span = s.speed.as_ref().map(|v| v.span());
                return Err(err(
                    "realtime.speed",
                    span,
                    format!(
                        "{v} disagrees with realtime.plant_rate = {r} Hz and timing.dt = {dt} s: \
                         the plant integrates one dt per loop, so speed = plant_rate * dt = {}; \
                         give only one of the two",
                        r * dt
                    ),
                ));
            }
            (r, v)
        }
    };
    let agent_rate =
        opt("realtime.agent_rate", &s.agent_rate)?.unwrap_or(Realtime::DEFAULT_AGENT_RATE);
    let leader_rate = opt("realtime.leader_rate", &s.leader_rate)?.unwrap_or(agent_rate);
    let link_timeout =
        opt("realtime.link_timeout", &s.link_timeout)?.unwrap_or(Realtime::DEFAULT_LINK_TIMEOUT);
    for (key, rate, v) in [
        ("realtime.agent_rate", agent_rate, &s.agent_rate),
        ("realtime.leader_rate", leader_rate, &s.leader_rate),
    ] {
        if rate > plant_rate {
            return Err(err(
                key,
                v.as_ref().map(|v| v.span()),
                format!(
                    "{rate} Hz is faster than the plant ({plant_rate} Hz): a controller cannot \
                     see new states more often than the plant makes them"
                ),
            ));
        }
    }
    let control_period = speed / agent_rate;
    let command_timeout = match &s.command_timeout {
        None => Realtime::DEFAULT_COMMAND_TIMEOUT_PERIODS * control_period,
        Some(v) => {
            let t = positive("realtime.command_timeout", v)?;
            // Relative slack: a timeout of exactly one period, written as a decimal,
            // may round just below speed / agent_rate.
            if t < control_period * (1.0 - 1e-9) {
                return Err(err(
                    "realtime.command_timeout",
                    Some(v.span()),
                    format!(
                        "{t} s is shorter than one control period ({control_period} s = \
                         speed / agent_rate = {speed} / {agent_rate} Hz): every command would \
                         count as lost before the next could come"
                    ),
                ));
            }
            t
        }
    };
    Ok(Realtime {
        plant_rate,
        agent_rate,
        leader_rate,
        link_timeout,
        speed,
        command_timeout,
        tolerance: opt("realtime.tolerance", &s.tolerance)?,
        heading_tolerance: opt("realtime.heading_tolerance", &s.heading_tolerance)?,
    })
}

/// `[safety]` with its defaults; the filter needs the kinematic unicycle (it predicts the
/// held command with that plant's step), `gain * dt <= 1` (else `h(k+1) >= (1 - gamma dt)
/// h(k)` lets `h` change sign) and a sensing radius beyond `D + 2 l`.
fn safety(section: Option<&crate::schema::SafetySection>, dt: f64, model: Model) -> Result<Safety> {
    let Some(s) = section else {
        return Ok(Safety {
            filter: None,
            body_size: Safety::DEFAULT_DISTANCE,
        });
    };
    let opt =
        |key: &str, v: &Option<Spanned<f64>>| v.as_ref().map(|v| positive(key, v)).transpose();
    let distance = opt("safety.distance", &s.distance)?.unwrap_or(Safety::DEFAULT_DISTANCE);
    let enabled = s.enabled.as_ref().is_none_or(|e| *e.get_ref());
    if !enabled {
        return Ok(Safety {
            filter: None,
            body_size: distance,
        });
    }
    let span = |v: &Option<Spanned<f64>>| v.as_ref().map(|v| v.span());
    let gain = opt("safety.gain", &s.gain)?.unwrap_or(Safety::DEFAULT_GAIN_DT / dt);
    if gain * dt > 1.0 {
        return Err(err(
            "safety.gain",
            span(&s.gain),
            format!(
                "{gain} 1/s with timing.dt = {dt} s gives gamma dt = {} > 1: the sampled \
                 barrier h(k+1) >= (1 - gamma dt) h(k) would let h change sign",
                gain * dt
            ),
        ));
    }
    let lookahead = opt("safety.lookahead", &s.lookahead)?.unwrap_or(Safety::DEFAULT_LOOKAHEAD);
    let radius = opt("safety.radius", &s.radius)?.unwrap_or(Safety::DEFAULT_RADIUS);
    let spec = cohort_agents::safety::SafetySpec {
        distance,
        gain,
        radius,
        lookahead,
    };
    if radius <= spec.lookahead_distance() {
        return Err(err(
            "safety.radius",
            span(&s.radius),
            format!(
                "{radius} m does not reach past D + 2 l = {} m: a vehicle would be inside \
                 the unsafe set before it is sensed",
                spec.lookahead_distance()
            ),
        ));
    }
    if model != Model::Unicycle {
        return Err(err(
            "safety.enabled",
            s.enabled.as_ref().map(|v| v.span()),
            format!(
                "the filter is for the kinematic unicycle (it predicts the held (v, w) with \
                 that plant's step), not agents.model = \"{}\"; set enabled = false",
                model.name()
            ),
        ));
    }
    Ok(Safety {
        filter: Some(spec),
        body_size: distance,
    })
}

fn positive(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = finite(key, v)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(err(key, Some(v.span()), format!("{x} must be > 0")))
    }
}

fn non_negative(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = finite(key, v)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        Err(err(key, Some(v.span()), format!("{x} must be >= 0")))
    }
}

fn pair(key: &str, v: &Spanned<[f64; 2]>, need: fn(f64) -> bool, what: &str) -> Result<[f64; 2]> {
    let x = *v.get_ref();
    if x.iter().all(|c| c.is_finite() && need(*c)) {
        Ok(x)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!("[{}, {}]: both entries must be {what}", x[0], x[1]),
        ))
    }
}

/// A key the kind needs: its absence is reported at the `kind = ...` line.
fn required<'a, T>(
    section: &str,
    name: &str,
    v: &'a Option<Spanned<T>>,
    kind: &str,
    kind_span: &Range<usize>,
) -> Result<&'a Spanned<T>> {
    v.as_ref().ok_or_else(|| {
        err(
            format!("{section}.{name}"),
            Some(kind_span.clone()),
            format!("missing: kind = \"{kind}\" needs `{name}`"),
        )
    })
}

/// Rejects keys that belong to another kind of the same section.
fn only_keys_of(section: &str, kind: &str, present: &Present) -> Result<()> {
    let Some((what, allowed)) = keys_for(section, kind) else {
        return Ok(());
    };
    for (key, span) in present {
        if !allowed.contains(key) {
            let list: Vec<String> = allowed.iter().map(|k| format!("`{k}`")).collect();
            return Err(err(
                format!("{section}.{key}"),
                span.clone(),
                format!(
                    "`{key}` is not a parameter of {what} `{kind}`, which takes {}",
                    list.join(", ")
                ),
            ));
        }
    }
    Ok(())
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
        // Timing.
        let t = &self.timing;
        let dt = positive("timing.dt", &t.dt)?;
        let duration = positive("timing.duration", &t.duration)?;
        let ratio = duration / dt;
        let ticks = ratio.round();
        let dspan = Some(t.duration.span());
        if !ratio.is_finite() || ticks > MAX_TICKS {
            return Err(err(
                "timing.duration",
                dspan,
                format!(
                    "duration / dt = {} / {} = {} steps is more than cohort can count \
                     exactly (2^53): make timing.duration shorter or timing.dt longer",
                    number(duration),
                    number(dt),
                    number(ratio)
                ),
            ));
        }
        // Past ~1e10 ticks a division's rounding error exceeds the absolute slack.
        let slack = TICK_SLACK.max(4.0 * f64::EPSILON * ratio);
        if (ratio - ticks).abs() > slack {
            return Err(err(
                "timing.duration",
                dspan,
                format!(
                    "duration / dt = {duration} / {dt} = {ratio} is not a whole number of \
                     steps: make duration a multiple of dt"
                ),
            ));
        }
        if ticks < 1.0 {
            return Err(err(
                "timing.duration",
                dspan,
                format!("{duration} s is shorter than one step (dt = {dt} s)"),
            ));
        }
        let record_every = *t.record_every.get_ref();
        if record_every == 0 {
            return Err(err(
                "timing.record_every",
                Some(t.record_every.span()),
                "must be at least 1 (1 records every tick)",
            ));
        }

        // Check.
        let c = &self.check;
        let tolerance = positive("check.tolerance", &c.tolerance)?;
        let heading_tolerance = c
            .heading_tolerance
            .as_ref()
            .map(|v| positive("check.heading_tolerance", v))
            .transpose()?;
        let settle_time = c
            .settle_time
            .as_ref()
            .map(|v| non_negative("check.settle_time", v))
            .transpose()?;

        let divergence_bound = c
            .divergence_bound
            .as_ref()
            .map(|v| positive("check.divergence_bound", v))
            .transpose()?;

        // Leader, model, agents.
        let trajectory = self.trajectory()?;
        let (model, torque_limit) = self.model()?;
        let speed_limit = self.speed_limit(&model)?;
        let kind = *self.agents.model.get_ref();
        if trajectory.is_scalar() == kind.is_vehicle() {
            let lk = self.leader.kind.get_ref().as_str();
            let message = if kind.is_vehicle() {
                format!(
                    "a {lk} leader is scalar (Ch. 3); {} vehicles need a planar leader: \
                     circle, line, figure-eight or sinusoid",
                    kind.as_str()
                )
            } else {
                format!(
                    "a {lk} leader is planar; {} agents need the scalar leader `harmonic`",
                    kind.as_str()
                )
            };
            return Err(err("leader.kind", Some(self.leader.kind.span()), message));
        }
        let vehicles = vehicle_count(&self.agents)?;
        let initial = initial_states(&self.agents, vehicles)?;
        if let Model::CarLike(car) = &model
            && let Some(j) = initial.iter().position(|x| x[3].abs() > car.phi_max)
        {
            return Err(err(
                "agents.initial",
                Some(self.agents.initial.span()),
                format!(
                    "vehicle {}'s steering angle phi = {} is outside car.phi_max = {}",
                    j + 1,
                    initial[j][3],
                    car.phi_max
                ),
            ));
        }
        let offsets = offsets(&self.agents, vehicles)?;
        let law = self.law_spec()?;

        // Graphs and schedule.
        let (graphs, schedule) = self.graphs_and_schedule(vehicles)?;
        let faults = crate::faults::fault_plan(
            self.faults.as_ref(),
            &crate::faults::Context {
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
            duration,
            ticks: ticks as u64,
            record_every,
            tolerance,
            heading_tolerance,
            settle_time,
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
            expect: c.expect,
            divergence_bound,
            faults,
            realtime: realtime(self.realtime.as_ref(), dt)?,
            output_format: self.output_format(),
            output_precision: self.output_precision()?,
            safety: safety(self.safety.as_ref(), dt, model)?,
        })
    }

    fn output_format(&self) -> OutputFormat {
        self.output
            .as_ref()
            .and_then(|o| o.format.as_ref())
            .map_or(OutputFormat::Csv, |f| *f.get_ref())
    }

    /// `[output] precision`; `float32` needs `format = "parquet"` (the CSV is exact).
    fn output_precision(&self) -> Result<OutputPrecision> {
        let Some(p) = self.output.as_ref().and_then(|o| o.precision.as_ref()) else {
            return Ok(OutputPrecision::Float64);
        };
        if *p.get_ref() == OutputPrecision::Float32 && self.output_format() != OutputFormat::Parquet
        {
            return Err(err(
                "output.precision",
                Some(p.span()),
                "\"float32\" applies to a Parquet trajectory only: add format = \"parquet\" \
                 (or --format parquet); trajectory.csv always holds the exact doubles",
            ));
        }
        Ok(*p.get_ref())
    }

    fn trajectory(&self) -> Result<Trajectory> {
        let l: &Leader = &self.leader;
        let kind = l.kind.get_ref().as_str();
        let kspan = l.kind.span();
        only_keys_of("leader", kind, &l.present())?;
        let num = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            finite(
                &format!("leader.{name}"),
                required("leader", name, v, kind, &kspan)?,
            )
        };
        let point = |name: &str, v: &Option<Spanned<[f64; 2]>>| -> Result<[f64; 2]> {
            v.as_ref().map_or(Ok([0.0, 0.0]), |v| {
                pair(&format!("leader.{name}"), v, |_| true, "finite")
            })
        };
        let opt = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            v.as_ref()
                .map_or(Ok(0.0), |v| finite(&format!("leader.{name}"), v))
        };
        let trajectory = match l.kind.get_ref() {
            LeaderKind::Circle => Trajectory::Circle {
                center: point("center", &l.center)?,
                radius: num("radius", &l.radius)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Line => Trajectory::Line {
                start: point("start", &l.start)?,
                heading: opt("heading", &l.heading)?,
                speed: num("speed", &l.speed)?,
            },
            LeaderKind::FigureEight => Trajectory::FigureEight {
                center: point("center", &l.center)?,
                a: num("a", &l.a)?,
                b: num("b", &l.b)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Sinusoid => Trajectory::Sinusoid {
                start: point("start", &l.start)?,
                speed: num("speed", &l.speed)?,
                amplitude: num("amplitude", &l.amplitude)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Harmonic => Trajectory::Harmonic {
                a_sin: opt("a_sin", &l.a_sin)?,
                a_cos: opt("a_cos", &l.a_cos)?,
                omega: num("omega", &l.omega)?,
            },
        };
        trajectory.validate().map_err(|e| {
            let cohort_leader::TrajectoryError::BadParameter { param, .. } = &e;
            // "center x" -> leader.center
            let name = param.split(' ').next().unwrap_or(param);
            let span = l
                .present()
                .into_iter()
                .find(|(k, _)| *k == name)
                .and_then(|(_, s)| s);
            err(format!("leader.{name}"), span, e.to_string())
        })?;
        Ok(trajectory)
    }

    fn model(&self) -> Result<(Model, Option<f64>)> {
        let kind = *self.agents.model.get_ref();
        match (kind, &self.car) {
            (ModelKind::CarLike, None) => {
                return Err(err(
                    "car",
                    Some(self.agents.model.span()),
                    "car-like vehicles need a [car] section with wheelbase, phi_max, \
                     phi_rate_max, steer_lag",
                ));
            }
            (ModelKind::CarLike, Some(c)) => {
                if self.plant.is_some() {
                    return Err(err(
                        "plant",
                        None,
                        "car-like vehicles take (v, w) commands; [plant] is for \
                         dynamic-unicycle vehicles",
                    ));
                }
                let params = CarParams {
                    wheelbase: positive("car.wheelbase", &c.wheelbase)?,
                    phi_max: positive("car.phi_max", &c.phi_max)?,
                    phi_rate_max: positive("car.phi_rate_max", &c.phi_rate_max)?,
                    steer_lag: positive("car.steer_lag", &c.steer_lag)?,
                };
                if params.phi_max >= std::f64::consts::FRAC_PI_2 {
                    return Err(err(
                        "car.phi_max",
                        Some(c.phi_max.span()),
                        format!(
                            "{} must be below pi/2: tan(phi) is unbounded there",
                            params.phi_max
                        ),
                    ));
                }
                return Ok((Model::CarLike(params), None));
            }
            (_, Some(_)) => {
                return Err(err(
                    "car",
                    None,
                    format!(
                        "only car-like vehicles take a [car] section (agents.model = \"{}\")",
                        kind.as_str()
                    ),
                ));
            }
            (_, None) => {}
        }
        match (kind, &self.plant) {
            (ModelKind::DynamicUnicycle, None) => Err(err(
                "plant",
                Some(self.agents.model.span()),
                "dynamic-unicycle vehicles need a [plant] section with m, inertia, r1, r2, b",
            )),
            (ModelKind::DynamicUnicycle, Some(p)) => {
                let params = DynamicParams {
                    m: positive("plant.m", &p.m)?,
                    inertia: positive("plant.inertia", &p.inertia)?,
                    r1: positive("plant.r1", &p.r1)?,
                    r2: positive("plant.r2", &p.r2)?,
                    b: positive("plant.b", &p.b)?,
                };
                let limit = p
                    .torque_limit
                    .as_ref()
                    .map(|v| positive("plant.torque_limit", v))
                    .transpose()?;
                Ok((Model::DynamicUnicycle(params), limit))
            }
            (_, Some(_)) => Err(err(
                "plant",
                None,
                format!(
                    "only dynamic-unicycle vehicles take a [plant] section \
                     (agents.model = \"{}\")",
                    kind.as_str()
                ),
            )),
            (ModelKind::SingleIntegrator, None) => Ok((Model::SingleIntegrator, None)),
            (ModelKind::DoubleIntegrator, None) => Ok((Model::DoubleIntegrator, None)),
            (ModelKind::Unicycle, None) => Ok((Model::Unicycle, None)),
            // Answered with [car] above; kept total rather than panicking.
            (ModelKind::CarLike, None) => Err(err("car", None, "car-like vehicles need [car]")),
        }
    }

    /// `agents.v_max`, `agents.w_max`: clipped by the plant, only where the input is
    /// `(v, w)`; a dynamic unicycle's `v, w` are states, limited through its torques.
    fn speed_limit(&self, model: &Model) -> Result<Option<SpeedLimit>> {
        let a = &self.agents;
        let (v, w) = (a.v_max.as_ref(), a.w_max.as_ref());
        let Some(first) = v.or(w) else {
            return Ok(None);
        };
        if !model.takes_velocities() {
            let key = if v.is_some() {
                "agents.v_max"
            } else {
                "agents.w_max"
            };
            return Err(err(
                key,
                Some(first.span()),
                format!(
                    "a speed limit clips the (v, w) command of unicycles and cars; \
                     {} vehicles take {} (use plant.torque_limit for a dynamic unicycle)",
                    self.agents.model.get_ref().as_str(),
                    model.input_names().join(", ")
                ),
            ));
        }
        let limit =
            |key, x: Option<&Spanned<f64>>| x.map_or(Ok(f64::INFINITY), |x| positive(key, x));
        Ok(Some(SpeedLimit {
            v_max: limit("agents.v_max", v)?,
            w_max: limit("agents.w_max", w)?,
        }))
    }

    fn law_spec(&self) -> Result<LawSpec> {
        let l = &self.law;
        let model = *self.agents.model.get_ref();
        let kind = *l.kind.get_ref();
        let kname = kind.as_str();
        let kspan = l.kind.span();
        let fits = match kind {
            LawKind::FirstOrder => model == ModelKind::SingleIntegrator,
            LawKind::DoubleIntegrator => model == ModelKind::DoubleIntegrator,
            LawKind::SingleVehicle => model == ModelKind::Unicycle,
            LawKind::Cascade | LawKind::Novel => model.is_vehicle(),
            LawKind::LookAhead => matches!(model, ModelKind::Unicycle | ModelKind::CarLike),
        };
        if !fits {
            let right = match model {
                ModelKind::SingleIntegrator => "first-order",
                ModelKind::DoubleIntegrator => "double-integrator",
                ModelKind::Unicycle => "single-vehicle, cascade, novel or look-ahead",
                ModelKind::DynamicUnicycle => "cascade or novel (with [law.torque])",
                ModelKind::CarLike => "cascade, novel or look-ahead",
            };
            let why = match kind {
                LawKind::FirstOrder => "drives single integrators (Ex. 3.1)",
                LawKind::DoubleIntegrator => "drives double integrators (Ex. 3.2)",
                LawKind::SingleVehicle => {
                    "steers one kinematic unicycle (Thm 4.4), not a torque-driven one"
                }
                LawKind::Cascade | LawKind::Novel => {
                    "steers planar vehicles in chained form (Ch. 4)"
                }
                LawKind::LookAhead => "commands (v, w) of kinematic vehicles, not wheel torques",
            };
            return Err(err(
                "law.kind",
                Some(kspan),
                format!(
                    "the {kname} law {why}; {} agents need the {right} law",
                    model.as_str()
                ),
            ));
        }
        match (model, &l.torque) {
            (ModelKind::DynamicUnicycle, None) => {
                return Err(err(
                    "law.torque",
                    Some(kspan),
                    "dynamic-unicycle vehicles are driven by wheel torques: add a [law.torque] \
                     section (kind = \"exact\" | \"robust\" | \"adaptive\")",
                ));
            }
            (ModelKind::Unicycle | ModelKind::CarLike, Some(t)) => {
                return Err(err(
                    "law.torque",
                    Some(t.kind.span()),
                    format!(
                        "{} take (v, w) directly; a torque section needs \
                         agents.model = \"dynamic-unicycle\" and a [plant]",
                        if model == ModelKind::CarLike {
                            "car-like vehicles"
                        } else {
                            "kinematic unicycles"
                        }
                    ),
                ));
            }
            _ => {}
        }
        only_keys_of("law", kname, &l.present())?;
        let gain = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            positive(
                &format!("law.{name}"),
                required("law", name, v, kname, &kspan)?,
            )
        };
        // Sign gains may be 0 or too small on purpose (negative controls); validate()
        // explains what that does.
        let sign_gain = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            non_negative(
                &format!("law.{name}"),
                required("law", name, v, kname, &kspan)?,
            )
        };
        let torque = match &l.torque {
            Some(t) => Some(self.torque_spec(t, kind)?),
            None => None,
        };
        let spec = match kind {
            LawKind::FirstOrder => LawSpec::FirstOrder {
                p: sign_gain("p", &l.p)?,
            },
            LawKind::DoubleIntegrator => LawSpec::DoubleIntegrator {
                k1: gain("k1", &l.k1)?,
                p: sign_gain("p", &l.p)?,
            },
            LawKind::SingleVehicle => LawSpec::SingleVehicle {
                k1: gain("k1", &l.k1)?,
                k2: gain("k2", &l.k2)?,
                k3: gain("k3", &l.k3)?,
            },
            LawKind::Cascade => LawSpec::Cascade {
                k2: gain("k2", &l.k2)?,
                k3: gain("k3", &l.k3)?,
                p1: sign_gain("p1", &l.p1)?,
                p2: sign_gain("p2", &l.p2)?,
                torque,
            },
            LawKind::Novel => LawSpec::Novel {
                alpha1: gain("alpha1", &l.alpha1)?,
                ku: gain("ku", &l.ku)?,
                rho1: sign_gain("rho1", &l.rho1)?,
                rho2: sign_gain("rho2", &l.rho2)?,
                boundary_layer: l
                    .boundary_layer
                    .as_ref()
                    .map_or(Ok(0.0), |v| non_negative("law.boundary_layer", v))?,
                torque,
            },
            // A car cannot turn tighter than l / tan(phi_max): the law keeps its speed
            // up to what the asked-for turn needs (docs/control-laws.md §14).
            LawKind::LookAhead => LawSpec::LookAhead {
                distance: gain("distance", &l.distance)?,
                gain: gain("gain", &l.gain)?,
                turn_radius: match self.model()?.0 {
                    Model::CarLike(c) => c.wheelbase / c.phi_max.tan(),
                    _ => 0.0,
                },
            },
        };
        // The agents crate has the last word on its own domains; the checks above
        // should make this unreachable, but a message beats a panic in the engine.
        spec.validate()
            .map_err(|e| err("law", Some(kspan), e.to_string()))?;
        Ok(spec)
    }

    fn torque_spec(&self, t: &Torque, law: LawKind) -> Result<TorqueSpec> {
        let kind = *t.kind.get_ref();
        let kname = kind.as_str();
        let kspan = t.kind.span();
        only_keys_of("law.torque", kname, &t.present())?;
        let plant = self.plant_truth().ok_or_else(|| {
            err(
                "plant",
                Some(kspan.clone()),
                "a torque law needs the vehicle geometry r1, r2, b from [plant]",
            )
        })?;
        let k = positive("law.torque.k", &t.k)?;
        let nominal = match (&t.nominal, kind) {
            (Some(n), _) => nominal(n)?,
            (None, TorqueKind::Exact) => (plant.m, plant.inertia),
            (None, _) => {
                return Err(err(
                    "law.torque.nominal",
                    Some(kspan),
                    format!(
                        "the {kname} law needs what the controller believes: \
                         nominal = {{ m = ..., inertia = ... }} (the truth is in [plant])"
                    ),
                ));
            }
        };
        let eta_kind = t.eta_derivative.as_ref().map_or(
            if law == LawKind::Cascade {
                EtaKind::Analytic
            } else {
                EtaKind::Filter
            },
            |e| *e.get_ref(),
        );
        let eta_span = t.eta_derivative.as_ref().map(Spanned::span);
        let eta_derivative = match eta_kind {
            EtaKind::Analytic => {
                if law == LawKind::Novel {
                    return Err(err(
                        "law.torque.eta_derivative",
                        eta_span,
                        "the novel law has sign terms, so eta' has impulses and no analytic \
                         form: use \"filter\" with filter_wf (docs/control-laws.md §8.2)",
                    ));
                }
                if let Some(wf) = &t.filter_wf {
                    return Err(err(
                        "law.torque.filter_wf",
                        Some(wf.span()),
                        "only used with eta_derivative = \"filter\" (here: analytic)",
                    ));
                }
                EtaDerivative::Analytic
            }
            EtaKind::Filter => {
                let wf = t.filter_wf.as_ref().ok_or_else(|| {
                    err(
                        "law.torque.filter_wf",
                        eta_span.clone().or(Some(kspan.clone())),
                        "the command filter needs its bandwidth filter_wf (rad/s), e.g. 30",
                    )
                })?;
                EtaDerivative::Filter {
                    wf: positive("law.torque.filter_wf", wf)?,
                }
            }
        };
        let law = match kind {
            TorqueKind::Exact => TorqueLaw::Exact,
            TorqueKind::Robust => TorqueLaw::Robust {
                beta: pair(
                    "law.torque.beta",
                    required("law.torque", "beta", &t.beta, kname, &kspan)?,
                    |x| x >= 0.0,
                    ">= 0 and finite",
                )?,
                boundary_layer: t
                    .boundary_layer
                    .as_ref()
                    .map_or(Ok(0.0), |v| non_negative("law.torque.boundary_layer", v))?,
            },
            TorqueKind::Adaptive => {
                let projection = match &t.projection {
                    Some(v) => {
                        let [lo, hi] = pair("law.torque.projection", v, |x| x > 0.0, "> 0")?;
                        if lo > hi {
                            return Err(err(
                                "law.torque.projection",
                                Some(v.span()),
                                format!("[{lo}, {hi}]: write [min, max] with min <= max"),
                            ));
                        }
                        [lo, hi]
                    }
                    None => DEFAULT_PROJECTION,
                };
                let [lo, hi] = projection;
                let inside = |x: f64| (lo..=hi).contains(&x);
                if !(inside(nominal.0) && inside(nominal.1)) {
                    return Err(err(
                        "law.torque.nominal",
                        t.nominal.as_ref().map(|n| n.m.span()),
                        format!(
                            "the initial estimate (m, inertia) = ({}, {}) must lie inside the \
                             projection [{lo}, {hi}]",
                            nominal.0, nominal.1
                        ),
                    ));
                }
                TorqueLaw::Adaptive {
                    gamma: pair(
                        "law.torque.gamma",
                        required("law.torque", "gamma", &t.gamma, kname, &kspan)?,
                        |x| x > 0.0,
                        "> 0 and finite",
                    )?,
                    projection,
                }
            }
        };
        Ok(TorqueSpec {
            law,
            k,
            nominal: DynamicParams {
                m: nominal.0,
                inertia: nominal.1,
                ..plant
            },
            eta_derivative,
        })
    }

    /// The plant's parameters as written (unchecked beyond what `model()` did).
    fn plant_truth(&self) -> Option<DynamicParams> {
        self.plant.as_ref().map(|p| DynamicParams {
            m: *p.m.get_ref(),
            inertia: *p.inertia.get_ref(),
            r1: *p.r1.get_ref(),
            r2: *p.r2.get_ref(),
            b: *p.b.get_ref(),
        })
    }

    fn graphs_and_schedule(&self, m: usize) -> Result<(Vec<(String, Graph)>, Schedule)> {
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

    /// A copy with every default written out: leader parameters, padded start states,
    /// formation offsets, torque options, a fixed schedule for a single named graph.
    /// Loading the normalised scenario resolves to the same [`Resolved`].
    pub fn normalized(&self) -> Scenario {
        let mut s = self.clone();
        let zero = || Some(unplaced([0.0, 0.0]));
        let l = &mut s.leader;
        match l.kind.get_ref() {
            LeaderKind::Circle | LeaderKind::FigureEight => {
                l.center = l.center.take().or_else(zero);
            }
            LeaderKind::Line => {
                l.start = l.start.take().or_else(zero);
                l.heading = l.heading.take().or(Some(unplaced(0.0)));
            }
            LeaderKind::Sinusoid => l.start = l.start.take().or_else(zero),
            LeaderKind::Harmonic => {
                l.a_sin = l.a_sin.take().or(Some(unplaced(0.0)));
                l.a_cos = l.a_cos.take().or(Some(unplaced(0.0)));
            }
        }
        let model = *s.agents.model.get_ref();
        let dim = model.state_names().len();
        for state in s.agents.initial.get_mut() {
            let v = state.get_mut();
            if v.len() < dim {
                v.resize(dim, 0.0);
            }
        }
        if model.is_vehicle() && s.agents.formation.is_none() {
            let n = s.agents.initial.get_ref().len();
            s.agents.formation = Some(Formation::Offsets(unplaced(vec![unplaced([0.0, 0.0]); n])));
        }
        let law = *s.law.kind.get_ref();
        let truth = self.plant_truth();
        if let Some(t) = &mut s.law.torque {
            let analytic = law == LawKind::Cascade;
            if t.eta_derivative.is_none() {
                t.eta_derivative = Some(unplaced(if analytic {
                    EtaKind::Analytic
                } else {
                    EtaKind::Filter
                }));
            }
            match t.kind.get_ref() {
                TorqueKind::Exact => {
                    if let (None, Some(p)) = (&t.nominal, truth) {
                        t.nominal = Some(Nominal {
                            m: unplaced(p.m),
                            inertia: unplaced(p.inertia),
                        });
                    }
                }
                TorqueKind::Robust => {
                    t.boundary_layer = t.boundary_layer.take().or(Some(unplaced(0.0)));
                }
                TorqueKind::Adaptive => {
                    t.projection = t.projection.take().or(Some(unplaced(DEFAULT_PROJECTION)));
                }
            }
        }
        if let Some(f) = &s.faults {
            s.faults = Some(crate::faults::normalized(f));
        }
        if let (Some(named), None) = (&s.graphs, &s.schedule)
            && let [(name, _)] = named.0.as_slice()
        {
            s.schedule = Some(ScheduleSection {
                kind: unplaced(ScheduleKind::Fixed),
                graph: Some(unplaced(name.clone())),
                negative: None,
                otherwise: None,
                period: None,
                sequence: None,
                intervals: None,
            });
        }
        s
    }

    /// The `scenario.toml` of a run folder: the normalised scenario (every default
    /// filled in) as TOML, under a comment header. Loading it gives the same
    /// [`Resolved`].
    ///
    /// Resolves first and returns its error if the scenario is invalid: the written
    /// text would otherwise re-report the problem at its own line numbers, not at the
    /// original file's.
    pub fn to_toml(&self) -> Result<String> {
        self.resolve()?;
        let body = toml::to_string(&self.normalized())
            .map_err(|e| ScenarioError::write(format!("cannot write the scenario as TOML: {e}")))?;
        let mut out = String::from(
            "# Resolved scenario: every default written out, so that running this file\n\
             # repeats the run exactly.\n",
        );
        if let Some(s) = &self.source.0 {
            out.push_str(&format!("# Source: {}\n", s.0));
        }
        out.push('\n');
        for line in body.lines() {
            out.push_str(&wrap_long_array(line));
            out.push('\n');
        }
        Ok(out)
    }

    /// Overrides the simulated time (the CLI's `--duration`).
    pub fn set_duration(&mut self, seconds: f64) {
        self.timing.duration = unplaced(seconds);
    }

    /// Overrides the seed (the CLI's `--seed`).
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }

    /// Overrides the trajectory's format (the CLI's `--format`).
    pub fn set_output_format(&mut self, format: OutputFormat) {
        self.output.get_or_insert_with(Default::default).format = Some(unplaced(format));
    }

    /// Overrides how a Parquet trajectory stores its data columns (the CLI's `--precision`).
    pub fn set_output_precision(&mut self, precision: OutputPrecision) {
        self.output.get_or_insert_with(Default::default).precision = Some(unplaced(precision));
    }

    /// Overrides how often ticks are recorded (the CLI's `--record-every`).
    pub fn set_record_every(&mut self, every: u64) {
        self.timing.record_every = unplaced(every);
    }

    /// Sets the bound a realtime run is judged against (`[realtime] tolerance` and
    /// `heading_tolerance`): the launcher writes the band it computed for a run into the
    /// run folder's scenario, so that every process, and a later reader, uses the same.
    pub fn set_realtime_tolerance(&mut self, position: f64, heading: Option<f64>) {
        let section = self.realtime.get_or_insert_with(Default::default);
        section.tolerance = Some(unplaced(position));
        section.heading_tolerance = heading.map(unplaced);
    }
}

/// `key = [a, b, ...]` longer than a line: one element per line, as a person would
/// write `initial` or `edges` (toml's pretty printer breaks every nested number too).
fn wrap_long_array(line: &str) -> String {
    const WIDTH: usize = 88;
    let Some((key, value)) = line.split_once(" = [") else {
        return line.to_owned();
    };
    if line.len() <= WIDTH || !value.ends_with(']') || key.contains('"') {
        return line.to_owned();
    }
    let inner = &value[..value.len() - 1];
    let mut elements = Vec::new();
    let (mut depth, mut in_string, mut start) = (0i32, false, 0);
    let bytes = inner.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\\' if in_string => i += 1,
            b'"' => in_string = !in_string,
            b'[' | b'{' if !in_string => depth += 1,
            b']' | b'}' if !in_string => depth -= 1,
            b',' if !in_string && depth == 0 => {
                elements.push(inner[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
        i += 1;
    }
    elements.push(inner[start..].trim());
    if depth != 0 || in_string || elements.len() < 2 {
        return line.to_owned();
    }
    let mut out = format!("{key} = [\n");
    for e in elements.iter().filter(|e| !e.is_empty()) {
        out.push_str(&format!("    {e},\n"));
    }
    out.push(']');
    out
}

fn nominal(n: &Nominal) -> Result<(f64, f64)> {
    Ok((
        positive("law.torque.nominal.m", &n.m)?,
        positive("law.torque.nominal.inertia", &n.inertia)?,
    ))
}

fn vehicle_count(a: &Agents) -> Result<usize> {
    let count = *a.count.get_ref();
    let span = Some(a.count.span());
    if count == 0 {
        return Err(err("agents.count", span, "needs at least one vehicle"));
    }
    if count > MAX_VEHICLES {
        return Err(err(
            "agents.count",
            span,
            format!(
                "{count} vehicles is more than the {MAX_VEHICLES} supported (the IPC \
                 messages have room for {MAX_VEHICLES})"
            ),
        ));
    }
    let n = a.initial.get_ref().len();
    if n != count {
        return Err(err(
            "agents.initial",
            Some(a.initial.span()),
            format!("{n} start states for agents.count = {count}: give one per vehicle"),
        ));
    }
    Ok(count)
}

fn initial_states(a: &Agents, count: usize) -> Result<Vec<State>> {
    let kind = *a.model.get_ref();
    let names = kind.state_names();
    let mut out = Vec::with_capacity(count);
    for (i, v) in a.initial.get_ref().iter().enumerate() {
        let key = format!("agents.initial[{i}]");
        let values = v.get_ref();
        if values.len() > names.len() {
            return Err(err(
                key,
                Some(v.span()),
                format!(
                    "{} values, but a {} state has {} ([{}])",
                    values.len(),
                    kind.as_str(),
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        let mut state: State = [0.0; 5];
        for (j, x) in values.iter().enumerate() {
            if !x.is_finite() {
                return Err(err(
                    key,
                    Some(v.span()),
                    format!("{} = {x} is not a finite number", names[j]),
                ));
            }
            state[j] = *x;
        }
        out.push(state);
    }
    Ok(out)
}

fn offsets(a: &Agents, count: usize) -> Result<Vec<[f64; 2]>> {
    let kind = *a.model.get_ref();
    match &a.formation {
        None => Ok(vec![[0.0, 0.0]; count]),
        Some(_) if !kind.is_vehicle() => Err(err(
            "agents.formation",
            None,
            format!(
                "{} agents take no formation (offsets are for planar vehicles)",
                kind.as_str()
            ),
        )),
        Some(Formation::Polygon(p)) => {
            let radius = non_negative("agents.formation.polygon.radius", &p.radius)?;
            let phase = finite("agents.formation.polygon.phase", &p.phase)?;
            Ok(polygon(count, radius, phase))
        }
        Some(Formation::Offsets(list)) => {
            let n = list.get_ref().len();
            if n != count {
                return Err(err(
                    "agents.formation.offsets",
                    Some(list.span()),
                    format!("{n} offsets for agents.count = {count}: give one per vehicle"),
                ));
            }
            list.get_ref()
                .iter()
                .enumerate()
                .map(|(i, o)| {
                    pair(
                        &format!("agents.formation.offsets[{i}]"),
                        o,
                        |_| true,
                        "finite",
                    )
                })
                .collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn polygon_matches_the_definition() {
        let p = polygon(4, 0.5, FRAC_PI_2 / 2.0);
        let h = 0.5 * std::f64::consts::FRAC_1_SQRT_2;
        for (got, want) in p.iter().zip([[h, h], [-h, h], [-h, -h], [h, -h]]) {
            assert!((got[0] - want[0]).abs() < 1e-15 && (got[1] - want[1]).abs() < 1e-15);
        }
        let p = polygon(5, 0.5, FRAC_PI_2);
        assert!(p[0][0].abs() < 1e-15 && (p[0][1] - 0.5).abs() < 1e-15);
    }

    /// The built-in `base` with `[table]` holding `section` appended, resolved.
    fn with_table(
        base: &str,
        table: &str,
        section: &str,
    ) -> std::result::Result<Resolved, ScenarioError> {
        let text = crate::builtin(base)
            .map(|b| b.toml.to_string())
            .unwrap_or_default();
        crate::parse(&format!("{text}\n[{table}]\n{section}\n"), "test.toml")?
            .scenario
            .resolve()
    }

    fn with_safety(base: &str, section: &str) -> std::result::Result<Resolved, ScenarioError> {
        with_table(base, "safety", section)
    }

    #[test]
    fn safety_defaults_off_switch_and_errors_name_the_key() {
        // Without the section: off, the default body size.
        let r = crate::builtin("sim2-novel")
            .map(|b| b.toml.to_string())
            .unwrap_or_default();
        let r = crate::parse(&r, "t.toml").and_then(|l| l.scenario.resolve());
        let safety = r.map(|r| r.safety).ok();
        assert_eq!(
            safety,
            Some(Safety {
                filter: None,
                body_size: 0.2
            })
        );
        // The section alone: on with every default (gamma = 0.5 / dt).
        let spec = with_safety("sim2-novel", "")
            .ok()
            .and_then(|r| r.safety.filter);
        assert_eq!(
            spec,
            Some(cohort_agents::safety::SafetySpec {
                distance: 0.2,
                gain: 500.0,
                radius: 1.0,
                lookahead: 0.05
            })
        );
        // Off, but the body size stays the stated one.
        let r = with_safety("sim2-novel", "enabled = false\ndistance = 0.3").map(|r| r.safety);
        assert_eq!(
            r.ok(),
            Some(Safety {
                filter: None,
                body_size: 0.3
            })
        );
        for (base, section, key, says) in [
            (
                "sim2-novel",
                "gain = 2000.0",
                "safety.gain",
                "gamma dt = 2 > 1",
            ),
            (
                "sim2-novel",
                "distance = 0.0",
                "safety.distance",
                "must be > 0",
            ),
            (
                "sim2-novel",
                "radius = 0.25",
                "safety.radius",
                "D + 2 l = 0.3",
            ),
            ("sim3-exact", "", "safety.enabled", "kinematic unicycle"),
        ] {
            let e = with_safety(base, section).err();
            assert_eq!(
                e.as_ref().and_then(|e| e.key()),
                Some(key),
                "{section}: {e:?}"
            );
            let e = e.map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(says), "{section}: {e}");
        }
    }

    fn with_realtime(section: &str) -> std::result::Result<Resolved, ScenarioError> {
        with_table("sim2-novel", "realtime", section)
    }

    #[test]
    fn realtime_defaults_and_keys() {
        let r = with_realtime("").map(|r| r.realtime).ok();
        let want = Realtime {
            plant_rate: 1000.0,
            agent_rate: 200.0,
            leader_rate: 200.0,
            link_timeout: 0.05,
            speed: 1.0,
            command_timeout: 0.02,
            tolerance: None,
            heading_tolerance: None,
        };
        assert_eq!(r, Some(want));
        let r = with_realtime("agent_rate = 100.0\nspeed = 0.5\nlink_timeout = 0.02")
            .map(|r| r.realtime)
            .ok();
        assert_eq!(
            r,
            Some(Realtime {
                plant_rate: 500.0,
                agent_rate: 100.0,
                leader_rate: 100.0,
                link_timeout: 0.02,
                speed: 0.5,
                command_timeout: 0.02,
                tolerance: None,
                heading_tolerance: None,
            })
        );
        assert!((want.control_period() - 0.005).abs() < 1e-15);
    }

    #[test]
    fn realtime_command_timeout_and_tolerances() {
        // The default follows the control period: 4 * speed / agent_rate.
        let r = with_realtime("agent_rate = 100.0").map(|r| r.realtime).ok();
        assert_eq!(r.map(|r| r.command_timeout), Some(0.04));
        let r = with_realtime("speed = 0.5").map(|r| r.realtime).ok();
        assert_eq!(r.map(|r| r.command_timeout), Some(0.01));
        let r = with_realtime("command_timeout = 0.1\ntolerance = 0.3\nheading_tolerance = 0.2")
            .map(|r| r.realtime)
            .ok();
        assert_eq!(
            r.map(|r| (r.command_timeout, r.tolerance, r.heading_tolerance)),
            Some((0.1, Some(0.3), Some(0.2)))
        );
        // Exactly one control period is allowed.
        let r = with_realtime("command_timeout = 0.005").map(|r| r.realtime.command_timeout);
        assert_eq!(r.ok(), Some(0.005));
    }

    #[test]
    fn realtime_new_keys_name_the_key() {
        for (section, key, says) in [
            (
                "command_timeout = 0.0",
                "realtime.command_timeout",
                "must be > 0",
            ),
            (
                "command_timeout = -0.1",
                "realtime.command_timeout",
                "must be > 0",
            ),
            (
                "command_timeout = nan",
                "realtime.command_timeout",
                "not a finite",
            ),
            (
                "command_timeout = inf",
                "realtime.command_timeout",
                "not a finite",
            ),
            (
                "command_timeout = 0.004",
                "realtime.command_timeout",
                "shorter than one control period",
            ),
            (
                "agent_rate = 100.0\ncommand_timeout = 0.009",
                "realtime.command_timeout",
                "(0.01 s = speed / agent_rate",
            ),
            ("tolerance = 0.0", "realtime.tolerance", "must be > 0"),
            ("tolerance = inf", "realtime.tolerance", "not a finite"),
            (
                "heading_tolerance = -1.0",
                "realtime.heading_tolerance",
                "must be > 0",
            ),
            (
                "heading_tolerance = nan",
                "realtime.heading_tolerance",
                "not a finite",
            ),
        ] {
            let e = with_realtime(section).err();
            assert_eq!(
                e.as_ref().and_then(|e| e.key()),
                Some(key),
                "{section}: {e:?}"
            );
            let e = e.map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(says), "{section}: {e}");
            // Located at the value in the file.
            assert!(e.starts_with("test.toml:"), "{e}");
        }
    }

    #[test]
    fn realtime_keys_round_trip_through_to_toml() {
        let text = crate::builtin("sim2-novel")
            .map(|b| b.toml.to_string())
            .unwrap_or_default();
        let written = |section: &str| -> String {
            crate::parse(&format!("{text}\n{section}\n"), "test.toml")
                .and_then(|l| l.scenario.to_toml())
                .unwrap_or_default()
        };
        let rt = "[realtime]\ncommand_timeout = 0.03\ntolerance = 0.25\nheading_tolerance = 0.5";
        let out = written(rt);
        for line in [
            "command_timeout = 0.03",
            "tolerance = 0.25",
            "heading_tolerance = 0.5",
        ] {
            assert!(out.contains(line), "{line} missing from\n{out}");
        }
        let again = crate::parse(&out, "again.toml").and_then(|l| l.resolve());
        assert_eq!(
            again.map(|r| r.realtime).ok(),
            with_realtime("command_timeout = 0.03\ntolerance = 0.25\nheading_tolerance = 0.5")
                .map(|r| r.realtime)
                .ok()
        );
        // Absent optional keys stay absent (the run computes the tolerances).
        let out = written("[realtime]\nagent_rate = 100.0");
        let section = out.split("[realtime]").nth(1).unwrap_or_default();
        assert!(section.contains("agent_rate = 100.0"), "{out}");
        for key in ["command_timeout", "tolerance"] {
            assert!(!section.contains(key), "{key} written:\n{out}");
        }
    }

    #[test]
    fn realtime_errors_name_the_key() {
        for (section, key) in [
            ("agent_rate = -1.0", "realtime.agent_rate"),
            ("agent_rate = 2000.0", "realtime.agent_rate"),
            ("plant_rate = 1000.0\nspeed = 2.0", "realtime.speed"),
        ] {
            let e = with_realtime(section)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains(key), "{section}: {e}");
        }
        let e = with_realtime("plant_hz = 1.0")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("plant_hz"), "{e}");
    }
}
