//! The result files of a campaign, all derived from its run folders and its definition
//! alone (so a sweep, a resumed sweep and the collection of its shards write the same
//! bytes): `sweep.csv` (one row per run), `timing.csv` (wall times), `sweep.json` (the
//! rows, the per-point statistics and the campaign), then the figures and `index.html`.
//!
//! `sweep.csv` holds only what the runs compute, which the engine reproduces to the bit;
//! the wall time, which no two runs share, is in `timing.csv` and `sweep.json`. So the
//! one file a researcher compares (or checksums) is identical for the same campaign
//! whoever ran it, in how many shards, with how many jobs, after how many resumes.

use std::path::Path;

use serde::Serialize;

use crate::campaign::{Campaign, Plan, SCHEMA, SWEEP_CSV, SWEEP_JSON, TIMING_CSV};
use crate::error::{Result, SweepError};
use crate::grid::{Grid, RunSpec};
pub use crate::rows::{PointStats, Row, point_stats};
use crate::runner::finished;

/// The rows of the finished runs among `runs` (from their folders in `dir`), and the
/// runs still missing.
pub fn gather(grid: &Grid, runs: &[RunSpec], dir: &Path) -> (Vec<Row>, Vec<RunSpec>) {
    let mut rows = Vec::with_capacity(runs.len());
    let mut missing = Vec::new();
    for r in runs {
        match finished(dir, r) {
            Some(s) => rows.push(Row::new(grid, r, &s)),
            None => missing.push(r.clone()),
        }
    }
    (rows, missing)
}

/// A float as the run folder writes it: shortest round trip.
fn num(v: f64) -> String {
    format!("{v}")
}

fn opt(v: Option<f64>) -> String {
    v.map(num).unwrap_or_default()
}

/// The columns of `sweep.csv`.
pub fn csv_header(grid: &Grid) -> Vec<String> {
    let mut h = vec!["index".to_string()];
    h.extend(grid.axes.iter().map(|a| a.key.to_string()));
    h.extend(
        [
            "seed",
            "outcome",
            "bound_met",
            "convergence_time_s",
            "final_max_position_error",
            "final_max_heading_error",
            "max_position_error_after_settle",
            "fraction_connected",
            "longest_disconnected_s",
            "link_drops",
            "run",
        ]
        .map(String::from),
    );
    h
}

fn csv_bytes(grid: &Grid, rows: &[Row]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| SweepError::Campaign(format!("writing {SWEEP_CSV}: {e}"));
    w.write_record(csv_header(grid)).map_err(err)?;
    for r in rows {
        let mut rec = vec![r.index.to_string()];
        rec.extend(r.values.iter().cloned());
        rec.extend([
            r.seed.to_string(),
            r.outcome.clone(),
            r.bound_met.to_string(),
            opt(r.convergence_time_s),
            num(r.final_max_position_error),
            num(r.final_max_heading_error),
            num(r.max_position_error_after_settle),
            opt(r.fraction_connected),
            opt(r.longest_disconnected_s),
            r.link_drops.to_string(),
            r.run.clone(),
        ]);
        w.write_record(&rec).map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| SweepError::Campaign(format!("writing {SWEEP_CSV}: {e}")))
}

fn timing_bytes(rows: &[Row]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| SweepError::Campaign(format!("writing {TIMING_CSV}: {e}"));
    w.write_record(["index", "run", "wall_time_s"])
        .map_err(err)?;
    for r in rows {
        w.write_record([r.index.to_string(), r.run.clone(), num(r.wall_time_s)])
            .map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| SweepError::Campaign(format!("writing {TIMING_CSV}: {e}")))
}

/// `sweep.json`.
#[derive(Debug, Serialize)]
pub struct SweepJson<'a> {
    pub schema: &'static str,
    pub campaign: &'a Campaign,
    pub keys: Vec<String>,
    pub runs_total: usize,
    pub runs_done: usize,
    /// Folders of the runs not done yet (an interrupted sweep).
    pub missing: Vec<String>,
    /// Sum of the runs' wall times, s.
    pub run_wall_time_s: f64,
    pub points: &'a [PointStats],
    pub rows: &'a [Row],
}

/// Everything a results write produced.
#[derive(Debug, Clone)]
pub struct Results {
    pub rows: Vec<Row>,
    pub points: Vec<PointStats>,
    pub missing: Vec<RunSpec>,
    /// Figure files, then `index.html`.
    pub files: Vec<std::path::PathBuf>,
    pub notes: Vec<String>,
}

/// Gathers the rows of `plan`'s runs from `dir` and writes every result file there.
pub fn write(plan: &Plan, dir: &Path) -> Result<Results> {
    let runs = plan.runs();
    let (rows, missing) = gather(&plan.grid, &runs, dir);
    let points = point_stats(&plan.grid, &rows);
    let put = |name: &str, bytes: &[u8]| {
        let path = dir.join(name);
        cohort_runfolder::write_atomic(&path, bytes).map_err(|e| SweepError::io(&path, e))
    };
    put(SWEEP_CSV, &csv_bytes(&plan.grid, &rows)?)?;
    put(TIMING_CSV, &timing_bytes(&rows)?)?;
    let json = SweepJson {
        schema: SCHEMA,
        campaign: &plan.campaign,
        keys: plan.grid.axes.iter().map(|a| a.key.to_string()).collect(),
        runs_total: runs.len(),
        runs_done: rows.len(),
        missing: missing.iter().map(|r| r.name.clone()).collect(),
        run_wall_time_s: rows.iter().map(|r| r.wall_time_s).sum(),
        points: &points,
        rows: &rows,
    };
    let mut text = serde_json::to_string_pretty(&json)
        .map_err(|e| SweepError::Campaign(format!("writing {SWEEP_JSON}: {e}")))?;
    text.push('\n');
    put(SWEEP_JSON, text.as_bytes())?;
    let (files, notes) = crate::figures::write(plan, &rows, &points, dir)?;
    Ok(Results {
        rows,
        points,
        missing,
        files,
        notes,
    })
}
