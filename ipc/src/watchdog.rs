//! The watchdog of a process's waits: a wait (for samples, or a publish held by a full
//! subscriber) that lasts past the watchdog time says who waits for what on stderr, for
//! the launcher to pass on, instead of a run hanging silently.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Lines a process writes to its stderr when it has waited past the watchdog time
/// ([`set_watchdog`]) start with this, so that the launcher (which reads every child's
/// stderr) can tell the user which process waits for what.
pub const WAIT_REPORT: &str = "cohort-wait:";

/// The watchdog time in ns (0: never report) and the name reports give this process.
static WATCHDOG_NS: AtomicU64 = AtomicU64::new(0);
static WHO: OnceLock<String> = OnceLock::new();

/// Makes every wait of this process that lasts `after` or more say so on stderr
/// ([`WAIT_REPORT`]), with `who` (e.g. `plant`) as the process's name: a lockstep run
/// that stops making progress then says who waits for what, instead of hanging silently.
pub fn set_watchdog(who: &str, after: Duration) {
    let _ = WHO.set(who.to_string());
    WATCHDOG_NS.store(
        after.as_nanos().min(u64::MAX as u128) as u64,
        Ordering::Relaxed,
    );
}

/// The watchdog time, if one is set.
pub fn watchdog() -> Option<Duration> {
    match WATCHDOG_NS.load(Ordering::Relaxed) {
        0 => None,
        ns => Some(Duration::from_nanos(ns)),
    }
}

/// Writes a [`WAIT_REPORT`] line: `cohort-wait: <who>: <text>`.
pub fn report_wait(text: &str) {
    let who = WHO.get().map_or("process", String::as_str);
    crate::process::say(&format!("{WAIT_REPORT} {who}: {text}"));
}
