//! The advisory lock that makes a folder one run's (or one campaign's) for as long as
//! that run lives: `<folder>/.lock` ([`LOCK`]), held with `flock(LOCK_EX | LOCK_NB)`.
//!
//! Who takes it, and when:
//!
//! * `cohort run`, in the command-line front before either engine starts, so that it
//!   covers the in-process engine and the process launcher alike, until the run's
//!   summary, MCAP export and figures are written;
//! * `cohort replay`, for the folder it writes;
//! * `cohort sweep` (and `sweep --resume`, `sweep collect`), for the campaign folder: the
//!   run folders inside it are the campaign's and take no lock of their own.
//!
//! The role processes of a run (the recorder, which writes the trajectory, events and
//! summary; the others, which write only their logs) are children of the launcher and
//! write into the folder that the launcher's `cohort run` locked: they need no lock of
//! their own, and a second `cohort run` on that folder is refused before any of them starts.
//!
//! A second taker gets [`LockError::Held`], naming the holder from the file's text (its
//! pid, when it took the lock, which command). The kernel releases a `flock` when the
//! process holding it dies, however it dies, so a lock file left by a dead process locks
//! nothing: the next taker takes it and writes its own text over the old. The pid in the
//! file is information for that message, never what decides.
//!
//! The file is left in place when the lock is released: removing a lock file that
//! another process may have just opened would let that process and a third one each
//! lock a different file of the same name. (A taker also checks, once it holds the lock,
//! that the file it locked is still the one at the path, which makes
//! [`RunLock::discard`]'s removal of an unused folder safe.)

use std::fmt;
use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{FileExt, MetadataExt};
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::utc::utc_iso;

/// The lock file of a run or campaign folder.
pub const LOCK: &str = ".lock";

/// Who holds a lock, as its file says.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Holder {
    pub pid: Option<u32>,
    /// When it took the lock (UTC, ISO 8601).
    pub started: Option<String>,
    /// The command that took it (`cohort run`, `cohort sweep`, ...).
    pub by: Option<String>,
}

impl Holder {
    /// Reads the `key=value` lines a holder writes (unknown keys and bad lines ignored).
    pub fn parse(text: &str) -> Holder {
        let mut h = Holder::default();
        for line in text.lines() {
            match line.split_once('=') {
                Some(("pid", v)) => h.pid = v.trim().parse().ok(),
                Some(("started", v)) => h.started = Some(v.trim().to_string()),
                Some(("by", v)) => h.by = Some(v.trim().to_string()),
                _ => {}
            }
        }
        h
    }

    fn text(&self) -> String {
        let mut out = String::new();
        if let Some(pid) = self.pid {
            out.push_str(&format!("pid={pid}\n"));
        }
        if let Some(s) = &self.started {
            out.push_str(&format!("started={s}\n"));
        }
        if let Some(b) = &self.by {
            out.push_str(&format!("by={b}\n"));
        }
        out
    }
}

impl fmt::Display for Holder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.pid {
            Some(pid) => write!(f, "process {pid}")?,
            // Between its flock and its write: a moment, but possible.
            None => write!(f, "another process (which has not written its pid yet)")?,
        }
        let details: Vec<String> = [
            self.by.clone(),
            self.started.as_ref().map(|s| format!("since {s}")),
        ]
        .into_iter()
        .flatten()
        .collect();
        if !details.is_empty() {
            write!(f, " ({})", details.join(", "))?;
        }
        Ok(())
    }
}

/// Why a folder could not be locked.
#[derive(Debug, Error)]
pub enum LockError {
    /// A live process holds it.
    #[error(
        "{} is in use by {holder} (lock file {}): a folder holds one run at a time; wait \
         for that one to end, or give another --out",
        .dir.display(),
        .dir.join(LOCK).display()
    )]
    Held { dir: PathBuf, holder: Holder },
    #[error("locking {}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
}

/// The exclusive lock of one folder, held until it is dropped (the descriptor closes and
/// the kernel releases the `flock`).
#[derive(Debug)]
pub struct RunLock {
    file: File,
    dir: PathBuf,
}

/// How often a taker tries again when the file it locked was replaced under it.
const ATTEMPTS: usize = 8;

impl RunLock {
    /// Takes the lock of the existing folder `dir` for the command `by`, and writes this
    /// process's pid, the time and `by` into the lock file. Never waits: a live holder is
    /// [`LockError::Held`].
    pub fn acquire(dir: &Path, by: &str) -> Result<RunLock, LockError> {
        let path = dir.join(LOCK);
        let io_err = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        for _ in 0..ATTEMPTS {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io_err)?;
            // SAFETY: flock on a descriptor this function owns; no memory is involved.
            let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
            if rc != 0 {
                let err = io::Error::last_os_error();
                if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    return Err(LockError::Held {
                        dir: dir.to_path_buf(),
                        holder: Holder::parse(&text),
                    });
                }
                return Err(io_err(err));
            }
            if !still_at(&file, &path) {
                // Removed (an unused folder discarded) or replaced between open and flock.
                continue;
            }
            let holder = Holder {
                pid: Some(std::process::id()),
                started: Some(utc_iso(std::time::SystemTime::now())),
                by: Some(by.to_string()),
            };
            file.set_len(0).map_err(io_err)?;
            file.write_all_at(holder.text().as_bytes(), 0)
                .map_err(io_err)?;
            return Ok(RunLock {
                file,
                dir: dir.to_path_buf(),
            });
        }
        Err(io_err(io::Error::other(
            "the lock file kept being replaced while it was being locked",
        )))
    }

    /// The locked folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Releases the lock and removes the folder if the lock file is all it holds (a
    /// command that failed before it wrote anything); anything else is left as it is.
    pub fn discard(self) {
        let dir = self.dir.clone();
        let only_lock = std::fs::read_dir(&dir)
            .map(|entries| entries.flatten().all(|e| e.file_name() == LOCK))
            .unwrap_or(false);
        if only_lock {
            // Removed while still held, so that no other taker can hold this file: one
            // that opened it meanwhile finds it gone from the path once it locks it.
            let _ = std::fs::remove_file(dir.join(LOCK));
            drop(self);
            let _ = std::fs::remove_dir(&dir);
        }
    }
}

/// Whether `file` is still the file at `path` (not removed, not replaced by another).
fn still_at(file: &File, path: &Path) -> bool {
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Closing the descriptor releases the lock anyway; unlocking first makes the
        // release independent of any descriptor a child might have inherited.
        // SAFETY: flock on the descriptor this value owns.
        unsafe {
            libc::flock(self.file.as_raw_fd(), libc::LOCK_UN);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_taker_is_refused_and_told_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(dir.path(), "cohort run").unwrap();
        let err = RunLock::acquire(dir.path(), "cohort run").unwrap_err();
        let LockError::Held { holder, .. } = &err else {
            panic!("{err}");
        };
        assert_eq!(holder.pid, Some(std::process::id()));
        assert_eq!(holder.by.as_deref(), Some("cohort run"));
        let said = err.to_string();
        assert!(
            said.contains(&format!("in use by process {}", std::process::id())),
            "{said}"
        );
        // Released on drop: the next taker gets it, and the file stays.
        drop(first);
        let again = RunLock::acquire(dir.path(), "cohort replay").unwrap();
        assert!(dir.path().join(LOCK).is_file());
        let text = std::fs::read_to_string(dir.path().join(LOCK)).unwrap();
        assert!(text.contains("by=cohort replay"), "{text}");
        drop(again);
    }

    #[test]
    fn a_lock_file_of_a_dead_process_is_not_obeyed() {
        let dir = tempfile::tempdir().unwrap();
        // What a killed holder leaves: its text, and no flock (the kernel released it).
        std::fs::write(
            dir.path().join(LOCK),
            "pid=999999\nstarted=2000-01-01T00:00:00Z\nby=cohort run\n",
        )
        .unwrap();
        let lock = RunLock::acquire(dir.path(), "cohort run").expect("a stale lock is taken");
        let text = std::fs::read_to_string(dir.path().join(LOCK)).unwrap();
        assert!(
            text.starts_with(&format!("pid={}\n", std::process::id())),
            "rewritten: {text}"
        );
        drop(lock);
    }

    #[test]
    fn discard_removes_only_a_folder_that_holds_nothing_but_the_lock() {
        let base = tempfile::tempdir().unwrap();
        let empty = base.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        RunLock::acquire(&empty, "t").unwrap().discard();
        assert!(!empty.exists());
        let used = base.path().join("used");
        std::fs::create_dir(&used).unwrap();
        let lock = RunLock::acquire(&used, "t").unwrap();
        std::fs::write(used.join("summary.json"), "{}").unwrap();
        lock.discard();
        assert!(used.join("summary.json").is_file() && used.join(LOCK).is_file());
    }

    #[test]
    fn holder_text_round_trips_and_tolerates_junk() {
        let h = Holder {
            pid: Some(12),
            started: Some("2025-01-02T03:04:05Z".into()),
            by: Some("cohort sweep".into()),
        };
        assert_eq!(Holder::parse(&h.text()), h);
        assert_eq!(Holder::parse("garbage\npid=x\n"), Holder::default());
        assert_eq!(
            h.to_string(),
            "process 12 (cohort sweep, since 2025-01-02T03:04:05Z)"
        );
    }
}
