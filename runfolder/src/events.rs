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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_line_is_the_columns() {
        assert_eq!(EVENTS_HEADER, EVENT_COLUMNS.join(","));
        let fields: Vec<&str> = EVENTS_HEADER.split(',').collect();
        assert_eq!(check_events_header(&fields), Ok(()));
        let err = check_events_header(&["tick", "t", "detail"]).unwrap_err();
        assert!(err.to_string().contains("tick,t,kind,detail"), "{err}");
    }
}
