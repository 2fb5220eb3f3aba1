//! `cohort bench safety`: what the collision-avoidance filter costs per agent per tick.
//!
//! Runs a `[safety]` scenario through the in-process engine (the same tasks and driver as
//! `cohort run`, its trajectory not written) with its steps timing their inner work
//! ([`cohort_engine::StepTimes`]): each agent's control law (`Agent::step`) and safety
//! filter (`agents::safety::filter`), split by whether the filter let the command pass,
//! and the plant's sensing of each vehicle (`sense_for`). The run is the scenario's own.
//! Per-call times include one `Instant::now` pair (about 20-40 ns on Linux).

use anyhow::Context;
use cohort_engine::{Model, Overrides};
use cohort_runtime::Options;

#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "The safety filter's cost per agent per tick: sensing, the filter when it lets the \
             command pass and when it changes it, next to the control law. Default: \
             sim2-novel-safe (5 unicycles), its first 10 s (the filter is active in the first 7.5)."
)]
pub struct SafetyBenchArgs {
    /// A scenario with `[safety]` on (path or built-in name).
    #[arg(long, default_value = "sim2-novel-safe")]
    pub scenario: String,
    /// Simulated seconds to run [default: 10].
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Write the figures to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<std::path::PathBuf>,
}

/// Per-call times of one kind of call, ns.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Timing {
    pub calls: u64,
    pub mean_ns: f64,
    pub p50_ns: f64,
    pub p99_ns: f64,
    pub max_ns: f64,
}

impl Timing {
    fn of(mut ns: Vec<f64>) -> Timing {
        ns.sort_by(f64::total_cmp);
        let at = |q: f64| {
            ns.get(((ns.len() as f64 - 1.0) * q).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        Timing {
            calls: ns.len() as u64,
            mean_ns: ns.iter().sum::<f64>() / ns.len().max(1) as f64,
            p50_ns: at(0.5),
            p99_ns: at(0.99),
            max_ns: ns.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// What `cohort bench safety` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SafetyReport {
    pub scenario: String,
    pub vehicles: usize,
    pub ticks: u64,
    /// The law's command per agent per tick, without the filter.
    pub law: Timing,
    /// What one agent's sensor sees (the plant computes it).
    pub sense: Timing,
    /// The filter, when the nominal command passed its check unchanged.
    pub filter_idle: Timing,
    /// The filter, when it projected (changed the command or stopped the vehicle).
    pub filter_active: Timing,
}

impl SafetyReport {
    pub fn table(&self) -> String {
        let mut out = format!(
            "scenario: {} ({} vehicles, {} ticks, in-process, per agent per tick)\n",
            self.scenario, self.vehicles, self.ticks
        );
        out.push_str(
            "call                    calls   mean [ns]   p50 [ns]   p99 [ns]   max [ns]\n",
        );
        for (name, t) in [
            ("control law", &self.law),
            ("sensing", &self.sense),
            ("filter, passes", &self.filter_idle),
            ("filter, projects", &self.filter_active),
        ] {
            out.push_str(&format!(
                "{name:<20} {:>8} {:>11.0} {:>10.0} {:>10.0} {:>10.0}\n",
                t.calls, t.mean_ns, t.p50_ns, t.p99_ns, t.max_ns
            ));
        }
        out
    }
}

/// Runs the measurement (see the module doc) and prints nothing.
pub fn safety(args: &SafetyBenchArgs) -> anyhow::Result<SafetyReport> {
    let overrides = Overrides {
        duration: Some(args.duration),
        ..Overrides::default()
    };
    let m = Model::load_with(&args.scenario, &overrides)
        .with_context(|| format!("loading {}", args.scenario))?;
    anyhow::ensure!(
        m.r.safety.filter.is_some(),
        "{} has no [safety] filter on",
        args.scenario
    );
    let times = cohort_engine::StepTimes::new();
    let options = Options {
        trajectory: false,
        step_times: Some(times.clone()),
        ..Options::default()
    };
    // Its own folder, removed after: two measurements of one process never share one.
    static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("cohort-bench-safety-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = cohort_runtime::run_in_process_opts(&m, &dir, &options, &mut |_, _| {}, &mut |_| {});
    let _ = std::fs::remove_dir_all(&dir);
    let summary = run.with_context(|| format!("running {}", args.scenario))?;
    anyhow::ensure!(
        summary.outcome == "completed",
        "the run of {} {}",
        args.scenario,
        summary.outcome
    );
    let t = times.take();
    let report = SafetyReport {
        scenario: m.r.name.clone(),
        vehicles: m.vehicles(),
        ticks: m.ticks(),
        law: Timing::of(t.law),
        sense: Timing::of(t.sense),
        filter_idle: Timing::of(t.filter_idle),
        filter_active: Timing::of(t.filter_active),
    };
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(report)
}
