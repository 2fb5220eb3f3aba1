//! `cohort`: the command-line front of the simulator. Lists and validates scenarios,
//! runs them (in one process, or as one OS process per role over iceoryx2), and draws
//! the thesis's figures from a run folder.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use cohort_engine::{Model, Overrides, Summary};
use cohort_launcher::Mode;
use cohort_report::run::InvalidRun;

mod live;

/// Exit status for a scenario that cannot be loaded or is invalid.
const EXIT_INVALID: u8 = 2;
/// Exit status for a run whose states diverged.
const EXIT_DIVERGED: u8 = 3;

#[derive(Parser, Debug)]
#[command(
    name = "cohort",
    version,
    about = "Multi-process simulator for distributed formation tracking of car-like robots",
    long_about = "cohort runs the control laws of C. Chen (2014), 'Distributed Formation \
        Tracking Control of Multiple Car-like Robots', either inside one process or with \
        every vehicle's controller, the leader, the plant, the topology manager and the \
        recorder as separate processes exchanging states over iceoryx2 shared memory."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// List the built-in scenarios, one line each.
    Scenarios,
    /// Check a scenario: graph analysis (eig(H), spanning tree), gain bounds, warnings.
    /// Exit status 0 if it is valid, 2 if not.
    Validate {
        /// A path to a TOML file or the name of a built-in scenario.
        scenario: String,
    },
    /// Run a scenario and write its run folder.
    Run(Box<RunArgs>),
    /// Run a lockstep run again in this process from its folder alone (its scenario.toml
    /// and the runtime changes events.csv logged: `cohort link`/`vehicle` commands,
    /// vehicles whose process died), into a folder equal to it byte for byte except
    /// summary.json's engine and wall time. Realtime runs are refused (not reproducible).
    Replay {
        /// The run folder to replay (written by `cohort run`, lockstep).
        run_dir: PathBuf,
        /// The folder to write: new, empty, or (with --force) a run folder to replace
        /// [default: <RUN_DIR>-replay, or <RUN_DIR>-replay-2, ... if that exists].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the run a --out folder holds. See `cohort run --force`.
        #[arg(long, requires = "out")]
        force: bool,
        /// Draw the figures into <OUT>/figures after the replay.
        #[arg(long)]
        report: bool,
        /// Do not show the progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Draw the figures of a run folder into <RUN_DIR>/figures (PNG + SVG + index.html).
    Report {
        /// The run folder written by `cohort run`.
        run_dir: Option<PathBuf>,
        /// Overlay the error plots of two run folders instead.
        #[arg(long, num_args = 2, value_names = ["RUN_A", "RUN_B"])]
        compare: Option<Vec<PathBuf>>,
        /// Where `--compare` writes its figures [default: <RUN_A>/compare].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print the wire contract: every message's layout, every service with its settings,
    /// the process indices, what each law broadcasts; with --scenario and --vehicle, all
    /// a controller written elsewhere needs to take that vehicle's place.
    Schema(cohort_launcher::schema::SchemaArgs),
    /// Run a scenario over seeds and a grid of its keys (a campaign): sweep.csv,
    /// statistics and figures; resumable, shardable.
    ///
    /// Runs SCENARIO once per seed and per point of the grid the --set flags span (their
    /// cartesian product), in worker threads, and writes DIR/sweep.csv (one row per run,
    /// no wall time: that is in timing.csv), sweep.json, figures/ and index.html. Each run
    /// keeps summary.json, events.csv and scenario.toml in DIR/runs/<run>/ (named by its
    /// index, swept values and seed); `cohort run DIR/runs/<run>/scenario.toml --engine
    /// in-process` repeats it alone. An interrupted sweep resumes with --resume DIR; --shard I/N runs one slice
    /// and `cohort sweep collect` merges the slices. Exit status 0 when every run ran (a
    /// run that diverged or failed is a row), 2 for a bad scenario or flag (before any
    /// run), 1 otherwise (an interrupted sweep, a folder that cannot be written).
    Sweep(cohort_sweep::SweepArgs),
    /// Write a run folder in another format: `cohort export mcap RUN_DIR` (Foxglove).
    #[command(subcommand)]
    Export(Export),
    /// Measure what communication costs on this machine (benchmarks, not tests).
    #[command(subcommand)]
    Bench(Bench),
    /// Disable or enable a link of a live run (processes engine, either mode), from its
    /// next tick on.
    Link(cohort_launcher::control::LinkArgs),
    /// Disable a vehicle of a live run (processes engine, either mode), from its next
    /// tick on.
    Vehicle(cohort_launcher::control::VehicleArgs),
    /// Show a live run's tick, graph in force, spanning tree and vehicles alive.
    Status(cohort_launcher::control::StatusArgs),
    /// Follow a live run as an observer (its recorder's observe/* services, taking no
    /// vehicle's place): a line per period (tick, time, largest errors, vehicles alive,
    /// connectivity, graph) and every event as it is written, until its last tick.
    Watch(cohort_launcher::watch::WatchArgs),
    /// Serve a live run to Foxglove over its WebSocket protocol (default
    /// ws://127.0.0.1:8765): the scene, the errors, the events, the status, as an
    /// observer that never holds the run; or play a finished run folder back with a
    /// time slider (docs/foxglove.md).
    View(cohort_view::ViewArgs),
    /// Run iceoryx2's Zenoh tunnel for one run on this host (normally started by
    /// `cohort run --only ...`): execs `cohort-tunnel`, built from the separate `tunnel/`
    /// workspace. `cohort tunnel --help` shows its flags.
    #[command(disable_help_flag = true)]
    Tunnel {
        /// The flags of cohort-tunnel (--run-id, --vehicles, --only, --listen, --connect,
        /// --zenoh-config, --period-us, ...).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

#[derive(Subcommand, Debug)]
enum Export {
    /// RUN_DIR/run.mcap for Foxglove: the 2-D scene (vehicles, leader, formation
    /// references, links in force) and plottable channels of states, inputs, errors,
    /// topology and events; log time = simulated time (docs/foxglove.md).
    Mcap(McapArgs),
}

#[derive(clap::Args, Debug)]
struct McapArgs {
    /// The run folder (trajectory.csv or trajectory.parquet, events.csv, scenario.toml).
    run_dir: PathBuf,
    /// The file to write [default: <RUN_DIR>/run.mcap].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    rates: McapRates,
}

/// The decimation of `cohort export mcap` and `cohort run --mcap`.
#[derive(clap::Args, Debug, Clone, Copy)]
struct McapRates {
    /// Scene messages per second of simulated time (rounded to whole recorded rows).
    #[arg(long, value_name = "HZ", default_value_t = 50.0)]
    scene_hz: f64,
    /// Messages per second of simulated time on each plot channel (states, inputs,
    /// errors), rounded to whole recorded rows.
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    plot_hz: f64,
}

impl McapRates {
    fn rates(self) -> cohort_report::mcap::Rates {
        cohort_report::mcap::Rates {
            scene_hz: self.scene_hz,
            plot_hz: self.plot_hz,
        }
    }
}

/// Writes `dir`'s run as MCAP and says where. A folder that cannot be read or that
/// contradicts itself is an [`InvalidRun`] error (exit status 2), unlike a failure to
/// write the file.
fn export_mcap(dir: &Path, out: Option<PathBuf>, rates: McapRates) -> anyhow::Result<()> {
    let run = cohort_report::Run::load(dir).map_err(|e| InvalidRun(format!("{e:#}")))?;
    cohort_report::mcap::check(&run)?;
    if let Some(why) = &run.trajectory.incomplete {
        eprintln!("warning: the trajectory is incomplete: {why}");
    }
    let path = out.unwrap_or_else(|| dir.join(cohort_report::mcap::MCAP_FILE));
    let done = cohort_report::mcap::export(&run, &path, rates.rates())
        .with_context(|| format!("writing {}", path.display()))?;
    let total: u64 = done.messages.values().sum();
    let size = std::fs::metadata(&path).map_or(0, |m| m.len());
    println!(
        "mcap: {} ({} messages on {} channels, {:.1} MB)",
        path.display(),
        total,
        done.messages.len(),
        size as f64 / 1e6
    );
    Ok(())
}

#[derive(Subcommand, Debug)]
enum Bench {
    /// One-hop latency of cohort's messages between two processes: iceoryx2 polled and
    /// event-woken, next to a Unix domain socket and UDP on loopback.
    Latency(cohort_bench::LatencyArgs),
    /// Ticks per second of lockstep runs as processes, per fleet size and wait strategy,
    /// next to the in-process engine.
    Lockstep(cohort_bench::LockstepArgs),
    /// How fast a realtime run's controllers answer the plant, per fleet size and
    /// [realtime] trigger (timer, sensor).
    Realtime(cohort_bench::RealtimeBenchArgs),
    /// Runs per second of a small campaign (`cohort sweep`) with --jobs 1 and 2, and the
    /// parallel efficiency of the worker threads.
    Sweep(cohort_bench::SweepBenchArgs),
    /// Rows/s and MB/s of the trajectory writer per format (CSV, Parquet), next to the
    /// CSV writer before its fast formatter, and the file sizes.
    Record(cohort_bench::RecordBenchArgs),
    /// The collision-avoidance filter's cost per agent per tick (sensing, the filter when
    /// it passes and when it projects), next to the control law.
    Safety(cohort_bench::SafetyBenchArgs),
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Engine {
    /// One OS process per role over iceoryx2 shared memory.
    Processes,
    /// Every role in one loop in this process (the reference).
    InProcess,
}

/// `--format`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Csv,
    Parquet,
}

/// `--precision`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Precision {
    Float64,
    Float32,
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// A path to a TOML file or the name of a built-in scenario (see `cohort scenarios`).
    scenario: String,
    /// The run folder to write: a new or empty folder, or (with --force) a run folder
    /// to replace; never a system folder or a file. A folder is one run's while it runs
    /// (its .lock): a second run on it is refused
    /// [default: runs/<scenario>-<engine>-<UTC yyyymmdd-hhmmss>-<pid>, with -2, -3, ...
    /// should that exist].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the run (finished, or the remains of one) that the --out folder holds: its
    /// files are deleted before this run starts, so the two never mix. Without it, such
    /// a folder is refused (exit 2). A flag rather than `cohort sweep --resume`'s
    /// behaviour: a single run cannot be resumed, only run again, and replacing a run's
    /// results should be asked for, not implied by the folder's name.
    #[arg(long, requires = "out")]
    force: bool,
    /// Where the roles run.
    #[arg(long, value_enum, default_value_t = Engine::Processes)]
    engine: Engine,
    /// Lockstep (deterministic, as fast as possible: bit for bit the in-process run) or
    /// realtime (every process on its own timer against the wall clock; needs --engine
    /// processes).
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    mode: Mode,
    /// (--engine in-process) The agents compute a command every N-th tick and the plant
    /// holds it in between: what a controller N times slower than the plant does to the
    /// error, without delay or jitter. (In realtime the control rate is the scenario's
    /// `[realtime] agent_rate`.)
    #[arg(long, value_name = "N", default_value_t = 1)]
    control_every: u64,
    /// Override the scenario's duration, in seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Write every N-th tick to trajectory.csv [default: the scenario's record_every].
    #[arg(long, value_name = "N")]
    record_every: Option<u64>,
    /// (--mode realtime) What starts an agent's control step: timer (its own loop at
    /// agent_rate, on the newest samples, as an embedded controller runs) or sensor (woken
    /// by the plant's sensor sample of each control tick: a command reaches the plant one
    /// plant period after its state) [default: the scenario's [realtime] trigger, else
    /// timer].
    #[arg(long, value_enum, value_name = "TRIGGER")]
    trigger: Option<cohort_launcher::TriggerArg>,
    /// The trajectory's format: csv (trajectory.csv) or parquet (trajectory.parquet:
    /// columnar, zstd, about 4x smaller; for long or large runs)
    /// [default: the scenario's [output] format, else csv].
    #[arg(long, value_enum, value_name = "FORMAT")]
    format: Option<Format>,
    /// (parquet) How the data columns are stored: float64 (exact) or float32 (lossy:
    /// each value rounded to the nearest f32, ~7 significant digits; about 12x smaller
    /// than the CSV) [default: the scenario's [output] precision, else float64].
    #[arg(long, value_enum, value_name = "PRECISION")]
    precision: Option<Precision>,
    /// Also write <OUT>/run.mcap for Foxglove after the run (`cohort export mcap`).
    #[arg(long)]
    mcap: bool,
    #[command(flatten)]
    mcap_rates: McapRates,
    /// Draw the figures into <OUT>/figures after the run.
    #[arg(long)]
    report: bool,
    /// Do not show the progress bar.
    #[arg(long)]
    quiet: bool,
    /// (--engine processes) Serve the run to Foxglove while it runs (`cohort view` in a
    /// process of its own, on ADDR:PORT [default when given without a value:
    /// 127.0.0.1:8765]; port 0 picks a free one, printed). Once the run is over the viewer
    /// keeps serving its last state until Ctrl-C. It answers anyone who can reach the
    /// port: keep it on 127.0.0.1 unless the network is yours [default: off].
    #[arg(
        long,
        value_name = "ADDR:PORT",
        num_args = 0..=1,
        default_missing_value = "127.0.0.1:8765"
    )]
    live: Option<String>,
    #[command(flatten)]
    process: cohort_launcher::launch::ProcessArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Scenarios => {
            list_scenarios();
            Ok(ExitCode::SUCCESS)
        }
        Command::Validate { scenario } => validate(&scenario),
        Command::Run(args) => run(*args),
        Command::Report {
            run_dir,
            compare,
            out,
        } => report(run_dir, compare, out),
        Command::Replay {
            run_dir,
            out,
            force,
            report,
            quiet,
        } => replay(&run_dir, out, force, report, quiet),
        Command::Link(args) => {
            cohort_launcher::control::link(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Vehicle(args) => {
            cohort_launcher::control::vehicle(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Status(args) => {
            cohort_launcher::control::status(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Watch(args) => {
            cohort_launcher::watch::watch(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::View(args) => {
            cohort_view::view(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(Bench::Latency(args)) => {
            cohort_bench::latency(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(Bench::Lockstep(args)) => {
            cohort_bench::lockstep(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(Bench::Realtime(args)) => {
            cohort_bench::realtime::realtime(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Export(Export::Mcap(args)) => {
            match export_mcap(&args.run_dir, args.out, args.rates) {
                Ok(()) => Ok(ExitCode::SUCCESS),
                Err(e) if e.is::<InvalidRun>() => {
                    eprintln!("error: {e:#}");
                    Ok(ExitCode::from(EXIT_INVALID))
                }
                Err(e) => Err(e),
            }
        }
        Command::Bench(Bench::Record(args)) => {
            print!("{}", cohort_bench::record::record(&args)?.table());
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(Bench::Sweep(args)) => {
            print!("{}", cohort_bench::sweep::sweep(&args)?.table());
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(Bench::Safety(args)) => {
            print!("{}", cohort_bench::safety::safety(&args)?.table());
            Ok(ExitCode::SUCCESS)
        }
        Command::Tunnel { args } => exec_tunnel(&args),
        Command::Schema(args) => {
            let model = match &args.scenario {
                Some(spec) => match load(spec, &Overrides::default()) {
                    Ok(m) => Some(m),
                    Err(code) => return Ok(code),
                },
                None => None,
            };
            cohort_launcher::schema::print(&args, model.as_ref())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep(args) => sweep(&args),
    }
}

/// `cohort sweep`: the library does the work; this hands it the process engine (each run
/// through the launcher, with a run id of its own) and maps its errors to exit statuses.
fn sweep(args: &cohort_sweep::SweepArgs) -> anyhow::Result<ExitCode> {
    let launch = |m: &Model, dir: &Path, index: usize| -> Result<Summary, String> {
        let process = cohort_launcher::launch::ProcessArgs {
            run_id: Some(format!(
                "{}-{index}",
                cohort_ipc::housekeeping::fresh_run_id()
            )),
            ..Default::default()
        };
        cohort_launcher::launch::launch(m, dir, &process, true).map_err(|e| format!("{e:#}"))
    };
    let engines = cohort_sweep::Engines {
        processes: Some(&launch),
    };
    match cohort_sweep::command(args, &engines) {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(e.exit_code()))
        }
    }
}

/// `cohort tunnel ...`: replaces this process with `cohort-tunnel ...` from the folder of
/// the role binaries.
fn exec_tunnel(args: &[String]) -> anyhow::Result<ExitCode> {
    use std::os::unix::process::CommandExt;
    let dir = cohort_launcher::launch::find_bin_dir(None)?;
    let binary = dir.join(cohort_launcher::launch::TUNNEL_BINARY);
    if !binary.is_file() {
        anyhow::bail!(
            "{} is not built: the Zenoh tunnel is a separate workspace that default builds \
             skip; build it with `cd tunnel && cargo build --release` (from tunnel/, so that its .cargo/config.toml puts it next to cohort)",
            binary.display()
        );
    }
    let err = std::process::Command::new(&binary).args(args).exec();
    Err(anyhow::anyhow!("starting {}: {err}", binary.display()))
}

fn list_scenarios() {
    let all = cohort_scenario::builtins();
    let width = all.iter().map(|b| b.name.len()).max().unwrap_or(0);
    for b in all {
        println!("{:width$}  {}", b.name, b.description);
    }
}

fn load(spec: &str, overrides: &Overrides) -> Result<Model, ExitCode> {
    Model::load_with(spec, overrides).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_INVALID)
    })
}

fn validate(spec: &str) -> anyhow::Result<ExitCode> {
    let m = match load(spec, &Overrides::default()) {
        Ok(m) => m,
        Err(code) => return Ok(code),
    };
    let analysis = cohort_scenario::validate(&m.r);
    println!("{analysis}");
    Ok(ExitCode::SUCCESS)
}

fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let overrides = Overrides {
        duration: args.duration,
        seed: args.seed,
        record_every: args.record_every,
        format: args.format.map(|f| match f {
            Format::Csv => cohort_scenario::OutputFormat::Csv,
            Format::Parquet => cohort_scenario::OutputFormat::Parquet,
        }),
        precision: args.precision.map(|p| match p {
            Precision::Float64 => cohort_scenario::OutputPrecision::Float64,
            Precision::Float32 => cohort_scenario::OutputPrecision::Float32,
        }),
        trigger: args.trigger.map(cohort_launcher::TriggerArg::trigger),
        ..Overrides::default()
    };
    let m = match load(&args.scenario, &overrides) {
        Ok(m) => m,
        Err(code) => return Ok(code),
    };
    let mut args = args;
    if args.trigger.is_some() && args.mode != Mode::Realtime {
        eprintln!(
            "warning: --trigger acts in --mode realtime only (a lockstep step always starts \
             when its inputs are in); it is written into the run's scenario.toml"
        );
    }
    match (args.mode, args.engine) {
        (Mode::Realtime, Engine::InProcess) => {
            eprintln!(
                "error: --mode realtime needs --engine processes: the in-process engine has \
                 no clocks of its own to run against (it is the lockstep reference; \
                 --control-every N emulates a slower controller in it)"
            );
            return Ok(ExitCode::from(EXIT_INVALID));
        }
        (_, Engine::Processes) if args.control_every != 1 => {
            eprintln!(
                "error: --control-every is an option of --engine in-process; in realtime the \
                 control rate is the scenario's [realtime] agent_rate"
            );
            return Ok(ExitCode::from(EXIT_INVALID));
        }
        (_, Engine::InProcess) if args.control_every == 0 => {
            eprintln!("error: --control-every 0: give a number of ticks, 1 or more");
            return Ok(ExitCode::from(EXIT_INVALID));
        }
        (mode, _) => args.process.mode = mode,
    }
    if let Some(listen) = &args.live
        && let Err(why) = live::check(
            listen,
            args.engine == Engine::InProcess,
            args.process.only.as_deref(),
        )
    {
        eprintln!("error: {why}");
        return Ok(ExitCode::from(EXIT_INVALID));
    }
    for w in &cohort_scenario::validate(&m.r).warnings {
        eprintln!("warning: [{}] {}", w.code, w.message);
    }
    let engine_name = match args.engine {
        Engine::Processes => "processes",
        Engine::InProcess => "in-process",
    };
    // Held until this function returns: the run, its MCAP export and its figures.
    let claimed = match claim_out(args.out.as_deref(), args.force, "cohort run", || {
        (
            PathBuf::from(RUNS),
            cohort_runfolder::claim::default_name(&m.r.name, &[engine_name]),
        )
    }) {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    let out = claimed.path().to_path_buf();
    let viewer = match &args.live {
        Some(listen) => {
            // The viewer must know the run id before the launcher would make one up.
            let run_id = args
                .process
                .run_id
                .get_or_insert_with(cohort_ipc::housekeeping::fresh_run_id)
                .clone();
            let wait = args.process.start_timeout.unwrap_or(30.0) + 30.0;
            Some(live::Live::start(
                &run_id,
                &out,
                listen,
                args.process.shared.host.as_deref(),
                std::time::Duration::from_secs_f64(wait),
            )?)
        }
        None => None,
    };
    let summary = match run_engine(&m, &args, &out) {
        Ok(Some(summary)) => summary,
        Ok(None) => return Ok(ExitCode::SUCCESS),
        Err(e) => {
            claimed.discard();
            if e.is::<cohort_launcher::handshake::ContractRefused>() {
                // An outside process brought a contract of another run: an invalid run,
                // like a scenario that contradicts itself.
                eprintln!("error: {e:#}");
                return Ok(ExitCode::from(EXIT_INVALID));
            }
            return Err(e);
        }
    };
    if args.mcap {
        export_mcap(&out, None, args.mcap_rates)?;
    }
    let code = conclude(&summary, &out, args.report)?;
    if let Some(viewer) = viewer {
        viewer.serve_until_stopped();
    }
    Ok(code)
}

/// The folder of default run folders.
const RUNS: &str = "runs";

/// Claims the folder `cohort run` or `cohort replay` writes (`given`, else a fresh one
/// named by `default`: parent folder and name) for `by`; a refusal is printed and is
/// exit status 2.
fn claim_out(
    given: Option<&Path>,
    force: bool,
    by: &str,
    default: impl FnOnce() -> (PathBuf, String),
) -> Result<cohort_runfolder::Claimed, ExitCode> {
    let claimed = match given {
        Some(path) => cohort_runfolder::claim::given(path, by, force),
        None => {
            let (parent, name) = default();
            cohort_runfolder::claim::fresh(&parent, &name, by)
        }
    };
    claimed.map_err(|e| {
        eprintln!("error: {e}");
        if e.is_refusal() {
            ExitCode::from(EXIT_INVALID)
        } else {
            ExitCode::FAILURE
        }
    })
}

/// Runs `m` with the engine `args` names into the claimed folder `out`; `None`: a
/// secondary host of a run across hosts, whose roles have ended.
fn run_engine(m: &Model, args: &RunArgs, out: &Path) -> anyhow::Result<Option<Summary>> {
    let summary = match args.engine {
        Engine::InProcess => {
            let bar = cohort_launcher::launch::progress_bar(m.ticks(), args.quiet);
            let every = (m.ticks() / 200).max(1);
            // Ctrl-C ends the run through its normal exit, with a summary that says so.
            cohort_os::signals::install();
            let options = cohort_runtime::Options {
                control_every: args.control_every,
                stop: || {
                    cohort_os::signals::stop_requested()
                        .then(|| format!("signal {}", cohort_os::signals::stop_signal()))
                },
                trajectory: true,
                ..cohort_runtime::Options::default()
            };
            let result =
                cohort_runtime::run_in_process_opts(m, out, &options, &mut |_, _| {}, &mut |k| {
                    if k % every == 0 {
                        bar.set_position(k);
                    }
                });
            cohort_os::signals::restore_default();
            bar.finish_and_clear();
            result.with_context(|| format!("running {}", m.r.name))?
        }
        Engine::Processes => {
            match cohort_launcher::launch::launch_host(m, out, &args.process, args.quiet)? {
                Some(summary) => summary,
                None => {
                    println!(
                        "this host's roles have ended; the run folder (trajectory, summary) is \
                         written on the primary host, the one running the plant. Logs: {}",
                        out.join(cohort_runfolder::LOGS).display()
                    );
                    return Ok(None);
                }
            }
        }
    };
    Ok(Some(summary))
}

/// The end of `cohort run` and `cohort replay`: the result table, the figures if asked
/// for, and the exit status (0 completed, 3 diverged, 1 otherwise).
fn conclude(summary: &Summary, out: &Path, report: bool) -> anyhow::Result<ExitCode> {
    print_summary(summary, out);
    if report {
        let written = cohort_report::render(out)?;
        println!(
            "figures: {} ({} files)",
            written.dir.display(),
            written.files.len()
        );
    }
    Ok(if summary.diverged {
        eprintln!("error: the run {}", summary.outcome);
        ExitCode::from(EXIT_DIVERGED)
    } else if summary.outcome == "completed" {
        ExitCode::SUCCESS
    } else {
        eprintln!("error: the run {}", summary.outcome);
        ExitCode::FAILURE
    })
}

fn replay(
    run: &Path,
    out: Option<PathBuf>,
    force: bool,
    report: bool,
    quiet: bool,
) -> anyhow::Result<ExitCode> {
    // Before the claim: with --force it would empty the very folder to be replayed.
    if let Some(out) = &out
        && let (Ok(a), Ok(b)) = (run.canonicalize(), out.canonicalize())
        && a == b
    {
        eprintln!(
            "error: {}",
            cohort_runtime::replay::ReplayError::SameFolder(out.clone())
        );
        return Ok(ExitCode::from(EXIT_INVALID));
    }
    let claimed = match claim_out(out.as_deref(), force, "cohort replay", || {
        // `.` or `..` name no folder: their real path does.
        let run = match run.file_name() {
            Some(_) => run.to_path_buf(),
            None => run.canonicalize().unwrap_or_else(|_| run.to_path_buf()),
        };
        let mut name = run.file_name().unwrap_or_default().to_os_string();
        name.push("-replay");
        let parent = run.parent().unwrap_or(Path::new("")).to_path_buf();
        (parent, name.to_string_lossy().into_owned())
    }) {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    let out = claimed.path().to_path_buf();
    let ticks =
        cohort_runfolder::read_summary(&run.join(cohort_runfolder::SUMMARY)).map_or(0, |s| s.ticks);
    let bar = cohort_launcher::launch::progress_bar(ticks, quiet);
    let every = (ticks / 200).max(1);
    let result = cohort_runtime::replay::replay(run, &out, &mut |k| {
        if k % every == 0 {
            bar.set_position(k);
        }
    });
    bar.finish_and_clear();
    let summary = match result {
        Ok(r) => {
            for w in &r.warnings {
                eprintln!("warning: {w}");
            }
            r.summary
        }
        Err(e) => {
            claimed.discard();
            // Writing the new folder failed: exit status 1; a bad run folder (or --out): 2.
            if !e.is_bad_input() {
                return Err(e.into());
            }
            eprintln!("error: {e}");
            return Ok(ExitCode::from(EXIT_INVALID));
        }
    };
    conclude(&summary, &out, report)
}

fn print_summary(s: &Summary, out: &Path) {
    let fmt_opt = |v: Option<f64>| v.map_or("never".to_string(), |v| format!("{v:.3} s"));
    let rows = [
        ("scenario", s.scenario.clone()),
        ("law / model", format!("{} / {}", s.law, s.model)),
        ("engine / mode", format!("{} / {}", s.engine, s.mode)),
        ("vehicles", s.vehicles.to_string()),
        (
            "simulated",
            format!("{} s ({} ticks of {} s)", s.duration_s, s.ticks, s.dt),
        ),
        (
            "wall time",
            format!("{:.3} s ({:.0} ticks/s)", s.wall_time_s, s.ticks_per_second),
        ),
        (
            "final max position error",
            format!("{:.6e}", s.final_errors.max_position_error),
        ),
        (
            "final max heading error",
            format!("{:.6e} rad", s.final_errors.max_heading_error),
        ),
        (
            "max position error after settle",
            format!("{:.6e}", s.max_position_error_after_settle),
        ),
        ("convergence time", fmt_opt(s.convergence_time_s)),
        ("tolerance", tolerance_text(s)),
        ("bound met", bound_text(s)),
        ("outcome", s.outcome.clone()),
        ("run folder", out.display().to_string()),
    ];
    let mut rows = rows.to_vec();
    if !s.external.is_empty() {
        rows.insert(
            3,
            (
                "external",
                format!("{} (not started by cohort)", s.external.join(", ")),
            ),
        );
    }
    if let Some(rt) = &s.realtime {
        let longest = rt
            .host_stalls
            .iter()
            .map(|h| h.length_ms)
            .fold(0.0f64, f64::max);
        rows.insert(
            rows.len() - 2,
            (
                "host stalls",
                format!(
                    "{} (longest {longest:.0} ms; measured by the launcher's bare timer loop)",
                    rt.host_stalls.len()
                ),
            ),
        );
    }
    let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    for (k, v) in rows {
        println!("{k:width$}  {v}");
    }
}

/// The tolerance, and for a realtime run where it came from.
fn tolerance_text(s: &Summary) -> String {
    match &s.realtime {
        Some(rt) if rt.tolerance_source == "emulated" => {
            let factor = cohort_launcher::band::BAND_FACTOR;
            match rt.emulated_band {
                // The floor applied: the band times the factor is below `[check]`'s.
                Some((position, _)) if factor * position < rt.lockstep_tolerance => format!(
                    "{} (the lockstep tolerance: {factor}x the band the agents' rate reaches \
                     without delay or jitter, {:.4}, is below it)",
                    s.tolerance,
                    factor * position
                ),
                _ => format!(
                    "{:.4} ({factor}x the band the agents' rate reaches without delay or \
                     jitter; lockstep {})",
                    s.tolerance, rt.lockstep_tolerance
                ),
            }
        }
        Some(rt) => format!(
            "{} ([realtime] tolerance; lockstep {})",
            s.tolerance, rt.lockstep_tolerance
        ),
        None => format!("{}", s.tolerance),
    }
}

/// Whether the bound holds, and what a realtime run did not count.
fn bound_text(s: &Summary) -> String {
    let verdict = if s.bound_met { "yes" } else { "NO" };
    match &s.realtime {
        Some(rt) if rt.excused_excursions > 0 => format!(
            "{verdict} ({} excursion(s) right after host stalls not counted: see summary.json)",
            rt.excused_excursions
        ),
        _ => verdict.to_string(),
    }
}

fn report(
    run_dir: Option<PathBuf>,
    compare: Option<Vec<PathBuf>>,
    out: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    let written = match (run_dir, compare) {
        (_, Some(pair)) => {
            let out = out.unwrap_or_else(|| pair[0].join("compare"));
            cohort_report::compare(&pair[0], &pair[1], &out)?
        }
        (Some(dir), None) => cohort_report::render(&dir)?,
        (None, None) => anyhow::bail!("give a run folder, or --compare RUN_A RUN_B"),
    };
    for f in &written.files {
        println!("{}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_runfolder::RealtimeSummary;

    /// A realtime summary judged by the emulated band `emulated` (m) with the lockstep
    /// tolerance 0.03.
    fn judged(emulated: f64) -> Summary {
        let tolerance = (cohort_launcher::band::BAND_FACTOR * emulated).max(0.03);
        Summary {
            tolerance,
            realtime: Some(RealtimeSummary {
                tolerance_source: "emulated".into(),
                emulated_band: Some((emulated, 0.0)),
                lockstep_tolerance: 0.03,
                ..RealtimeSummary::default()
            }),
            ..Summary::default()
        }
    }

    #[test]
    fn the_tolerance_label_says_which_rule_set_it() {
        let floor = tolerance_text(&judged(0.004));
        assert!(floor.starts_with("0.03 (the lockstep tolerance"), "{floor}");
        assert!(floor.contains("0.0120, is below it"), "{floor}");
        // Negative control: a band above the floor is the band's.
        let band = tolerance_text(&judged(0.02));
        assert!(band.starts_with("0.0600 (3x the band"), "{band}");
        assert!(!band.contains("is below it"), "{band}");
    }
}
