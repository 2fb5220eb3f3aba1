//! `cohort sweep`: campaigns of runs of one scenario over seeds and a grid of its keys,
//! on one machine (worker threads over in-process runs, or runs as processes) or on a
//! cluster (deterministic shards, merged by `collect`; Slurm and GNU parallel lines).
//!
//! ```text
//! cli::define(flags)      -> Campaign        campaign.json: scenario text, seeds, --set, engine
//! Plan::new(campaign)     -> Plan            the typed grid, one validated Model per point
//! runner::execute(plan)   -> runs/<name>/    the runs still missing, atomically each
//! results::write(plan)    -> sweep.csv, sweep.json, timing.csv, figures/, index.html
//! collect::collect(dirs)  -> one folder      the shards merged, as the unsharded sweep
//! ```
//!
//! Every result file is a function of the campaign and its run folders alone, so a
//! resumed or a collected campaign writes the same bytes as one run straight through.
//! The process engine is handed in by the caller ([`runner::ProcessEngine`]): this crate
//! does not depend on iceoryx2.

pub mod apply;
pub mod campaign;
pub mod cli;
pub mod collect;
pub mod emit;
mod error;
pub mod figures;
pub mod grid;
pub mod results;
mod rows;
pub mod runner;
pub mod stats;

pub use campaign::{Campaign, Engine, Keep, Plan};
pub use cli::{Engines, SweepArgs, command};
pub use error::{Result, SweepError};
pub use grid::{Grid, KeyPath, RunSpec, Seeds, SetArg, Shard};
pub use runner::{ProcessEngine, RunOptions, execute};
