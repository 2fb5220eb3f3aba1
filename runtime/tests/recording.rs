//! The trajectory writers: the fast CSV formatter writes the very bytes of the `std::fmt`
//! one on real runs of every model (with `lost` and extra columns), and
//! `trajectory.parquet` holds exactly the CSV's numbers.

use std::path::Path;

use cohort_engine::{CsvFormatter, Model, Overrides, WriterTuning};
use cohort_runtime::{Options, run_in_process_opts};
use cohort_scenario::OutputFormat;

fn model(name: &str, duration: f64, format: OutputFormat) -> Model {
    Model::load_with(
        name,
        &Overrides {
            duration: Some(duration),
            record_every: Some(1),
            format: Some(format),
            ..Overrides::default()
        },
    )
    .expect("built-in loads")
}

fn run(m: &Model, dir: &Path, formatter: CsvFormatter) {
    let options = Options {
        writer: WriterTuning {
            formatter,
            ..WriterTuning::default()
        },
        ..Options::default()
    };
    let s = run_in_process_opts(m, dir, &options, &mut |_, _| {}, &mut |_| {}).expect("runs");
    assert_eq!(s.outcome, "completed");
}

/// Every model, `lost` (faults-vehicle-loss) and extra columns (sim3-adaptive).
const SCENARIOS: [(&str, f64); 5] = [
    ("ex3.1-first-order", 2.0),
    ("ex3.2-double-integrator", 2.0),
    ("sim2-novel", 1.0),
    ("sim3-adaptive", 0.5),
    ("faults-vehicle-loss", 3.0),
];

#[test]
fn the_fast_csv_formatter_writes_the_bytes_of_std_fmt() {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, duration) in SCENARIOS {
        let m = model(name, duration, OutputFormat::Csv);
        let std = dir.path().join("std");
        run(&m, &std, CsvFormatter::Std);
        let b = std::fs::read(std.join("trajectory.csv")).expect("csv");
        for formatter in [CsvFormatter::Fast, CsvFormatter::Ryu] {
            let fast = dir.path().join("fast");
            run(&m, &fast, formatter);
            let a = std::fs::read(fast.join("trajectory.csv")).expect("csv");
            assert!(a.len() > 1000, "{name}: a real trajectory");
            assert!(a == b, "{name}: {formatter:?} differs from std::fmt");
        }
    }
}

/// A CSV's rows as numbers.
fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|f| f.parse().expect("number")).collect())
        .collect();
    (header, rows)
}

#[test]
fn parquet_holds_exactly_the_csv_numbers() {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, duration) in SCENARIOS {
        let csv_dir = dir.path().join(format!("{name}-csv"));
        let pq_dir = dir.path().join(format!("{name}-parquet"));
        run(
            &model(name, duration, OutputFormat::Csv),
            &csv_dir,
            CsvFormatter::Fast,
        );
        run(
            &model(name, duration, OutputFormat::Parquet),
            &pq_dir,
            CsvFormatter::Fast,
        );
        assert!(
            !pq_dir.join("trajectory.csv").exists(),
            "{name}: one format"
        );
        let (header, rows) = csv_rows(&csv_dir.join("trajectory.csv"));
        let read = cohort_runfolder::parquet::read_parquet(&pq_dir.join("trajectory.parquet"))
            .expect("the parquet file reads back");
        assert_eq!(read.names, header, "{name}: the same columns");
        assert_eq!(read.values[0].len(), rows.len(), "{name}: the same rows");
        for (c, column) in read.values.iter().enumerate() {
            for (i, &v) in column.iter().enumerate() {
                // Bit for bit (NaN never occurs in a completed run).
                assert!(
                    v.to_bits() == rows[i][c].to_bits(),
                    "{name}: row {i} column {}: {v} != {}",
                    header[c],
                    rows[i][c]
                );
            }
        }
        // The summaries agree too: the format changes only the file.
        let summary = |d: &Path| {
            let mut s = cohort_runfolder::read_summary(&d.join("summary.json")).expect("summary");
            s.wall_time_s = 0.0;
            s.ticks_per_second = 0.0;
            s
        };
        assert_eq!(summary(&csv_dir), summary(&pq_dir), "{name}");
    }
}

#[test]
fn a_parquet_file_of_another_layout_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("x.parquet");
    std::fs::write(&path, b"not parquet").expect("write");
    let err = cohort_runfolder::parquet::read_parquet(&path).unwrap_err();
    assert!(!err.to_string().is_empty());
}
