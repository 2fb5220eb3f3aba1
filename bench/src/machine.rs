//! The facts about the machine a benchmark ran on, recorded with its figures: latencies
//! mean little without the core count, the kernel, the clock source and the load.

use std::time::{SystemTime, UNIX_EPOCH};

/// The machine and build a benchmark ran on.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Machine {
    /// CPUs this process may run on (`std::thread::available_parallelism`).
    pub nproc: usize,
    /// CPUs online (`sysconf(_SC_NPROCESSORS_ONLN)`).
    pub cpus_online: i64,
    /// `/proc/cpuinfo`'s first model name.
    pub cpu_model: String,
    /// `uname -s -r -v -m`.
    pub kernel: String,
    pub hostname: String,
    /// The kernel's clock source (`tsc`, `kvm-clock`, ...): what a time stamp costs.
    pub clocksource: String,
    /// `/proc/loadavg` when the benchmark started (other work on the machine).
    pub loadavg: String,
    /// Start of the benchmark, UTC, ISO 8601.
    pub date_utc: String,
    /// `release` or `debug` (debug figures are not meaningful).
    pub build: String,
    /// The iceoryx2 version (pinned in the workspace's Cargo.toml).
    pub iceoryx2: String,
}

impl Machine {
    /// Looks at the machine now.
    pub fn probe() -> Machine {
        let read = |path: &str| {
            std::fs::read_to_string(path)
                .map(|s| s.trim().to_string())
                .unwrap_or_else(|_| "unknown".to_string())
        };
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".to_string());
        let (kernel, hostname) = uname();
        // SAFETY: sysconf has no memory-safety preconditions.
        let cpus_online = i64::from(unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) } as i32);
        Machine {
            nproc: std::thread::available_parallelism().map_or(1, |n| n.get()),
            cpus_online,
            cpu_model,
            kernel,
            hostname,
            clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
            loadavg: read("/proc/loadavg"),
            date_utc: iso_utc(SystemTime::now()),
            build: if cfg!(debug_assertions) {
                "debug"
            } else {
                "release"
            }
            .to_string(),
            iceoryx2: cohort_launcher::schema::ICEORYX2_VERSION.to_string(),
        }
    }
}

/// (`sysname release version machine`, `nodename`).
fn uname() -> (String, String) {
    // SAFETY: `utsname` is plain old data, so all-zero is a valid value, and `uname` only
    // writes NUL-terminated strings into its fixed-size fields.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return ("unknown".to_string(), "unknown".to_string());
    }
    let field = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    let kernel = format!(
        "{} {} {} {}",
        field(&u.sysname),
        field(&u.release),
        field(&u.version),
        field(&u.machine)
    );
    (kernel, field(&u.nodename))
}

/// `YYYY-MM-DDTHH:MM:SSZ` of a time.
pub fn iso_utc(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rest) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's algorithm;
/// no date crate is a dependency of cohort).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn dates_are_iso() {
        assert_eq!(iso_utc(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        let t = UNIX_EPOCH + Duration::from_secs(1_709_210_096);
        assert_eq!(iso_utc(t), "2024-02-29T12:34:56Z");
    }
}
