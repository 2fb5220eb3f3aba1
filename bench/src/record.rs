//! `cohort bench record`: how fast the run-folder writer records a trajectory, in rows/s
//! and MB/s, for each format in one process, next to the CSV writer as it was before
//! the fast formatter (`csv-std`: `std::fmt`'s `{}` per number), and the file sizes.
//!
//! Method: every measurement is a whole in-process run of the scenario (default
//! sim2-novel-64, every tick recorded) into a fresh folder; the same run without a
//! trajectory (summary and events only: the same simulation and statistics) is the
//! baseline, and a format's writer time is its run's time minus the baseline's. Times
//! are the process's CPU time (user + system, `getrusage`) over the run, not the wall
//! clock: on a machine shared with other work the wall clock counts the waits for a
//! core too, which would make the ratios depend on the neighbours; the wall times are
//! kept in the JSON.
//! Rounds alternate the formats (baseline, csv-std, csv, ...), so a neighbour's load
//! falls on all of them, and the table shows the medians. Rows/s = rows written /
//! writer time; MB/s = file bytes / writer time (10^6 bytes).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use cohort_engine::{CsvFormatter, Model, Overrides, WriterTuning};
use cohort_runtime::Options;
use cohort_scenario::{OutputFormat, OutputPrecision};

use crate::sweep::median;

/// Version of the JSON layout.
pub const JSON_SCHEMA: &str = "cohort.bench.record/1";

/// What a run records its trajectory as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BenchFormat {
    /// trajectory.csv through `std::fmt` (the writer before the fast formatter).
    CsvStd,
    /// trajectory.csv, ryu's digits laid out as `{}` (the fast writer before zmij).
    CsvRyu,
    /// trajectory.csv, the fast formatter (the default writer: zmij's digits).
    Csv,
    /// trajectory.parquet (zstd), exact doubles.
    Parquet,
    /// trajectory.parquet with `[output] precision = "float32"` (lossy).
    ParquetF32,
}

impl BenchFormat {
    fn name(self) -> &'static str {
        match self {
            BenchFormat::CsvStd => "csv-std",
            BenchFormat::CsvRyu => "csv-ryu",
            BenchFormat::Csv => "csv",
            BenchFormat::Parquet => "parquet",
            BenchFormat::ParquetF32 => "parquet-f32",
        }
    }

    fn file(self) -> &'static str {
        match self {
            BenchFormat::CsvStd | BenchFormat::CsvRyu | BenchFormat::Csv => {
                cohort_runfolder::TRAJECTORY
            }
            BenchFormat::Parquet | BenchFormat::ParquetF32 => cohort_runfolder::TRAJECTORY_PARQUET,
        }
    }

    fn output(self) -> OutputFormat {
        match self {
            BenchFormat::CsvStd | BenchFormat::CsvRyu | BenchFormat::Csv => OutputFormat::Csv,
            BenchFormat::Parquet | BenchFormat::ParquetF32 => OutputFormat::Parquet,
        }
    }

    fn options(self) -> Options {
        Options {
            writer: WriterTuning {
                formatter: match self {
                    BenchFormat::CsvStd => CsvFormatter::Std,
                    BenchFormat::CsvRyu => CsvFormatter::Ryu,
                    BenchFormat::Csv | BenchFormat::Parquet | BenchFormat::ParquetF32 => {
                        CsvFormatter::Fast
                    }
                },
                // The writers of before wrote on the simulation's thread.
                pipelined: !matches!(self, BenchFormat::CsvStd | BenchFormat::CsvRyu),
                gather: true,
            },
            ..Options::default()
        }
    }
}

/// `cohort bench record`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Rows/s and MB/s of the trajectory writer per format, next to the CSV writer \
             before the fast formatter, and the file sizes",
    long_about = "Runs the scenario in process with every tick recorded, once per format and \
        once without a trajectory (the baseline) per --repeat round, each into a fresh folder. \
        A format's writer time is its run's CPU time (all threads) minus the baseline's, its \
        added wall time its run's wall time minus the baseline's; the table shows rows/s, \
        MB/s, the file size and the ratios to csv-std (the CSV writer as it was: std::fmt per \
        number, on the simulation's thread) and to csv (the size). csv-ryu is the writer \
        before zmij and the writer thread; csv (the default) formats with zmij on a thread \
        of its own, as parquet does; parquet-f32 stores the data columns as float32."
)]
pub struct RecordBenchArgs {
    /// The scenario (a built-in name or a file).
    #[arg(long, default_value = "sim2-novel-64")]
    pub scenario: String,
    /// Simulated seconds per run [default: the scenario's duration].
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Formats to compare, comma separated (csv-std is the baseline of the speed ratio).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [BenchFormat::CsvStd, BenchFormat::CsvRyu, BenchFormat::Csv, BenchFormat::Parquet, BenchFormat::ParquetF32])]
    pub formats: Vec<BenchFormat>,
    /// Rounds; the table shows the medians.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Where the run folders go (removed after) [default: the temp dir].
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Write every figure to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// One format's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordCell {
    pub format: BenchFormat,
    /// Wall time of each round's run, s.
    pub wall_s: Vec<f64>,
    /// CPU time (user + system) of each round's run, s.
    pub cpu_s: Vec<f64>,
    pub median_cpu_s: f64,
    /// Median CPU time minus the baseline's, s.
    pub writer_s: f64,
    pub rows_per_s: f64,
    pub mb_per_s: f64,
    pub file_bytes: u64,
    /// csv-std's writer time over this one's (1 if csv-std was not measured).
    pub speedup_vs_csv_std: f64,
    /// Median wall time of the run, s.
    pub median_wall_s: f64,
    /// Median wall time minus the baseline's: what recording adds to the run, s.
    pub wall_over_baseline_s: f64,
    /// csv-std's added wall time over this one's (1 if csv-std was not measured).
    pub wall_speedup_vs_csv_std: f64,
    /// csv's file size over this one's (1 if csv was not measured).
    pub smaller_than_csv: f64,
}

/// What `cohort bench record` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordReport {
    pub schema: String,
    pub scenario: String,
    pub vehicles: usize,
    pub ticks: u64,
    pub rows: u64,
    /// CPU time of each round's run without a trajectory, s.
    pub baseline_cpu_s: Vec<f64>,
    pub baseline_wall_s: Vec<f64>,
    pub median_baseline_s: f64,
    pub median_baseline_wall_s: f64,
    pub cells: Vec<RecordCell>,
}

impl RecordReport {
    pub fn table(&self) -> String {
        let mut out = format!(
            "{}: {} vehicles, {} ticks, {} rows per run (in process, every tick); baseline \
             without a trajectory {:.3} s CPU, {:.3} s wall\n",
            self.scenario,
            self.vehicles,
            self.ticks,
            self.rows,
            self.median_baseline_s,
            self.median_baseline_wall_s
        );
        out.push_str(
            "format       cpu [s]  writer cpu [s]     rows/s    MB/s  wall [s]  added wall [s]  \
             file [MB]  cpu vs csv-std  wall vs csv-std  size vs csv\n",
        );
        for c in &self.cells {
            out.push_str(&format!(
                "{:<11} {:>8.3}  {:>14.3}  {:>9.0}  {:>6.1}  {:>8.3}  {:>14.3}  {:>9.1}  \
                 {:>13.2}x  {:>14.2}x  {:>10.2}x\n",
                c.format.name(),
                c.median_cpu_s,
                c.writer_s,
                c.rows_per_s,
                c.mb_per_s,
                c.median_wall_s,
                c.wall_over_baseline_s,
                c.file_bytes as f64 / 1e6,
                c.speedup_vs_csv_std,
                c.wall_speedup_vs_csv_std,
                c.smaller_than_csv
            ));
        }
        out
    }
}

/// This process's CPU time so far (user + system), s.
fn cpu_time() -> f64 {
    // SAFETY: getrusage fills the struct it is given; RUSAGE_SELF is always valid.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(u.ru_utime) + secs(u.ru_stime)
}

/// One run's times.
struct Timed {
    cpu: f64,
    wall: f64,
    bytes: u64,
}

/// One in-process run into `dir` (emptied first): its CPU and wall time, its trajectory's
/// size.
fn timed_run(m: &Model, dir: &Path, options: &Options, file: Option<&str>) -> Result<Timed> {
    let _ = std::fs::remove_dir_all(dir);
    let (start, cpu) = (Instant::now(), cpu_time());
    let s = cohort_runtime::run_in_process_opts(m, dir, options, &mut |_, _| {}, &mut |_| {})?;
    let (wall, cpu) = (start.elapsed().as_secs_f64(), cpu_time() - cpu);
    anyhow::ensure!(s.outcome == "completed", "the run {}", s.outcome);
    let bytes = match file {
        Some(f) => std::fs::metadata(dir.join(f))
            .with_context(|| format!("reading {}", dir.join(f).display()))?
            .len(),
        None => 0,
    };
    let _ = std::fs::remove_dir_all(dir);
    Ok(Timed { cpu, wall, bytes })
}

/// `cohort bench record`.
pub fn record(args: &RecordBenchArgs) -> Result<RecordReport> {
    let overrides = Overrides {
        duration: args.duration,
        record_every: Some(1),
        ..Overrides::default()
    };
    let m = Model::load_with(&args.scenario, &overrides)?;
    let models = args
        .formats
        .iter()
        .map(|f| {
            m.with_overrides(&Overrides {
                format: Some(f.output()),
                precision: (*f == BenchFormat::ParquetF32).then_some(OutputPrecision::Float32),
                ..Overrides::default()
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let root = args
        .dir
        .clone()
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("cohort-bench-record-{}", std::process::id()));
    let baseline_opts = Options {
        trajectory: false,
        ..Options::default()
    };
    let mut baseline = Vec::new();
    let mut baseline_wall = Vec::new();
    let mut walls: Vec<Vec<f64>> = vec![Vec::new(); args.formats.len()];
    let mut cpus: Vec<Vec<f64>> = vec![Vec::new(); args.formats.len()];
    let mut bytes = vec![0u64; args.formats.len()];
    for _ in 0..args.repeat.max(1) {
        let b = timed_run(&m, &root.join("none"), &baseline_opts, None)?;
        baseline.push(b.cpu);
        baseline_wall.push(b.wall);
        for (k, f) in args.formats.iter().enumerate() {
            let dir = root.join(f.name());
            let run = timed_run(&models[k], &dir, &f.options(), Some(f.file()))?;
            walls[k].push(run.wall);
            cpus[k].push(run.cpu);
            bytes[k] = run.bytes;
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    let base = median(&baseline);
    let rows = (m.ticks() / m.r.record_every.max(1) + 1) * (m.vehicles() as u64 + 1);
    // A writer time below a millisecond is noise: the ratios would be meaningless.
    let writer: Vec<f64> = cpus.iter().map(|w| (median(w) - base).max(1e-3)).collect();
    let base_wall = median(&baseline_wall);
    let added: Vec<f64> = walls
        .iter()
        .map(|w| (median(w) - base_wall).max(1e-3))
        .collect();
    let of = |f: BenchFormat| args.formats.iter().position(|&g| g == f);
    let cells = args
        .formats
        .iter()
        .enumerate()
        .map(|(k, &format)| RecordCell {
            format,
            wall_s: walls[k].clone(),
            cpu_s: cpus[k].clone(),
            median_cpu_s: median(&cpus[k]),
            writer_s: writer[k],
            rows_per_s: rows as f64 / writer[k],
            mb_per_s: bytes[k] as f64 / 1e6 / writer[k],
            file_bytes: bytes[k],
            speedup_vs_csv_std: of(BenchFormat::CsvStd).map_or(1.0, |i| writer[i] / writer[k]),
            median_wall_s: median(&walls[k]),
            wall_over_baseline_s: added[k],
            wall_speedup_vs_csv_std: of(BenchFormat::CsvStd).map_or(1.0, |i| added[i] / added[k]),
            smaller_than_csv: of(BenchFormat::Csv)
                .map_or(1.0, |i| bytes[i] as f64 / bytes[k].max(1) as f64),
        })
        .collect();
    let report = RecordReport {
        schema: JSON_SCHEMA.into(),
        scenario: m.r.name.clone(),
        vehicles: m.vehicles(),
        ticks: m.ticks(),
        rows,
        baseline_cpu_s: baseline,
        baseline_wall_s: baseline_wall,
        median_baseline_s: base,
        median_baseline_wall_s: base_wall,
        cells,
    };
    if let Some(path) = &args.json {
        crate::write_json(path, &report)?;
    }
    Ok(report)
}
