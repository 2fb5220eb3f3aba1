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
//! file is readable only once its footer is written, so a crashed run loses its
//! trajectory (CSV keeps every flushed row: the lockstep default for that reason).
//! DOUBLE and FLOAT columns use BYTE_STREAM_SPLIT (their bytes grouped by significance,
//! which zstd compresses far better than plain doubles); the integers are delta-encoded.
//!
//! [`Precision::Float32`] (`[output] precision = "float32"`) is lossy: each data value is
//! rounded to the nearest `f32` (about 7 significant digits, a relative error of at most
//! 2^-24 = 6e-8), which halves what the low mantissa bits of doubles cost. `tick`, `t`,
//! `vehicle` and `lost` stay exact.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, Encoding, Type as Physical, ZstdLevel};
use parquet::column::reader::get_typed_column_reader;
use parquet::data_type::{DoubleType, FloatType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, Type};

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

/// `trajectory.parquet` being written.
pub struct ParquetTrajectory {
    writer: Option<SerializedFileWriter<File>>,
    names: Vec<String>,
    /// One buffer per column, in file order; integers kept as f64 until written (exact:
    /// ticks stay below 2^53).
    buffers: Vec<Vec<f64>>,
    rows: usize,
    precision: Precision,
    /// The group's rows in file order (vehicle-major), reused.
    order: Vec<u32>,
}

impl ParquetTrajectory {
    /// Creates (truncates) `path` for the rows of `columns`.
    pub fn create(
        path: &Path,
        columns: &Columns,
        precision: Precision,
    ) -> Result<ParquetTrajectory, ParquetError> {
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
        let schema = Type::group_type_builder("trajectory")
            .with_fields(fields)
            .build()?;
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
        let file = File::create(path)?;
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props.build()))?;
        Ok(ParquetTrajectory {
            writer: Some(writer),
            buffers: vec![Vec::with_capacity(ROW_GROUP_ROWS); names.len()],
            names,
            rows: 0,
            precision,
            order: Vec::with_capacity(ROW_GROUP_ROWS),
        })
    }

    /// Adds a row: the key, then the data columns in [`Columns`] order.
    pub fn row(&mut self, tick: u64, t: f64, vehicle: u64, fields: &[f64]) {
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
        Ok(())
    }

    fn write_group(&mut self) -> Result<(), ParquetError> {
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
        Ok(())
    }

    /// Writes the last row group and the footer.
    pub fn finish(&mut self) -> Result<(), ParquetError> {
        self.write_group()?;
        if let Some(writer) = self.writer.take() {
            writer.close()?;
        }
        Ok(())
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
}

/// Reads a whole `trajectory.parquet` (or any Parquet file with a trajectory's columns
/// as flat INT64 / DOUBLE columns, such as one written by pandas or polars).
pub fn read_parquet(path: &Path) -> Result<ParquetColumns, ParquetError> {
    let reader = SerializedFileReader::try_from(path)?;
    let meta = reader.metadata();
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
