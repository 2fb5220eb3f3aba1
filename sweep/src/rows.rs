//! The rows of a campaign's results: one [`Row`] per finished run and one [`PointStats`]
//! per grid point over its seeds. Both the result files and the figures are made from
//! these.

use cohort_engine::Summary;
use serde::Serialize;

use crate::grid::{Grid, RunSpec};
use crate::stats::{Spread, Z95, wilson};

/// One run's row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub index: usize,
    /// The value of every `--set` key, as a cell (in the order of the flags).
    pub values: Vec<String>,
    pub seed: u64,
    /// `completed`, `diverged`, `failed`, `aborted`.
    pub outcome: String,
    /// The summary's outcome with its reason.
    pub outcome_detail: String,
    pub bound_met: bool,
    pub convergence_time_s: Option<f64>,
    pub final_max_position_error: f64,
    pub final_max_heading_error: f64,
    pub max_position_error_after_settle: f64,
    pub fraction_connected: Option<f64>,
    pub longest_disconnected_s: Option<f64>,
    pub link_drops: u64,
    pub wall_time_s: f64,
    /// The run's folder under `runs/`.
    pub run: String,
    #[serde(skip)]
    pub point: usize,
}

impl Row {
    pub fn new(grid: &Grid, run: &RunSpec, s: &Summary) -> Row {
        let kind = s.outcome.split(':').next().unwrap_or("").trim().to_string();
        Row {
            index: run.index,
            values: grid
                .axes
                .iter()
                .zip(&run.choice)
                .map(|(a, &c)| a.text(c))
                .collect(),
            seed: run.seed,
            outcome: kind,
            outcome_detail: s.outcome.clone(),
            bound_met: s.bound_met,
            convergence_time_s: s.convergence_time_s,
            final_max_position_error: s.final_errors.max_position_error,
            final_max_heading_error: s.final_errors.max_heading_error,
            max_position_error_after_settle: s.max_position_error_after_settle,
            fraction_connected: s.fraction_connected,
            longest_disconnected_s: s.longest_disconnected_s,
            link_drops: s.link_drops,
            wall_time_s: s.wall_time_s,
            run: run.name.clone(),
            point: run.point,
        }
    }
}

/// What every run of one grid point gave, over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointStats {
    pub point: usize,
    pub values: Vec<String>,
    pub runs: usize,
    pub completed: usize,
    pub diverged: usize,
    /// Failed or aborted.
    pub failed: usize,
    pub bound_met: usize,
    /// `bound_met / runs`.
    pub fraction_met: f64,
    /// 95 % Wilson interval of that fraction.
    pub wilson95: (f64, f64),
    /// Over the runs that converged.
    pub convergence_time_s: Option<Spread>,
    /// Runs that never converged (or did not complete).
    pub never_converged: usize,
    pub final_max_position_error: Option<Spread>,
    pub fraction_connected: Option<Spread>,
}

/// The statistics of every grid point that has rows, in point order.
pub fn point_stats(grid: &Grid, rows: &[Row]) -> Vec<PointStats> {
    let mut out = Vec::new();
    for p in 0..grid.points() {
        let of: Vec<&Row> = rows.iter().filter(|r| r.point == p).collect();
        if of.is_empty() {
            continue;
        }
        let choice = grid.choice(p);
        let met = of.iter().filter(|r| r.bound_met).count();
        let conv: Vec<f64> = of.iter().filter_map(|r| r.convergence_time_s).collect();
        let errors: Vec<f64> = of.iter().map(|r| r.final_max_position_error).collect();
        let connected: Vec<f64> = of.iter().filter_map(|r| r.fraction_connected).collect();
        out.push(PointStats {
            point: p,
            values: grid
                .axes
                .iter()
                .zip(&choice)
                .map(|(a, &c)| a.text(c))
                .collect(),
            runs: of.len(),
            completed: of.iter().filter(|r| r.outcome == "completed").count(),
            diverged: of.iter().filter(|r| r.outcome == "diverged").count(),
            failed: of
                .iter()
                .filter(|r| r.outcome != "completed" && r.outcome != "diverged")
                .count(),
            bound_met: met,
            fraction_met: met as f64 / of.len() as f64,
            wilson95: wilson(met, of.len(), Z95),
            convergence_time_s: Spread::of(&conv),
            never_converged: of.len() - conv.len(),
            final_max_position_error: Spread::of(&errors),
            fraction_connected: Spread::of(&connected),
        });
    }
    out
}
