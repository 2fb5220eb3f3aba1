//! The layout of a run folder, defined once for the writer (`cohort-engine`'s
//! `RunWriter`) and every reader (`cohort-report`, the launcher): the file names, the
//! columns of `trajectory.csv` ([`Columns`], [`ModelKind`]), the header of `events.csv`,
//! and `summary.json` ([`Summary`]) with its reader and an atomic writer.
//!
//! A run folder holds:
//!
//! | file | written by | what |
//! |---|---|---|
//! | [`SCENARIO`] | the engine (and the launcher, before it spawns the roles) | the resolved scenario, overrides applied |
//! | [`TRAJECTORY`] | the engine's recorder | one row per vehicle (0 = virtual leader) per recorded tick |
//! | [`EVENTS`] | the engine's recorder | switches, faults, warnings |
//! | [`SUMMARY`] | the engine's recorder, amended by the launcher in realtime mode | the command-line contract |
//! | [`LATENCY`] | the launcher, realtime mode only | latency percentiles per process and link |
//! | [`LOGS`]`/` | the launcher | one log per role process |
//! | [`FIGURES`]`/` | `cohort report` | PNG, SVG and `index.html` |
//!
//! This crate depends on no other cohort crate, so that a reader needs neither the
//! engine nor the laws to understand a run folder.

mod columns;
mod events;
mod fs;
mod summary;

pub use columns::{Columns, HeaderError, KEY_COLUMNS, LOST, ModelKind};
pub use events::{EVENT_COLUMNS, EVENTS_HEADER, check_events_header};
pub use fs::write_atomic;
pub use summary::{
    Excursion, FAULT_KINDS, FaultEntry, FinalErrors, Granted, MAX_EXCURSIONS, ProcessFailure,
    RealtimeSummary, RunFolderError, Stall, Summary, VehicleFinal, read_summary, read_summary_json,
    write_summary,
};

/// The resolved scenario the run was made from.
pub const SCENARIO: &str = "scenario.toml";
/// The recorded rows; columns in [`Columns`].
pub const TRAJECTORY: &str = "trajectory.csv";
/// The events; header [`EVENTS_HEADER`].
pub const EVENTS: &str = "events.csv";
/// The run's results: [`Summary`].
pub const SUMMARY: &str = "summary.json";
/// Latency percentiles of a realtime run.
pub const LATENCY: &str = "latency.json";
/// The folder of the role processes' logs.
pub const LOGS: &str = "logs";
/// The folder `cohort report` writes by default.
pub const FIGURES: &str = "figures";
