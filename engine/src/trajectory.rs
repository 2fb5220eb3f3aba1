//! Where the recorded rows go: a [`Sink`] takes each row as numbers (the key `tick, t,
//! vehicle` and the data columns in `cohort_runfolder::Columns` order, `lost` as 0/1)
//! and writes them in its format. [`CsvSink`] writes `trajectory.csv`: the rows of a tick
//! are formatted into one reused buffer ([`crate::numfmt`], no allocation per row) and
//! handed to the buffered file once per tick. [`ParquetSink`] writes
//! `trajectory.parquet` (`cohort_runfolder::parquet`).

use std::path::{Path, PathBuf};

use cohort_runfolder::Columns;
use cohort_runfolder::parquet::{ParquetError, ParquetTrajectory};

use crate::csvfile::{CsvFile, WriteError};
use crate::numfmt::{push_f64, push_u64};

/// A trajectory file being written, row by row.
pub(crate) trait Sink: Send {
    /// One row: `fields` are the data columns after `tick, t, vehicle`.
    fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]);
    /// The rows of one tick are in; `durable`: on disk before this returns.
    fn end_tick(&mut self, durable: bool) -> Result<(), WriteError>;
    /// Writes what is buffered.
    fn flush(&mut self) -> Result<(), WriteError>;
    /// The last row is in: completes the file (a footer, for a columnar file).
    fn finish(&mut self) -> Result<(), WriteError>;
}

/// How `trajectory.csv` formats its numbers. Both give the same bytes (tests check it);
/// [`CsvFormatter::Std`] is the writer as it was before the fast one, kept for
/// `cohort bench record` to compare against in the same process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CsvFormatter {
    /// ryu's shortest digits, laid out as `{}` lays them out ([`crate::numfmt`]).
    #[default]
    Fast,
    /// `std::fmt`'s `{}` through `write!`.
    Std,
}

/// `trajectory.csv`.
pub(crate) struct CsvSink {
    file: CsvFile,
    /// The rows of the tick under way.
    buf: Vec<u8>,
    formatter: CsvFormatter,
    /// `tick,t,` of the tick under way, formatted once for all its rows.
    prefix: Vec<u8>,
    prefix_of: Option<(u64, u64)>,
}

impl CsvSink {
    pub(crate) fn create(
        path: PathBuf,
        header: &str,
        formatter: CsvFormatter,
    ) -> Result<CsvSink, WriteError> {
        Ok(CsvSink {
            file: CsvFile::create(path, header)?,
            buf: Vec::with_capacity(64 * 1024),
            formatter,
            prefix: Vec::with_capacity(48),
            prefix_of: None,
        })
    }
}

impl Sink for CsvSink {
    fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
        let b = &mut self.buf;
        match self.formatter {
            CsvFormatter::Fast => {
                if self.prefix_of != Some((tick, t.to_bits())) {
                    self.prefix.clear();
                    push_u64(&mut self.prefix, tick);
                    self.prefix.push(b',');
                    push_f64(&mut self.prefix, t);
                    self.prefix.push(b',');
                    self.prefix_of = Some((tick, t.to_bits()));
                }
                b.extend_from_slice(&self.prefix);
                push_u64(b, vehicle);
                for &x in fields {
                    b.push(b',');
                    push_f64(b, x);
                }
            }
            CsvFormatter::Std => {
                use std::io::Write as _;
                // Writing into a Vec cannot fail.
                let _ = write!(b, "{tick},{t},{vehicle}");
                for x in fields {
                    let _ = write!(b, ",{x}");
                }
            }
        }
        b.push(b'\n');
    }

    fn end_tick(&mut self, durable: bool) -> Result<(), WriteError> {
        let written = self.file.write_bytes(&self.buf);
        self.buf.clear();
        written?;
        if durable {
            self.file.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), WriteError> {
        self.file.flush()
    }

    fn finish(&mut self) -> Result<(), WriteError> {
        self.file.flush()
    }
}

/// `trajectory.parquet`.
pub(crate) struct ParquetSink {
    path: PathBuf,
    file: ParquetTrajectory,
}

impl ParquetSink {
    pub(crate) fn create(path: PathBuf, columns: &Columns) -> Result<ParquetSink, WriteError> {
        let file = ParquetTrajectory::create(&path, columns).map_err(|e| failed(&path, e))?;
        Ok(ParquetSink { path, file })
    }
}

/// A Parquet error as a [`WriteError`] naming the file.
fn failed(path: &Path, e: ParquetError) -> WriteError {
    let source = match e {
        ParquetError::External(e) => match e.downcast::<std::io::Error>() {
            Ok(io) => *io,
            Err(other) => std::io::Error::other(other),
        },
        other => std::io::Error::other(other.to_string()),
    };
    WriteError::new(path, source)
}

impl Sink for ParquetSink {
    fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
        self.file.row(tick, t, vehicle, fields);
    }

    fn end_tick(&mut self, _durable: bool) -> Result<(), WriteError> {
        // A Parquet file is readable only once its footer is written: flushing a row
        // group per tick would make it no more durable, only larger.
        self.file.end_tick().map_err(|e| failed(&self.path, e))
    }

    fn flush(&mut self) -> Result<(), WriteError> {
        Ok(())
    }

    fn finish(&mut self) -> Result<(), WriteError> {
        self.file.finish().map_err(|e| failed(&self.path, e))
    }
}
