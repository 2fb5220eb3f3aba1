//! `summary.json`: [`Summary`] and its parts (field names and serde attributes are the
//! command-line contract: scripts and tests read these keys), the fault kinds copied
//! into it from `events.csv`, and its reader and writer.

use std::io;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::write_atomic;

/// The `events.csv` kinds that are faults, copied into `summary.json`'s `faults`.
pub const FAULT_KINDS: &[&str] = &[
    "command",
    "link-down",
    "link-up",
    "vehicle-disabled",
    "vehicle-lost",
];

/// One entry of `summary.json`'s `faults`: a fault event as in `events.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultEntry {
    pub tick: u64,
    pub t: f64,
    /// One of [`FAULT_KINDS`].
    pub kind: String,
    /// `key=value` pairs, e.g. `link=1<-0 cause=event`.
    pub detail: String,
}

/// JSON has no NaN: serde_json writes a NaN error (a run stopped before its first
/// tick was measured) as `null`; reading it back gives NaN again.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct VehicleFinal {
    pub vehicle: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub position_error: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub heading_error: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct FinalErrors {
    pub t: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_position_error: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_heading_error: f64,
    pub per_vehicle: Vec<VehicleFinal>,
}

/// `summary.json`. Field names are part of the command-line contract. Reading one back
/// tolerates missing fields (older run folders), which take their defaults.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default)]
pub struct Summary {
    pub scenario: String,
    pub description: String,
    pub thesis: Option<String>,
    pub origin: String,
    pub law: String,
    pub model: String,
    pub engine: String,
    pub mode: String,
    pub vehicles: usize,
    pub seed: u64,
    pub dt: f64,
    pub duration_s: f64,
    pub ticks: u64,
    pub ticks_run: u64,
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_time_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub ticks_per_second: f64,
    #[serde(rename = "final")]
    pub final_errors: FinalErrors,
    pub convergence_time_s: Option<f64>,
    pub tolerance: f64,
    pub heading_tolerance: Option<f64>,
    pub settle_time: Option<f64>,
    /// Largest errors from `settle_time` on (the whole run if there is none).
    #[serde(deserialize_with = "nan_if_null")]
    pub max_position_error_after_settle: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_heading_error_after_settle: f64,
    /// Smallest max-over-vehicles position error from `settle_time` on: a negative
    /// control (`expect = "no-convergence"`) must keep it above the tolerance.
    #[serde(deserialize_with = "nan_if_null")]
    pub min_position_error_after_settle: f64,
    /// `converge`, or `no-convergence` for a negative control.
    pub expect: String,
    /// Whether the scenario's `[check]` bound holds.
    pub bound_met: bool,
    pub dropped_samples: u64,
    /// Samples the links' loss model (`faults.loss`) dropped at the receivers.
    pub link_drops: u64,
    /// Wheel-torque commands the plant's torque limit clipped (dynamic unicycle).
    pub torque_saturations: u64,
    /// `(v, w)` commands the plant's speed limit (`agents.v_max`, `agents.w_max`)
    /// clipped (unicycle, car).
    #[serde(default)]
    pub speed_clips: u64,
    /// Every fault event of the run (runtime commands, link outages, disabled and lost
    /// vehicles), in order.
    pub faults: Vec<FaultEntry>,
    /// Vehicles disabled or lost during the run, ascending; left out of the errors.
    pub lost_vehicles: Vec<usize>,
    /// Fraction of the recorded ticks at which the graph in force had a spanning tree
    /// rooted at the leader over the alive vehicles; `null` if the topology was not
    /// recorded.
    pub fraction_connected: Option<f64>,
    /// Longest stretch (s) without such a spanning tree; `null` as above.
    pub longest_disconnected_s: Option<f64>,
    pub diverged: bool,
    pub outcome: String,
    pub warnings: Vec<String>,
    /// `command-timeout` events: commands the plant took as lost for being older than
    /// `[realtime] command_timeout` (realtime runs; never in lockstep).
    pub command_timeouts: u64,
    /// Stretches after the settle time during which the error was above the tolerance,
    /// in time order (at most [`MAX_EXCURSIONS`]; the count is `excursion_count`).
    pub excursions: Vec<Excursion>,
    pub excursion_count: u64,
    /// The process whose death ended the run (or that the run survived, see
    /// `lost_vehicles`), as the launcher saw it.
    pub process_failure: Option<ProcessFailure>,
    /// Realtime runs: the bound's source, the host's stalls, and what the OS granted.
    pub realtime: Option<RealtimeSummary>,
    /// The roles taken by processes cohort did not start (`cohort run --external`), e.g.
    /// `agent-2`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<String>,
    /// The closest any two vehicles came (axle to axle, every tick); `null` with fewer
    /// than two vehicles.
    pub closest: Option<Closest>,
    /// `[safety] distance` (m; 0.2 without the section): the body size close approaches
    /// are counted against.
    pub body_size: f64,
    /// Ticks at which some pair was closer than `body_size`.
    pub ticks_closer_than_body: u64,
    /// With `[safety]` on: how often the collision-avoidance filter bit.
    pub safety: Option<SafetyActivity>,
}

/// The closest approach of a run: which pair, how close, when.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Closest {
    /// m, axle to axle (`|x_i - x_j|` for the scalar models).
    #[serde(deserialize_with = "nan_if_null")]
    pub distance: f64,
    /// The two vehicles, ascending.
    pub pair: [usize; 2],
    pub tick: u64,
    pub t: f64,
}

/// The safety filter's activity over a run (`safety-on` / `safety-off` in `events.csv`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(default)]
pub struct SafetyActivity {
    /// Agent-ticks at which the filter changed the command (summed over the agents).
    pub active_ticks: u64,
    /// Stretches of consecutive active ticks, over every agent.
    pub intervals: u64,
    /// Agent-ticks at which no projection passed and the vehicle was stopped instead.
    pub stopped_ticks: u64,
    /// First and last tick's time (s) any agent's filter was active; `null` if never.
    pub first_t: Option<f64>,
    pub last_t: Option<f64>,
}

/// How many excursions `summary.json` lists at most.
pub const MAX_EXCURSIONS: usize = 100;

/// A stretch after the settle time with the position error (or the heading error) above
/// its tolerance.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Excursion {
    /// First and last tick's time, s (simulated).
    pub from: f64,
    pub to: f64,
    /// The largest position error in it, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub peak: f64,
    /// The largest heading error in it, rad.
    #[serde(default, deserialize_with = "nan_if_null")]
    pub heading_peak: f64,
    /// Realtime: the host stall (measured by the launcher's bare timer loop) that began
    /// before it, when the excursion lies wholly within the recovery windows of host
    /// stalls; such an excursion is the host's, not the control's, and does not count
    /// against the bound.
    #[serde(default)]
    pub after_host_stall: Option<Stall>,
}

/// A stall of a periodic loop: when it began (s since the run's time origin) and how long
/// the loop did not wake.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Stall {
    pub t: f64,
    pub length_ms: f64,
}

/// A process of the run that ended without being asked to.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default)]
pub struct ProcessFailure {
    /// `plant`, `agent-3`, ...
    pub role: String,
    pub pid: u32,
    /// The tag of the host it ran on (`None`: this one, or untagged).
    pub host: Option<String>,
    /// How it ended: `exited with status 1`, `was killed by signal 9 (SIGKILL)`, `died
    /// (its iceoryx2 node is dead)`.
    pub status: String,
    /// The last tick of the plant's clock the launcher had seen.
    pub tick: u64,
    /// Whether the run went on without it (`on_vehicle_loss = "continue"`).
    pub survived: bool,
}

/// What a realtime run adds to its summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default)]
pub struct RealtimeSummary {
    /// Where `tolerance` and `heading_tolerance` came from: `scenario` (a stated
    /// `[realtime] tolerance`) or `emulated` (three times the band the agents' control
    /// rate reaches without delay or jitter, at least `[check]`'s tolerance).
    pub tolerance_source: String,
    /// The band of the emulation, when it was run: position (m) and heading (rad).
    pub emulated_band: Option<(f64, f64)>,
    /// The `[check]` tolerance of the scenario (the lockstep bound).
    pub lockstep_tolerance: f64,
    /// Stalls of the launcher's bare timer loop (the host's, not cohort's), in time order.
    pub host_stalls: Vec<Stall>,
    /// Excursions the run had after host stalls, not counted against the bound.
    pub excused_excursions: u64,
    /// Per process: what the OS granted it (scheduling class, priority, CPUs, locked
    /// memory) and its deadline misses.
    pub granted: std::collections::BTreeMap<String, Granted>,
    /// Processes whose timing report is missing (they died before writing it).
    pub missing_reports: Vec<String>,
    /// The file with the timing figures.
    pub latency: String,
}

/// What the OS granted one realtime process.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default)]
pub struct Granted {
    pub sched_fifo: bool,
    pub priority: Option<i32>,
    pub sched_error: Option<String>,
    pub cpus: Option<Vec<usize>>,
    pub cpus_granted: bool,
    pub memory_locked: bool,
    pub deadline_misses: u64,
}

/// A run-folder file that could not be read; every variant names the file, the cause
/// is the [`std::error::Error::source`].
#[derive(Debug, Error)]
pub enum RunFolderError {
    #[error("cannot read {}", .path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("cannot parse {}", .path.display())]
    Parse {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{} is not a JSON object", .path.display())]
    NotObject { path: PathBuf },
}

fn read_text(path: &Path) -> Result<String, RunFolderError> {
    std::fs::read_to_string(path).map_err(|source| RunFolderError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a `summary.json` into a [`Summary`]; missing fields take their defaults, a
/// `null` final error is NaN.
pub fn read_summary(path: &Path) -> Result<Summary, RunFolderError> {
    serde_json::from_str(&read_text(path)?).map_err(|source| RunFolderError::Parse {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a `summary.json` as the JSON object it is, every field kept: for readers that
/// show what a file holds (the report's table) rather than what this version writes,
/// e.g. the `realtime` block the launcher adds, or fields of another version.
pub fn read_summary_json(
    path: &Path,
) -> Result<serde_json::Map<String, serde_json::Value>, RunFolderError> {
    let value: serde_json::Value =
        serde_json::from_str(&read_text(path)?).map_err(|source| RunFolderError::Parse {
            path: path.to_path_buf(),
            source,
        })?;
    match value {
        serde_json::Value::Object(map) => Ok(map),
        _ => Err(RunFolderError::NotObject {
            path: path.to_path_buf(),
        }),
    }
}

/// Writes `summary` to `path` as pretty JSON with a final line end, atomically
/// ([`write_atomic`]): a launcher waiting for the file never reads half of it.
pub fn write_summary(path: &Path, summary: &Summary) -> io::Result<()> {
    let json = serde_json::to_string_pretty(summary).map_err(io::Error::other)?;
    write_atomic(path, (json + "\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Summary {
        Summary {
            scenario: "sim2-novel".into(),
            law: "novel".into(),
            vehicles: 2,
            dt: 0.001,
            final_errors: FinalErrors {
                t: 0.0,
                max_position_error: f64::NAN,
                max_heading_error: 0.25,
                per_vehicle: vec![
                    VehicleFinal {
                        vehicle: 1,
                        position_error: f64::NAN,
                        heading_error: -0.5,
                    },
                    VehicleFinal {
                        vehicle: 2,
                        position_error: 0.125,
                        heading_error: 0.0,
                    },
                ],
            },
            convergence_time_s: Some(3.5),
            faults: vec![FaultEntry {
                tick: 7,
                t: 0.007,
                kind: "link-down".into(),
                detail: "link=1<-0 cause=event".into(),
            }],
            lost_vehicles: vec![2],
            ..Summary::default()
        }
    }

    /// NaN != NaN, so compare the NaN fields apart and the rest with them zeroed.
    fn without_nans(mut s: Summary) -> Summary {
        s.final_errors.max_position_error = 0.0;
        s.final_errors.per_vehicle[0].position_error = 0.0;
        s
    }

    #[test]
    fn summary_round_trips_with_a_nan_error_written_as_null() {
        let s = sample();
        let json = serde_json::to_string_pretty(&s).unwrap();
        let value: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(value["final"]["max_position_error"].is_null(), "{json}");
        assert!(value["final"]["per_vehicle"][0]["position_error"].is_null());
        // The contract's key names.
        assert_eq!(value["final"]["max_heading_error"], 0.25);
        assert_eq!(value["convergence_time_s"], 3.5);
        assert_eq!(value["faults"][0]["kind"], "link-down");

        let back: Summary = serde_json::from_str(&json).unwrap();
        assert!(back.final_errors.max_position_error.is_nan());
        assert!(back.final_errors.per_vehicle[0].position_error.is_nan());
        assert_eq!(without_nans(back), without_nans(s));
    }

    #[test]
    fn read_summary_reads_what_write_summary_wrote_and_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(crate::SUMMARY);
        write_summary(&path, &sample()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with("}\n"), "{text}");
        let back = read_summary(&path).unwrap();
        assert_eq!(without_nans(back), without_nans(sample()));
        let map = read_summary_json(&path).unwrap();
        assert_eq!(map["scenario"], "sim2-novel");

        // Missing fields take their defaults (older run folders).
        std::fs::write(&path, r#"{"scenario": "old", "unknown": 1}"#).unwrap();
        let old = read_summary(&path).unwrap();
        assert_eq!(old.scenario, "old");
        assert_eq!(old.tolerance, 0.0);

        std::fs::write(&path, "{ not json").unwrap();
        let err = read_summary(&path).unwrap_err();
        assert!(matches!(err, RunFolderError::Parse { .. }), "{err:?}");
        assert!(err.to_string().contains("summary.json"), "{err}");
        std::fs::write(&path, "[1]").unwrap();
        let err = read_summary_json(&path).unwrap_err();
        assert!(err.to_string().contains("not a JSON object"), "{err}");
        let missing = dir.path().join("nope").join(crate::SUMMARY);
        let err = read_summary(&missing).unwrap_err();
        assert!(err.to_string().contains("nope"), "{err}");
    }
}
