//! SIGINT / SIGTERM as a flag every wait loop polls, so a stop request ends a process through
//! its normal exit path and iceoryx2 removes its shared memory (a process killed inside a
//! signal handler would leave it behind for the next start to clean).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe work here: two atomic stores.
    SIGNAL.store(signal, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT and SIGTERM (and SIGHUP: the terminal went away).
pub fn install() {
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: `on_signal` is async-signal-safe (atomic stores only) and the sigaction
        // struct is fully initialised (zeroed, then the handler set) before the call.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            // No SA_RESTART: a blocking wait returns EINTR and sees the flag at once.
            action.sa_flags = 0;
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// Gives SIGINT, SIGTERM and SIGHUP back their default action (the launcher, once its run
/// is over, inside a `cohort` process that goes on).
pub fn restore_default() {
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: resetting a signal to SIG_DFL has no preconditions.
        unsafe {
            libc::signal(signal, libc::SIG_DFL);
        }
    }
}

/// Has a stop been requested (signal or [`request_stop`])?
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The signal that requested the stop, 0 if none.
pub fn stop_signal() -> i32 {
    SIGNAL.load(Ordering::Relaxed)
}

/// Requests a stop from inside the process.
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Makes the kernel send SIGTERM to this process when the parent that spawned it dies, so
/// an orphaned simulation process never lingers. Returns false if the parent is already gone.
pub fn die_with_parent(expected_parent: Option<u32>) -> bool {
    // SAFETY: plain prctl/getppid calls without pointers.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
        match expected_parent {
            Some(pid) => libc::getppid() as u32 == pid,
            None => true,
        }
    }
}
