//! A CSV file written in whole rows, for the run folder: a failed write (a full disk)
//! never leaves a torn last row behind, and the error names the file.

use std::fs::File;
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A write to a run-folder file that failed; says which file.
#[derive(Debug, thiserror::Error)]
#[error("writing {}", .path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

impl WriteError {
    pub fn new(path: &Path, source: io::Error) -> WriteError {
        WriteError {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// A CSV file, buffered, written in whole rows.
#[derive(Debug)]
pub struct CsvFile {
    path: PathBuf,
    /// `None` once a write failed: the file has been cut at its last complete row.
    out: Option<BufWriter<File>>,
    /// The first failure, repeated to every later call.
    failed: Option<io::ErrorKind>,
}

impl CsvFile {
    /// Creates (truncates) `path` and writes `header` as its first line.
    pub fn create(path: PathBuf, header: &str) -> Result<CsvFile, WriteError> {
        // Readable too: cutting a torn row reads the file's tail back.
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .map_err(|e| WriteError::new(&path, e))?;
        let mut f = CsvFile {
            path,
            out: Some(BufWriter::with_capacity(64 * 1024, file)),
            failed: None,
        };
        f.write(header)?;
        f.write("\n")?;
        Ok(f)
    }

    /// Appends `text`, whole rows ending in a newline (buffered).
    pub fn write(&mut self, text: &str) -> Result<(), WriteError> {
        self.write_bytes(text.as_bytes())
    }

    /// [`CsvFile::write`] of bytes.
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), WriteError> {
        let result = match &mut self.out {
            Some(out) => out.write_all(bytes),
            None => return Err(self.again()),
        };
        result.map_err(|e| self.fail(e))
    }

    /// Writes what is buffered to the file.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        let result = match &mut self.out {
            Some(out) => out.flush(),
            None => return Err(self.again()),
        };
        result.map_err(|e| self.fail(e))
    }

    fn again(&self) -> WriteError {
        WriteError::new(
            &self.path,
            io::Error::new(
                self.failed.unwrap_or(io::ErrorKind::Other),
                "an earlier write to this file failed",
            ),
        )
    }

    /// A write failed: drops what is still buffered (without writing it: a `BufWriter`
    /// flushes on drop) and cuts the file at its last complete row, so every row in it
    /// is whole.
    fn fail(&mut self, e: io::Error) -> WriteError {
        self.failed = Some(e.kind());
        if let Some(out) = self.out.take() {
            let (mut file, _unwritten) = out.into_parts();
            // Best effort: on a disk this full even truncating may fail, and the
            // first error is the one to report.
            let _ = cut_at_last_newline(&mut file);
        }
        WriteError::new(&self.path, e)
    }
}

/// Truncates `file` just after its last newline.
fn cut_at_last_newline(file: &mut File) -> io::Result<()> {
    let len = file.seek(SeekFrom::End(0))?;
    let mut end = len;
    let mut buf = [0u8; 4096];
    while end > 0 {
        let start = end.saturating_sub(buf.len() as u64);
        let n = (end - start) as usize;
        file.seek(SeekFrom::Start(start))?;
        file.read_exact(&mut buf[..n])?;
        if let Some(i) = buf[..n].iter().rposition(|&b| b == b'\n') {
            return file.set_len(start + i as u64 + 1);
        }
        end = start;
    }
    file.set_len(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torn_row_is_cut_off() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "a,b\n1,2\n3,").expect("write");
        let mut f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .expect("open");
        cut_at_last_newline(&mut f).expect("cut");
        assert_eq!(
            std::fs::read_to_string(&path).ok().as_deref(),
            Some("a,b\n1,2\n")
        );
    }

    #[test]
    fn a_file_written_by_csvfile_can_be_cut() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("t.csv");
        let mut f = CsvFile::create(path.clone(), "a,b").expect("create");
        f.write("1,2\n3,").expect("write");
        f.flush().expect("flush");
        // What a failed write does to the file it holds.
        let e = f.fail(io::Error::other("disk full"));
        assert!(e.to_string().contains("t.csv"));
        assert_eq!(
            std::fs::read_to_string(&path).ok().as_deref(),
            Some("a,b\n1,2\n")
        );
        assert!(f.write("5,6\n").is_err(), "a failed file stays failed");
    }

    #[test]
    fn errors_name_the_file() {
        let e = CsvFile::create(PathBuf::from("/nonexistent-dir/x.csv"), "a").err();
        let text = e.map(|e| e.to_string()).unwrap_or_default();
        assert!(text.contains("/nonexistent-dir/x.csv"), "{text}");
    }
}
