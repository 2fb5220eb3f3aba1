//! `cohort replay RUN_DIR`: a lockstep run of the processes engine, changed while it ran
//! (`cohort link`, `cohort vehicle`, a vehicle's process killed), run again in this
//! process from its folder alone: the resolved `scenario.toml` and the runtime changes
//! `events.csv` logged with the tick each took effect (a [`Script`]). The new folder is
//! the original byte for byte, except `summary.json`'s `engine` (`replay`),
//! `wall_time_s` and `ticks_per_second`. What only the original launcher saw
//! (`process_failure`, `external`) is copied from the original summary.
//!
//! Refused: realtime runs (what happened when depended on the wall clock, and is not
//! reproducible), runs of the in-process engine's slow-control emulation (its rate is
//! not in the folder), runs that ended early (an interruption or a death that aborted
//! the run is not a logged change), and folders without the files replay reads.
//!
//! A tampered `events.csv` is refused before anything runs, naming the line: it is read
//! line by line in bounded memory (at most [`MAX_EVENT_LINE_BYTES`] a line, at most
//! [`max_event_lines`] lines), binary data and text that is not UTF-8 are named as such,
//! every row's tick is one of the run's, and every runtime change fits the scenario
//! (a vehicle and link it has; [`ScriptCheck`]). Messages cut what they echo of the file.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use cohort_runfolder::{EVENTS, EVENTS_HEADER, RunFolderError, SCENARIO, SUMMARY};

use cohort_engine::{EngineError, Model, Script, ScriptCheck, ScriptError, Summary, quoted};

use crate::{Options, RunError, run_in_process_script};

/// Why a run folder cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{}: no {file}: replay reads the resolved scenario.toml, events.csv and summary.json of a run folder", .dir.display())]
    Missing { dir: PathBuf, file: &'static str },
    #[error(
        "{}: a realtime run cannot be replayed: when each command and death took effect depended on the wall clock, and the runs' own timing (samples taken at their age) is not reproducible; only lockstep runs replay exactly",
        .dir.display()
    )]
    Realtime { dir: PathBuf },
    #[error("{}: cannot be replayed: {why}", .dir.display())]
    NotReplayable { dir: PathBuf, why: String },
    #[error(transparent)]
    Summary(#[from] RunFolderError),
    #[error("{}:{line}: {why}", .path.display())]
    Events {
        path: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{}:{line}: {source}", .path.display())]
    Script {
        path: PathBuf,
        line: usize,
        #[source]
        source: ScriptError,
    },
    #[error("--out {} is the run folder being replayed: give another folder", .0.display())]
    SameFolder(PathBuf),
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    Run(#[from] RunError),
}

impl ReplayError {
    /// Whether the run folder (or the command line) is at fault, rather than writing the
    /// new folder: `cohort replay` exits with status 2 for these, 1 for the others.
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            ReplayError::Engine(
                EngineError::Io { .. } | EngineError::Write(_) | EngineError::Diverged(_)
            ) | ReplayError::Run(
                RunError::Engine(
                    EngineError::Io { .. } | EngineError::Write(_) | EngineError::Diverged(_)
                ) | RunError::Task(_)
            )
        )
    }
}

/// What `summary.json` says of a replay's engine.
pub const REPLAY_ENGINE: &str = "replay";

/// The longest line of `events.csv` replay reads, in bytes, without its line end. cohort
/// writes a few hundred at most (an event's detail is a few `key=value` words, a
/// warning a sentence or two).
pub const MAX_EVENT_LINE_BYTES: usize = 64 * 1024;

/// Per-tick events beyond the links, vehicles and safety filters: a graph switch, the
/// connectivity verdict, a divergence, commands that change nothing, warnings at tick 0.
const OTHER_EVENTS_PER_TICK: u64 = 8;

/// The most data lines of `events.csv` a run of `ticks` ticks and `m` vehicles can log:
/// at every one of its `ticks + 1` ticks, each of its `m * m` links going down or up,
/// each vehicle disabled or lost and each safety filter switching (`2 * m`), and
/// [`OTHER_EVENTS_PER_TICK`] more. Far more than any run logs (a change is rare), but
/// what a folder must not pass: replay keeps every runtime change in memory.
pub fn max_event_lines(ticks: u64, m: usize) -> u64 {
    let m = m as u64;
    ticks
        .saturating_add(1)
        .saturating_mul(m * m + 2 * m + OTHER_EVENTS_PER_TICK)
}

/// One line of `events.csv` as text, without its line end; `None` at the end of the
/// file. Reads at most [`MAX_EVENT_LINE_BYTES`] (and the line end) into `buf`.
fn next_line<'b>(
    reader: &mut impl BufRead,
    buf: &'b mut Vec<u8>,
) -> Result<Option<&'b str>, String> {
    buf.clear();
    // The longest line and its "\r\n".
    let cap = MAX_EVENT_LINE_BYTES as u64 + 2;
    let n = reader
        .by_ref()
        .take(cap)
        .read_until(b'\n', buf)
        .map_err(|e| format!("cannot read: {e}"))?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
    }
    if buf.len() > MAX_EVENT_LINE_BYTES {
        return Err(format!(
            "the line is longer than {MAX_EVENT_LINE_BYTES} bytes (the limit; cohort writes \
             lines of a few hundred)"
        ));
    }
    let text = std::str::from_utf8(buf).map_err(|e| {
        let valid = &buf[..e.valid_up_to()];
        let column = String::from_utf8_lossy(valid).chars().count() + 1;
        format!(
            "not UTF-8 text (binary data?): byte 0x{:02x} at column {column} is not UTF-8",
            buf[e.valid_up_to()]
        )
    })?;
    if let Some((i, c)) = text
        .char_indices()
        .find(|&(_, c)| c.is_control() && c != '\t')
    {
        return Err(format!(
            "binary data, not text: the control character U+{:04X} at column {}",
            u32::from(c),
            text[..i].chars().count() + 1
        ));
    }
    Ok(Some(text))
}

/// Reads a run folder's runtime changes from its `events.csv`, line by line, checking
/// each against the run of `m` (see the module doc).
fn read_script(path: &Path, m: &Model) -> Result<Script, ReplayError> {
    let file = std::fs::File::open(path).map_err(|source| RunFolderError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let events = |line, why: String| ReplayError::Events {
        path: path.to_path_buf(),
        line,
        why,
    };
    let (ticks, vehicles) = (m.ticks(), m.vehicles());
    let max_lines = max_event_lines(ticks, vehicles);
    let mut reader = BufReader::new(file);
    let mut buf = Vec::new();
    match next_line(&mut reader, &mut buf).map_err(|why| events(1, why))? {
        Some(EVENTS_HEADER) => {}
        Some(other) => {
            return Err(events(
                1,
                format!("the header is {}, not {EVENTS_HEADER}", quoted(other)),
            ));
        }
        None => return Err(events(1, format!("empty: no header {EVENTS_HEADER}"))),
    }
    let mut check = ScriptCheck::new(m);
    let mut script = Script::none();
    for line in 2usize.. {
        let Some(text) = next_line(&mut reader, &mut buf).map_err(|why| events(line, why))? else {
            break;
        };
        if line as u64 - 1 > max_lines {
            return Err(events(
                line,
                format!(
                    "more than {max_lines} events: a run of {ticks} ticks and {vehicles} \
                     vehicles logs at most (ticks + 1) * (m^2 + 2 m + \
                     {OTHER_EVENTS_PER_TICK}) = {max_lines} (every link, vehicle and \
                     safety filter changing at every tick)"
                ),
            ));
        }
        let row = cohort_runfolder::parse_event_line(text).ok_or_else(|| {
            events(
                line,
                format!("not a row tick,t,kind,\"detail\": {}", quoted(text)),
            )
        })?;
        if row.tick > ticks {
            return Err(events(
                line,
                format!(
                    "tick {} is past the run's last tick, {ticks} (the scenario's \
                     duration / dt)",
                    row.tick
                ),
            ));
        }
        let logged = Script::read_event(row.tick, &row.kind, &row.detail).map_err(|source| {
            ReplayError::Script {
                path: path.to_path_buf(),
                line,
                source,
            }
        })?;
        if let Some(logged) = logged {
            check.check(logged).map_err(|why| {
                events(
                    line,
                    format!("a logged runtime change does not fit the scenario: {why}"),
                )
            })?;
            script.add(logged);
        }
    }
    Ok(script)
}

/// What a replay wrote, and what the user should know about it.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub summary: Summary,
    /// Deaths of vehicles that were heard at their last tick (see
    /// [`Script::heard_when_silenced`]), said in words.
    pub warnings: Vec<String>,
}

/// Replays the run in `run` into `out` (see the module doc); `progress` gets every tick.
pub fn replay(
    run: &Path,
    out: &Path,
    progress: &mut dyn FnMut(u64),
) -> Result<Replayed, ReplayError> {
    for file in [SCENARIO, EVENTS, SUMMARY] {
        if !run.join(file).is_file() {
            return Err(ReplayError::Missing {
                dir: run.to_path_buf(),
                file,
            });
        }
    }
    let original = cohort_runfolder::read_summary(&run.join(SUMMARY))?;
    let refuse = |why: String| ReplayError::NotReplayable {
        dir: run.to_path_buf(),
        why,
    };
    match original.mode.as_str() {
        "realtime" => {
            return Err(ReplayError::Realtime {
                dir: run.to_path_buf(),
            });
        }
        "lockstep" => {}
        other => {
            return Err(refuse(format!(
                "its mode is {other:?} (the in-process engine's slow-control emulation, \
                 whose rate is not in the folder: run it again with `cohort run \
                 --control-every N`); only lockstep runs replay"
            )));
        }
    }
    if original.outcome != "completed" && !original.diverged {
        return Err(refuse(format!(
            "it ended as {:?}: what ended it is not a logged runtime change; only completed \
             or diverged runs replay",
            original.outcome
        )));
    }
    if let (Ok(a), Ok(b)) = (run.canonicalize(), out.canonicalize())
        && a == b
    {
        return Err(ReplayError::SameFolder(out.to_path_buf()));
    }
    let scenario = run.join(SCENARIO);
    // Checked as this file (errors name it), then read as where the scenario first came
    // from (the summary and the file's `# Source:` line say so), not this copy of it.
    let copy = cohort_scenario::load(&scenario.to_string_lossy()).map_err(EngineError::from)?;
    let loaded =
        cohort_scenario::parse(&copy.source, &original.origin).map_err(EngineError::from)?;
    let m = Model::from_loaded(&loaded, &cohort_engine::Overrides::default())?;
    let script = read_script(&run.join(EVENTS), &m)?;
    let mut summary = run_in_process_script(&m, out, &Options::default(), &script, progress)?;
    summary.engine = REPLAY_ENGINE.to_string();
    summary.process_failure = original.process_failure;
    summary.external = original.external;
    let path = out.join(SUMMARY);
    cohort_runfolder::write_summary(&path, &summary).map_err(|source| EngineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let warnings = script
        .heard_when_silenced(&m)
        .into_iter()
        .map(|(k, j, hearers)| {
            let hearers: Vec<String> = hearers.iter().map(usize::to_string).collect();
            format!(
                "vehicle {j}'s process died at tick {k} while vehicles {} heard it: whether \
                 its agent sent its broadcast of tick {k} before it died is not logged; the \
                 replay takes it that it had not, and differs from tick {k} on if it had",
                hearers.join(", ")
            )
        })
        .collect();
    Ok(Replayed { summary, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_in_process_with;
    use cohort_engine::{RuntimeChange, TopologyCommand};

    fn model() -> Model {
        let m = Model::load("faults-vehicle-loss").unwrap();
        m.with_overrides(&cohort_engine::Overrides {
            duration: Some(1.0),
            ..Default::default()
        })
        .unwrap()
    }

    /// A run changed through the control hook (as the live manager is) is replayed from
    /// its folder alone, byte for byte; a missing change makes it differ.
    #[test]
    fn a_run_changed_at_runtime_replays_from_its_folder() {
        let m = model();
        let tmp = tempfile::tempdir().unwrap();
        let live = tmp.path().join("live");
        let changes = [
            (
                300,
                RuntimeChange::Command(TopologyCommand::DisableLink {
                    receiver: 3,
                    sender: 1,
                }),
            ),
            (
                500,
                RuntimeChange::Command(TopologyCommand::EnableLink {
                    receiver: 3,
                    sender: 1,
                }),
            ),
            (700, RuntimeChange::VehicleLost(2)),
        ];
        // The death as the processes see it: silent at 690, lost at the manager at 700.
        let mut script = Script::none();
        for (at, c) in changes {
            script.push(at, c);
        }
        script.push_silent(690, 2);
        run_in_process_script(&m, &live, &Options::default(), &script, &mut |_| {}).unwrap();
        let events = std::fs::read_to_string(live.join(EVENTS)).unwrap();
        assert!(
            events.contains(",vehicle-silent,\"vehicle=2 last_command_tick=689\""),
            "{events}"
        );
        assert!(
            events.contains("\n700,0.7000000000000001,vehicle-lost,"),
            "{events}"
        );

        let again = tmp.path().join("again");
        let r = replay(&live, &again, &mut |_| {}).unwrap();
        assert_eq!(r.summary.engine, "replay");
        // Nobody hears vehicle 2 in faults-vehicle-loss.
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        for f in [SCENARIO, EVENTS, cohort_runfolder::TRAJECTORY] {
            assert!(
                std::fs::read(live.join(f)).unwrap() == std::fs::read(again.join(f)).unwrap(),
                "{f} differs"
            );
        }
        // Without the logged changes: an undisturbed run, which differs.
        let plain = tmp.path().join("plain");
        run_in_process_with(&m, &plain, &mut |_, _| {}, &mut |_| {}).unwrap();
        assert!(
            std::fs::read(live.join(cohort_runfolder::TRAJECTORY)).unwrap()
                != std::fs::read(plain.join(cohort_runfolder::TRAJECTORY)).unwrap()
        );
        assert!(matches!(
            replay(&live, &live, &mut |_| {}),
            Err(ReplayError::SameFolder(_))
        ));
    }

    #[test]
    fn folders_replay_cannot_use_are_refused() {
        let m = model();
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("run");
        crate::run_in_process(&m, &run, &mut |_| {}).unwrap();
        let out = tmp.path().join("out");
        // Realtime.
        let path = run.join(SUMMARY);
        let mut s = cohort_runfolder::read_summary(&path).unwrap();
        s.mode = "realtime".into();
        cohort_runfolder::write_summary(&path, &s).unwrap();
        let e = replay(&run, &out, &mut |_| {}).unwrap_err();
        assert!(matches!(e, ReplayError::Realtime { .. }), "{e}");
        assert!(e.to_string().contains("realtime run cannot be replayed"));
        // Ended early.
        s.mode = "lockstep".into();
        s.outcome = "aborted: agent-2 (pid 1) was killed".into();
        cohort_runfolder::write_summary(&path, &s).unwrap();
        let e = replay(&run, &out, &mut |_| {}).unwrap_err();
        assert!(
            e.to_string().contains("only completed or diverged runs"),
            "{e}"
        );
        // A bad event line names the file and line.
        s.outcome = "completed".into();
        cohort_runfolder::write_summary(&path, &s).unwrap();
        let events = run.join(EVENTS);
        let mut text = std::fs::read_to_string(&events).unwrap();
        text.push_str("12,0.012,command,\"disable link=9<-0\"\n");
        std::fs::write(&events, &text).unwrap();
        let e = replay(&run, &out, &mut |_| {}).unwrap_err();
        assert!(
            e.to_string().contains("in none of the scenario's graphs"),
            "{e}"
        );
        // No events.csv.
        std::fs::remove_file(&events).unwrap();
        let e = replay(&run, &out, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("no events.csv"), "{e}");
    }
}
