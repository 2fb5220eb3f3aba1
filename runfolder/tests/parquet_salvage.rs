//! A `trajectory.parquet` that cannot be finished is still read: after a failed write
//! (a disk that fills up, played by a target that takes only so many bytes) the file is
//! closed over the row groups written whole; dropped unfinished, over every whole tick;
//! where even the footer cannot be written, a marker says why and the reader says so.
//! The negative controls: a file cut where the write failed (what the writer used to
//! leave) is unreadable, and a clean finish notes nothing.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use cohort_runfolder::parquet::{
    ParquetTrajectory, Precision, ROW_GROUP_ROWS, Target, incomplete_marker, read_parquet,
};
use cohort_runfolder::{Columns, ModelKind};

/// A file on a disk of `capacity` bytes: writes past it fail as a full disk does, and
/// cutting the file back frees the room again.
struct SmallDisk {
    file: File,
    len: u64,
    capacity: u64,
}

impl SmallDisk {
    fn create(path: &Path, capacity: u64) -> SmallDisk {
        SmallDisk {
            file: File::create(path).expect("create"),
            len: 0,
            capacity,
        }
    }
}

impl Write for SmallDisk {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let room = self.capacity.saturating_sub(self.len) as usize;
        if room == 0 {
            return Err(io::Error::new(
                io::ErrorKind::StorageFull,
                "No space left on device",
            ));
        }
        let n = self.file.write(&buf[..buf.len().min(room)])?;
        self.len += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Target for SmallDisk {
    fn truncate(&mut self, len: u64) -> io::Result<()> {
        Target::truncate(&mut self.file, len)?;
        self.len = len;
        Ok(())
    }
}

fn columns() -> Columns {
    Columns {
        model: ModelKind::SingleIntegrator,
        lost: false,
        extras: Vec::new(),
    }
}

/// Two vehicles (and the leader): three rows a tick.
const ROWS_PER_TICK: u64 = 3;

/// The ticks that fill `groups` row groups and a bit.
fn ticks_for(groups: usize) -> u64 {
    (groups * ROW_GROUP_ROWS) as u64 / ROWS_PER_TICK + 1000
}

/// Writes tick `k`'s rows; `Err` once a write failed.
fn tick<W: Target>(p: &mut ParquetTrajectory<W>, k: u64) -> Result<(), String> {
    for j in 0..ROWS_PER_TICK {
        let x = k as f64 * 0.001 + j as f64;
        p.row(k, k as f64 * 0.001, j, &[x, 0.5, x, 0.0, 0.0]);
    }
    p.end_tick().map_err(|e| e.to_string())
}

struct Scratch {
    _tmp: tempfile::TempDir,
    path: PathBuf,
}

fn scratch() -> Scratch {
    let tmp = tempfile::tempdir().expect("temp dir");
    Scratch {
        path: tmp.path().join("trajectory.parquet"),
        _tmp: tmp,
    }
}

fn disk(path: &Path, capacity: u64) -> ParquetTrajectory<SmallDisk> {
    ParquetTrajectory::to_target(
        SmallDisk::create(path, capacity),
        Some(incomplete_marker(path)),
        &columns(),
        Precision::Float64,
    )
    .expect("create")
}

/// The bytes of the first `groups` row groups and the last tick they hold, from a run
/// on a disk with room (the data is the same every time).
fn after_groups(groups: usize) -> (u64, u64) {
    let s = scratch();
    let mut p = disk(&s.path, u64::MAX);
    let mut bytes = p.bytes_written();
    let mut seen = 0;
    for k in 0.. {
        tick(&mut p, k).expect("room");
        if p.bytes_written() != bytes {
            bytes = p.bytes_written();
            seen += 1;
            if seen == groups {
                return (bytes, k);
            }
        }
    }
    unreachable!()
}

/// Writes ticks until one fails; returns its error.
fn until_full(p: &mut ParquetTrajectory<SmallDisk>, ticks: u64) -> String {
    for k in 0..ticks {
        if let Err(e) = tick(p, k) {
            return e;
        }
    }
    p.finish().expect_err("the disk is full").to_string()
}

#[test]
fn a_failed_write_leaves_the_row_groups_before_it_readable() {
    let (two, last) = after_groups(2);
    let s = scratch();
    // Room for two groups and a little of the third (a group is far larger than 8 KiB),
    // which is room for the footer once the third is cut off.
    let mut p = disk(&s.path, two + 8192);
    let e = until_full(&mut p, ticks_for(4));
    assert!(e.contains("No space left on device"), "{e}");
    // Later rows and calls change nothing, and say the file is closed.
    assert!(tick(&mut p, 10_000_000).is_ok());
    assert!(p.finish().is_err());
    drop(p);
    let read = read_parquet(&s.path).unwrap_or_else(|e| panic!("{e}"));
    let rows = read.values[0].len();
    // Whole groups only: a group closes at the end of the tick that fills it, so two
    // hold every row of ticks 0..=last.
    assert_eq!(rows as u64, (last + 1) * ROWS_PER_TICK, "whole groups only");
    assert!(rows >= 2 * ROW_GROUP_ROWS, "{rows}");
    assert_eq!(read.values[0][rows - 1], last as f64);
    // In the CSV's order, every row of every tick up to the last one.
    assert_eq!(read.values[0][0], 0.0);
    assert_eq!(read.values[2][..3], [0.0, 1.0, 2.0]);
    let note = read.incomplete.expect("the footer says why");
    assert!(note.contains("writing it failed"), "{note}");
    assert!(note.contains("No space left on device"), "{note}");
    assert!(note.contains(&format!("the ticks up to {last}")), "{note}");
    assert!(!incomplete_marker(&s.path).exists());

    // The negative control: the file as the failed write left it, cut at the full
    // disk, is no Parquet file.
    let cut = scratch();
    let mut bytes = std::fs::read(&s.path).expect("read");
    bytes.truncate(two as usize);
    std::fs::write(&cut.path, &bytes).expect("write");
    assert!(read_parquet(&cut.path).is_err());
}

#[test]
fn a_failed_first_group_leaves_an_empty_readable_file() {
    let (one, _) = after_groups(1);
    let s = scratch();
    // Room for most of the first group, and for a footer once that is cut.
    let mut p = disk(&s.path, one - 100);
    until_full(&mut p, ticks_for(1));
    drop(p);
    let read = read_parquet(&s.path).unwrap_or_else(|e| panic!("{e}"));
    assert!(read.values.iter().all(Vec::is_empty));
    let note = read.incomplete.expect("noted");
    assert!(note.contains("the file holds no rows"), "{note}");
}

#[test]
fn a_file_that_cannot_be_closed_is_marked_and_refused() {
    let (one, _) = after_groups(1);
    let s = scratch();
    // Room for one group and ten bytes: not for a footer, even after the cut.
    let mut p = disk(&s.path, one + 10);
    let e = until_full(&mut p, ticks_for(3));
    drop(p);
    let marker = incomplete_marker(&s.path);
    let text = std::fs::read_to_string(&marker).expect("the marker");
    assert!(text.contains(&e), "{text}");
    assert!(text.contains("no Parquet reader can read it"), "{text}");
    let err = read_parquet(&s.path).expect_err("refused").to_string();
    assert!(err.contains("is incomplete"), "{err}");
    assert!(err.contains("trajectory.parquet.incomplete"), "{err}");
    assert!(err.contains("no Parquet reader can read it"), "{err}");
    // A new file in its place removes the stale marker.
    let mut p = ParquetTrajectory::create(&s.path, &columns(), Precision::Float64).expect("create");
    assert!(!marker.exists());
    tick(&mut p, 0).expect("room");
    p.finish().expect("finish");
    assert!(read_parquet(&s.path).expect("read").incomplete.is_none());
}

#[test]
fn an_unfinished_file_is_closed_over_its_whole_ticks() {
    let s = scratch();
    let mut p = ParquetTrajectory::create(&s.path, &columns(), Precision::Float64).expect("create");
    let ticks = ticks_for(1);
    for k in 0..ticks {
        tick(&mut p, k).expect("room");
    }
    // Half a tick more, then the writer goes away unfinished.
    p.row(ticks, 0.0, 0, &[0.0; 5]);
    drop(p);
    let read = read_parquet(&s.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(read.values[0].len() as u64, ticks * ROWS_PER_TICK);
    assert_eq!(read.values[0].last(), Some(&((ticks - 1) as f64)));
    let note = read.incomplete.expect("noted");
    assert!(note.contains("closed without a clean finish"), "{note}");
    assert!(
        note.contains(&format!("the ticks up to {}", ticks - 1)),
        "{note}"
    );

    // The negative control: a clean finish notes nothing.
    let mut p = ParquetTrajectory::create(&s.path, &columns(), Precision::Float64).expect("create");
    for k in 0..10 {
        tick(&mut p, k).expect("room");
    }
    p.finish().expect("finish");
    drop(p);
    let read = read_parquet(&s.path).expect("read");
    assert_eq!(read.values[0].len(), 30);
    assert_eq!(read.incomplete, None);
}
