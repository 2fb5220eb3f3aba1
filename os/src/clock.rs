//! The run clock behind `Header::send_time_ns` and every realtime deadline.
//!
//! On one machine it is `CLOCK_MONOTONIC`, the same clock in every process, so receive time
//! minus send time is a message's age. Across machines each host's `CLOCK_MONOTONIC`
//! counts from its own boot: a secondary host's processes add the offset to the primary's
//! clock that their `cohort-tunnel` estimated (`--clock-offset-ns`), so all of a run's
//! time stamps and deadlines are on the primary's clock.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicI64, Ordering};

/// Offset of the run clock from this host's clock, ns (0 on the primary host).
static OFFSET_NS: AtomicI64 = AtomicI64::new(0);

/// Environment variable that shifts this process's view of `CLOCK_MONOTONIC` by a number
/// of nanoseconds: a test bed on one machine uses it to play a host whose clock differs.
pub const TEST_SKEW_ENV: &str = "COHORT_TEST_CLOCK_SKEW_NS";

fn skew_ns() -> i64 {
    static SKEW: OnceLock<i64> = OnceLock::new();
    *SKEW.get_or_init(|| {
        std::env::var(TEST_SKEW_ENV)
            .ok()
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(0)
    })
}

fn raw_monotonic_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// This host's `CLOCK_MONOTONIC` in nanoseconds (shifted by [`TEST_SKEW_ENV`] if set).
pub fn host_ns() -> u64 {
    (raw_monotonic_ns() + skew_ns()).max(0) as u64
}

/// The run clock in nanoseconds: this host's clock plus the offset to the primary host.
pub fn monotonic_ns() -> u64 {
    (host_ns() as i64 + OFFSET_NS.load(Ordering::Relaxed)).max(0) as u64
}

/// Sets the offset of the run clock from this host's clock (a secondary host's processes,
/// from their tunnel's estimate).
pub fn set_offset_ns(offset: i64) {
    OFFSET_NS.store(offset, Ordering::Relaxed);
}

/// The offset of the run clock from this host's clock, ns.
pub fn offset_ns() -> i64 {
    OFFSET_NS.load(Ordering::Relaxed)
}

/// A run-clock instant as the raw `CLOCK_MONOTONIC` value `clock_nanosleep` sleeps to.
pub fn to_raw_monotonic(run_ns: u64) -> u64 {
    (run_ns as i64 - OFFSET_NS.load(Ordering::Relaxed) - skew_ns()).max(0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_run_clock_round_trips_to_the_raw_clock() {
        let run = monotonic_ns();
        let raw = to_raw_monotonic(run) as i64;
        assert!((raw - raw_monotonic_ns()).abs() < 1_000_000_000);
    }
}
