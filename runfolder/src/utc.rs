//! UTC calendar times without a time-zone database: the stamp in a default run folder's
//! name and the start time in a lock file.

use std::time::SystemTime;

/// `yyyymmdd-hhmmss`, UTC: the time in a default folder name.
pub fn utc_stamp(t: SystemTime) -> String {
    let [y, mo, d, h, mi, s] = utc_fields(t);
    format!("{y:04}{mo:02}{d:02}-{h:02}{mi:02}{s:02}")
}

/// `yyyy-mm-ddThh:mm:ssZ`: the time in a lock file.
pub fn utc_iso(t: SystemTime) -> String {
    let [y, mo, d, h, mi, s] = utc_fields(t);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
}

/// Year, month, day, hour, minute, second (UTC) of `t` (before 1970: 1970-01-01).
fn utc_fields(t: SystemTime) -> [u64; 6] {
    let secs = t
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (y, m, d) = civil_from_days(secs / 86_400);
    let rest = secs % 86_400;
    [y, m, d, rest / 3600, rest % 3600 / 60, rest % 60]
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's
/// `civil_from_days`, for non-negative days).
fn civil_from_days(days: u64) -> (u64, u64, u64) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + u64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn at(secs: u64) -> SystemTime {
        SystemTime::UNIX_EPOCH + Duration::from_secs(secs)
    }

    #[test]
    fn utc_dates_are_right_across_leap_days() {
        assert_eq!(utc_iso(at(0)), "1970-01-01T00:00:00Z");
        assert_eq!(utc_iso(at(951_782_400)), "2000-02-29T00:00:00Z");
        assert_eq!(utc_iso(at(1_735_689_599)), "2024-12-31T23:59:59Z");
        assert_eq!(utc_stamp(at(1_735_689_600)), "20250101-000000");
        assert_eq!(utc_iso(at(4_107_542_400)), "2100-03-01T00:00:00Z");
    }
}
