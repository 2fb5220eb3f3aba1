//! `cohort sweep` end to end, through the real binary: a small grid in process gives the
//! expected rows and a row repeats alone with `cohort run`; three shards run as separate
//! processes and collected give the unsharded sweep's `sweep.csv` byte for byte; a
//! sweep killed with SIGKILL halfway resumes to the same result; a bad `--set` is
//! refused with exit status 2 before any run; `--engine processes` gives the in-process
//! rows; `--emit` writes a Slurm script and a GNU parallel line.
//!
//! `sweep.csv` holds no wall time (that is in `timing.csv` and `sweep.json`), so the
//! comparisons are of whole files. The tests signal only the sweeps they started, by pid.

use cohort_tests::SpawnGuarded;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use cohort_tests::{COHORT, output_timeout, scratch, signal, text};

const TIMEOUT: Duration = Duration::from_secs(180);

fn sweep(args: &[&str], out: &Path) -> Output {
    let mut cmd = Command::new(&*COHORT);
    cmd.arg("sweep")
        .args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    output_timeout(cmd, TIMEOUT)
}

fn cohort(args: &[&str]) -> Output {
    let mut cmd = Command::new(&*COHORT);
    cmd.args(args);
    output_timeout(cmd, TIMEOUT)
}

fn ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what} failed:\n{}", text(o));
}

fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).expect("sweep.csv reads");
    let header = r
        .headers()
        .expect("a header")
        .iter()
        .map(String::from)
        .collect();
    let rows = r
        .records()
        .map(|rec| rec.expect("a row").iter().map(String::from).collect())
        .collect();
    (header, rows)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("readable")).expect("valid JSON")
}

/// The run folders of a campaign (finished ones: no `.partial`).
fn finished_runs(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir.join("runs"))
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| !n.ends_with(".partial"))
                .collect()
        })
        .unwrap_or_default()
}

/// A summary without what differs between two runs of the same thing: the wall time,
/// and where the scenario was read from.
fn comparable(mut s: serde_json::Value) -> serde_json::Value {
    for k in ["wall_time_s", "ticks_per_second", "origin"] {
        s.as_object_mut().expect("an object").remove(k);
    }
    s
}

/// 2 keys x 3 values x 4 seeds of faults-random-links (seeded link failures), 2 s each.
const GRID: [&str; 10] = [
    "faults-random-links",
    "--seeds",
    "0..4",
    "--set",
    "faults.loss.drop=0,0.1,0.3",
    "--set",
    "law.p2=1,2,3",
    "--set",
    "timing.duration=2",
    "--set=check.settle_time=1",
];

#[test]
fn a_small_grid_in_process_gives_the_expected_rows_and_each_row_repeats_alone() {
    let base = scratch("sweep-grid");
    let out = base.join("camp");
    let o = sweep(&GRID[..], &out);
    ok(&o, "the sweep");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("95% Wilson"), "a summary table:\n{stdout}");

    let (header, rows) = csv_rows(&out.join("sweep.csv"));
    assert_eq!(
        header,
        [
            "index",
            "faults.loss.drop",
            "law.p2",
            "timing.duration",
            "check.settle_time",
            "seed",
            "outcome",
            "bound_met",
            "convergence_time_s",
            "final_max_position_error",
            "final_max_heading_error",
            "max_position_error_after_settle",
            "fraction_connected",
            "longest_disconnected_s",
            "link_drops",
            "run",
        ]
    );
    assert_eq!(rows.len(), 36, "3 x 3 values x 4 seeds");
    let mut seen = BTreeSet::new();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string(), "rows in index order");
        assert_eq!(r[6], "completed", "row {i}: {r:?}");
        assert_eq!((r[3].as_str(), r[4].as_str()), ("2.0", "1.0"));
        // The first key slowest, the seeds fastest.
        let drop = ["0.0", "0.1", "0.3"][i / 12];
        let p2 = ["1.0", "2.0", "3.0"][i / 4 % 3];
        assert_eq!((r[1].as_str(), r[2].as_str()), (drop, p2), "row {i}");
        assert_eq!(r[5], (i % 4).to_string());
        assert!(seen.insert((r[1].clone(), r[2].clone(), r[5].clone())));
        let fc: f64 = r[12].parse().expect("fraction_connected is a number");
        assert!((0.0..=1.0).contains(&fc));
        // The run's own folder agrees with its row, and keeps only what a row needs.
        let dir = out.join("runs").join(&r[15]);
        let s = json(&dir.join("summary.json"));
        assert_eq!(s["seed"], (i % 4) as u64);
        assert_eq!(
            s["final"]["max_position_error"].as_f64(),
            Some(r[9].parse::<f64>().unwrap())
        );
        assert!(dir.join("events.csv").is_file() && dir.join("scenario.toml").is_file());
        assert!(!dir.join("trajectory.csv").exists(), "nothing recorded");
    }
    // Another seed, another run: the dropped samples follow the seed.
    assert_ne!(rows[12][9], rows[13][9], "seeds 0 and 1 drop other samples");
    // Drops at 0 and 0.3 differ.
    assert_eq!(rows[0][14], "0");
    assert_ne!(rows[24][14], "0");

    let j = json(&out.join("sweep.json"));
    assert_eq!(j["runs_done"], 36);
    assert_eq!(j["points"].as_array().map(Vec::len), Some(9));
    assert_eq!(j["points"][0]["runs"], 4);
    let timing = std::fs::read_to_string(out.join("timing.csv")).unwrap();
    assert_eq!(timing.lines().count(), 37);
    for stem in [
        "faults.loss.drop-final-error",
        "faults.loss.drop-bound-met",
        "law.p2-final-error",
        "law.p2-bound-met",
        "error-vs-connected",
    ] {
        for ext in ["png", "svg"] {
            let f = out.join("figures").join(format!("{stem}.{ext}"));
            assert!(f.is_file(), "{} is missing", f.display());
        }
    }
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(index.contains("figures/law.p2-bound-met.svg"));

    // A row alone: `cohort run` of its scenario.toml with its seed gives its summary.
    let row = &rows[29];
    let dir = out.join("runs").join(&row[15]);
    let again = base.join("again");
    let scenario = dir.join("scenario.toml");
    let o = cohort(&[
        "run",
        scenario.to_str().unwrap(),
        "--seed",
        &row[5],
        "--engine",
        "in-process",
        "--quiet",
        "--out",
        again.to_str().unwrap(),
    ]);
    ok(&o, "cohort run of a row's scenario");
    assert_eq!(
        comparable(json(&again.join("summary.json"))),
        comparable(json(&dir.join("summary.json"))),
        "the row's run repeats alone"
    );
    assert_eq!(
        std::fs::read(again.join("events.csv")).unwrap(),
        std::fs::read(dir.join("events.csv")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// 2 keys x 3 values x 2 seeds, 1 s each.
const SMALL: [&str; 9] = [
    "faults-random-links",
    "--seeds",
    "0..2",
    "--set",
    "faults.loss.drop=0,0.2,0.4",
    "--set",
    "law.p1=1,2,3",
    "--set",
    "timing.duration=1",
];

#[test]
fn three_shards_as_processes_collected_equal_the_unsharded_sweep() {
    let base = scratch("sweep-shards");
    let whole = base.join("whole");
    ok(&sweep(&SMALL, &whole), "the unsharded sweep");
    // The three shards at once, each its own `cohort sweep` process.
    let children: Vec<_> = (1..=3)
        .map(|i| {
            let mut cmd = Command::new(&*COHORT);
            cmd.arg("sweep")
                .args(SMALL)
                .args([
                    "--jobs",
                    "1",
                    "--quiet",
                    "--shard",
                    &format!("{i}/3"),
                    "--out",
                ])
                .arg(base.join(format!("shard-{i}")))
                .stdout(Stdio::piped())
                .stderr(Stdio::piped());
            cmd.spawn_guarded().expect("spawning a shard")
        })
        .collect();
    for (i, c) in children.into_iter().enumerate() {
        let o = cohort_tests::wait_output(c, TIMEOUT);
        ok(&o, &format!("shard {}", i + 1));
    }
    // A shard holds its slice: run index mod 3.
    let (_, rows) = csv_rows(&base.join("shard-2").join("sweep.csv"));
    let indices: Vec<String> = rows.iter().map(|r| r[0].clone()).collect();
    assert_eq!(indices, ["1", "4", "7", "10", "13", "16"]);

    let merged = base.join("merged");
    let shard = |i: usize| base.join(format!("shard-{i}")).display().to_string();
    let o = cohort(&[
        "sweep",
        "collect",
        &shard(3),
        &shard(1),
        &shard(2),
        "--out",
        merged.to_str().unwrap(),
    ]);
    ok(&o, "collect");
    assert_eq!(
        std::fs::read(merged.join("sweep.csv")).unwrap(),
        std::fs::read(whole.join("sweep.csv")).unwrap(),
        "the collected sweep.csv is the unsharded one, byte for byte"
    );
    assert_eq!(
        std::fs::read(merged.join("campaign.json")).unwrap(),
        std::fs::read(whole.join("campaign.json")).unwrap()
    );
    assert_eq!(finished_runs(&merged), finished_runs(&whole));
    assert_eq!(finished_runs(&merged).len(), 18);
    // Collecting without one shard names what is missing.
    let o = cohort(&[
        "sweep",
        "collect",
        &shard(1),
        &shard(2),
        "--out",
        base.join("partial").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("in none of the folders"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_sweep_killed_halfway_resumes_to_the_same_result() {
    let base = scratch("sweep-kill");
    // 12 runs of 6 s of faults-link-outage: long enough to kill the sweep among them.
    let grid = [
        "faults-link-outage",
        "--set",
        "faults.events[0].duration=0.5,1,2",
        "--set",
        "law.p2=5,6",
        "--seeds",
        "0..2",
        "--set",
        "timing.duration=6",
        "--set",
        "check.settle_time=5",
    ];
    let reference = base.join("reference");
    ok(&sweep(&grid, &reference), "the reference sweep");
    let total = finished_runs(&reference).len();
    assert_eq!(total, 12);

    let killed = base.join("killed");
    let mut child = Command::new(&*COHORT)
        .arg("sweep")
        .args(grid)
        .args(["--jobs", "1", "--quiet", "--out"])
        .arg(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn_guarded()
        .expect("spawning the sweep");
    let start = Instant::now();
    while finished_runs(&killed).len() < total / 2 {
        assert!(start.elapsed() < TIMEOUT, "the sweep never got halfway");
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(child.id(), libc::SIGKILL);
    let status = child.wait().expect("reaping the sweep");
    assert!(!status.success());
    let done = finished_runs(&killed).len();
    assert!(
        done < total,
        "killed before the end ({done} of {total} done)"
    );
    assert!(
        !killed.join("sweep.csv").exists(),
        "a killed sweep wrote no results"
    );

    let o = cohort(&["sweep", "--resume", killed.to_str().unwrap(), "--quiet"]);
    ok(&o, "the resumed sweep");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("{} run(s) in", total - done))
            && stdout.contains(&format!("{done} done before")),
        "runs only what is missing:\n{stdout}"
    );
    assert_eq!(
        std::fs::read(killed.join("sweep.csv")).unwrap(),
        std::fs::read(reference.join("sweep.csv")).unwrap(),
        "the resumed sweep gives the same sweep.csv"
    );
    assert!(
        !std::fs::read_dir(killed.join("runs"))
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".partial"))
    );
    // Resuming a complete campaign runs nothing.
    let o = cohort(&["sweep", "--resume", killed.to_str().unwrap(), "--quiet"]);
    ok(&o, "resuming a complete sweep");
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 run(s) in"));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_bad_set_is_refused_with_exit_2_before_any_run() {
    let base = scratch("sweep-bad");
    for (set, names) in [
        ("law.k9=1,2", "law.k9"),
        ("law.p2=1,abc", "law.p2=abc"),
        ("faults.events[2].duration=1", "faults.events[2].duration"),
        ("timing.dt=0.001,-1", "timing.dt"),
    ] {
        let out = base.join("never");
        let o = sweep(&["faults-link-outage", "--set", set], &out);
        assert_eq!(o.status.code(), Some(2), "--set {set}:\n{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(names),
            "--set {set}: the error names {names}:\n{err}"
        );
        assert!(!out.exists(), "--set {set}: nothing was written");
    }
    // A misspelt scenario and bad seeds are refused the same way.
    let o = sweep(&["no-such-scenario"], &base.join("never"));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = sweep(&["sim2-novel", "--seeds", "5..2"], &base.join("never"));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!base.join("never").exists());
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn the_process_engine_gives_the_in_process_rows() {
    let base = scratch("sweep-procs");
    let grid = [
        "sim2-novel",
        "--set",
        "law.rho1=1.5,2",
        "--set",
        "timing.duration=0.3",
    ];
    let inproc = base.join("in-process");
    ok(&sweep(&grid, &inproc), "the in-process sweep");
    let procs = base.join("processes");
    let mut args = grid.to_vec();
    args.extend(["--engine", "processes"]);
    let o = sweep(&args, &procs);
    ok(&o, "the processes sweep");
    assert_eq!(
        std::fs::read(procs.join("sweep.csv")).unwrap(),
        std::fs::read(inproc.join("sweep.csv")).unwrap(),
        "both engines give the same rows, to the bit"
    );
    for run in finished_runs(&procs) {
        let dir = procs.join("runs").join(run);
        assert_eq!(json(&dir.join("summary.json"))["engine"], "processes");
        assert!(!dir.join("trajectory.csv").exists() && !dir.join("logs").exists());
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn emit_writes_a_slurm_script_and_a_parallel_line() {
    let base = scratch("sweep-emit");
    let out = base.join("camp");
    let o = cohort(&[
        "sweep",
        "faults-random-links",
        "--seeds",
        "0..50",
        "--set",
        "faults.loss.drop=0,0.25,0.5",
        "--emit",
        "slurm",
        "--shards",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o, "--emit slurm");
    let script = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(script.contains("#SBATCH --array=1-5"), "{script}");
    assert!(
        script.contains("--shard \"$SLURM_ARRAY_TASK_ID/5\""),
        "{script}"
    );
    assert!(!out.exists(), "--emit runs nothing");
    let file = base.join("job.slurm");
    std::fs::create_dir_all(&base).unwrap();
    std::fs::write(&file, &script).unwrap();
    let o = Command::new("bash")
        .arg("-n")
        .arg(&file)
        .output()
        .expect("bash");
    assert!(o.status.success(), "bash -n: {}", text(&o));

    let o = cohort(&[
        "sweep",
        "faults-random-links",
        "--set",
        "faults.loss.drop=0,0.5",
        "--emit",
        "parallel",
        "--shards",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o, "--emit parallel");
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(line.contains("parallel -q "), "{line}");
    assert!(
        line.contains("::: $(seq 1 3)") && line.contains("sweep collect"),
        "{line}"
    );
    let _ = std::fs::remove_dir_all(&base);
}
