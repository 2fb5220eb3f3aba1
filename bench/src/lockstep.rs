//! `cohort bench lockstep`: how fast the process engine runs a lockstep simulation, in
//! ticks per second, for several fleet sizes and each `--wait` strategy, next to the
//! in-process engine on the same scenario in the same run.
//!
//! Method: every cell is a real `cohort run` of a Simulation II fleet (5 vehicles is
//! sim2-novel itself, larger fleets come from `cohort_scenario::novel_fleet_toml`) for a
//! short simulated duration, with every process of a run (plant, leader, topology,
//! recorder, one agent per vehicle). The figure is the plant's own loop rate, which it
//! logs when it is done (`ticks_per_s=` in `logs/plant.log`: from the start signal to its
//! last tick), so the start-up of tens of processes does not count; the launcher's wall
//! time, start-up included, is kept next to it. The in-process figure is the engine's
//! own ticks per second on the same model. Each cell runs `--repeat` times; the table
//! shows the best and the median, and the median's ratio to the in-process median.
//!
//! Both engines write the same run folder (trajectory.csv with every tick), so the ratio
//! compares the cost of the lockstep protocol, not of what is recorded.
//!
//! A watched cell (`--observers`: threads reading the recorder's frames; `--viewers`: real
//! `cohort view` processes, each with a Foxglove client, see [`crate::viewers`]) runs with
//! the first wait strategy and also shows its ratio to that strategy's unwatched cell.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use cohort_engine::{Model, Overrides};

use super::machine::Machine;
use cohort_ipc::WaitStrategy;
use cohort_launcher::SharedArgs;
use cohort_launcher::launch::{ProcessArgs, launch};

/// Version of the JSON layout.
pub const JSON_SCHEMA: &str = "cohort.bench.lockstep/1";
/// `--quick`: simulated seconds per cell, and one run per cell.
pub const QUICK_DURATION: f64 = 0.05;
/// Default `--repeat`.
pub const DEFAULT_REPEAT: usize = 3;

/// The default simulated duration for a fleet of `n`: long enough for a steady loop rate,
/// short enough that the default benchmark takes about a minute on 2 cores (well within 3).
pub fn default_duration(n: usize) -> f64 {
    match n {
        0..=5 => 10.0,
        6..=16 => 5.0,
        _ => 2.0,
    }
}

/// `cohort bench lockstep`: ticks per second of the process engine per wait strategy.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Ticks per second of a lockstep run as processes, per fleet size and wait \
             strategy, next to the in-process engine",
    long_about = "Runs Simulation II fleets (5 vehicles: sim2-novel; larger: sim2-novel's \
        graph in blocks of 5, see cohort_scenario::novel_fleet_toml) with --engine processes \
        once per --wait strategy, and with the in-process engine, for a short simulated \
        duration each. Reports the plant's own loop rate (process start-up excluded), best \
        and median of --repeat runs, and each one's ratio to the in-process engine. Prints a \
        table, and with --json writes every figure and the machine facts."
)]
pub struct LockstepArgs {
    /// Fleet sizes, comma separated (5 is sim2-novel itself; at most 64).
    #[arg(long, value_name = "N,..", value_delimiter = ',', default_values_t = [5usize, 16, 64])]
    pub vehicles: Vec<usize>,
    /// Wait strategies of the process engine, comma separated: block, yield, adaptive,
    /// spin (spin only when named: it needs a core per process).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_values_t = [WaitStrategy::Block, WaitStrategy::Yield, WaitStrategy::Adaptive]
    )]
    pub waits: Vec<WaitStrategy>,
    /// Simulated seconds per run: one value for every fleet, or one per --vehicles entry
    /// [default: 10 s up to 5 vehicles, 5 s up to 16, 2 s beyond].
    #[arg(long, value_name = "S,..", value_delimiter = ',')]
    pub duration: Vec<f64>,
    /// Runs per cell; the table shows the best and the median.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_REPEAT)]
    pub repeat: usize,
    /// A smoke run: 0.05 simulated s per cell, one run each; overrides --duration and
    /// --repeat.
    #[arg(long)]
    pub quick: bool,
    /// Polling budget of --wait adaptive, in microseconds [default: the launcher's, 30 per
    /// process of the run, at least 200].
    #[arg(long, value_name = "US")]
    pub poll_budget_us: Option<u64>,
    /// Folder holding cohort-plant, cohort-agent, ... [default: the folder of this
    /// executable, or its parent].
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Write every figure and the machine facts to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also run each fleet with this agent (agent:J) left to a process cohort does not
    /// start, with the first of --waits: a controller of yours next to the all-Rust run
    /// [default: none].
    #[arg(long, value_name = "agent:J", requires = "with")]
    pub external: Option<String>,
    /// (--external) The command that starts that process, run by `sh -c`; `{contract}`,
    /// `{scenario}` and `{run_id}` are replaced by its contract file, the resolved
    /// scenario file and the run id, e.g.
    /// "target/python-venv/bin/python -m cohort.examples.novel --contract {contract}".
    #[arg(long = "with", value_name = "COMMAND", requires = "external")]
    pub with: Option<String>,
    /// Also run each fleet with this many observers attached (threads of this process
    /// reading the recorder's observe/frame at --observer-hz, as a live view would), with
    /// the first of --waits: what watching a run costs it [default: 0, none; at most 4].
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub observers: usize,
    /// (--observers) How often each observer takes the newest frame, per second.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    pub observer_hz: f64,
    /// Also run each fleet with this many `cohort view` processes attached (each a live
    /// Foxglove server, with one WebSocket client of this process subscribed to every
    /// channel), with the first of --waits. Each viewer takes one of a run's 4 observer
    /// slots, as an --observers thread does (the two cells are separate runs)
    /// [default: 0, none; at most 4].
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub viewers: usize,
    /// (--viewers) The channels each client subscribes to, comma separated topics such as
    /// "/scene,/status,/vehicle/1/error": what a layout of a few panels asks for
    /// [default: every advertised channel].
    #[arg(
        long,
        value_name = "TOPIC,..",
        value_delimiter = ',',
        requires = "viewers"
    )]
    pub viewer_topics: Option<Vec<String>>,
}

/// The settings a benchmark ran with (after `--quick` and the defaults).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Settings {
    pub vehicles: Vec<usize>,
    /// Simulated seconds per run, one per fleet.
    pub duration_s: Vec<f64>,
    pub waits: Vec<String>,
    pub repeat: usize,
    pub quick: bool,
    pub poll_budget_us: Option<u64>,
}

/// The figures of one fleet x engine (or wait strategy).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LockstepCell {
    pub vehicles: usize,
    /// The scenario run (`sim2-novel`, `sim2-novel-16`, ...).
    pub scenario: String,
    /// `in-process` or `processes`.
    pub engine: String,
    /// The wait strategy (processes only).
    pub wait: Option<String>,
    /// The table's name: `in-process` or the wait strategy.
    pub label: String,
    /// Ticks per run (including tick 0).
    pub ticks: u64,
    pub duration_s: f64,
    /// Ticks per second of each run: the plant's loop rate, or the in-process engine's.
    pub ticks_per_s: Vec<f64>,
    pub best_ticks_per_s: f64,
    pub median_ticks_per_s: f64,
    /// Microseconds per tick at the median.
    pub median_us_per_tick: f64,
    /// This median over the in-process median of the same fleet (None if that was not
    /// measured).
    pub ratio_to_in_process: Option<f64>,
    /// Wall time of each run as the launcher saw it, start-up of every process included, s.
    pub wall_s: Vec<f64>,
    /// (a watched cell: observers or viewers) This median over the median of the same
    /// wait strategy unwatched, in the same invocation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_to_unwatched: Option<f64>,
    /// (the viewer cell) Message data frames the viewers' clients got, per run (summed
    /// over the clients).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub client_messages: Vec<u64>,
    /// (the viewer cell) Bytes of those frames, per run.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub client_bytes: Vec<u64>,
    /// (the viewer cell) CPU time of the viewer processes, per run, s (start-up, the run
    /// and the second they linger after it).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub viewer_cpu_s: Vec<f64>,
}

/// Everything `cohort bench lockstep` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LockstepReport {
    /// [`JSON_SCHEMA`].
    pub schema: String,
    pub machine: Machine,
    pub settings: Settings,
    /// How the figures were obtained, in a sentence.
    pub method: String,
    /// Per fleet: in-process first, then the wait strategies in the order given.
    pub results: Vec<LockstepCell>,
    /// The JSON written, if any.
    pub json: Option<PathBuf>,
}

impl LockstepReport {
    /// The cell of fleet `vehicles` and `label` (`in-process` or a wait strategy's name).
    pub fn get(&self, vehicles: usize, label: &str) -> Option<&LockstepCell> {
        self.results
            .iter()
            .find(|c| c.vehicles == vehicles && c.label == label)
    }

    /// The aligned table printed on stdout.
    pub fn table(&self) -> String {
        let mut header = vec![
            "vehicles",
            "engine",
            "ticks",
            "best/s",
            "median/s",
            "us/tick",
            "vs in-process",
            "wall s",
        ];
        // The watched cells' columns, only when there are such cells.
        let watched = self.results.iter().any(|c| c.ratio_to_unwatched.is_some());
        let viewed = self.results.iter().any(|c| !c.client_messages.is_empty());
        if watched {
            header.push("vs unwatched");
        }
        if viewed {
            header.extend(["client msgs", "client bytes", "viewer cpu s"]);
        }
        let mut rows: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
        let dash = || "-".to_string();
        for c in &self.results {
            let mut row = vec![
                c.vehicles.to_string(),
                c.label.clone(),
                c.ticks.to_string(),
                format!("{:.0}", c.best_ticks_per_s),
                format!("{:.0}", c.median_ticks_per_s),
                format!("{:.1}", c.median_us_per_tick),
                c.ratio_to_in_process
                    .map_or_else(dash, |r| format!("{r:.3}x")),
                format!("{:.2}", median(&c.wall_s)),
            ];
            if watched {
                row.push(
                    c.ratio_to_unwatched
                        .map_or_else(dash, |r| format!("{r:.3}x")),
                );
            }
            if viewed {
                // Medians over the runs.
                let of = |v: &[u64]| {
                    let f: Vec<f64> = v.iter().map(|&x| x as f64).collect();
                    if f.is_empty() {
                        dash()
                    } else {
                        format!("{:.0}", median(&f))
                    }
                };
                row.extend([of(&c.client_messages), of(&c.client_bytes)]);
                row.push(if c.viewer_cpu_s.is_empty() {
                    dash()
                } else {
                    format!("{:.2}", median(&c.viewer_cpu_s))
                });
            }
            rows.push(row);
        }
        let m = &self.machine;
        let mut out = format!(
            "lockstep ticks per second (processes: the plant's loop, start-up excluded; wall s: \
             the launcher's, start-up included), median of {} run(s); {} CPUs, {}, {} build\n",
            self.settings.repeat, m.nproc, m.kernel, m.build
        );
        out.push_str(&crate::table::aligned(&rows, &[1], false));
        out
    }
}

/// Runs `cohort bench lockstep`, prints its table, writes its JSON if asked.
pub fn lockstep(args: &LockstepArgs) -> Result<LockstepReport> {
    let settings = settings(args)?;
    let machine = Machine::probe();
    let process_args = |wait| ProcessArgs {
        shared: SharedArgs {
            wait,
            poll_budget_us: args.poll_budget_us,
            ..SharedArgs::default()
        },
        bin_dir: args.bin_dir.clone(),
        ..ProcessArgs::default()
    };
    // Fail before the first run if the binaries are missing, not after the in-process one.
    let bin_dir = cohort_launcher::launch::find_bin_dir(args.bin_dir.as_deref())?;
    // `cohort view` is this program when it is `cohort`, else the one next to the roles.
    let viewer_exe = match bin_dir.join("cohort") {
        beside if beside.is_file() => beside,
        _ => std::env::current_exe().context("locating the running executable")?,
    };
    let scratch = scratch_dir();
    let mut results = Vec::new();
    let measured = (|| -> Result<()> {
        for (&n, &duration) in settings.vehicles.iter().zip(&settings.duration_s) {
            let model = fleet_model(n, duration)?;
            let mut cells = Vec::new();
            let mut cell = new_cell(&model, n, duration, None);
            for i in 0..settings.repeat {
                eprintln!(
                    "cohort bench lockstep: {} ({n} vehicles) in-process, run {}/{}",
                    model.r.name,
                    i + 1,
                    settings.repeat
                );
                let out = scratch.join(format!("{n}-in-process-{i}"));
                let start = Instant::now();
                let s = cohort_runtime::run_in_process(&model, &out, &mut |_| {})
                    .with_context(|| format!("running {} in-process", model.r.name))?;
                cell.wall_s.push(start.elapsed().as_secs_f64());
                cell.ticks_per_s.push(s.ticks_per_second);
                let _ = std::fs::remove_dir_all(&out);
            }
            cells.push(cell);
            let fleet = format!("{} ({n} vehicles) processes", model.r.name);
            let model = &model;
            // Every processes cell of the fleet, each with the run it repeats.
            let mut planned: Vec<Planned> = Vec::new();
            for &wait in &waits_of(args) {
                let what = format!("{fleet} --wait {}", wait.name());
                let run: Box<RunOnce> = Box::new(move |out| {
                    launch(model, out, &process_args(wait), true).with_context(|| {
                        format!("running {} --wait {}", model.r.name, wait.name())
                    })?;
                    Ok(None)
                });
                planned.push((new_cell(model, n, duration, Some(wait)), what, run));
            }
            // The watched and external cells run with the first wait strategy.
            let wait = waits_of(args)
                .first()
                .copied()
                .unwrap_or(WaitStrategy::Adaptive);
            let what = |extra: &str| format!("{fleet} --wait {}, {extra}", wait.name());
            let labelled = |label: String| {
                let mut cell = new_cell(model, n, duration, Some(wait));
                cell.label = label;
                cell
            };
            // The observed and viewed cells, which get a ratio to their unwatched cell.
            let mut watched = Vec::new();
            if args.observers > 0 {
                let (o, hz) = (args.observers, args.observer_hz);
                let run: Box<RunOnce> = Box::new(move |out| {
                    observed_run(model, out, &process_args(wait), o, hz)?;
                    Ok(None)
                });
                let cell = labelled(format!("{} + {o} observers", wait.name()));
                watched.push(cell.label.clone());
                planned.push((cell, what(&format!("{o} observers")), run));
            }
            if args.viewers > 0 {
                let clients = match &args.viewer_topics {
                    Some(t) => format!("client on {}", t.join(",")),
                    None => "client".to_string(),
                };
                let label = match args.viewers {
                    1 => format!("{} + 1 viewer + {clients}", wait.name()),
                    v => format!("{} + {v} viewers + {clients}s", wait.name()),
                };
                let (viewers, topics) = (args.viewers, args.viewer_topics.as_deref());
                let viewer_exe = &viewer_exe;
                let run: Box<RunOnce> = Box::new(move |out| {
                    let process = process_args(wait);
                    let got = super::viewers::viewed_run(
                        model, out, &process, viewers, viewer_exe, topics,
                    )?;
                    Ok(Some(got))
                });
                watched.push(label.clone());
                planned.push((labelled(label), what(&format!("{viewers} viewers")), run));
            }
            if let (Some(role), Some(command)) = (&args.external, &args.with) {
                let run: Box<RunOnce> = Box::new(move |out| {
                    external_run(model, out, &process_args(wait), role, command)?;
                    Ok(None)
                });
                let cell = labelled(format!("{} + external {role}", wait.name()));
                planned.push((cell, what(&format!("{role} external")), run));
            }
            in_rounds(&mut planned, settings.repeat, &scratch)?;
            for (mut cell, _, _) in planned {
                if watched.contains(&cell.label) {
                    against_unwatched(&cells, &mut cell);
                }
                cells.push(cell);
            }
            finish(&mut cells);
            results.extend(cells);
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    measured?;

    let mut report = LockstepReport {
        schema: JSON_SCHEMA.to_string(),
        machine,
        settings,
        method: "Simulation II fleets run for a short simulated duration with --engine \
                 processes once per wait strategy (figure: the plant's loop rate from the \
                 start signal to its last tick, logged by cohort-plant) and with the \
                 in-process engine (its own ticks per second); the processes cells of a \
                 fleet run in rounds (one run of each per round); best and median of the \
                 repeats; ratio = median / in-process median of the same fleet."
            .to_string(),
        results,
        json: None,
    };
    if let Some(path) = &args.json {
        report.json = Some(path.clone());
        crate::write_json(path, &report)?;
    }
    print!("{}", report.table());
    Ok(report)
}

fn settings(args: &LockstepArgs) -> Result<Settings> {
    let mut vehicles = Vec::new();
    for &n in &args.vehicles {
        if n == 0 || n > 64 {
            bail!("--vehicles {n}: a fleet has 1 to 64 vehicles");
        }
        if !vehicles.contains(&n) {
            vehicles.push(n);
        }
    }
    let waits = waits_of(args)
        .iter()
        .map(|w| w.name().to_string())
        .collect();
    if vehicles.is_empty() {
        bail!("nothing to measure: --vehicles needs at least one value");
    }
    let duration_s: Vec<f64> = if args.quick {
        vec![QUICK_DURATION; vehicles.len()]
    } else {
        match args.duration.as_slice() {
            [] => vehicles.iter().map(|&n| default_duration(n)).collect(),
            [d] => vec![*d; vehicles.len()],
            list if list.len() == args.vehicles.len() && vehicles.len() == list.len() => {
                list.to_vec()
            }
            list => bail!(
                "--duration has {} values for {} fleets: give one, or one per --vehicles entry",
                list.len(),
                vehicles.len()
            ),
        }
    };
    if let Some(d) = duration_s.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
        bail!("--duration {d}: must be a positive number of seconds");
    }
    let slots = cohort_ipc_schema::graph::OBSERVERS;
    if args.viewers > slots {
        bail!(
            "--viewers {}: a run has room for {slots} observers, and each viewer is one",
            args.viewers
        );
    }
    let repeat = if args.quick { 1 } else { args.repeat };
    if repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    Ok(Settings {
        vehicles,
        duration_s,
        waits,
        repeat,
        quick: args.quick,
        poll_budget_us: args.poll_budget_us,
    })
}

/// One run of `model` with `role` (agent:J) left to `command`: its contract written first,
/// the command started (it attaches before the launcher, which accepts it), the run
/// launched, the command waited for (and ended, by pid, if it outstays the run).
fn external_run(
    model: &Model,
    out: &Path,
    process: &ProcessArgs,
    role: &str,
    command: &str,
) -> Result<()> {
    let placement = cohort_ipc::tunnel::Placement::parse_external(role, model.vehicles())?;
    let agents: Vec<usize> = placement
        .indices()
        .filter(|&i| (1..=model.vehicles()).contains(&i))
        .collect();
    let [j] = agents[..] else {
        bail!("--external {role}: give one agent, agent:J");
    };
    let run_id = cohort_ipc::housekeeping::fresh_run_id();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let contract = out.join(format!("agent-{j}.contract.json"));
    let c = cohort_launcher::schema::contract(Some((model, j)), Some(&run_id), process.mode)?;
    std::fs::write(&contract, serde_json::to_string_pretty(&c)?)
        .with_context(|| format!("writing {}", contract.display()))?;
    let scenario = out.join(format!("agent-{j}.scenario.toml"));
    std::fs::write(&scenario, &model.resolved_toml)
        .with_context(|| format!("writing {}", scenario.display()))?;
    let line = command
        .replace("{contract}", &contract.display().to_string())
        .replace("{scenario}", &scenario.display().to_string())
        .replace("{run_id}", &run_id);
    let log = std::fs::File::create(out.join("external.log"))?;
    let mut child = std::process::Command::new("sh")
        .args(["-c", &line])
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("starting `{line}`"))?;
    let process = ProcessArgs {
        run_id: Some(run_id),
        external: Some(role.to_string()),
        start_timeout: Some(60.0),
        ..process.clone()
    };
    let launched = launch(model, out, &process, true);
    let deadline = Instant::now() + std::time::Duration::from_secs(15);
    while child.try_wait()?.is_none() && Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if child.try_wait()?.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    launched.with_context(|| {
        let said = std::fs::read_to_string(out.join("external.log")).unwrap_or_default();
        format!(
            "running {} with {role} external (`{line}` said: {said})",
            model.r.name
        )
    })?;
    Ok(())
}

/// One run of `model` watched by `observers` observers, each a thread of this process
/// that attaches before the launch (a run may start with its observers waiting) and takes
/// the newest frame `hz` times a second until the run's last tick.
fn observed_run(
    model: &Model,
    out: &Path,
    process: &ProcessArgs,
    observers: usize,
    hz: f64,
) -> Result<()> {
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;
    let slots = cohort_ipc_schema::graph::OBSERVERS;
    if observers > slots {
        bail!("--observers {observers}: a run has room for {slots}");
    }
    if !(hz.is_finite() && hz > 0.0) {
        bail!("--observer-hz {hz}: must be a positive number");
    }
    let run_id = cohort_ipc::housekeeping::fresh_run_id();
    let over = Arc::new(AtomicBool::new(false));
    let period = std::time::Duration::from_secs_f64(1.0 / hz);
    let threads: Vec<_> = (0..observers)
        .map(|_| {
            let (id, over) = (run_id.clone(), over.clone());
            std::thread::spawn(move || -> Result<u64> {
                let o = cohort_ipc::observe::Observer::open(
                    &id,
                    16,
                    std::time::Duration::from_secs(60),
                )?;
                let mut frames = 0;
                while !over.load(Ordering::Relaxed) {
                    if let Some(f) = o.newest_frame()? {
                        frames += 1;
                        if f.header.tick >= f.last_tick {
                            break;
                        }
                    }
                    std::thread::sleep(period);
                }
                Ok(frames)
            })
        })
        .collect();
    let process = ProcessArgs {
        run_id: Some(run_id),
        ..process.clone()
    };
    let launched = launch(model, out, &process, true);
    over.store(true, Ordering::Relaxed);
    for t in threads {
        let frames = t
            .join()
            .map_err(|_| anyhow::anyhow!("an observer thread panicked"))??;
        if frames == 0 && launched.is_ok() {
            bail!("an observer of {} saw no frame", model.r.name);
        }
    }
    launched.with_context(|| format!("running {} with {observers} observers", model.r.name))?;
    Ok(())
}

/// `--waits` in the order given, each once.
fn waits_of(args: &LockstepArgs) -> Vec<WaitStrategy> {
    let mut waits = Vec::new();
    for &w in &args.waits {
        if !waits.contains(&w) {
            waits.push(w);
        }
    }
    waits
}

/// Simulation II with `n` vehicles: sim2-novel itself for 5, else the generated fleet.
/// The Simulation II fleet of `n` vehicles (sim2-novel itself for 5) with `overrides`
/// (without a duration: the scenario's own).
pub(crate) fn fleet_model_with(n: usize, overrides: Overrides) -> Result<Model> {
    if n == 5 {
        return Ok(Model::load_with("sim2-novel", &overrides)?);
    }
    let name = format!("novel_fleet_toml({n})");
    let loaded = cohort_scenario::parse(&cohort_scenario::novel_fleet_toml(n), &name)?;
    Model::from_loaded(&loaded, &overrides).with_context(|| format!("loading {name}"))
}

fn fleet_model(n: usize, duration: f64) -> Result<Model> {
    let overrides = Overrides {
        duration: Some(duration),
        ..Overrides::default()
    };
    fleet_model_with(n, overrides)
}

fn new_cell(model: &Model, n: usize, duration: f64, wait: Option<WaitStrategy>) -> LockstepCell {
    LockstepCell {
        vehicles: n,
        scenario: model.r.name.clone(),
        engine: if wait.is_some() {
            "processes"
        } else {
            "in-process"
        }
        .to_string(),
        wait: wait.map(|w| w.name().to_string()),
        label: wait.map_or("in-process", |w| w.name()).to_string(),
        ticks: model.ticks() + 1,
        duration_s: duration,
        ticks_per_s: Vec::new(),
        best_ticks_per_s: 0.0,
        median_ticks_per_s: 0.0,
        median_us_per_tick: 0.0,
        ratio_to_in_process: None,
        wall_s: Vec::new(),
        ratio_to_unwatched: None,
        client_messages: Vec::new(),
        client_bytes: Vec::new(),
        viewer_cpu_s: Vec::new(),
    }
}

/// One run of a processes cell in the folder it is given (which it may fill), saying
/// what a viewer's clients got, if there were any.
type RunOnce<'a> = dyn Fn(&Path) -> Result<Option<super::viewers::Received>> + 'a;

/// A processes cell, its progress line, and its run.
type Planned<'a> = (LockstepCell, String, Box<RunOnce<'a>>);

/// Runs every cell of `planned` `repeat` times, in rounds (each round runs each cell
/// once, in order), so that a machine that gets busier or quieter during the benchmark
/// weighs on every cell alike rather than on the last ones. Each run has its own folder
/// under `scratch` (removed after); a cell keeps the launcher's wall time and the
/// plant's loop rate of each run.
fn in_rounds(planned: &mut [Planned<'_>], repeat: usize, scratch: &Path) -> Result<()> {
    static FOLDERS: AtomicU64 = AtomicU64::new(0);
    for i in 0..repeat {
        for (cell, what, run) in planned.iter_mut() {
            eprintln!("cohort bench lockstep: {what}, run {}/{repeat}", i + 1);
            let out = scratch.join(format!("run-{}", FOLDERS.fetch_add(1, Ordering::Relaxed)));
            let start = Instant::now();
            let got = run(&out)?;
            cell.wall_s.push(start.elapsed().as_secs_f64());
            cell.ticks_per_s.push(plant_loop_rate(&out)?);
            if let Some(got) = got {
                cell.client_messages.push(got.messages);
                cell.client_bytes.push(got.bytes);
                cell.viewer_cpu_s.push(got.viewer_cpu_s);
            }
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    Ok(())
}

/// Sets the ratio of a watched `cell` (observers or viewers) to the cell of the same wait
/// strategy without them, among `cells`.
fn against_unwatched(cells: &[LockstepCell], cell: &mut LockstepCell) {
    let base = cells
        .iter()
        .find(|c| c.wait == cell.wait && c.label == c.wait.clone().unwrap_or_default())
        .map(|c| median(&c.ticks_per_s))
        .filter(|b| *b > 0.0);
    cell.ratio_to_unwatched = base.map(|b| median(&cell.ticks_per_s) / b);
}

/// Fills best, median and the ratios of one fleet's cells (in-process first).
fn finish(cells: &mut [LockstepCell]) {
    for c in cells.iter_mut() {
        c.best_ticks_per_s = c.ticks_per_s.iter().copied().fold(0.0, f64::max);
        c.median_ticks_per_s = median(&c.ticks_per_s);
        c.median_us_per_tick = 1e6 / c.median_ticks_per_s;
    }
    let base = cells
        .iter()
        .find(|c| c.wait.is_none())
        .map(|c| c.median_ticks_per_s)
        .filter(|b| *b > 0.0);
    for c in cells.iter_mut() {
        c.ratio_to_in_process = base.map(|b| c.median_ticks_per_s / b);
    }
}

/// The median of a cell's runs; 0 for none.
fn median(xs: &[f64]) -> f64 {
    crate::table::median(xs).unwrap_or(0.0)
}

/// The plant's loop rate from its log's `plant done ... ticks_per_s=<rate>` line.
fn plant_loop_rate(run: &Path) -> Result<f64> {
    let path = run.join("logs/plant.log");
    let log =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    log.lines()
        .filter(|l| l.contains("plant done"))
        .flat_map(str::split_whitespace)
        .find_map(|w| w.strip_prefix("ticks_per_s="))
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|r| r.is_finite() && *r > 0.0)
        .with_context(|| {
            format!(
                "no `plant done ... ticks_per_s=` line in {}",
                path.display()
            )
        })
}

/// A fresh scratch folder for the run folders of this invocation.
fn scratch_dir() -> PathBuf {
    // Pid and a counter: two benchmarks at once, or two calls in one test, never share it.
    static CALLS: AtomicU64 = AtomicU64::new(0);
    std::env::temp_dir().join(format!(
        "cohort-bench-lockstep-{}-{}",
        std::process::id(),
        CALLS.fetch_add(1, Ordering::Relaxed)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_ratios() {
        let mk = |wait: Option<&str>, rates: Vec<f64>| LockstepCell {
            vehicles: 5,
            scenario: "x".into(),
            engine: "e".into(),
            wait: wait.map(str::to_string),
            label: wait.unwrap_or("in-process").into(),
            ticks: 1,
            duration_s: 1.0,
            ticks_per_s: rates,
            best_ticks_per_s: 0.0,
            median_ticks_per_s: 0.0,
            median_us_per_tick: 0.0,
            ratio_to_in_process: None,
            wall_s: vec![],
            ratio_to_unwatched: None,
            client_messages: vec![],
            client_bytes: vec![],
            viewer_cpu_s: vec![],
        };
        let mut cells = vec![
            mk(None, vec![100.0, 300.0, 200.0]),
            mk(Some("yield"), vec![50.0]),
        ];
        finish(&mut cells);
        assert_eq!(cells[0].best_ticks_per_s, 300.0);
        assert_eq!(cells[0].ratio_to_in_process, Some(1.0));
        assert_eq!(cells[1].ratio_to_in_process, Some(0.25));
        assert_eq!(cells[1].median_us_per_tick, 20_000.0);
    }
}
