//! `cohort bench latency --quick` end to end: it spawns the real peer binary for every
//! transport x payload, and its JSON must hold every cell with sane figures, the machine
//! facts, the plot files, and no leftover shared memory. `cohort bench lockstep --quick`
//! likewise runs every fleet x engine/strategy cell and writes each one to its JSON.
//! Benchmarks are commands, not tests: nothing here asserts a timing.

use std::path::PathBuf;

use clap::Parser;
use cohort_bench::{LatencyArgs, LockstepArgs, latency, lockstep};

#[derive(Parser, Debug)]
struct Cli {
    #[command(flatten)]
    args: LatencyArgs,
}

#[derive(Parser, Debug)]
struct LockstepCli {
    #[command(flatten)]
    args: LockstepArgs,
}

#[derive(Parser, Debug)]
struct RealtimeCli {
    #[command(flatten)]
    args: cohort_bench::RealtimeBenchArgs,
}

fn scratch(name: &str) -> PathBuf {
    cohort_tests::scratch(&format!("bench-{name}"))
}

const TRANSPORTS: [&str; 6] = [
    "iox-poll",
    "iox-event",
    "uds",
    "udp",
    "uds-poll",
    "udp-poll",
];
const PAYLOADS: [(&str, u64); 3] = [("sensor", 408), ("topology", 576), ("64k", 65_536)];

#[test]
fn quick_latency_writes_every_cell_to_json() {
    let dir = scratch("quick");
    let json = dir.join("out").join("latency.json");
    let cli = Cli::try_parse_from([
        "bench".into(),
        "--quick".into(),
        "--transports".into(),
        TRANSPORTS.join(","),
        "--json".into(),
        json.display().to_string(),
        "--peer".into(),
        cohort_tests::bin("cohort-bench-peer").display().to_string(),
    ])
    .expect("flags parse");
    let report = latency(&cli.args).expect("the benchmark runs");
    assert!(
        report.leftover_files.is_empty(),
        "left behind: {:?}",
        report.leftover_files
    );

    let text = std::fs::read_to_string(&json).expect("JSON written");
    let v: serde_json::Value = serde_json::from_str(&text).expect("well-formed JSON");
    assert_eq!(v["schema"], "cohort.bench.latency/1");
    let machine = &v["machine"];
    assert!(machine["nproc"].as_u64().is_some_and(|n| n >= 1));
    for key in ["kernel", "date_utc", "cpu_model", "build"] {
        assert!(
            machine[key].as_str().is_some_and(|s| !s.is_empty()),
            "{key}"
        );
    }
    let results = v["results"].as_array().expect("results");
    assert_eq!(results.len(), TRANSPORTS.len() * PAYLOADS.len());
    for t in TRANSPORTS {
        for (p, bytes) in PAYLOADS {
            let cell = results
                .iter()
                .find(|r| r["transport"] == t && r["payload"] == p)
                .unwrap_or_else(|| panic!("no cell {t} / {p}"));
            assert_eq!(cell["bytes"].as_u64(), Some(bytes), "{t} / {p}");
            let expected = if p == "64k" { 50 } else { 200 };
            assert_eq!(cell["samples"].as_u64(), Some(expected), "{t} / {p}");
            for stats in ["rtt_ns", "one_way_ns"] {
                let f = |k: &str| {
                    cell[stats][k]
                        .as_f64()
                        .unwrap_or_else(|| panic!("{t} / {p}: {stats}.{k}"))
                };
                for k in ["min", "mean", "p50", "p90", "p99", "p999", "max"] {
                    assert!(f(k) > 0.0, "{t} / {p}: {stats}.{k} = {}", f(k));
                }
                assert!(f("min") <= f("p50"), "{t} / {p}: {stats}");
                assert!(f("p50") <= f("p90"), "{t} / {p}: {stats}");
                assert!(f("p90") <= f("p99"), "{t} / {p}: {stats}");
                assert!(f("p99") <= f("p999"), "{t} / {p}: {stats}");
                assert!(f("p999") <= f("max"), "{t} / {p}: {stats}");
            }
            let ratio = cell["ratio_p50_to_iox_poll"].as_f64().expect("ratio");
            assert!(ratio > 0.0);
            if t == "iox-poll" {
                assert!((ratio - 1.0).abs() < 1e-9);
            }
            assert!(
                cell["peer_exit"]
                    .as_str()
                    .is_some_and(|s| s == "exited with status 0"),
                "{t} / {p}: peer {}",
                cell["peer_exit"]
            );
            let cdf = cell["cdf_one_way_ns"].as_array().expect("cdf");
            assert!(cdf.len() > 10);
        }
    }

    // The plot lands next to the JSON by default.
    for ext in ["png", "svg"] {
        let file = json.with_file_name(format!("latency-cdf.{ext}"));
        let len = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{} missing or empty", file.display());
    }
    assert!(report.table().contains("iceoryx2 event"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn flags_have_their_documented_defaults() {
    let cli = Cli::try_parse_from(["bench"]).expect("no flag is required");
    let a = &cli.args;
    assert_eq!(
        (a.samples, a.samples_large, a.warmup, a.quick),
        (20_000, 2_000, 1_000, false)
    );
    assert_eq!(a.transports.len(), 4);
    assert_eq!(a.payloads.len(), 3);
    assert!(a.json.is_none() && a.plot.is_none() && a.peer.is_none());
    assert!(Cli::try_parse_from(["bench", "--payloads", "sensor,nope"]).is_err());
}

#[test]
fn quick_lockstep_writes_every_cell_to_json() {
    let dir = scratch("lockstep");
    let json = dir.join("out").join("lockstep.json");
    let cli = LockstepCli::try_parse_from([
        "bench".to_string(),
        "--quick".to_string(),
        "--json".to_string(),
        json.display().to_string(),
        "--bin-dir".to_string(),
        // The role binaries sit next to this one's binary target.
        cohort_tests::bin("cohort-plant")
            .parent()
            .expect("bin folder")
            .display()
            .to_string(),
    ])
    .expect("flags parse");
    let report = lockstep(&cli.args).expect("the benchmark runs");

    let text = std::fs::read_to_string(&json).expect("JSON written");
    let v: serde_json::Value = serde_json::from_str(&text).expect("well-formed JSON");
    assert_eq!(v["schema"], "cohort.bench.lockstep/1");
    assert!(v["machine"]["nproc"].as_u64().is_some_and(|n| n >= 1));
    assert_eq!(v["settings"]["repeat"], 1);
    let results = v["results"].as_array().expect("results");
    let labels = ["in-process", "block", "yield", "adaptive"];
    assert_eq!(results.len(), 3 * labels.len());
    for n in [5u64, 16, 64] {
        for label in labels {
            let cell = results
                .iter()
                .find(|r| r["vehicles"] == n && r["label"] == label)
                .unwrap_or_else(|| panic!("no cell {n} / {label}"));
            let f = |k: &str| {
                cell[k]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{n} / {label}: {k}"))
            };
            for k in [
                "best_ticks_per_s",
                "median_ticks_per_s",
                "median_us_per_tick",
                "ratio_to_in_process",
            ] {
                assert!(
                    f(k) > 0.0 && f(k).is_finite(),
                    "{n} / {label}: {k} = {}",
                    f(k)
                );
            }
            assert!(f("best_ticks_per_s") >= f("median_ticks_per_s"));
            assert_eq!(cell["ticks"], 51, "{n} / {label}: 0.05 s of 1 ms ticks");
            let runs = cell["ticks_per_s"].as_array().expect("runs");
            assert_eq!(runs.len(), 1);
            assert_eq!(
                cell["engine"],
                if label == "in-process" {
                    "in-process"
                } else {
                    "processes"
                }
            );
        }
        let base = report
            .get(n as usize, "in-process")
            .expect("in-process cell");
        assert_eq!(base.ratio_to_in_process, Some(1.0));
    }
    assert_eq!(
        report.get(5, "block").map(|c| c.scenario.as_str()),
        Some("sim2-novel")
    );
    assert_eq!(
        report.get(64, "yield").map(|c| c.scenario.as_str()),
        Some("sim2-novel-64")
    );
    assert!(report.table().contains("adaptive"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn realtime_measures_both_triggers_and_their_ratio() {
    let dir = scratch("realtime");
    let json = dir.join("realtime.json");
    let bin_dir = cohort_tests::bin("cohort-plant")
        .parent()
        .expect("bin folder")
        .display()
        .to_string();
    let cli = RealtimeCli::try_parse_from(
        ["bench", "--vehicles", "5", "--duration", "2", "--json"]
            .map(String::from)
            .into_iter()
            .chain([json.display().to_string(), "--bin-dir".into(), bin_dir]),
    )
    .expect("flags parse");
    let report = cohort_bench::realtime::realtime(&cli.args).expect("the benchmark runs");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("JSON written"))
            .expect("well-formed JSON");
    assert_eq!(v["schema"], "cohort.bench.realtime/2");
    let results = v["results"].as_array().expect("results");
    assert_eq!(results.len(), 2, "{v}");
    for (cell, trigger) in results.iter().zip(["timer", "sensor"]) {
        assert_eq!(cell["trigger"], trigger);
        assert_eq!(cell["vehicles"], 5);
        assert_eq!(cell["idle"], "awake");
        for figures in ["response", "end_to_end"] {
            let runs = cell[figures].as_array().expect("figures per run");
            assert_eq!(runs.len(), 1, "{cell}");
            assert!(runs[0]["count"].as_u64().unwrap_or(0) > 100, "{cell}");
        }
    }
    // The timer is its own baseline; the table names both rows.
    assert_eq!(report.results[0].ratio_to_timer, Some(1.0));
    assert!(report.results[1].ratio_to_timer.is_some_and(|r| r > 0.0));
    let table = report.table();
    assert!(
        table.contains("timer") && table.contains("sensor"),
        "{table}"
    );
    // A fleet the wire cannot carry is refused before any run.
    let cli = RealtimeCli::try_parse_from(["bench", "--vehicles", "65"]).expect("flags parse");
    assert!(cohort_bench::realtime::realtime(&cli.args).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn quick_lockstep_measures_a_fleet_with_an_external_agent() {
    // cohort's own agent binary, started by the benchmark as the outside process.
    let agent = cohort_tests::bin("cohort-agent");
    let command = format!(
        "{} --vehicle 2 --scenario {{scenario}} --run-id {{run_id}}",
        agent.display()
    );
    let cli = LockstepCli::try_parse_from([
        "bench".to_string(),
        "--quick".to_string(),
        "--vehicles".to_string(),
        "5".to_string(),
        "--waits".to_string(),
        "adaptive".to_string(),
        "--external".to_string(),
        "agent:2".to_string(),
        "--with".to_string(),
        command,
        "--bin-dir".to_string(),
        agent.parent().expect("bin folder").display().to_string(),
    ])
    .expect("flags parse");
    let report = lockstep(&cli.args).expect("the benchmark runs");
    let cell = report
        .get(5, "adaptive + external agent:2")
        .expect("the external cell");
    assert_eq!(cell.ticks_per_s.len(), 1);
    assert!(cell.median_ticks_per_s > 0.0 && cell.ratio_to_in_process.is_some());
    assert!(report.table().contains("adaptive + external agent:2"));
    assert!(
        LockstepCli::try_parse_from(["bench", "--external", "agent:2"]).is_err(),
        "--external needs --with"
    );
}

#[test]
fn quick_lockstep_measures_a_fleet_with_observers_attached() {
    let plant = cohort_tests::bin("cohort-plant");
    let bin_dir = plant.parent().expect("bin folder").display().to_string();
    let args = |observers: &str| {
        LockstepCli::try_parse_from([
            "bench",
            "--quick",
            "--vehicles",
            "5",
            "--waits",
            "adaptive",
            "--observers",
            observers,
            "--bin-dir",
            &bin_dir,
        ])
        .expect("flags parse")
    };
    let report = lockstep(&args("2").args).expect("the benchmark runs");
    let cell = report
        .get(5, "adaptive + 2 observers")
        .expect("the observed cell");
    assert_eq!(cell.ticks_per_s.len(), 1);
    assert!(cell.median_ticks_per_s > 0.0 && cell.ratio_to_in_process.is_some());
    // A run has four observer slots: a fifth observer is refused before any run.
    let refused = lockstep(&args("5").args).expect_err("five observers");
    assert!(format!("{refused:#}").contains("room for 4"), "{refused:#}");
}

#[test]
fn lockstep_measures_a_fleet_with_a_viewer_and_its_client() {
    let plant = cohort_tests::bin("cohort-plant");
    let bin_dir = plant.parent().expect("bin folder").display().to_string();
    // A second of simulated time, not --quick: the viewer serves from the run's first
    // frame on, and its client should see the run rather than only its last state.
    let with = |viewers: &str, more: &[&str]| {
        let mut flags = vec![
            "bench",
            "--vehicles",
            "5",
            "--duration",
            "1",
            "--repeat",
            "1",
            "--waits",
            "yield",
            "--viewers",
            viewers,
            "--bin-dir",
            &bin_dir,
        ];
        flags.extend(more);
        LockstepCli::try_parse_from(flags).expect("flags parse")
    };
    let args = |viewers: &str| with(viewers, &[]);
    let report = lockstep(&args("1").args).expect("the benchmark runs");
    let cell = report
        .get(5, "yield + 1 viewer + client")
        .expect("the viewer cell");
    assert_eq!(cell.ticks_per_s.len(), 1);
    assert!(cell.median_ticks_per_s > 0.0 && cell.ratio_to_unwatched.is_some());
    assert!(cell.client_messages[0] > 0, "{:?}", cell.client_messages);
    assert!(cell.client_bytes[0] > cell.client_messages[0]);
    // The plain cell has no client figures.
    assert!(
        report
            .get(5, "yield")
            .expect("yield")
            .client_messages
            .is_empty()
    );
    let table = report.table();
    assert!(table.contains("yield + 1 viewer + client") && table.contains("client msgs"));
    assert!(cell.viewer_cpu_s[0] > 0.0, "{:?}", cell.viewer_cpu_s);

    // A client on the scene alone gets a scene per frame and nothing else: far fewer
    // bytes than a client on every channel, in the same benchmark setting.
    let scene = lockstep(&with("1", &["--viewer-topics", "/scene"]).args).expect("scene only");
    let few = scene
        .get(5, "yield + 1 viewer + client on /scene")
        .expect("the cell names its topics");
    assert!(few.client_messages[0] > 0, "{:?}", few.client_messages);
    assert!(few.client_messages[0] < cell.client_messages[0]);
    // Control: a topic no viewer advertises is an error naming it, not a quiet zero.
    let none = lockstep(&with("1", &["--viewer-topics", "/nope"]).args).expect_err("/nope");
    assert!(format!("{none:#}").contains("no channel /nope"), "{none:#}");

    // Control: a fifth viewer does not fit a run's four observer slots, refused before
    // any run, by the library and by the command (exit status 1, as for --vehicles 0).
    let refused = lockstep(&args("5").args).expect_err("five viewers");
    assert!(format!("{refused:#}").contains("room for 4"), "{refused:#}");
    for bad in [["--viewers", "5"], ["--vehicles", "0"]] {
        let out = std::process::Command::new(cohort_tests::bin("cohort"))
            .args(["bench", "lockstep", "--bin-dir", &bin_dir])
            .args(bad)
            .output()
            .expect("cohort bench lockstep");
        assert_eq!(out.status.code(), Some(1), "{bad:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains(bad[0]), "{bad:?}: {said}");
    }
}

#[test]
fn lockstep_flags_have_their_documented_defaults() {
    let cli = LockstepCli::try_parse_from(["bench"]).expect("no flag is required");
    let a = &cli.args;
    assert_eq!(a.vehicles, [5, 16, 64]);
    let waits: Vec<&str> = a.waits.iter().map(|w| w.name()).collect();
    assert_eq!(waits, ["block", "yield", "adaptive"]);
    assert!(a.duration.is_empty() && !a.quick && a.json.is_none());
    assert_eq!(a.repeat, 3);
    assert_eq!((a.observers, a.observer_hz, a.viewers), (0, 30.0, 0));
    assert!(LockstepCli::try_parse_from(["bench", "--waits", "block,nope"]).is_err());
}

#[derive(Parser, Debug)]
struct SweepCli {
    #[command(flatten)]
    args: cohort_bench::SweepBenchArgs,
}

#[test]
fn quick_sweep_bench_measures_every_job_count() {
    let dir = scratch("sweep");
    let json = dir.join("sweep.json");
    let cli = SweepCli::try_parse_from([
        "bench",
        "--seeds",
        "0..2",
        "--set",
        "timing.duration=0.2",
        "--repeat",
        "1",
        "--dir",
        dir.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ])
    .expect("flags parse");
    let report = cohort_bench::sweep::sweep(&cli.args).expect("the benchmark runs");
    assert_eq!(report.runs, 2);
    assert_eq!(
        report.cells.iter().map(|c| c.jobs).collect::<Vec<_>>(),
        [1, 2]
    );
    assert!(report.cells.iter().all(|c| c.runs_per_s > 0.0));
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("json written")).expect("valid");
    assert_eq!(written["schema"], cohort_bench::sweep::JSON_SCHEMA);
    assert!(report.table().contains("efficiency"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[derive(Parser, Debug)]
struct RecordCli {
    #[command(flatten)]
    args: cohort_bench::RecordBenchArgs,
}

#[test]
fn quick_record_bench_measures_every_format() {
    let dir = scratch("record");
    let json = dir.join("record.json");
    let cli = RecordCli::try_parse_from([
        "bench",
        "--scenario",
        "sim2-novel",
        "--duration",
        "0.5",
        "--repeat",
        "1",
        "--dir",
        dir.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ])
    .expect("flags parse");
    let report = cohort_bench::record::record(&cli.args).expect("the benchmark runs");
    // 501 ticks x (5 vehicles + the leader).
    assert_eq!(report.rows, 501 * 6);
    let formats: Vec<String> = report
        .cells
        .iter()
        .map(|c| {
            serde_json::to_value(c.format)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(
        formats,
        ["csv-std", "csv-ryu", "csv", "parquet", "parquet-f32"]
    );
    assert!(
        report
            .cells
            .iter()
            .all(|c| c.rows_per_s > 0.0 && c.file_bytes > 0 && c.median_wall_s > 0.0)
    );
    // The three CSV writers write the same file; Parquet is smaller, float32 more so.
    let size = |k: usize| report.cells[k].file_bytes;
    assert_eq!(size(0), size(2));
    assert_eq!(size(1), size(2));
    assert!(size(3) < size(2));
    assert!(size(4) < size(3));
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("json written")).expect("valid");
    assert_eq!(written["schema"], cohort_bench::record::JSON_SCHEMA);
    assert!(report.table().contains("wall vs csv-std"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[derive(Parser, Debug)]
struct SafetyCli {
    #[command(flatten)]
    args: cohort_bench::SafetyBenchArgs,
}

#[test]
fn quick_safety_bench_times_every_call_kind() {
    let dir = scratch("safety");
    let json = dir.join("safety.json");
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let cli = SafetyCli::try_parse_from([
        "bench",
        "--duration",
        "0.6",
        "--json",
        json.to_str().unwrap(),
    ])
    .expect("flags parse");
    assert_eq!(cli.args.scenario, "sim2-novel-safe");
    let report = cohort_bench::safety::safety(&cli.args).expect("the benchmark runs");
    assert_eq!((report.vehicles, report.ticks), (5, 600));
    // The engine's agents command at every tick 0..=600, and the plant senses for them.
    assert_eq!(report.law.calls, 5 * 601);
    assert_eq!(report.sense.calls, 5 * 601);
    assert_eq!(
        report.filter_idle.calls + report.filter_active.calls,
        5 * 601
    );
    // sim2-novel-safe's filter bites from t = 0.41 s.
    assert!(report.filter_active.calls > 0);
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("json written")).expect("valid");
    assert_eq!(written["vehicles"], 5);
    assert!(report.table().contains("filter, projects"));
    // A scenario without the filter is refused, naming it.
    let cli = SafetyCli::try_parse_from(["bench", "--scenario", "sim2-novel"]).expect("parse");
    let e = cohort_bench::safety::safety(&cli.args)
        .err()
        .map(|e| e.to_string());
    assert!(e.is_some_and(|e| e.contains("sim2-novel has no [safety]")));
    let _ = std::fs::remove_dir_all(&dir);
}
