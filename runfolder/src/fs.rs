//! Writing a file that another process may read at the same moment.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `bytes` to `path` so that a reader sees either the old content or the new,
/// never a torn file: the bytes go to a temporary file in the same folder (so the rename
/// stays on one file system), which is fsynced and then renamed over `path`.
///
/// The process roles load `scenario.toml` while the recorder writes it again, and a
/// launcher may read `summary.json` as the recorder finishes it: a plain
/// `fs::write` truncates first, so those readers could see an empty or half file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    // Unique per process and per call, so two writers (threads or processes) of one
    // target never share a temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} names no file", path.display()),
        )
    })?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = (|| {
        let mut file = File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if written.is_err() {
        // Best effort: the error that matters is the one returned.
        let _ = fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_creates_and_replaces_content() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("summary.json");
        write_atomic(&path, b"first, and longer than the second").expect("first write");
        assert_eq!(
            fs::read(&path).unwrap(),
            b"first, and longer than the second"
        );
        write_atomic(&path, b"second").expect("second write");
        assert_eq!(fs::read(&path).unwrap(), b"second");
        // No temporary file is left behind.
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("summary.json")]);
    }

    #[test]
    fn write_atomic_into_a_missing_folder_fails_and_leaves_nothing() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("nope").join("summary.json");
        assert!(write_atomic(&path, b"x").is_err());
        assert!(!dir.path().join("nope").exists());
    }
}
