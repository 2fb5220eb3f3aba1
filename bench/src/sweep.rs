//! `cohort bench sweep`: campaign throughput, in runs per second, of the same small grid
//! with each `--jobs` count in one process, and the parallel efficiency of the in-process
//! engine's worker threads: `rate(N) / (N * rate(1))`.
//!
//! Method: every measurement is a fresh campaign folder (nothing resumed) run through
//! `cohort_sweep::execute`, as `cohort sweep` runs it (summaries and events written, no
//! trajectory); the time is that call's wall time, from the first run's start to the
//! last run's end, so the result files written after it do not count. The job counts
//! alternate (1, 2, 1, 2, ...) for `--repeat` rounds, so a neighbour's load on the
//! machine falls on both, and the table shows the median of each.

use std::path::PathBuf;

use anyhow::{Context, Result};
use cohort_sweep::{Plan, RunOptions, SweepArgs};

/// Version of the JSON layout.
pub const JSON_SCHEMA: &str = "cohort.bench.sweep/1";

/// `cohort bench sweep`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Runs per second of a small campaign with --jobs 1 and 2 (or --jobs ...), and \
             the parallel efficiency",
    long_about = "Runs the same campaign (in-process engine, summaries only) once per job \
        count and per --repeat round, each into a fresh folder, and prints runs/s, the \
        speed-up over one job and the parallel efficiency (speed-up / jobs). Default grid: \
        faults-random-links (5 unicycles, 40 s simulated) over 8 seeds and two drop rates, \
        16 runs."
)]
pub struct SweepBenchArgs {
    /// The scenario of the campaign.
    #[arg(long, default_value = "faults-random-links")]
    pub scenario: String,
    /// Its seeds (as `cohort sweep --seeds`).
    #[arg(long, default_value = "0..8")]
    pub seeds: String,
    /// Its grid (as `cohort sweep --set`, repeatable).
    #[arg(long = "set", value_name = "KEY=V1,V2,..", default_values_t = ["faults.loss.drop=0.05,0.2".to_string()])]
    pub set: Vec<String>,
    /// Job counts to compare, comma separated (the first is the baseline).
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
    pub jobs: Vec<usize>,
    /// Rounds; the table shows the median of each job count.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Where the campaign folders go (removed after) [default: the temp dir].
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Write every figure to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// One job count's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepCell {
    pub jobs: usize,
    /// Wall time of each round, s.
    pub wall_s: Vec<f64>,
    pub median_wall_s: f64,
    pub runs_per_s: f64,
    /// Over the first job count's runs/s.
    pub speedup: f64,
    /// `speedup * baseline jobs / jobs`.
    pub efficiency: f64,
}

/// What `cohort bench sweep` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepReport {
    pub schema: String,
    pub scenario: String,
    pub seeds: String,
    pub set: Vec<String>,
    pub runs: usize,
    pub cores: usize,
    pub cells: Vec<SweepCell>,
}

impl SweepReport {
    pub fn table(&self) -> String {
        let mut out = format!(
            "campaign: {} --seeds {} {} ({} runs, in-process, {} cores)\n",
            self.scenario,
            self.seeds,
            self.set
                .iter()
                .map(|s| format!("--set {s}"))
                .collect::<Vec<_>>()
                .join(" "),
            self.runs,
            self.cores
        );
        out.push_str("jobs  median wall [s]  runs/s  speed-up  efficiency\n");
        for c in &self.cells {
            out.push_str(&format!(
                "{:>4}  {:>15.3}  {:>6.2}  {:>8.2}  {:>9.1}%\n",
                c.jobs,
                c.median_wall_s,
                c.runs_per_s,
                c.speedup,
                c.efficiency * 100.0
            ));
        }
        out
    }
}

/// The median of `v` (NaN when empty).
pub(crate) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => (s[n / 2 - 1] + s[n / 2]) / 2.0,
    }
}

/// `cohort bench sweep`.
pub fn sweep(args: &SweepBenchArgs) -> Result<SweepReport> {
    let define = SweepArgs {
        command: None,
        scenario: Some(args.scenario.clone()),
        seeds: Some(args.seeds.clone()),
        set: args.set.clone(),
        jobs: None,
        engine: cohort_sweep::Engine::InProcess,
        out: None,
        keep: cohort_sweep::Keep::Summaries,
        shard: None,
        resume: None,
        emit: None,
        shards: 1,
        quiet: true,
    };
    let plan = Plan::new(cohort_sweep::cli::define(&define)?)?;
    let runs = plan.runs().len();
    let root = args
        .dir
        .clone()
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("cohort-bench-sweep-{}", std::process::id()));
    let mut walls: Vec<Vec<f64>> = vec![Vec::new(); args.jobs.len()];
    for round in 0..args.repeat.max(1) {
        for (k, &jobs) in args.jobs.iter().enumerate() {
            let dir = root.join(format!("r{round}-j{jobs}"));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            plan.campaign.save(&dir)?;
            let done = cohort_sweep::execute(
                &plan,
                &dir,
                &RunOptions {
                    jobs: jobs.max(1),
                    quiet: true,
                    processes: None,
                },
            )?;
            anyhow::ensure!(done.ran == runs, "{} of {runs} runs ran", done.ran);
            walls[k].push(done.wall_s);
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    let base_rate = runs as f64 / median(&walls[0]);
    let base_jobs = args.jobs.first().copied().unwrap_or(1).max(1) as f64;
    let cells = args
        .jobs
        .iter()
        .zip(&walls)
        .map(|(&jobs, w)| {
            let m = median(w);
            let rate = runs as f64 / m;
            let speedup = rate / base_rate;
            SweepCell {
                jobs,
                wall_s: w.clone(),
                median_wall_s: m,
                runs_per_s: rate,
                speedup,
                efficiency: speedup * base_jobs / jobs.max(1) as f64,
            }
        })
        .collect();
    let report = SweepReport {
        schema: JSON_SCHEMA.into(),
        scenario: args.scenario.clone(),
        seeds: args.seeds.clone(),
        set: args.set.clone(),
        runs,
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        cells,
    };
    if let Some(path) = &args.json {
        crate::write_json(path, &report)?;
    }
    Ok(report)
}
