//! Ctrl-C / SIGTERM as a flag: the workers take no new run, the runs under way end as
//! interrupted (their folders stay `.partial`, so a resume runs them again), and the
//! results of the runs done are written before the command exits.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only async-signal-safe work here: one atomic store.
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT, SIGTERM and SIGHUP. The process launcher installs
/// its own for each run and restores the default after it, so the runner installs this
/// one again after every run of `--engine processes`.
pub fn install() {
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: `on_signal` is async-signal-safe (one atomic store) and the sigaction
        // struct is fully initialised (zeroed, then the handler set) before the call.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = 0;
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// Whether a stop was requested (a signal, or [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Requests a stop from inside the process (a run of the process engine that was
/// interrupted: its launcher caught the signal).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// For `cohort_runtime::Options::stop`.
pub(crate) fn engine_stop() -> Option<String> {
    stop_requested().then(|| "the sweep was interrupted".to_string())
}
