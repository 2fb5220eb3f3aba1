//! `events.csv`: its header (one row per event, `tick, t, kind, detail`, the detail quoted:
//! `key=value` words, e.g. `graph=G2 spanning_tree=true`), its rows parsed back, and the
//! command timeouts they record per vehicle.

use std::collections::BTreeMap;
use std::io::BufRead;

use crate::HeaderError;

/// The columns of `events.csv`.
pub const EVENT_COLUMNS: [&str; 4] = ["tick", "t", "kind", "detail"];

/// [`EVENT_COLUMNS`] as the writer writes them (without the line end).
pub const EVENTS_HEADER: &str = "tick,t,kind,detail";

/// Checks the header of an `events.csv` (its fields, already split and trimmed): it must
/// start with [`EVENT_COLUMNS`]. Columns after them are tolerated, for files from a
/// newer version.
pub fn check_events_header<S: AsRef<str>>(header: &[S]) -> Result<(), HeaderError> {
    let names: Vec<&str> = header.iter().map(AsRef::as_ref).collect();
    if names.len() < EVENT_COLUMNS.len() || names[..EVENT_COLUMNS.len()] != EVENT_COLUMNS {
        return Err(HeaderError::Key {
            expected: &EVENT_COLUMNS,
            found: names.join(","),
        });
    }
    Ok(())
}

/// One row of `events.csv` as the writer wrote it: `tick,t,kind,"detail"`.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRow {
    pub tick: u64,
    pub kind: String,
    /// Unquoted: `key=value` words.
    pub detail: String,
}

/// Parses one data line of an `events.csv` written by cohort (the detail in double
/// quotes, inner quotes doubled); `None` if the line is not such a row.
pub fn parse_event_line(line: &str) -> Option<EventRow> {
    let (tick, rest) = line.split_once(',')?;
    let (_t, rest) = rest.split_once(',')?;
    let (kind, detail) = rest.split_once(',')?;
    let detail = detail.trim_end_matches(['\r', '\n']);
    let inner = detail.strip_prefix('"')?.strip_suffix('"')?;
    Some(EventRow {
        tick: tick.trim().parse().ok()?,
        kind: kind.trim().to_string(),
        detail: inner.replace("\"\"", "\""),
    })
}

/// How often one vehicle's commands timed out at the plant, and the first tick it did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeouts {
    pub count: u64,
    pub first_tick: u64,
}

/// The `command-timeout` rows of an `events.csv`, per vehicle (its `vehicle=J` word),
/// read line by line; rows that are not cohort's are passed over.
pub fn command_timeouts(events: impl BufRead) -> BTreeMap<usize, Timeouts> {
    let mut per_vehicle: BTreeMap<usize, Timeouts> = BTreeMap::new();
    for line in events.lines().map_while(Result::ok) {
        let Some(row) = parse_event_line(&line).filter(|r| r.kind == "command-timeout") else {
            continue;
        };
        let Some(j) = row
            .detail
            .split_whitespace()
            .find_map(|w| w.strip_prefix("vehicle="))
            .and_then(|j| j.parse().ok())
        else {
            continue;
        };
        per_vehicle
            .entry(j)
            .and_modify(|t| t.count += 1)
            .or_insert(Timeouts {
                count: 1,
                first_tick: row.tick,
            });
    }
    per_vehicle
}

/// One line for an end-of-run table: `command timeouts: 3 (vehicle 2: 2, first at tick
/// 21; vehicle 4: 1, first at tick 900)`, or `command timeouts: none`.
pub fn command_timeouts_line(per_vehicle: &BTreeMap<usize, Timeouts>) -> String {
    if per_vehicle.is_empty() {
        return "command timeouts: none".into();
    }
    let total: u64 = per_vehicle.values().map(|t| t.count).sum();
    let each: Vec<String> = per_vehicle
        .iter()
        .map(|(j, t)| format!("vehicle {j}: {}, first at tick {}", t.count, t.first_tick))
        .collect();
    format!(
        "command timeouts: {total} ({}; the plant braked each until a fresh command came, \
         see events.csv)",
        each.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_timeouts_are_counted_per_vehicle() {
        let csv = "tick,t,kind,detail\n\
                   21,0.021,command-timeout,\"vehicle=3 command_tick=none timeout_ticks=20\"\n\
                   87,0.087,command-resumed,\"vehicle=3\"\n\
                   400,0.4,command-timeout,\"vehicle=5 command_tick=370 timeout_ticks=20\"\n\
                   900,0.9,command-timeout,\"vehicle=3 command_tick=870 timeout_ticks=20\"\n\
                   950,0.95,command,\"disable link=1<-0 vehicle=4\"\n";
        let per = command_timeouts(csv.as_bytes());
        assert_eq!(
            per.into_iter().collect::<Vec<_>>(),
            [
                (
                    3,
                    Timeouts {
                        count: 2,
                        first_tick: 21
                    }
                ),
                (
                    5,
                    Timeouts {
                        count: 1,
                        first_tick: 400
                    }
                )
            ]
        );
        let line = command_timeouts_line(&command_timeouts(csv.as_bytes()));
        assert!(line.starts_with("command timeouts: 3 (vehicle 3: 2, first at tick 21; vehicle 5: 1, first at tick 400;"), "{line}");
        // Negative control: a run without them says so.
        let quiet = "tick,t,kind,detail\n87,0.087,command-resumed,\"vehicle=3\"\n";
        assert_eq!(
            command_timeouts_line(&command_timeouts(quiet.as_bytes())),
            "command timeouts: none"
        );
    }

    #[test]
    fn an_event_line_parses_back() {
        let row = parse_event_line("4180,4.18,command,\"disable link=1<-0 \"\"x\"\"\"").unwrap();
        assert_eq!(row.tick, 4180);
        assert_eq!(row.kind, "command");
        assert_eq!(row.detail, "disable link=1<-0 \"x\"");
        assert_eq!(parse_event_line("4180,4.18,command,unquoted"), None);
        assert_eq!(parse_event_line("x,4.18,command,\"a\""), None);
    }

    #[test]
    fn the_header_line_is_the_columns() {
        assert_eq!(EVENTS_HEADER, EVENT_COLUMNS.join(","));
        let fields: Vec<&str> = EVENTS_HEADER.split(',').collect();
        assert_eq!(check_events_header(&fields), Ok(()));
        let err = check_events_header(&["tick", "t", "detail"]).unwrap_err();
        assert!(err.to_string().contains("tick,t,kind,detail"), "{err}");
    }
}
