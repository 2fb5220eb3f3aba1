//! `cohort bench realtime`: how fast a realtime run's controllers answer, per fleet size and
//! `[realtime] trigger`, from the run's own `latency.json`.
//!
//! Method: every cell is a real `cohort run --mode realtime` of a Simulation II fleet (5
//! vehicles: sim2-novel; larger: `cohort_scenario::novel_fleet_toml`) with every process
//! of the run, once per trigger. Two figures per run, both measured by the plant (it
//! remembers when it published each tick's sensor sample): the **response**, from the plant
//! publishing a sensor sample to the agent publishing the command computed from it (the
//! command's send time), and **end to end**, to the plant period that applies that
//! command. With `timer` an agent reads its sample at its own deadline and commands a fifth
//! of a period later, so the plant applies a command two plant periods after its state;
//! with `sensor` the sample wakes the agent and the command is in by the plant's next
//! period. `--idle` runs each cell with the host's CPUs kept awake in one of the ways of
//! `cohort run --idle`, which shows what a sleeping CPU's wake-up adds to the tail. Each cell runs `--repeat` times; the table shows the medians of the
//! runs' percentiles and each cell's response p99 as a ratio to the timer's of the same
//! fleet and idle.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use cohort_engine::Overrides;
use cohort_launcher::launch::{ProcessArgs, launch};
use cohort_launcher::{Idle, Mode, SharedArgs, TriggerArg};
use cohort_runtime::timing::{Figures, LatencyReport};

use super::lockstep::fleet_model_with;
use super::machine::Machine;

/// Version of the JSON layout.
pub const JSON_SCHEMA: &str = "cohort.bench.realtime/2";

/// `cohort bench realtime`: the controllers' response and end-to-end time per trigger.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "How fast a realtime run's controllers answer the plant, per fleet size and \
             [realtime] trigger (timer, sensor)",
    long_about = "Runs Simulation II fleets (5 vehicles: sim2-novel; larger: sim2-novel's \
        graph in blocks of 5) with --mode realtime once per trigger, and reads each run's \
        latency.json: the response (sensor sample published -> the command computed from it \
        published) and end to end (-> the plant period that applies it), p50, p99 and \
        p99.9, and whether the run met its bound. Prints a table, and with --json writes \
        every figure and the machine facts."
)]
pub struct RealtimeBenchArgs {
    /// Fleet sizes, comma separated (5 is sim2-novel itself; at most 64).
    #[arg(long, value_name = "N,..", value_delimiter = ',', default_values_t = [5usize, 64])]
    pub vehicles: Vec<usize>,
    /// Triggers, comma separated: timer, sensor.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_values_t = [TriggerArg::Timer, TriggerArg::Sensor]
    )]
    pub triggers: Vec<TriggerArg>,
    /// How the host's CPUs idle during each run, comma separated (`cohort run --idle`):
    /// awake (a zero-latency PM QoS request, `cohort run`'s default), spin (and an
    /// idle-class spinner per CPU), os (left to the OS).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Idle::Awake])]
    pub idle: Vec<Idle>,
    /// Simulated (= wall-clock) seconds per run [default: the scenario's own (sim2-novel
    /// 20 s, sim2-novel-64 30 s), so that its bound is judged from its settle time on].
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Runs per cell; the table shows the medians.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub repeat: usize,
    /// Folder holding cohort-plant, cohort-agent, ... [default: the folder of this
    /// executable, or its parent].
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Write every figure and the machine facts to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// One fleet and trigger: each run's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RealtimeCell {
    pub vehicles: usize,
    pub idle: Idle,
    pub trigger: TriggerArg,
    pub response: Vec<Figures>,
    pub end_to_end: Vec<Figures>,
    pub bound_met: Vec<bool>,
    /// The median response p99 over the timer's of the same fleet and idle.
    pub ratio_to_timer: Option<f64>,
}

impl RealtimeCell {
    /// The median over the runs of one percentile of `of`.
    fn median(&self, of: impl Fn(&RealtimeCell) -> &Vec<Figures>, p: fn(&Figures) -> u64) -> f64 {
        let v: Vec<f64> = of(self).iter().map(|f| p(f) as f64).collect();
        crate::table::median(&v).unwrap_or(f64::NAN)
    }
}

/// What `cohort bench realtime` measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RealtimeReport {
    pub schema: String,
    pub machine: Machine,
    /// `--duration`, if given (else each scenario's own).
    pub duration_s: Option<f64>,
    pub repeat: usize,
    pub method: String,
    pub results: Vec<RealtimeCell>,
}

impl RealtimeReport {
    /// The aligned table printed on stdout.
    pub fn table(&self) -> String {
        let header = [
            "vehicles",
            "idle",
            "trigger",
            "response p50",
            "p99",
            "p99.9",
            "end to end p50",
            "p99",
            "p99.9",
            "bound met",
            "response p99 vs timer",
        ];
        let mut rows: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
        let us = |v: f64| {
            if v.is_nan() {
                "-".to_string()
            } else {
                format!("{v:.0}")
            }
        };
        for c in &self.results {
            let r = |p: fn(&Figures) -> u64| us(c.median(|c| &c.response, p));
            let e = |p: fn(&Figures) -> u64| us(c.median(|c| &c.end_to_end, p));
            let met = c.bound_met.iter().filter(|&&m| m).count();
            rows.push(vec![
                c.vehicles.to_string(),
                c.idle.name().to_string(),
                c.trigger.trigger().name().to_string(),
                r(|f| f.p50_us),
                r(|f| f.p99_us),
                r(|f| f.p999_us),
                e(|f| f.p50_us),
                e(|f| f.p99_us),
                e(|f| f.p999_us),
                format!("{met}/{}", c.bound_met.len()),
                c.ratio_to_timer
                    .map_or_else(|| "-".to_string(), |x| format!("{x:.3}x")),
            ]);
        }
        let m = &self.machine;
        let mut out = format!(
            "realtime controllers, us (response: sensor sample published -> command \
             published; end to end: -> applied by the plant), median of {} run(s) of {}; \
             {} CPUs, {}, {} build\n",
            self.repeat,
            self.duration_s.map_or_else(
                || "the scenario's duration".to_string(),
                |d| format!("{d} s")
            ),
            m.nproc,
            m.kernel,
            m.build
        );
        out.push_str(&crate::table::aligned(&rows, &[1, 2], false));
        out
    }
}

/// Runs `cohort bench realtime`, prints its table, writes its JSON if asked.
pub fn realtime(args: &RealtimeBenchArgs) -> Result<RealtimeReport> {
    if args.vehicles.iter().any(|&n| n == 0 || n > 64) {
        bail!("--vehicles: a fleet has 1 to 64 vehicles");
    }
    if args.repeat == 0 || args.duration.is_some_and(|d| d.is_nan() || d <= 0.0) {
        bail!("--repeat and --duration must be positive");
    }
    // Fail before the first run if the binaries are missing.
    cohort_launcher::launch::find_bin_dir(args.bin_dir.as_deref())?;
    let machine = Machine::probe();
    if args.idle.is_empty() || args.triggers.is_empty() {
        bail!("--idle and --triggers need at least one value each");
    }
    let scratch =
        std::env::temp_dir().join(format!("cohort-bench-realtime-{}", std::process::id()));
    let mut results = Vec::new();
    let measured = (|| -> Result<()> {
        for (&n, &idle) in args
            .vehicles
            .iter()
            .flat_map(|n| args.idle.iter().map(move |i| (n, i)))
        {
            let process = ProcessArgs {
                shared: SharedArgs::default(),
                bin_dir: args.bin_dir.clone(),
                mode: Mode::Realtime,
                idle,
                ..ProcessArgs::default()
            };
            let mut cells: Vec<RealtimeCell> = Vec::new();
            for &t in &args.triggers {
                let overrides = Overrides {
                    trigger: Some(t.trigger()),
                    duration: args.duration,
                    ..Overrides::default()
                };
                let model = fleet_model_with(n, overrides)?;
                let mut cell = RealtimeCell {
                    vehicles: n,
                    idle,
                    trigger: t,
                    response: Vec::new(),
                    end_to_end: Vec::new(),
                    bound_met: Vec::new(),
                    ratio_to_timer: None,
                };
                for i in 0..args.repeat {
                    eprintln!(
                        "cohort bench realtime: {} ({n} vehicles) --idle {} --trigger {}, run {}/{}",
                        model.r.name,
                        idle.name(),
                        t.trigger().name(),
                        i + 1,
                        args.repeat
                    );
                    let out =
                        scratch.join(format!("{n}-{}-{}-{i}", idle.name(), t.trigger().name()));
                    let summary = launch(&model, &out, &process, true).with_context(|| {
                        format!("running {} --trigger {}", model.r.name, t.trigger().name())
                    })?;
                    let (response, end_to_end) = figures_of(&out)?;
                    cell.response.push(response);
                    cell.end_to_end.push(end_to_end);
                    cell.bound_met.push(summary.bound_met);
                    let _ = std::fs::remove_dir_all(&out);
                }
                cells.push(cell);
            }
            let timer = cells
                .iter()
                .find(|c| c.trigger == TriggerArg::Timer)
                .map(|c| c.median(|c| &c.response, |f| f.p99_us));
            for c in &mut cells {
                let p99 = c.median(|c| &c.response, |f| f.p99_us);
                c.ratio_to_timer = timer.filter(|t| *t > 0.0).map(|t| p99 / t);
            }
            results.extend(cells);
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    measured?;
    let report = RealtimeReport {
        schema: JSON_SCHEMA.to_string(),
        machine,
        duration_s: args.duration,
        repeat: args.repeat,
        method: "Simulation II fleets run with --mode realtime once per [realtime] trigger; \
                 figures from each run's latency.json (measured by the plant); medians over \
                 the repeats."
            .to_string(),
        results,
    };
    if let Some(path) = &args.json {
        crate::write_json(path, &report)?;
    }
    print!("{}", report.table());
    Ok(report)
}

/// The response and end-to-end figures of the run in `out`.
fn figures_of(out: &Path) -> Result<(Figures, Figures)> {
    let path = out.join("latency.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let report: LatencyReport =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    match (report.response, report.end_to_end) {
        (Some(r), Some(e)) => Ok((r, e)),
        _ => bail!(
            "{}: no response or end-to-end figures (no command reached the plant)",
            path.display()
        ),
    }
}
