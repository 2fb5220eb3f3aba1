//! `cohort export mcap` of a tampered run folder: a row of a vehicle the scenario does
//! not have, and a state that is not a number, are refused naming the file and the line
//! (or, for Parquet, the tick); the untampered folder exports (the negative control).

use std::path::{Path, PathBuf};

use cohort_report::mcap::{Rates, check, export};
use cohort_report::run::Run;
use cohort_runfolder::parquet::{ParquetTrajectory, Precision};
use cohort_runfolder::{Columns, TRAJECTORY, TRAJECTORY_PARQUET};

/// A short real run of `sim2-novel` (5 unicycles).
fn real_run(dir: &Path) {
    let overrides = cohort_engine::Overrides {
        duration: Some(0.05),
        ..Default::default()
    };
    let m = cohort_engine::Model::load_with("sim2-novel", &overrides).expect("load");
    cohort_runtime::run_in_process(&m, dir, &mut |_| {}).expect("run");
}

fn csv_lines(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join(TRAJECTORY))
        .expect("trajectory.csv")
        .lines()
        .map(str::to_string)
        .collect()
}

fn write_lines(dir: &Path, lines: &[String]) {
    std::fs::write(dir.join(TRAJECTORY), lines.join("\n") + "\n").expect("write");
}

/// The error of exporting `dir`, which must be refused.
fn refused(dir: &Path) -> String {
    let run = Run::load(dir).expect("the folder loads");
    let e = check(&run).expect_err("refused").to_string();
    // `export` refuses it too, and writes nothing.
    let out = dir.join("refused.mcap");
    assert!(export(&run, &out, Rates::default()).is_err(), "{e}");
    assert!(!out.exists());
    e
}

fn exports(dir: &Path) {
    let run = Run::load(dir).expect("the folder loads");
    check(&run).unwrap_or_else(|e| panic!("{e}"));
    let done = export(&run, &dir.join("run.mcap"), Rates::default()).expect("exports");
    assert!(done.messages.values().sum::<u64>() > 0);
}

/// Replaces field `column` of line `line` (0-based: the header is line 0).
fn set_field(lines: &mut [String], line: usize, column: usize, value: &str) {
    let mut fields: Vec<&str> = lines[line].split(',').collect();
    fields[column] = value;
    lines[line] = fields.join(",");
}

fn scratch() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join("run");
    real_run(&dir);
    (tmp, dir)
}

#[test]
fn a_vehicle_outside_the_scenario_is_refused_with_its_line() {
    let (_tmp, dir) = scratch();
    exports(&dir);
    let original = csv_lines(&dir);
    // Vehicle 99 in place of vehicle 3 on line 10 (a follower's row of tick 1).
    let mut lines = original.clone();
    let line = lines
        .iter()
        .position(|l| l.starts_with("1,") && l.split(',').nth(2) == Some("3"))
        .expect("vehicle 3 at tick 1");
    set_field(&mut lines, line, 2, "99");
    write_lines(&dir, &lines);
    let e = refused(&dir);
    let file = dir.join(TRAJECTORY);
    assert_eq!(
        e,
        format!(
            "{}: line {}: vehicle 99 is not one of the scenario's (followers 1..=5, 0 the \
             leader)",
            file.display(),
            line + 1
        )
    );
    // Vehicle 5, the scenario's last, is one of them (the negative control).
    let mut lines = original.clone();
    set_field(&mut lines, line, 2, "5");
    write_lines(&dir, &lines);
    exports(&dir);
    // Without scenario.toml, summary.json still says how many vehicles there are.
    std::fs::remove_file(dir.join("scenario.toml")).expect("remove");
    set_field(&mut lines, line, 2, "6");
    write_lines(&dir, &lines);
    assert!(refused(&dir).contains("vehicle 6 is not one"));
}

#[test]
fn a_state_that_is_not_a_number_is_refused_with_its_line() {
    let (_tmp, dir) = scratch();
    let original = csv_lines(&dir);
    let header: Vec<&str> = original[0].split(',').collect();
    for (name, value) in [("x", "NaN"), ("theta", "inf"), ("y_ref", "-inf")] {
        let column = header.iter().position(|c| *c == name).expect("column");
        let mut lines = original.clone();
        set_field(&mut lines, 20, column, value);
        write_lines(&dir, &lines);
        let e = refused(&dir);
        let fields: Vec<&str> = lines[20].split(',').collect();
        assert!(
            e.starts_with(&format!(
                "{}: line 21: {name} = {value} for vehicle {} at tick {}: ",
                dir.join(TRAJECTORY).display(),
                fields[2],
                fields[0]
            )),
            "{e}"
        );
    }
    // An input that is not a number is not a state (a diverging law's last command).
    let column = header.iter().position(|c| *c == "v").expect("v");
    let mut lines = original.clone();
    set_field(&mut lines, 20, column, "NaN");
    write_lines(&dir, &lines);
    exports(&dir);
}

#[test]
fn a_parquet_row_is_named_by_its_tick() {
    let (_tmp, dir) = scratch();
    let lines = csv_lines(&dir);
    let header: Vec<&str> = lines[0].split(',').collect();
    let columns = Columns::parse(&header).expect("header");
    let x = header.iter().position(|c| *c == "x").expect("x") - 3;
    let write = |nan_at: Option<(u64, u64)>| {
        let path = dir.join(TRAJECTORY_PARQUET);
        let mut p = ParquetTrajectory::create(&path, &columns, Precision::Float64).expect("create");
        for line in &lines[1..] {
            let f: Vec<f64> = line
                .split(',')
                .map(|v| v.parse().expect("number"))
                .collect();
            let (tick, vehicle) = (f[0] as u64, f[2] as u64);
            let mut data = f[3..].to_vec();
            if nan_at == Some((tick, vehicle)) {
                data[x] = f64::NAN;
            }
            p.row(tick, f[1], vehicle, &data);
        }
        p.finish().expect("finish");
    };
    std::fs::remove_file(dir.join(TRAJECTORY)).expect("remove the CSV");
    write(None);
    exports(&dir);
    write(Some((7, 2)));
    let e = refused(&dir);
    assert!(
        e.starts_with(&format!(
            "{}: the row of tick 7, vehicle 2: x = NaN for vehicle 2 at tick 7",
            dir.join(TRAJECTORY_PARQUET).display()
        )),
        "{e}"
    );
}
