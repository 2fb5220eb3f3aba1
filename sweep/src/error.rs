//! The one error type of the sweep library, and the exit status each kind maps to.

use std::path::PathBuf;

/// What can stop a campaign (a failed *run* never does: it is a row).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The scenario cannot be loaded or is invalid as it is.
    #[error("{0}")]
    Scenario(String),
    /// A `--set` that names no key of the scenario, or gives a value it cannot take.
    #[error("--set {key}={value}: {message}")]
    Set {
        key: String,
        value: String,
        message: String,
    },
    /// A malformed flag value (`--seeds`, `--shard`, a `--set` without `=`...).
    #[error("{0}")]
    Usage(String),
    /// A campaign folder that does not fit the request (resume, collect).
    #[error("{0}")]
    Campaign(String),
    /// A file of the campaign could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The campaign folder cannot be claimed: another sweep holds it (its lock), it is a
    /// system folder, or the file system refused.
    #[error(transparent)]
    Folder(#[from] cohort_runfolder::ClaimError),
    /// Stopped by Ctrl-C / SIGTERM before every run was done.
    #[error("interrupted: {done} of {total} runs done; resume with `cohort sweep --resume {}`", .dir.display())]
    Interrupted {
        done: usize,
        total: usize,
        dir: PathBuf,
    },
}

impl SweepError {
    /// 2 for a bad scenario or flag, or a folder another sweep holds (nothing ran), 1
    /// for anything else.
    pub fn exit_code(&self) -> u8 {
        match self {
            SweepError::Scenario(_) | SweepError::Set { .. } | SweepError::Usage(_) => 2,
            SweepError::Folder(e) if e.is_refusal() => 2,
            _ => 1,
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> SweepError {
        SweepError::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T> = std::result::Result<T, SweepError>;
