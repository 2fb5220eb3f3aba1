//! The header of `events.csv`: one row per event, `tick, t, kind, detail`, the detail
//! quoted (it holds `key=value` words, e.g. `graph=G2 spanning_tree=true`).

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

#[cfg(test)]
mod tests {
    use super::*;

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
