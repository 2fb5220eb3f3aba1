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
//! | [`TRAJECTORY_PARQUET`] | the engine's recorder, `[output] format = "parquet"` | the same rows and columns, columnar ([`parquet`](mod@parquet)) |
//! | [`EVENTS`] | the engine's recorder | switches, faults, warnings |
//! | [`SUMMARY`] | the engine's recorder, amended by the launcher in realtime mode | the command-line contract |
//! | [`LATENCY`] | the launcher, realtime mode only | latency percentiles per process and link |
//! | [`LOGS`]`/` | the launcher | one log per role process |
//! | [`TIMING`]`/` | each realtime process (an external agent too, where it may) | its loop's timing report, merged into [`LATENCY`] |
//! | [`FIGURES`]`/` | `cohort report` | PNG, SVG and `index.html` |
//! | [`LOCK`] | `cohort run` / `replay` (`sweep`: its campaign folder) | the advisory lock that makes the folder one run's ([`lock`]) |
//!
//! Which folder a command writes, and that it is that command's alone, is [`claim`]'s.
//!
//! This crate depends on no other cohort crate, so that a reader needs neither the
//! engine nor the laws to understand a run folder.

pub mod claim;
mod columns;
mod events;
mod fs;
pub mod lock;
pub mod parquet;
mod summary;
pub mod utc;

pub use claim::{ClaimError, Claimed};
pub use columns::{Columns, HeaderError, KEY_COLUMNS, LOST, ModelKind};
pub use events::{
    EVENT_COLUMNS, EVENTS_HEADER, EventRow, Timeouts, check_events_header, command_timeouts,
    command_timeouts_line, parse_event_line,
};
pub use fs::write_atomic;
pub use lock::{LOCK, LockError, RunLock};
pub use summary::{
    Closest, Excursion, FAULT_KINDS, FaultEntry, FinalErrors, Granted, MAX_EXCURSIONS,
    ProcessFailure, RealtimeSummary, RunFolderError, SafetyActivity, Stall, Summary, VehicleFinal,
    read_summary, read_summary_json, write_summary,
};

/// The resolved scenario the run was made from.
pub const SCENARIO: &str = "scenario.toml";
/// The recorded rows; columns in [`Columns`].
pub const TRAJECTORY: &str = "trajectory.csv";
/// The recorded rows as Parquet (`[output] format = "parquet"`); the same columns.
pub const TRAJECTORY_PARQUET: &str = "trajectory.parquet";

/// The format of a run's trajectory file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum TrajectoryFormat {
    /// [`TRAJECTORY`]: text, every flushed row readable even if the run crashes.
    #[default]
    Csv,
    /// [`TRAJECTORY_PARQUET`]: columnar and compressed, readable once the run ends.
    Parquet,
}

impl TrajectoryFormat {
    pub const ALL: [TrajectoryFormat; 2] = [TrajectoryFormat::Csv, TrajectoryFormat::Parquet];

    /// The name in `[output] format` and `--format`.
    pub fn name(self) -> &'static str {
        match self {
            TrajectoryFormat::Csv => "csv",
            TrajectoryFormat::Parquet => "parquet",
        }
    }

    /// The file it writes in the run folder.
    pub fn file(self) -> &'static str {
        match self {
            TrajectoryFormat::Csv => TRAJECTORY,
            TrajectoryFormat::Parquet => TRAJECTORY_PARQUET,
        }
    }

    pub fn from_name(name: &str) -> Option<TrajectoryFormat> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The trajectory file of the run folder `dir`: the CSV if there is one, else the
    /// Parquet file (`None` if neither exists).
    pub fn find(dir: &std::path::Path) -> Option<(TrajectoryFormat, std::path::PathBuf)> {
        Self::ALL
            .into_iter()
            .map(|f| (f, dir.join(f.file())))
            .find(|(_, p)| p.is_file())
    }
}

/// The events; header [`EVENTS_HEADER`].
pub const EVENTS: &str = "events.csv";
/// The run's results: [`Summary`].
pub const SUMMARY: &str = "summary.json";
/// Latency percentiles of a realtime run.
pub const LATENCY: &str = "latency.json";
/// The folder of the role processes' logs.
pub const LOGS: &str = "logs";
/// The folder of the realtime processes' timing reports, one `<role>.json` each.
pub const TIMING: &str = "latency";
/// The folder `cohort report` writes by default.
pub const FIGURES: &str = "figures";

/// The largest position error and the largest absolute heading error over `live`, the
/// `(position_error, heading_error)` of each vehicle that still takes part (0 for none):
/// what `/errors`, `cohort watch` and the live view show, computed once.
pub fn worst_errors(live: impl IntoIterator<Item = (f64, f64)>) -> (f64, f64) {
    live.into_iter().fold((0.0f64, 0.0f64), |(p, h), (ep, eh)| {
        (p.max(ep.abs()), h.max(eh.abs()))
    })
}

#[cfg(test)]
mod worst_errors_tests {
    #[test]
    fn worst_errors_are_the_largest_magnitudes() {
        assert_eq!(
            super::worst_errors([(0.5, -0.3), (0.2, 0.1), (-0.7, 0.05)]),
            (0.7, 0.3)
        );
        assert_eq!(super::worst_errors([]), (0.0, 0.0));
        // Negative control: a sign is not a magnitude.
        assert_ne!(super::worst_errors([(0.1, -0.9)]).1, -0.9);
    }
}
