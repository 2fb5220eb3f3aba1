//! The flags of a run's processes, declared once: [`SharedArgs`] (given to `cohort run`
//! and handed on unchanged), [`RoleArgs`] (what every role process takes) and
//! [`RoleArgs::to_argv`], the only place that turns them back into a command line.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use cohort_engine::{Model, Overrides};
use cohort_ipc::WaitStrategy;
use cohort_ipc::wait::auto_budget;

/// Lockstep (deterministic, as fast as possible) or realtime (against the wall clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Mode {
    /// Every process waits for the samples of tick k: the run equals the in-process
    /// engine's bit for bit.
    #[default]
    Lockstep,
    /// Every process on its own timer at its role's rate, using the newest sample it has.
    Realtime,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }

    pub fn is_realtime(self) -> bool {
        self == Mode::Realtime
    }
}

/// `--trigger` (`cohort run`, `cohort bench realtime`): `[realtime] trigger` on the
/// command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerArg {
    /// The agent's own timer at agent_rate.
    Timer,
    /// The plant's sensor sample.
    Sensor,
}

impl TriggerArg {
    pub fn trigger(self) -> cohort_scenario::Trigger {
        match self {
            TriggerArg::Timer => cohort_scenario::Trigger::Timer,
            TriggerArg::Sensor => cohort_scenario::Trigger::Sensor,
        }
    }
}

/// `--idle`: how a realtime run keeps the host's CPUs out of their idle sleep
/// ([`cohort_os::awake::KeepAwake`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Idle {
    /// A zero-latency PM QoS request.
    #[default]
    Awake,
    /// The request, and an idle-class spinner per CPU.
    Spin,
    /// Left to the operating system.
    Os,
}

impl Idle {
    pub fn name(self) -> &'static str {
        match self {
            Idle::Awake => "awake",
            Idle::Spin => "spin",
            Idle::Os => "os",
        }
    }
}

/// Default of `--watchdog`.
pub const DEFAULT_WATCHDOG_S: f64 = 10.0;

/// The flags every process of a run shares: `cohort run` takes them and hands them on to
/// each role process as they are.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct SharedArgs {
    /// (lockstep) How the processes wait for samples: block (sleep on an iceoryx2 event),
    /// yield (poll and yield the CPU), spin (poll in a tight loop), adaptive (poll with
    /// yield for --poll-budget-us, then block). Across hosts (--only) adaptive becomes
    /// yield (a tunnel hop outlasts its budget); block works there too (each host's tunnel
    /// wakes the processes of its host that sleep).
    #[arg(long, value_enum, default_value_t = WaitStrategy::Adaptive)]
    pub wait: WaitStrategy,
    /// (lockstep) Polling budget of --wait adaptive, in microseconds [default: 30 per
    /// process of the run, at least 200].
    #[arg(long, value_name = "US")]
    pub poll_budget_us: Option<u64>,
    /// (realtime) Pin every process to these CPUs, e.g. `0,1` or `1` [default: unpinned].
    #[arg(long, value_name = "LIST")]
    pub cpus: Option<String>,
    /// This host's tag: its iceoryx2 domain becomes cohort_<RUN_ID>.<TAG>_. Needed only
    /// when several "hosts" share one machine (a test bed) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
    /// A process that has waited this many seconds for a sample (or to deliver one)
    /// says for what, in its log and on the launcher's terminal.
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_WATCHDOG_S)]
    pub watchdog: f64,
}

impl Default for SharedArgs {
    fn default() -> Self {
        SharedArgs {
            wait: WaitStrategy::Adaptive,
            poll_budget_us: None,
            cpus: None,
            host: None,
            watchdog: DEFAULT_WATCHDOG_S,
        }
    }
}

impl SharedArgs {
    /// The polling budget of `adaptive` in a run of `vehicles` followers.
    pub fn budget(&self, vehicles: usize) -> Duration {
        self.poll_budget_us
            .map_or_else(|| auto_budget(vehicles + 4), Duration::from_micros)
    }

    /// `--watchdog` as a duration (a bad value: the default).
    pub fn watchdog(&self) -> Duration {
        Duration::try_from_secs_f64(self.watchdog)
            .unwrap_or(Duration::from_secs_f64(DEFAULT_WATCHDOG_S))
    }

    fn push_argv(&self, out: &mut Vec<String>) {
        out.extend(["--wait".into(), self.wait.name().into()]);
        if let Some(us) = self.poll_budget_us {
            out.extend(["--poll-budget-us".into(), us.to_string()]);
        }
        if let Some(cpus) = &self.cpus {
            out.extend(["--cpus".into(), cpus.clone()]);
        }
        if let Some(host) = &self.host {
            out.extend(["--host".into(), host.clone()]);
        }
        out.extend(["--watchdog".into(), self.watchdog.to_string()]);
    }
}

/// The flags of every role process (`cohort-plant`, `cohort-agent`, ...). The launcher
/// builds one of these per process and passes [`RoleArgs::to_argv`]; a role started by
/// hand takes the same flags.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct RoleArgs {
    /// The scenario: a path to a TOML file or the name of a built-in scenario. Every
    /// process of a run must be given the same one (the launcher passes the run folder's
    /// resolved scenario.toml).
    #[arg(long, value_name = "PATH|NAME")]
    pub scenario: String,
    /// The run to join: its services live under cohort/<RUN_ID>/ in the iceoryx2 domain
    /// cohort_<RUN_ID>_. 1 to 40 characters of [A-Za-z0-9-].
    #[arg(long, value_name = "RUN_ID")]
    pub run_id: String,
    /// Lockstep or realtime; every process of a run must be given the same.
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    pub mode: Mode,
    #[command(flatten)]
    pub shared: SharedArgs,
    /// The scenario's origin to record [default: the --scenario value]. Given, --scenario
    /// is a resolved scenario file (the launcher's) and is recorded verbatim.
    #[arg(long, value_name = "TEXT")]
    pub origin: Option<String>,
    /// Override the scenario's duration, in seconds [default: the scenario's].
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Override the scenario's seed [default: the scenario's].
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Override the scenario's record_every [default: the scenario's].
    #[arg(long, value_name = "N")]
    pub record_every: Option<u64>,
    /// Give up if the launcher has not sent START after this many seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 120.0)]
    pub start_timeout: f64,
    /// Process id of the supervising launcher: exit when it dies (set by the launcher)
    /// [default: none].
    #[arg(long, value_name = "PID")]
    pub parent_pid: Option<u32>,
    /// (realtime) Write this process's timing figures (JSON) here at exit [default:
    /// nowhere].
    #[arg(long, value_name = "FILE")]
    pub latency_out: Option<PathBuf>,
    /// Offset of the run clock from this host's CLOCK_MONOTONIC, in ns (set by the
    /// launcher of a secondary host from its tunnel's estimate).
    #[arg(
        long,
        value_name = "NS",
        default_value_t = 0,
        allow_hyphen_values = true
    )]
    pub clock_offset_ns: i64,
}

impl RoleArgs {
    /// Role flags for run `run_id` of `scenario`, every other flag at its default.
    pub fn new(scenario: &str, run_id: &str, mode: Mode) -> RoleArgs {
        RoleArgs {
            scenario: scenario.to_string(),
            run_id: run_id.to_string(),
            mode,
            shared: SharedArgs::default(),
            origin: None,
            duration: None,
            seed: None,
            record_every: None,
            start_timeout: 120.0,
            parent_pid: None,
            latency_out: None,
            clock_offset_ns: 0,
        }
    }

    /// The command line that parses back to `self`.
    pub fn to_argv(&self) -> Vec<String> {
        let mut out: Vec<String> = vec![
            "--scenario".into(),
            self.scenario.clone(),
            "--run-id".into(),
            self.run_id.clone(),
            "--mode".into(),
            self.mode.name().into(),
        ];
        self.shared.push_argv(&mut out);
        let mut opt = |flag: &str, v: Option<String>| {
            if let Some(v) = v {
                out.extend([flag.to_string(), v]);
            }
        };
        opt("--origin", self.origin.clone());
        opt("--duration", self.duration.map(|v| v.to_string()));
        opt("--seed", self.seed.map(|v| v.to_string()));
        opt("--record-every", self.record_every.map(|v| v.to_string()));
        opt("--start-timeout", Some(self.start_timeout.to_string()));
        opt("--parent-pid", self.parent_pid.map(|v| v.to_string()));
        opt(
            "--latency-out",
            self.latency_out.as_ref().map(|p| p.display().to_string()),
        );
        if self.clock_offset_ns != 0 {
            out.extend(["--clock-offset-ns".into(), self.clock_offset_ns.to_string()]);
        }
        out
    }

    /// Loads the model exactly as the launcher did.
    pub fn load_model(&self) -> anyhow::Result<Model> {
        let overrides = Overrides {
            duration: self.duration,
            seed: self.seed,
            record_every: self.record_every,
            ..Overrides::default()
        };
        let model = match &self.origin {
            // The launcher's resolved scenario, overrides applied: resolved as it is, its
            // text kept, so the run folder's scenario.toml equals the in-process engine's.
            Some(origin) if overrides.is_empty() => Model::load_resolved(&self.scenario, origin),
            Some(_) => bail!("--origin (the launcher's resolved scenario) takes no overrides"),
            None => Model::load_with(&self.scenario, &overrides),
        }
        .with_context(|| format!("loading scenario {}", self.scenario))?;
        if model.vehicles() > cohort_ipc_schema::MAX_VEHICLES {
            bail!(
                "the scenario has {} vehicles; the wire format carries at most {}",
                model.vehicles(),
                cohort_ipc_schema::MAX_VEHICLES
            );
        }
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Probe {
        #[command(flatten)]
        role: RoleArgs,
    }

    fn round_trip(args: &RoleArgs) -> RoleArgs {
        let mut argv = vec!["probe".to_string()];
        argv.extend(args.to_argv());
        Probe::try_parse_from(&argv)
            .unwrap_or_else(|e| panic!("{argv:?}: {e}"))
            .role
    }

    #[test]
    fn role_flags_parse_back_to_themselves() {
        let plain = RoleArgs::new("sim2-novel", "r1", Mode::Lockstep);
        assert_eq!(round_trip(&plain), plain);
        let full = RoleArgs {
            mode: Mode::Realtime,
            shared: SharedArgs {
                wait: WaitStrategy::Yield,
                poll_budget_us: Some(300),
                cpus: Some("0,1".into()),
                host: Some("b".into()),
                watchdog: 2.5,
            },
            origin: Some("builtin:sim2-novel".into()),
            duration: Some(0.25),
            seed: Some(7),
            record_every: Some(10),
            start_timeout: 30.0,
            parent_pid: Some(1234),
            latency_out: Some(PathBuf::from("/tmp/x y/plant.json")),
            clock_offset_ns: -7_000_000_000,
            ..plain
        };
        assert_eq!(round_trip(&full), full);
    }
}
