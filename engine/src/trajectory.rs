//! Where the recorded rows go: a [`Sink`] takes each row as numbers (the key `tick, t,
//! vehicle` and the data columns in `cohort_runfolder::Columns` order, `lost` as 0/1)
//! and writes them in its format. [`CsvSink`] writes `trajectory.csv`: the rows of a tick
//! are formatted into one reused buffer ([`crate::numfmt`], no allocation per row) and
//! handed to the buffered file once per tick. [`ParquetSink`] writes
//! `trajectory.parquet` (`cohort_runfolder::parquet`).

use std::path::{Path, PathBuf};

use cohort_runfolder::Columns;
use cohort_runfolder::parquet::{ParquetError, ParquetTrajectory, Precision};

use crate::csvfile::{CsvFile, WriteError};
use crate::numfmt::{push_f64, push_f64_ryu, push_u64};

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
    /// zmij's shortest digits, laid out as `{}` lays them out ([`crate::numfmt`]).
    #[default]
    Fast,
    /// ryu's shortest digits, laid out alike (the fast writer before zmij).
    Ryu,
    /// `std::fmt`'s `{}` through `write!`.
    Std,
}

/// How the trajectory is written: the same bytes whichever is chosen (`cohort bench
/// record` compares them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterTuning {
    pub formatter: CsvFormatter,
    /// Format and write on a thread of its own ([`PipelinedSink`]; the default).
    pub pipelined: bool,
    /// With `pipelined`: gather non-durable ticks to [`BATCH_NUMBERS`] numbers before
    /// waking the writer thread (the default: the in-process engine outruns a writer woken
    /// every tick). Without: hand each tick over as it ends, so a process killed outright
    /// (a realtime recorder) loses only what the file's own buffer held.
    pub gather: bool,
}

impl Default for WriterTuning {
    fn default() -> Self {
        WriterTuning {
            formatter: CsvFormatter::Fast,
            pipelined: true,
            gather: true,
        }
    }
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

impl CsvSink {
    /// A row through a fast formatter: `tick,t,` formatted once per tick, the digits
    /// appended to the tick's buffer, room for the whole row reserved once.
    #[inline(always)]
    fn fast_row(
        &mut self,
        tick: u64,
        t: f64,
        vehicle: u64,
        fields: &[f64],
        push: fn(&mut Vec<u8>, f64),
    ) {
        if self.prefix_of != Some((tick, t.to_bits())) {
            self.prefix.clear();
            push_u64(&mut self.prefix, tick);
            self.prefix.push(b',');
            push(&mut self.prefix, t);
            self.prefix.push(b',');
            self.prefix_of = Some((tick, t.to_bits()));
        }
        let b = &mut self.buf;
        // Room for typical numbers (17 digits, a sign, a point, a few zeros); a longer
        // row grows the buffer as it goes.
        b.reserve(self.prefix.len() + 21 + 25 * fields.len());
        b.extend_from_slice(&self.prefix);
        push_u64(b, vehicle);
        for &x in fields {
            b.push(b',');
            push(b, x);
        }
        b.push(b'\n');
    }
}

impl Sink for CsvSink {
    fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
        match self.formatter {
            CsvFormatter::Fast => self.fast_row(tick, t, vehicle, fields, push_f64),
            CsvFormatter::Ryu => self.fast_row(tick, t, vehicle, fields, push_f64_ryu),
            CsvFormatter::Std => {
                use std::io::Write as _;
                let b = &mut self.buf;
                // Writing into a Vec cannot fail.
                let _ = write!(b, "{tick},{t},{vehicle}");
                for x in fields {
                    let _ = write!(b, ",{x}");
                }
                b.push(b'\n');
            }
        }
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
    pub(crate) fn create(
        path: PathBuf,
        columns: &Columns,
        precision: Precision,
    ) -> Result<ParquetSink, WriteError> {
        let file =
            ParquetTrajectory::create(&path, columns, precision).map_err(|e| failed(&path, e))?;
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

/// How many batches may wait for the writer thread before the simulation waits.
const PIPELINE_BATCHES: usize = 64;

/// How many numbers of non-durable ticks the simulation gathers before it hands them over
/// (64 KiB, a few ticks of a large fleet, tens of a small one): handing over every tick
/// woke the writer thread, which keeps up and sleeps in between, once a tick, a tenth of
/// the simulation thread's time at 64 vehicles.
const BATCH_NUMBERS: usize = 8 * 1024;

/// What the simulation hands the writer thread.
enum Batch {
    /// Whole ticks' rows, each `width` numbers: `tick, t, vehicle`, then the fields;
    /// `ends[i]`: where tick `i`'s rows end in `rows`. `durable`: the last tick is.
    Ticks {
        rows: Vec<f64>,
        ends: Vec<usize>,
        width: usize,
        durable: bool,
    },
    Flush,
    Finish,
}

/// A [`Sink`] that formats and writes on a thread of its own: the simulation copies each
/// row's numbers into a buffer and hands whole ticks over a bounded channel, a durable
/// tick at once, others once [`BATCH_NUMBERS`] have gathered (or each as it ends, without
/// [`WriterTuning::gather`]), so on two cores formatting overlaps the simulation. The same bytes as the sink it wraps, in
/// the same order. Durability is kept: `end_tick(durable = true)` (the lockstep recorder),
/// [`Sink::flush`] and [`Sink::finish`] return only once the writer has written (and
/// flushed) everything gathered before, and report its error. A write error of a
/// non-durable tick is reported by the next call that hands ticks over after it
/// happened, naming the file;
/// from then on every call reports it and nothing more is written.
pub(crate) struct PipelinedSink {
    to_writer: Option<std::sync::mpsc::SyncSender<Batch>>,
    /// The writer's answers: one per durable tick, flush and finish, and any error.
    replies: std::sync::mpsc::Receiver<Result<(), WriteError>>,
    /// Emptied batch buffers coming back for reuse (no allocation per batch).
    spare: std::sync::mpsc::Receiver<(Vec<f64>, Vec<usize>)>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The ticks gathered and not yet handed over.
    rows: Vec<f64>,
    ends: Vec<usize>,
    width: usize,
    /// Hand the gathered ticks over once they hold this many numbers.
    batch_numbers: usize,
    path: PathBuf,
}

/// A copy of `e` (an I/O error cannot be cloned): the same file, kind and message.
fn copy_error(e: &WriteError) -> WriteError {
    WriteError::new(
        &e.path,
        std::io::Error::new(e.source.kind(), e.source.to_string()),
    )
}

impl PipelinedSink {
    /// Moves `inner` (writing `path`) onto a writer thread; `gather` as
    /// [`WriterTuning::gather`].
    pub(crate) fn spawn(
        mut inner: Box<dyn Sink>,
        path: PathBuf,
        gather: bool,
    ) -> Result<PipelinedSink, WriteError> {
        use std::sync::mpsc;
        let (to_writer, batches) = mpsc::sync_channel::<Batch>(PIPELINE_BATCHES);
        let (reply, replies) = mpsc::channel();
        let (give_back, spare) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("trajectory-writer".into())
            .spawn(move || {
                let mut failed: Option<WriteError> = None;
                let answer = |r: Result<(), WriteError>| {
                    let _ = reply.send(r);
                };
                for batch in batches {
                    let result = match batch {
                        Batch::Ticks {
                            mut rows,
                            mut ends,
                            width,
                            durable,
                        } => {
                            let r = match &failed {
                                Some(e) => Err(copy_error(e)),
                                None => {
                                    let mut r = Ok(());
                                    let mut start = 0;
                                    for (i, &end) in ends.iter().enumerate() {
                                        for row in rows[start..end].chunks_exact(width) {
                                            inner.row(
                                                row[0] as u64,
                                                row[1],
                                                row[2] as u64,
                                                &row[3..],
                                            );
                                        }
                                        start = end;
                                        r = inner.end_tick(durable && i + 1 == ends.len());
                                        if r.is_err() {
                                            break;
                                        }
                                    }
                                    r
                                }
                            };
                            rows.clear();
                            ends.clear();
                            let _ = give_back.send((rows, ends));
                            match r {
                                // Non-durable ticks are not answered (the simulation does
                                // not wait), except with their first error.
                                Ok(()) if !durable => continue,
                                Err(_) if !durable && failed.is_some() => continue,
                                r => r,
                            }
                        }
                        Batch::Flush => match &failed {
                            Some(e) => Err(copy_error(e)),
                            None => inner.flush(),
                        },
                        Batch::Finish => {
                            let r = match &failed {
                                Some(e) => Err(copy_error(e)),
                                None => inner.finish(),
                            };
                            answer(r);
                            return;
                        }
                    };
                    if let Err(e) = &result
                        && failed.is_none()
                    {
                        failed = Some(copy_error(e));
                    }
                    answer(result);
                }
            })
            .map_err(|e| WriteError::new(&path, e))?;
        Ok(PipelinedSink {
            to_writer: Some(to_writer),
            replies,
            spare,
            thread: Some(thread),
            rows: Vec::new(),
            ends: Vec::new(),
            width: 0,
            batch_numbers: if gather { BATCH_NUMBERS } else { 0 },
            path,
        })
    }

    /// Hands `batch` over; `wait`: returns the writer's answer to it.
    fn send(&mut self, batch: Batch, wait: bool) -> Result<(), WriteError> {
        let sent = self
            .to_writer
            .as_ref()
            .is_some_and(|tx| tx.send(batch).is_ok());
        if !sent {
            return Err(self.stopped());
        }
        if wait {
            return self.replies.recv().unwrap_or_else(|_| Err(self.stopped()));
        }
        // An error of an earlier tick.
        match self.replies.try_recv() {
            Ok(r) => r,
            Err(_) => Ok(()),
        }
    }

    /// Hands the gathered ticks over, if any; `wait` as for [`PipelinedSink::send`] (the
    /// last tick is durable if `wait`).
    fn hand_over(&mut self, wait: bool) -> Result<(), WriteError> {
        if self.ends.is_empty() {
            return Ok(());
        }
        let (next_rows, next_ends) = self.spare.try_recv().unwrap_or_else(|_| {
            (
                Vec::with_capacity(self.rows.capacity()),
                Vec::with_capacity(self.ends.capacity()),
            )
        });
        let rows = std::mem::replace(&mut self.rows, next_rows);
        let ends = std::mem::replace(&mut self.ends, next_ends);
        let width = self.width.max(1);
        self.send(
            Batch::Ticks {
                rows,
                ends,
                width,
                durable: wait,
            },
            wait,
        )
    }

    /// The writer thread is gone (it panicked, or finished already).
    fn stopped(&self) -> WriteError {
        WriteError::new(
            &self.path,
            std::io::Error::other("the trajectory writer thread stopped"),
        )
    }
}

impl Sink for PipelinedSink {
    #[inline]
    fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
        self.width = 3 + fields.len();
        self.rows
            .extend_from_slice(&[tick as f64, t, vehicle as f64]);
        self.rows.extend_from_slice(fields);
    }

    fn end_tick(&mut self, durable: bool) -> Result<(), WriteError> {
        self.ends.push(self.rows.len());
        if durable || self.rows.len() >= self.batch_numbers {
            self.hand_over(durable)
        } else {
            Ok(())
        }
    }

    fn flush(&mut self) -> Result<(), WriteError> {
        self.hand_over(false)?;
        self.send(Batch::Flush, true)
    }

    fn finish(&mut self) -> Result<(), WriteError> {
        let r = self
            .hand_over(false)
            .and_then(|()| self.send(Batch::Finish, true));
        self.to_writer = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        r
    }
}

impl Drop for PipelinedSink {
    fn drop(&mut self) {
        // Unfinished (an aborted run): the writer writes what it has, then ends.
        if self.to_writer.is_some() {
            let _ = self.hand_over(false);
        }
        self.to_writer = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// Notes every call it gets.
    struct Calls(Arc<Mutex<Vec<String>>>);

    impl Sink for Calls {
        fn row(&mut self, tick: u64, _t: f64, vehicle: u64, fields: &[f64]) {
            self.0
                .lock()
                .unwrap()
                .push(format!("row {tick} {vehicle} {fields:?}"));
        }
        fn end_tick(&mut self, durable: bool) -> Result<(), WriteError> {
            self.0.lock().unwrap().push(format!("end {durable}"));
            Ok(())
        }
        fn flush(&mut self) -> Result<(), WriteError> {
            self.0.lock().unwrap().push("flush".into());
            Ok(())
        }
        fn finish(&mut self) -> Result<(), WriteError> {
            self.0.lock().unwrap().push("finish".into());
            Ok(())
        }
    }

    fn feed(sink: &mut dyn Sink, ticks: std::ops::Range<u64>, durable: bool) {
        for k in ticks {
            for j in 0..3 {
                sink.row(k, k as f64, j, &[k as f64, j as f64]);
            }
            sink.end_tick(durable).unwrap();
        }
    }

    #[test]
    fn the_writer_thread_gets_every_tick_as_the_sink_would_in_gathered_batches() {
        let direct = Arc::new(Mutex::new(Vec::new()));
        let mut sink = Calls(direct.clone());
        // Enough ticks for several batches and a partial one.
        let ticks = 0..(3 * BATCH_NUMBERS as u64 / 15 + 7);
        feed(&mut sink, ticks.clone(), false);
        sink.flush().unwrap();
        feed(&mut sink, 0..2, true);
        sink.finish().unwrap();

        let piped = Arc::new(Mutex::new(Vec::new()));
        let mut sink =
            PipelinedSink::spawn(Box::new(Calls(piped.clone())), PathBuf::from("t"), true).unwrap();
        feed(&mut sink, ticks, false);
        // Gathered, not yet handed over: the writer has not seen the last ticks.
        assert!(piped.lock().unwrap().len() < direct.lock().unwrap().len() - 10);
        sink.flush().unwrap();
        feed(&mut sink, 0..1, true);
        // A durable tick is written before end_tick returns.
        assert_eq!(piped.lock().unwrap().last().unwrap(), "end true");
        feed(&mut sink, 1..2, true);
        sink.finish().unwrap();
        assert_eq!(*piped.lock().unwrap(), *direct.lock().unwrap());
    }

    #[test]
    fn without_gathering_every_tick_is_handed_over_as_it_ends() {
        let piped = Arc::new(Mutex::new(Vec::new()));
        let mut sink =
            PipelinedSink::spawn(Box::new(Calls(piped.clone())), PathBuf::from("t"), false)
                .unwrap();
        for k in 0..5 {
            feed(&mut sink, k..k + 1, false);
            assert!(
                sink.rows.is_empty() && sink.ends.is_empty(),
                "tick {k} kept"
            );
        }
        sink.finish().unwrap();
        // Three rows and an end a tick, then the finish.
        assert_eq!(piped.lock().unwrap().len(), 5 * 4 + 1);
    }

    #[test]
    fn an_unfinished_pipelined_sink_writes_what_it_gathered_when_dropped() {
        let piped = Arc::new(Mutex::new(Vec::new()));
        let mut sink =
            PipelinedSink::spawn(Box::new(Calls(piped.clone())), PathBuf::from("t"), true).unwrap();
        feed(&mut sink, 0..3, false);
        drop(sink);
        let calls = piped.lock().unwrap();
        assert_eq!(calls.len(), 3 * 4, "{calls:?}");
        assert_eq!(calls.last().unwrap(), "end false");
    }
}
