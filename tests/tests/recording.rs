//! Recording formats end to end, through the real `cohort` binary:
//! * `--format parquet` as processes writes the same numbers as the in-process CSV, and
//!   pyarrow (what pandas reads Parquet with) reads them back exactly;
//! * `cohort report` draws a Parquet run;
//! * `cohort run --mcap` writes run.mcap, read back with the mcap crate: its channels,
//!   message counts and values against trajectory.csv.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use cohort_tests::foxglove_client::mcap_messages;
use cohort_tests::{cohort, python, run_ok, scratch, skip, text};

const LIMIT: Duration = Duration::from_secs(120);

/// `trajectory.csv`: header and rows as numbers.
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

/// pyarrow reads `parquet` and compares it with `csv` value for value, after sorting by
/// `tick, vehicle` (a row group's rows are vehicle-major); prints the row count.
const PYARROW_CHECK: &str = r#"
import csv, sys
import pyarrow.parquet as pq
table = pq.read_table(sys.argv[1])
table = table.sort_by([("tick", "ascending"), ("vehicle", "ascending")])
with open(sys.argv[2], newline="") as f:
    rows = list(csv.reader(f))
header, rows = rows[0], rows[1:]
assert table.column_names == header, (table.column_names, header)
assert table.num_rows == len(rows), (table.num_rows, len(rows))
for c, name in enumerate(header):
    col = table.column(name).to_pylist()
    kind = str(table.schema.field(name).type)
    assert kind == ("int64" if name in ("tick", "vehicle", "lost") else "double"), (name, kind)
    for i, v in enumerate(col):
        want = int(rows[i][c]) if kind == "int64" else float(rows[i][c])
        assert v == want, (name, i, v, rows[i][c])
print(table.num_rows)
"#;

#[test]
fn parquet_as_processes_matches_the_in_process_csv_and_reads_in_pyarrow() {
    let dir = scratch("parquet");
    let (csv_run, pq_run) = (dir.join("csv"), dir.join("parquet"));
    let short = ["--duration", "0.5"];
    run_ok("faults-vehicle-loss", "in-process", &csv_run, &short, LIMIT);
    let mut args = short.to_vec();
    args.extend(["--format", "parquet"]);
    run_ok("faults-vehicle-loss", "processes", &pq_run, &args, LIMIT);
    let parquet = pq_run.join("trajectory.parquet");
    assert!(!pq_run.join("trajectory.csv").exists());
    let read = cohort_runfolder::parquet::read_parquet(&parquet).expect("reads back");
    let (header, rows) = csv_rows(&csv_run.join("trajectory.csv"));
    assert_eq!(read.names, header);
    assert_eq!(read.values[0].len(), rows.len());
    for (c, column) in read.values.iter().enumerate() {
        for (i, v) in column.iter().enumerate() {
            assert!(v.to_bits() == rows[i][c].to_bits(), "row {i} {}", header[c]);
        }
    }
    // The report reads either format.
    let o = cohort(&["report", pq_run.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(pq_run.join("figures/index.html").is_file());

    match python() {
        Ok(py) => {
            let o = Command::new(py)
                .args(["-c", PYARROW_CHECK])
                .arg(&parquet)
                .arg(csv_run.join("trajectory.csv"))
                .output()
                .expect("python runs");
            assert!(o.status.success(), "pyarrow check failed:\n{}", text(&o));
            assert_eq!(
                String::from_utf8_lossy(&o.stdout).trim(),
                rows.len().to_string()
            );
        }
        Err(why) => skip("parquet_..._reads_in_pyarrow", &why),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_mcap_writes_a_scene_and_plot_channels_that_match_trajectory_csv() {
    let dir = scratch("mcap");
    let out = dir.join("run");
    // sim3-switching: 4 dynamic unicycles, topology switches; 1 s at 1 kHz = 1001 rows.
    run_ok(
        "sim3-switching",
        "in-process",
        &out,
        &["--duration", "1", "--mcap"],
        LIMIT,
    );
    let msgs = mcap_messages(&out.join("run.mcap"));
    let (header, rows) = csv_rows(&out.join("trajectory.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).expect("column");
    let vehicles = rows.iter().map(|r| r[2] as usize).max().expect("rows");
    let ticks = rows.len() / (vehicles + 1);
    assert_eq!(ticks, 1001);
    // 50 Hz scene: every 20th of 1001 rows = 51; 100 Hz plots: every 10th = 101.
    assert_eq!(msgs["/scene"].len(), 51);
    assert_eq!(msgs["/errors"].len(), 101);
    assert_eq!(msgs["/leader"].len(), 101);
    for j in 1..=vehicles {
        for kind in ["state", "input", "error"] {
            assert_eq!(
                msgs[&format!("/vehicle/{j}/{kind}")].len(),
                101,
                "{j} {kind}"
            );
        }
    }
    assert!(!msgs.contains_key(&format!("/vehicle/{}/state", vehicles + 1)));
    let switches = std::fs::read_to_string(out.join("events.csv"))
        .expect("events")
        .lines()
        .skip(1)
        .count();
    assert_eq!(msgs["/events"].len(), switches);
    assert!(!msgs["/topology"].is_empty());

    // Values: vehicle 3 at the 6th plot message (row 50) is trajectory.csv's row.
    let row = &rows[50 * (vehicles + 1) + 3];
    let (time, state) = &msgs["/vehicle/3/state"][5];
    assert_eq!(
        *time,
        (row[1] * 1e9).round() as u64,
        "log time = simulated time"
    );
    assert_eq!(state["x"].as_f64(), Some(row[col("x")]));
    assert_eq!(state["theta"].as_f64(), Some(row[col("theta")]));
    let (_, input) = &msgs["/vehicle/3/input"][5];
    assert_eq!(input["tau1"].as_f64(), Some(row[col("tau1")]));
    let (_, error) = &msgs["/vehicle/3/error"][5];
    assert_eq!(
        error["position_error"].as_f64(),
        Some(row[col("position_error")])
    );
    // The last row is always in.
    let last = rows.last().expect("rows");
    let (t_last, _) = msgs["/vehicle/4/state"].last().expect("messages");
    assert_eq!(*t_last, (last[1] * 1e9).round() as u64);

    // The scene at row 20: 4 vehicle arrows whose quaternion is the heading about z,
    // the leader, 4 references, the links in force as a line list.
    let (_, scene) = &msgs["/scene"][1];
    let entities = scene["entities"].as_array().expect("entities");
    let by_id = |id: &str| {
        entities
            .iter()
            .find(|e| e["id"] == id)
            .unwrap_or_else(|| panic!("no entity {id}"))
    };
    let arrows = by_id("vehicles")["arrows"].as_array().expect("arrows");
    assert_eq!(arrows.len(), vehicles);
    let row = &rows[20 * (vehicles + 1) + 1];
    let p = &arrows[0]["pose"];
    assert_eq!(p["position"]["x"].as_f64(), Some(row[col("x")]));
    let half = row[col("theta")] / 2.0;
    let q = &p["orientation"];
    assert!((q["z"].as_f64().expect("z") - half.sin()).abs() < 1e-12);
    assert!((q["w"].as_f64().expect("w") - half.cos()).abs() < 1e-12);
    assert_eq!(
        by_id("references")["spheres"].as_array().map(Vec::len),
        Some(vehicles)
    );
    assert_eq!(by_id("leader")["arrows"].as_array().map(Vec::len), Some(1));
    let line = &by_id("links")["lines"][0];
    assert_eq!(line["type"], 2);
    let points = line["points"].as_array().expect("points").len();
    assert!(points >= 2 && points % 2 == 0, "{points} points");
    let _ = std::fs::remove_dir_all(&dir);
}
