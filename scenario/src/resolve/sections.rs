//! The sections that set how a run is stepped, judged, paced, protected and written:
//! `[timing]`, `[check]`, `[realtime]`, `[safety]` and `[output]`, each with its
//! defaults.

use cohort_plant::Model;
use serde_spanned::Spanned;

use super::check::{Result, err, non_negative, positive};
use crate::error::number;
use crate::schema::{
    OutputFormat, OutputPrecision, RealtimeSection, SafetySection, Scenario, Trigger,
};

/// A tick count must be an integer to within this many ticks (`duration / dt` carries
/// floating-point noise: `20 / 0.001 = 20000.000000000004`).
const TICK_SLACK: f64 = 1e-6;

/// Largest tick count: tick times `k as f64 * dt` are exact up to 2^53.
const MAX_TICKS: f64 = 9_007_199_254_740_992.0;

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
    /// What starts an agent's control step.
    pub trigger: Trigger,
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

    /// Plant ticks per control period when `agent_rate` divides `plant_rate` (within a
    /// part in 10^9), else `None`.
    pub fn stride_of(plant_rate: f64, agent_rate: f64) -> Option<u64> {
        let n = (plant_rate / agent_rate).round();
        (n >= 1.0 && (plant_rate / agent_rate / n - 1.0).abs() < 1e-9).then_some(n as u64)
    }
}

/// `[timing]`, checked.
pub(super) struct Steps {
    pub dt: f64,
    pub duration: f64,
    /// `round(duration / dt)`.
    pub ticks: u64,
    pub record_every: u64,
}

/// `[check]`, checked.
pub(super) struct Bounds {
    pub tolerance: f64,
    pub heading_tolerance: Option<f64>,
    pub settle_time: Option<f64>,
    pub divergence_bound: Option<f64>,
}

impl Scenario {
    /// `[timing]`: a positive step, a duration that is a whole number of steps (at
    /// least one, at most 2^53), and a recording stride of at least 1.
    pub(super) fn steps(&self) -> Result<Steps> {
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

        Ok(Steps {
            dt,
            duration,
            ticks: ticks as u64,
            record_every,
        })
    }

    /// `[check]`: the bounds a run is judged against.
    pub(super) fn bounds(&self) -> Result<Bounds> {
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
        Ok(Bounds {
            tolerance,
            heading_tolerance,
            settle_time,
            divergence_bound,
        })
    }

    pub(super) fn output_format(&self) -> OutputFormat {
        self.output
            .as_ref()
            .and_then(|o| o.format.as_ref())
            .map_or(OutputFormat::Csv, |f| *f.get_ref())
    }

    /// `[output] precision`; `float32` needs `format = "parquet"` (the CSV is exact).
    pub(super) fn output_precision(&self) -> Result<OutputPrecision> {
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
}

/// `[realtime]` with its defaults. `plant_rate` and `speed` are tied by `speed =
/// plant_rate * dt` (the plant integrates one `dt` per loop): give either, or both if
/// they agree.
pub(super) fn realtime(section: Option<&RealtimeSection>, dt: f64) -> Result<Realtime> {
    let empty = RealtimeSection::default();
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
    let trigger = s.trigger.as_ref().map(|t| *t.get_ref()).unwrap_or_default();
    if trigger == Trigger::Sensor && Realtime::stride_of(plant_rate, agent_rate).is_none() {
        return Err(err(
            "realtime.trigger",
            s.trigger.as_ref().map(|t| t.span()),
            format!(
                "\"sensor\" wakes an agent on every n-th sensor sample, so agent_rate must \
                 divide plant_rate: {plant_rate} Hz / {agent_rate} Hz is not a whole number"
            ),
        ));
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
        trigger,
    })
}

/// `[safety]` with its defaults; the filter needs a plant whose one-step prediction it
/// knows (the kinematic unicycle or the car-like vehicle, both driven by `(v, w)`),
/// `gain * dt <= 1` (else `h(k+1) >= (1 - gamma dt) h(k)` lets `h` change sign) and a
/// sensing radius beyond `D + 2 l`.
pub(super) fn safety(section: Option<&SafetySection>, dt: f64, model: Model) -> Result<Safety> {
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
    let Some(vehicle) = cohort_agents::safety::Vehicle::of(&model) else {
        return Err(err(
            "safety.enabled",
            s.enabled.as_ref().map(|v| v.span()),
            format!(
                "the filter is for the kinematic unicycle and the car-like vehicle (it \
                 predicts the held (v, w) with that plant's step), not agents.model = \
                 \"{}\"; set enabled = false",
                model.name()
            ),
        ));
    };
    let spec = cohort_agents::safety::SafetySpec {
        distance,
        gain,
        radius,
        lookahead,
        vehicle,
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
    Ok(Safety {
        filter: Some(spec),
        body_size: distance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Resolved, ScenarioError};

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
                lookahead: 0.05,
                vehicle: cohort_agents::safety::Vehicle::Unicycle,
            })
        );
        // A car scenario: accepted, the filter predicts with the car's own plant.
        let car = with_safety("sim2-car", "")
            .ok()
            .and_then(|r| r.safety.filter.map(|f| (f.vehicle, r.model)));
        assert!(
            matches!(car, Some((cohort_agents::safety::Vehicle::Car(p), Model::CarLike(q))) if p == q),
            "{car:?}"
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
            (
                "ex3.1-first-order",
                "",
                "safety.enabled",
                "car-like vehicle",
            ),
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
            trigger: Trigger::Timer,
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
                trigger: Trigger::Timer,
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
            (
                "trigger = \"sensor\"\nagent_rate = 300.0",
                "realtime.trigger",
                "must divide plant_rate",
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
    fn realtime_trigger_is_timer_unless_sensor_is_asked_for() {
        let trigger = |section: &str| with_realtime(section).map(|r| r.realtime.trigger).ok();
        assert_eq!(trigger(""), Some(Trigger::Timer));
        assert_eq!(trigger("trigger = \"timer\""), Some(Trigger::Timer));
        assert_eq!(trigger("trigger = \"sensor\""), Some(Trigger::Sensor));
        // 1000 Hz / 250 Hz: every 4th sample.
        assert_eq!(
            trigger("trigger = \"sensor\"\nagent_rate = 250.0"),
            Some(Trigger::Sensor)
        );
        let e = with_realtime("trigger = \"clock\"")
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref()
                .is_some_and(|e| e.contains("trigger") && e.contains("sensor")),
            "{e:?}"
        );
        assert_eq!(Realtime::stride_of(1000.0, 200.0), Some(5));
        assert_eq!(Realtime::stride_of(1000.0, 300.0), None);
        assert_eq!(Realtime::stride_of(1000.0, 1000.0), Some(1));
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
