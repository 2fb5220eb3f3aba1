//! What every process binary (`cohort-plant`, `cohort-agent`, ...) shares: the common
//! flags, loading the model, logging, and the start-up handshake with the launcher.
//!
//! Handshake: a process creates all its ports first (so no sample can be published before
//! its subscribers exist), then notifies the run's `ready` event with its process index, then
//! waits for `START` on the `control` service. The launcher sends `START` once every process
//! it spawned is ready.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use cohort_engine::{Model, Overrides};
use cohort_ipc_schema::{Header, RunControl, control, names};

use super::clock::monotonic_ns;
use super::signals;
use super::transport::{Kind, LOCKSTEP_BUFFER, Pub, Run, Sub, receive, send};
use super::wait::{WaitStrategy, auto_budget};

/// Flags every process binary takes.
#[derive(clap::Args, Debug, Clone)]
pub struct CommonArgs {
    /// The scenario: a path to a TOML file or the name of a built-in scenario. Every
    /// process of a run must be given the same one (the launcher passes the run folder's
    /// resolved scenario.toml).
    #[arg(long, value_name = "PATH|NAME")]
    pub scenario: String,
    /// The run to join: its services live under cohort/<RUN_ID>/ in the iceoryx2 domain
    /// cohort_<RUN_ID>_. 1 to 40 characters of [A-Za-z0-9-].
    #[arg(long, value_name = "RUN_ID")]
    pub run_id: String,
    /// How to wait for samples: block (sleep on an iceoryx2 event), yield (poll and
    /// yield the CPU), spin (poll in a tight loop), adaptive (poll with yield for
    /// --poll-budget-us, then block).
    #[arg(long, value_enum, default_value_t = WaitStrategy::Adaptive)]
    pub wait: WaitStrategy,
    /// Polling budget of --wait adaptive before it sleeps, in microseconds [default: 30 per
    /// process of the run, at least 200].
    #[arg(long, value_name = "US")]
    pub poll_budget_us: Option<u64>,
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
    /// Process id of the supervising launcher: exit when it dies (set by the launcher).
    #[arg(long, value_name = "PID")]
    pub parent_pid: Option<u32>,
    /// Run on the wall clock at the scenario's `[realtime]` rates instead of in lockstep
    /// (set by `cohort run --mode realtime`).
    #[arg(long)]
    pub realtime: bool,
    /// (--realtime) Write this process's timing figures (JSON) here at exit.
    #[arg(long, value_name = "FILE")]
    pub latency_out: Option<std::path::PathBuf>,
    /// (--realtime) Pin this process to these CPUs, e.g. `0,1` or `1`.
    #[arg(long, value_name = "LIST")]
    pub cpus: Option<String>,
    /// This host's tag: join the run in the iceoryx2 domain cohort_<RUN_ID>.<TAG>_ instead
    /// of cohort_<RUN_ID>_ (set by the launcher when several hosts share one machine)
    /// [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
    /// Offset of the run clock from this host's CLOCK_MONOTONIC, in ns (set by the launcher
    /// of a secondary host from its tunnel's estimate).
    #[arg(
        long,
        value_name = "NS",
        default_value_t = 0,
        allow_hyphen_values = true
    )]
    pub clock_offset_ns: i64,
}

impl CommonArgs {
    /// Loads the model exactly as the launcher did.
    pub fn load_model(&self) -> anyhow::Result<Model> {
        let overrides = Overrides {
            duration: self.duration,
            seed: self.seed,
            record_every: self.record_every,
        };
        let mut model = Model::load_with(&self.scenario, &overrides)
            .with_context(|| format!("loading scenario {}", self.scenario))?;
        if let Some(origin) = &self.origin {
            // The file is the launcher's resolved scenario: keep its text as is, rather
            // than this process's re-rendering of it (which would name the file as the
            // source), so the run folder's scenario.toml equals the in-process engine's.
            model.origin.clone_from(origin);
            model.resolved_toml = std::fs::read_to_string(&self.scenario)
                .with_context(|| format!("reading {}", self.scenario))?;
        }
        if model.vehicles() > cohort_ipc_schema::MAX_VEHICLES {
            bail!(
                "the scenario has {} vehicles; the wire format carries at most {}",
                model.vehicles(),
                cohort_ipc_schema::MAX_VEHICLES
            );
        }
        Ok(model)
    }

    /// The polling budget of `adaptive` in a run of `vehicles` followers.
    pub fn budget(&self, vehicles: usize) -> Duration {
        self.poll_budget_us
            .map_or_else(|| auto_budget(vehicles + 4), Duration::from_micros)
    }
}

/// The exit status of a role binary: success, or the error with the process's name in
/// front (the launcher shows the last lines of a failed process's log).
pub fn exit_code(who: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{who}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Sets up a role process: [`init_supervised`], then the run clock's offset.
pub fn init_process(args: &CommonArgs) -> anyhow::Result<()> {
    init_supervised(args.parent_pid, args.host.as_deref())?;
    super::clock::set_offset_ns(args.clock_offset_ns);
    Ok(())
}

/// Sets up a process the launcher supervises (a role, the tunnel): stop signals, exit on
/// the launcher's death, the host tag, logging to stderr (the launcher sends it to
/// `logs/<role>.log`) and iceoryx2's own log level (warnings only unless `IOX2_LOG_LEVEL`
/// says otherwise).
pub fn init_supervised(parent_pid: Option<u32>, host: Option<&str>) -> anyhow::Result<()> {
    signals::install();
    if parent_pid.is_some() && !signals::die_with_parent(parent_pid) {
        bail!("the launcher (pid {parent_pid:?}) is already gone");
    }
    super::transport::set_host(host)?;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
    Ok(())
}

/// The control subscriber and the ready notifier of a process.
pub struct Handshake {
    control: Sub<RunControl>,
    control_name: String,
    ready: super::transport::Wake,
    index: usize,
}

impl Handshake {
    /// Opens the control and ready services. Create it before the other ports, and call
    /// [`Handshake::ready_and_wait_start`] after them.
    pub fn new(run: &Run, index: usize) -> anyhow::Result<Handshake> {
        let control_name = names::control(run.run_id());
        let control = run.subscriber(&control_name, Kind::Control, LOCKSTEP_BUFFER)?;
        let ready = run.notifier(&names::ready(run.run_id()))?;
        Ok(Handshake {
            control,
            control_name,
            ready,
            index,
        })
    }

    /// Tells the launcher this process is ready and waits for `START`, which it returns
    /// (its send time is the realtime mode's common time origin).
    pub fn ready_and_wait_start(&self, timeout: Duration) -> anyhow::Result<RunControl> {
        self.ready.notify_id(self.index);
        let start = Instant::now();
        let mut last_notify = Instant::now();
        loop {
            while let Some(msg) = receive(&self.control, &self.control_name)? {
                match msg.command {
                    control::START => return Ok(msg),
                    control::STOP => bail!("stopped by the launcher before the start"),
                    _ => {}
                }
            }
            if signals::stop_requested() {
                bail!(
                    "stopped by signal {} before the start",
                    signals::stop_signal()
                );
            }
            if start.elapsed() > timeout {
                bail!("no START from the launcher within {timeout:?}");
            }
            // The launcher may have created its ready listener after our first notify
            // (a process started by hand before `cohort run`): repeat now and then.
            if last_notify.elapsed() > Duration::from_millis(500) {
                self.ready.notify_id(self.index);
                last_notify = Instant::now();
            }
            // Start-up is not time critical: a short sleep, not a busy wait.
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Whether the launcher asked to stop (checked between ticks where cheap).
    pub fn stop_sent(&self) -> anyhow::Result<bool> {
        while let Some(msg) = receive(&self.control, &self.control_name)? {
            if msg.command == control::STOP {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// A header for a message of `source` at `tick`.
pub fn header(src: u32, tick: u64, sim_time: f64) -> Header {
    Header::new(src, tick, sim_time, monotonic_ns())
}

/// Publishes a run-control message.
pub fn send_control(
    publisher: &Pub<RunControl>,
    service: &str,
    src: u32,
    tick: u64,
    sim_time: f64,
    command: u32,
    arg: u64,
) -> anyhow::Result<()> {
    let msg = RunControl {
        header: header(src, tick, sim_time),
        command,
        reserved: 0,
        arg,
    };
    send(publisher, msg, service)?;
    Ok(())
}

/// How a run-ahead producer's loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockEnd {
    /// The plant finished the last tick.
    Done,
    /// The plant diverged at this tick.
    Diverged(u64),
}

/// The loop of a producer that is a pure function of the tick (the leader, the topology
/// manager in lockstep): publish ticks `0..LOOKAHEAD` at once, then, whenever the plant
/// announces tick `c` on the clock, publish up to `c + LOOKAHEAD - 1`; after the last tick,
/// wait for the plant's `DONE` (so no subscriber ever sees its publisher vanish early).
/// `publish(k)` publishes tick `k`; `flush()` runs after each batch (wakes consumers).
pub fn run_ahead(
    waiter: &mut super::wait::Waiter,
    clock: &Sub<RunControl>,
    clock_name: &str,
    ticks: u64,
    mut publish: impl FnMut(u64) -> anyhow::Result<()>,
    mut flush: impl FnMut(),
) -> anyhow::Result<ClockEnd> {
    use super::transport::LOOKAHEAD;
    let mut next = 0u64;
    let mut advance_to = |target: u64, next: &mut u64| -> anyhow::Result<()> {
        let target = target.min(ticks + 1);
        while *next < target {
            publish(*next)?;
            *next += 1;
        }
        Ok(())
    };
    advance_to(LOOKAHEAD, &mut next)?;
    flush();
    loop {
        let msg = waiter.wait(&|| "the plant's clock".to_string(), || {
            receive(clock, clock_name)
        })?;
        match msg.command {
            control::TICK => {
                advance_to(msg.header.tick + LOOKAHEAD, &mut next)?;
                flush();
            }
            control::DONE => return Ok(ClockEnd::Done),
            control::DIVERGED => return Ok(ClockEnd::Diverged(msg.header.tick)),
            _ => {}
        }
    }
}
