//! What every process the launcher supervises shares (the role processes and the tunnel):
//! stop signals, exit on the launcher's death, the host tag, logging, and an exit status
//! that never panics.
//!
//! A supervised process logs to its stderr, which the launcher reads through a pipe and
//! writes to `logs/<role>.log`. Nothing here may panic on a failed write: on a full disk
//! the launcher's write fails, not the child's, and a child whose pipe broke (its launcher
//! died) is about to end anyway.

use std::io::Write as _;

use cohort_os::signals;

use crate::{domain, error};

/// Why a supervised process could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("the launcher (pid {0}) is already gone")]
    LauncherGone(u32),
    #[error(transparent)]
    Ipc(#[from] error::IpcError),
}

/// Sets up a process the launcher supervises: stop signals, exit on the launcher's death
/// (`parent_pid`), the host tag, logging to stderr and iceoryx2's own log level (warnings
/// only unless `IOX2_LOG_LEVEL` says otherwise).
pub fn init_supervised(parent_pid: Option<u32>, host: Option<&str>) -> Result<(), SetupError> {
    signals::install();
    if let Some(pid) = parent_pid
        && !signals::die_with_parent(Some(pid))
    {
        return Err(SetupError::LauncherGone(pid));
    }
    domain::set_host(host)?;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        // Its default reports a failed write with eprintln!, which panics.
        .log_internal_errors(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
    Ok(())
}

/// Writes one line to stderr, ignoring a failure (`eprintln!` panics on one).
pub fn say(line: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{line}");
    let _ = err.flush();
}

/// The exit status of a supervised process: success, or the error with the process's
/// name in front (the launcher shows the last lines of a failed process's log).
pub fn exit_code<E: std::fmt::Display>(who: &str, result: Result<(), E>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}`: an anyhow error with its causes.
            say(&format!("{who}: error: {e:#}"));
            std::process::ExitCode::FAILURE
        }
    }
}
