//! `trajectory.parquet`: the columns of `trajectory.csv` ([`Columns`]) in a columnar,
//! zstd-compressed file that pandas, polars and DuckDB read as it is. `tick`,
//! `vehicle` and `lost` are INT64, every other column DOUBLE (or, with
//! [`Precision::Float32`], `t` DOUBLE and the data columns FLOAT), all REQUIRED.
//!
//! Row order: within each row group the rows are **vehicle-major**: every tick of the
//! group for vehicle 0 (the leader), then every tick for vehicle 1, and so on; the row
//! groups follow each other in time (each holds whole ticks). So each column chunk is a
//! few smooth time series, which BYTE_STREAM_SPLIT + zstd compresses far better than the
//! CSV's interleaving of 65 vehicles (sim2-novel-64: about 1.3x smaller, losslessly). A
//! reader that wants the CSV's order sorts by `tick, vehicle` ([`read_parquet`] does).
//!
//! Written with the `parquet` crate's low-level column writers (no Arrow: a fraction of
//! the build). Rows are buffered per column and written as a row group every
//! [`ROW_GROUP_ROWS`] rows (at a tick's end) and at [`ParquetTrajectory::finish`]; the
//! file is readable only once its footer is written, so a run killed outright loses its
//! trajectory (CSV keeps every flushed row: the lockstep default for that reason).
//!
//! A file that cannot be finished is closed over what it has. When a write fails (a
//! full disk), the file is cut back to the row groups written whole and a footer over
//! them is written (the cut frees the room a footer needs); dropped without
//! [`ParquetTrajectory::finish`], it is finished with every whole tick buffered. Either
//! way the footer says why in its key-value metadata ([`INCOMPLETE_KEY`]), and
//! [`read_parquet`] hands that on ([`ParquetColumns::incomplete`]). Where not even that
//! can be written, a text file beside it ([`incomplete_marker`]) says why, and
//! [`read_parquet`] refuses the file with that text.
//! DOUBLE and FLOAT columns use BYTE_STREAM_SPLIT (their bytes grouped by significance,
//! which zstd compresses far better than plain doubles); the integers are delta-encoded.
//!
//! [`Precision::Float32`] (`[output] precision = "float32"`) is lossy: each data value is
//! rounded to the nearest `f32` (about 7 significant digits, a relative error of at most
//! 2^-24 = 6e-8), which halves what the low mantissa bits of doubles cost. `tick`, `t`,
//! `vehicle` and `lost` stay exact.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, Encoding, Type as Physical, ZstdLevel};
use parquet::column::reader::get_typed_column_reader;
use parquet::data_type::{DoubleType, FloatType, Int64Type};
use parquet::file::metadata::{
    FileMetaData, KeyValue, ParquetMetaData, ParquetMetaDataWriter, RowGroupMetaData,
};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, SchemaDescriptor, Type};

use crate::columns::{Columns, KEY_COLUMNS, LOST};

/// Rows per row group (about 16 MB of buffered columns for a dynamic unicycle run).
pub const ROW_GROUP_ROWS: usize = 128 * 1024;
/// zstd's level: 3 is its default, fast and within a few percent of the higher ones
/// on this data.
const ZSTD_LEVEL: i32 = 3;

/// A `parquet` crate error, or a file whose layout is not a trajectory's.
pub type ParquetError = parquet::errors::ParquetError;

/// Whether column `name` holds integers.
fn is_integer(name: &str) -> bool {
    name == "tick" || name == "vehicle" || name == LOST
}

/// How the data columns' values are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// DOUBLE: the run's numbers exactly (the default).
    #[default]
    Float64,
    /// FLOAT: each value rounded to the nearest `f32` (lossy; `t` stays DOUBLE).
    Float32,
}

/// The physical type of column `name`.
fn physical(name: &str, precision: Precision) -> Physical {
    if is_integer(name) {
        Physical::INT64
    } else if name == "t" || precision == Precision::Float64 {
        Physical::DOUBLE
    } else {
        Physical::FLOAT
    }
}

/// The footer's key-value metadata of a file closed without a clean finish: why, and
/// the last tick it holds.
pub const INCOMPLETE_KEY: &str = "cohort.incomplete";

/// The text file that says why `path` could not be closed into a readable file:
/// `trajectory.parquet.incomplete` beside `trajectory.parquet`.
pub fn incomplete_marker(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".incomplete");
    path.with_file_name(name)
}

/// What a trajectory is written to: a file, or (in tests) anything that can be cut
/// back after a failed write.
pub trait Target: Write + Send {
    /// Keeps the first `len` bytes written and writes on from there.
    fn truncate(&mut self, len: u64) -> io::Result<()>;
}

impl Target for File {
    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)?;
        self.seek(SeekFrom::Start(len)).map(|_| ())
    }
}

/// The target behind the `parquet` crate's writer: once the file is closed by hand
/// ([`ParquetTrajectory`]'s salvage), whatever that writer still holds buffered is
/// dropped rather than written after the footer.
struct Guarded<W> {
    target: W,
    closed: bool,
}

impl<W: Write> Write for Guarded<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.closed {
            return Ok(buf.len());
        }
        self.target.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.closed {
            return Ok(());
        }
        self.target.flush()
    }
}

impl<W: Target> Guarded<W> {
    /// Cuts the file back to `len` bytes, writes `footer` there, and closes it.
    fn close_at(&mut self, len: u64, footer: &[u8]) -> io::Result<()> {
        self.closed = true;
        self.target.truncate(len)?;
        self.target.write_all(footer)?;
        self.target.flush()
    }
}

/// `trajectory.parquet` being written (to a [`File`], or any [`Target`]).
pub struct ParquetTrajectory<W: Target = File> {
    writer: Option<SerializedFileWriter<Guarded<W>>>,
    schema: Arc<SchemaDescriptor>,
    names: Vec<String>,
    /// One buffer per column, in file order; integers kept as f64 until written (exact:
    /// ticks stay below 2^53).
    buffers: Vec<Vec<f64>>,
    rows: usize,
    /// The buffered rows of whole ticks (those before the last [`Self::end_tick`]).
    whole_rows: usize,
    precision: Precision,
    /// The group's rows in file order (vehicle-major), reused.
    order: Vec<u32>,
    /// The row groups in the target whole (written and flushed), where they end, and
    /// the last tick they hold: what a salvage keeps.
    written: Vec<RowGroupMetaData>,
    written_bytes: u64,
    last_tick: Option<u64>,
    /// Where to say why, if the file cannot be closed at all.
    marker: Option<PathBuf>,
    /// Why the file was closed early (a failed write): [`Self::finish`] reports it.
    failed: Option<String>,
}

impl ParquetTrajectory<File> {
    /// Creates (truncates) `path` for the rows of `columns`, and removes a stale
    /// [`incomplete_marker`] of it.
    pub fn create(
        path: &Path,
        columns: &Columns,
        precision: Precision,
    ) -> Result<ParquetTrajectory<File>, ParquetError> {
        let marker = incomplete_marker(path);
        match std::fs::remove_file(&marker) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e.into()),
            _ => {}
        }
        let file = File::create(path)?;
        ParquetTrajectory::to_target(file, Some(marker), columns, precision)
    }
}

impl<W: Target> ParquetTrajectory<W> {
    /// Writes the rows of `columns` to `target`; `marker` is the file to write why it
    /// could not be closed, if it comes to that.
    pub fn to_target(
        target: W,
        marker: Option<PathBuf>,
        columns: &Columns,
        precision: Precision,
    ) -> Result<ParquetTrajectory<W>, ParquetError> {
        let names: Vec<String> = columns.names().map(str::to_string).collect();
        let fields = names
            .iter()
            .map(|n| {
                Type::primitive_type_builder(n, physical(n, precision))
                    .with_repetition(parquet::basic::Repetition::REQUIRED)
                    .build()
                    .map(Arc::new)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let schema = Arc::new(
            Type::group_type_builder("trajectory")
                .with_fields(fields)
                .build()?,
        );
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL)?))
            .set_dictionary_enabled(false)
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_created_by(format!("cohort {}", env!("CARGO_PKG_VERSION")));
        for n in &names {
            let encoding = if is_integer(n) {
                Encoding::DELTA_BINARY_PACKED
            } else {
                Encoding::BYTE_STREAM_SPLIT
            };
            props = props.set_column_encoding(ColumnPath::from(n.as_str()), encoding);
        }
        let target = Guarded {
            target,
            closed: false,
        };
        let mut writer =
            SerializedFileWriter::new(target, schema.clone(), Arc::new(props.build()))?;
        // The leading magic in the target: a salvage keeps it.
        writer.flush()?;
        let written_bytes = writer.bytes_written() as u64;
        Ok(ParquetTrajectory {
            writer: Some(writer),
            schema: Arc::new(SchemaDescriptor::new(schema)),
            buffers: vec![Vec::with_capacity(ROW_GROUP_ROWS); names.len()],
            names,
            rows: 0,
            whole_rows: 0,
            precision,
            order: Vec::with_capacity(ROW_GROUP_ROWS),
            written: Vec::new(),
            written_bytes,
            last_tick: None,
            marker,
            failed: None,
        })
    }

    /// Adds a row: the key, then the data columns in [`Columns`] order. Dropped once
    /// the file is closed (after a failed write).
    pub fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
        if self.writer.is_none() {
            return;
        }
        let key = [tick as f64, t, vehicle as f64];
        for (buf, &x) in self.buffers.iter_mut().zip(key.iter().chain(fields)) {
            buf.push(x);
        }
        self.rows += 1;
    }

    /// At a tick's end: writes a row group once enough rows are buffered.
    pub fn end_tick(&mut self) -> Result<(), ParquetError> {
        if self.rows >= ROW_GROUP_ROWS {
            self.write_group()?;
        }
        self.whole_rows = self.rows;
        Ok(())
    }

    /// The bytes of the row groups written whole so far.
    pub fn bytes_written(&self) -> u64 {
        self.written_bytes
    }

    /// Writes the buffered rows as a row group; on failure, closes the file over the
    /// groups before it ([`Self::salvage`]).
    fn write_group(&mut self) -> Result<(), ParquetError> {
        self.try_write_group().inspect_err(|e| self.salvage(e))
    }

    fn try_write_group(&mut self) -> Result<(), ParquetError> {
        if self.rows == 0 {
            return Ok(());
        }
        let writer = self
            .writer
            .as_mut()
            .ok_or_else(|| ParquetError::General("the file is closed".into()))?;
        let mut group = writer.next_row_group()?;
        // Vehicle-major: a stable sort by vehicle keeps each vehicle's ticks in order.
        let vehicles = &self.buffers[2]; // KEY_COLUMNS: tick, t, vehicle
        let last_tick = self.buffers[0].last().map(|&t| t as u64);
        self.order.clear();
        self.order.extend(0..self.rows as u32);
        self.order.sort_by_key(|&i| vehicles[i as usize] as u64);
        let order = &self.order;
        let mut ints: Vec<i64> = Vec::with_capacity(self.rows);
        let mut doubles: Vec<f64> = Vec::with_capacity(self.rows);
        let mut floats: Vec<f32> = Vec::new();
        for (name, buf) in self.names.iter().zip(&mut self.buffers) {
            let mut column = group
                .next_column()?
                .ok_or_else(|| ParquetError::General(format!("no column {name}")))?;
            let values = order.iter().map(|&i| buf[i as usize]);
            match physical(name, self.precision) {
                Physical::INT64 => {
                    ints.clear();
                    ints.extend(values.map(|x| x as i64));
                    column.typed::<Int64Type>().write_batch(&ints, None, None)?;
                }
                Physical::FLOAT => {
                    floats.clear();
                    floats.extend(values.map(|x| x as f32));
                    column
                        .typed::<FloatType>()
                        .write_batch(&floats, None, None)?;
                }
                _ => {
                    doubles.clear();
                    doubles.extend(values);
                    column
                        .typed::<DoubleType>()
                        .write_batch(&doubles, None, None)?;
                }
            }
            column.close()?;
            buf.clear();
        }
        group.close()?;
        self.rows = 0;
        // In the target, not only in the writer's buffer, before it counts as written.
        writer.flush()?;
        let group = writer.flushed_row_groups().last().cloned();
        self.written.extend(group);
        self.written_bytes = writer.bytes_written() as u64;
        self.last_tick = last_tick.or(self.last_tick);
        Ok(())
    }

    /// Writes the last row group and the footer; an error if a failed write closed the
    /// file early.
    pub fn finish(&mut self) -> Result<(), ParquetError> {
        if let Some(why) = &self.failed {
            return Err(ParquetError::General(format!(
                "the file was closed early: {why}"
            )));
        }
        self.write_group()?;
        if let Some(writer) = self.writer.as_mut() {
            if let Err(e) = writer.finish() {
                self.salvage(&e);
                return Err(e);
            }
            self.writer = None;
        }
        Ok(())
    }

    /// What the footer of a file closed without a clean finish says, holding the ticks
    /// up to `last`.
    fn incomplete_note(why: &str, last: Option<u64>) -> String {
        let upto = last.map_or_else(|| "no rows".to_string(), |k| format!("the ticks up to {k}"));
        format!("{why}; the file holds {upto}")
    }

    /// After a failed write: cuts the file back to the row groups written whole and
    /// writes a footer over them; if even that fails, writes the [`incomplete_marker`].
    fn salvage(&mut self, error: &ParquetError) {
        let Some(mut writer) = self.writer.take() else {
            return;
        };
        self.failed = Some(error.to_string());
        // Rows that can never be written: later ticks find nothing to write.
        for buf in &mut self.buffers {
            buf.clear();
        }
        self.rows = 0;
        self.whole_rows = 0;
        let note = Self::incomplete_note(&format!("writing it failed ({error})"), self.last_tick);
        let footer = self.footer(writer.properties(), &note);
        let closed = footer.and_then(|bytes| {
            writer
                .inner_mut()
                .close_at(self.written_bytes, &bytes)
                .map_err(ParquetError::from)
        });
        // Whatever the writer still buffers goes nowhere now (the target is closed).
        drop(writer);
        if let Err(e) = closed {
            self.mark_incomplete(&format!(
                "{note}, but it could not be closed ({e}): it has no footer, and no \
                 Parquet reader can read it"
            ));
        }
    }

    /// A footer over the row groups written whole, noting `note` (no page index: a
    /// reader does not need one).
    fn footer(&self, props: &WriterProperties, note: &str) -> Result<Vec<u8>, ParquetError> {
        let rows = self.written.iter().map(RowGroupMetaData::num_rows).sum();
        let file = FileMetaData::new(
            props.writer_version().as_num(),
            rows,
            Some(props.created_by().to_string()),
            Some(vec![KeyValue::new(
                INCOMPLETE_KEY.to_string(),
                note.to_string(),
            )]),
            self.schema.clone(),
            None,
        );
        let meta = ParquetMetaData::new(file, self.written.clone());
        let mut bytes = Vec::new();
        ParquetMetaDataWriter::new(&mut bytes, &meta)
            .with_preserve_page_index_locations(false)
            .finish()?;
        Ok(bytes)
    }

    /// Best effort: the marker says why; an empty one at least says that (creating a
    /// file takes no data blocks on a full disk).
    fn mark_incomplete(&self, why: &str) {
        if let Some(marker) = &self.marker
            && std::fs::write(marker, format!("{why}\n")).is_err()
        {
            let _ = File::create(marker);
        }
    }
}

impl<W: Target> Drop for ParquetTrajectory<W> {
    /// Unfinished (a run that stopped without [`ParquetTrajectory::finish`]): finishes
    /// the file with every whole tick buffered, noting so in the footer.
    fn drop(&mut self) {
        let Some(writer) = self.writer.as_mut() else {
            return;
        };
        let last = (self.whole_rows.checked_sub(1))
            .map(|i| self.buffers[0][i] as u64)
            .or(self.last_tick);
        let note = Self::incomplete_note("closed without a clean finish", last);
        writer.append_key_value_metadata(KeyValue::new(INCOMPLETE_KEY.to_string(), note));
        for buf in &mut self.buffers {
            buf.truncate(self.whole_rows);
        }
        self.rows = self.whole_rows;
        let _ = self.finish();
    }
}

/// A `trajectory.parquet` read back: its [`Columns`] and every column's values (FLOAT
/// columns widened to `f64`), the rows in the CSV's order (by `tick`, then `vehicle`),
/// `values[0]` is `tick`, `values[1]` `t`, `values[2]` `vehicle`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParquetColumns {
    pub columns: Columns,
    /// Every column name, `tick` first.
    pub names: Vec<String>,
    pub values: Vec<Vec<f64>>,
    /// Why the file ends early, if it was closed without a clean finish
    /// ([`INCOMPLETE_KEY`]).
    pub incomplete: Option<String>,
}

/// Reads a whole `trajectory.parquet` (or any Parquet file with a trajectory's columns
/// as flat INT64 / DOUBLE columns, such as one written by pandas or polars). A file
/// with an [`incomplete_marker`] is refused with the marker's text.
pub fn read_parquet(path: &Path) -> Result<ParquetColumns, ParquetError> {
    let marker = incomplete_marker(path);
    if marker.exists() {
        // The marker is a line or two; a few KB of it at most.
        let mut why = String::new();
        if let Ok(file) = File::open(&marker) {
            let _ = std::io::Read::read_to_string(&mut std::io::Read::take(file, 4096), &mut why);
        }
        let why = why.trim();
        let why = if why.is_empty() {
            "no reason given"
        } else {
            why
        };
        return Err(ParquetError::General(format!(
            "{} is incomplete ({}): {why}",
            path.display(),
            marker.display()
        )));
    }
    let reader = SerializedFileReader::try_from(path)?;
    let meta = reader.metadata();
    let incomplete = meta
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|kv| kv.key == INCOMPLETE_KEY))
        .map(|kv| kv.value.clone().unwrap_or_default());
    let schema = meta.file_metadata().schema_descr();
    let names: Vec<String> = schema.columns().iter().map(|c| c.path().string()).collect();
    let columns = Columns::parse(&names).map_err(|e| ParquetError::General(e.to_string()))?;
    let rows = usize::try_from(meta.file_metadata().num_rows()).unwrap_or(0);
    let mut values: Vec<Vec<f64>> = vec![Vec::with_capacity(rows); names.len()];
    for g in 0..reader.num_row_groups() {
        let group = reader.get_row_group(g)?;
        let n = usize::try_from(group.metadata().num_rows()).unwrap_or(0);
        for (c, out) in values.iter_mut().enumerate() {
            let desc = schema.column(c);
            let reader = group.get_column_reader(c)?;
            let mut defs = Vec::new();
            match desc.physical_type() {
                Physical::DOUBLE => {
                    let mut r = get_typed_column_reader::<DoubleType>(reader);
                    let mut v = Vec::with_capacity(n);
                    r.read_records(n, Some(&mut defs), None, &mut v)?;
                    ensure_complete(&names[c], v.len(), n)?;
                    out.extend_from_slice(&v);
                }
                Physical::FLOAT => {
                    let mut r = get_typed_column_reader::<FloatType>(reader);
                    let mut v = Vec::with_capacity(n);
                    r.read_records(n, Some(&mut defs), None, &mut v)?;
                    ensure_complete(&names[c], v.len(), n)?;
                    out.extend(v.iter().map(|&x| f64::from(x)));
                }
                Physical::INT64 => {
                    let mut r = get_typed_column_reader::<Int64Type>(reader);
                    let mut v = Vec::with_capacity(n);
                    r.read_records(n, Some(&mut defs), None, &mut v)?;
                    ensure_complete(&names[c], v.len(), n)?;
                    out.extend(v.iter().map(|&x| x as f64));
                }
                other => {
                    return Err(ParquetError::General(format!(
                        "column {} is {other}, not INT64, DOUBLE or FLOAT",
                        names[c]
                    )));
                }
            }
        }
    }
    debug_assert_eq!(
        names.len(),
        KEY_COLUMNS.len() + columns.data_columns().count()
    );
    tick_order(&names, &mut values);
    Ok(ParquetColumns {
        columns,
        names,
        values,
        incomplete,
    })
}

/// Puts the rows in the CSV's order, by `tick` then `vehicle` (a trajectory.parquet's row
/// groups are vehicle-major); stable, and nothing to do for a file already in that order.
fn tick_order(names: &[String], values: &mut [Vec<f64>]) {
    let column = |name: &str| names.iter().position(|n| n == name);
    let (Some(tick), Some(vehicle)) = (column("tick"), column("vehicle")) else {
        return;
    };
    let key = |i: usize| (values[tick][i], values[vehicle][i]);
    let rows = values[tick].len();
    if (1..rows).all(|i| key(i - 1) <= key(i)) {
        return;
    }
    let mut order: Vec<usize> = (0..rows).collect();
    order.sort_by(|&a, &b| {
        key(a)
            .partial_cmp(&key(b))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for column in values.iter_mut() {
        *column = order.iter().map(|&i| column[i]).collect();
    }
}

/// A column with nulls (fewer values than rows) is not a trajectory's.
fn ensure_complete(name: &str, got: usize, rows: usize) -> Result<(), ParquetError> {
    if got == rows {
        Ok(())
    } else {
        Err(ParquetError::General(format!(
            "column {name} has {got} values in a row group of {rows} rows (nulls?)"
        )))
    }
}
