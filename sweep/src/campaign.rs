//! A campaign's definition (`campaign.json`, written before the first run, so that
//! `--resume` and `collect` need nothing but the folder) and its plan: the typed grid
//! and one validated [`Model`] per grid point. A plan is complete before any run
//! starts: a bad `--set` fails here, naming the key.

use std::path::Path;

use cohort_engine::{Model, Overrides};
use serde::{Deserialize, Serialize};

use crate::apply::Base;
use crate::error::{Result, SweepError};
use crate::grid::{Grid, RunSpec, SetArg, Shard};

/// File names of a campaign folder.
pub const CAMPAIGN: &str = "campaign.json";
pub const RUNS: &str = "runs";
pub const SWEEP_CSV: &str = "sweep.csv";
pub const SWEEP_JSON: &str = "sweep.json";
pub const TIMING_CSV: &str = "timing.csv";
pub const FIGURES: &str = "figures";
pub const INDEX: &str = "index.html";
/// Version of `campaign.json` and `sweep.json`.
pub const SCHEMA: &str = "cohort.sweep/1";

/// Which engine runs each point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Engine {
    /// Every role in one loop in a worker thread (the reference; the fast one).
    InProcess,
    /// One OS process per role over iceoryx2 (`cohort run --engine processes`).
    Processes,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::InProcess => "in-process",
            Engine::Processes => "processes",
        }
    }
}

/// What each run folder keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Keep {
    /// `summary.json`, `events.csv` and `scenario.toml` (the run is not recorded).
    Summaries,
    /// The whole run folder: `trajectory.csv` too (and `logs/` with --engine processes).
    Runs,
}

/// One `--set` as given.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetSpec {
    pub key: String,
    pub values: Vec<String>,
}

/// `campaign.json`: everything a campaign is, so that its folder alone resumes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Campaign {
    pub schema: String,
    /// The SCENARIO argument as given (a built-in name or a path).
    pub scenario: String,
    /// `builtin:<name>` or the path.
    pub origin: String,
    /// The scenario's text when the campaign started (a later edit of the file does not
    /// change a campaign under way).
    pub source: String,
    pub seeds: Vec<u64>,
    /// `--seeds` as given (`None`: the scenario's own seed).
    pub seeds_text: Option<String>,
    pub set: Vec<SetSpec>,
    pub engine: Engine,
    pub keep: Keep,
    /// `--shard I/N`: this folder holds one slice of the campaign.
    pub shard: Option<Shard>,
}

impl Campaign {
    /// The same campaign without its shard (what shards of one campaign share).
    pub fn whole(&self) -> Campaign {
        Campaign {
            shard: None,
            ..self.clone()
        }
    }

    /// Reads `DIR/campaign.json`.
    pub fn load(dir: &Path) -> Result<Campaign> {
        let path = dir.join(CAMPAIGN);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                SweepError::Campaign(format!(
                    "{} is not a campaign folder (it has no {CAMPAIGN})",
                    dir.display()
                ))
            } else {
                SweepError::io(&path, e)
            }
        })?;
        let c: Campaign = serde_json::from_str(&text)
            .map_err(|e| SweepError::Campaign(format!("{}: {e}", path.display())))?;
        if c.schema != SCHEMA {
            return Err(SweepError::Campaign(format!(
                "{}: schema {} (this cohort reads {SCHEMA})",
                path.display(),
                c.schema
            )));
        }
        Ok(c)
    }

    /// Writes `DIR/campaign.json` (atomically).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(CAMPAIGN);
        let mut text = serde_json::to_string_pretty(self)
            .map_err(|e| SweepError::Campaign(format!("{}: {e}", path.display())))?;
        text.push('\n');
        cohort_runfolder::write_atomic(&path, text.as_bytes()).map_err(|e| SweepError::io(&path, e))
    }
}

/// A campaign ready to run: the base scenario, the typed grid, and a validated model per
/// grid point.
#[derive(Debug, Clone)]
pub struct Plan {
    pub campaign: Campaign,
    pub base: Base,
    pub grid: Grid,
    /// One per grid point, in point order.
    points: Vec<Model>,
}

impl Plan {
    /// Types and checks every value and every grid point. Nothing has run yet: an error
    /// here is the user's (exit status 2).
    pub fn new(campaign: Campaign) -> Result<Plan> {
        let base = Base::new(&campaign.source, &campaign.origin)?;
        let mut axes = Vec::with_capacity(campaign.set.len());
        for s in &campaign.set {
            let arg = SetArg {
                key: s.key.parse()?,
                values: s.values.clone(),
            };
            if axes
                .iter()
                .any(|a: &crate::grid::Axis| a.key.segments == arg.key.segments)
            {
                return Err(SweepError::Usage(format!(
                    "--set {}: the key is given twice",
                    s.key
                )));
            }
            axes.push(base.axis(&arg)?);
        }
        let grid = Grid {
            axes,
            seeds: campaign.seeds.clone(),
        };
        if grid.is_empty() {
            return Err(SweepError::Usage("the grid has no run".into()));
        }
        // Each value alone was checked above; a combination may still be invalid (two
        // counts that must agree): check every point, and name the point.
        let mut points = Vec::with_capacity(grid.points());
        for p in 0..grid.points() {
            let choice = grid.choice(p);
            let assignments: Vec<_> = grid
                .axes
                .iter()
                .zip(&choice)
                .map(|(a, &c)| (&a.key, &a.values[c]))
                .collect();
            points.push(base.model(&assignments)?);
        }
        Ok(Plan {
            campaign,
            base,
            grid,
            points,
        })
    }

    /// The runs of this folder (its shard's, or all), in index order.
    pub fn runs(&self) -> Vec<RunSpec> {
        self.grid.shard_runs(self.campaign.shard)
    }

    /// The model of one run: its grid point with its seed.
    pub fn model(&self, run: &RunSpec) -> Result<Model> {
        self.points[run.point]
            .with_overrides(&Overrides {
                seed: Some(run.seed),
                ..Overrides::default()
            })
            .map_err(|e| SweepError::Scenario(e.to_string()))
    }

    /// The grid point's model (seed as the scenario says).
    pub fn point_model(&self, point: usize) -> &Model {
        &self.points[point]
    }
}
