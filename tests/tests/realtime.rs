//! End-to-end test of `cohort run --mode realtime`: real processes on their own timers.
//!
//! No timing assertions (the CI host is a shared 2-vCPU VM that stalls for tens of ms now
//! and then): the test checks the structure of `latency.json` and that the formation still
//! converges, with a tolerance set from measurement.
//!
//! Tolerance. The remaining error of sim2-novel is the sign-chattering band of its
//! sliding-mode estimators, which grows linearly with the control period. Emulated in one
//! process without jitter (`cohort run --engine in-process --control-every N`), the band
//! after t = 10 s is 0.019 m at 1 kHz, 0.094 m at 200 Hz and 0.188 m at 100 Hz. The
//! realtime run adds delay (a neighbour read a fifth of a period after it broadcast, a
//! command picked up at the plant's next tick: about 2 ms from sensor to command) and
//! jitter. The run judges itself against three times the emulated band (`[realtime]
//! tolerance`'s default, computed by the launcher and written into summary.json), and
//! this test holds its 99th percentile to the same, at least 0.15 m and 0.03 rad. A host
//! stall (the VM stalls for tens of ms now and then) holds every process for its length
//! and leaves a transient; the launcher's bare timer loop measures them, and the band is
//! measured outside their recovery windows. The 20 s scenario is cut to 14 s (the bound
//! holds from 10 s): 4 s of settled run is 800 control periods.
//!
//! Triggers. With `[realtime] trigger = "timer"` (the default) an agent commands a fifth of
//! its period after its own deadline, so the plant applies a command two plant periods
//! (2 ms) after the state it answers, by construction; with `"sensor"` the sample wakes the
//! agent and its command is in by the plant's next period (1 ms). The sensor test holds
//! the median end-to-end time below 1.9 plant periods, and the timer test is its negative
//! control: the same check fails there. A median, not a tail: a stall of the shared VM
//! moves the tail, not half of 14 000 commands.

use std::process::Command;
use std::sync::Mutex;

use cohort_tests::{COHORT, scratch, unique};

const DURATION: f64 = 14.0;

/// The realtime runs share two cores: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Below this median end-to-end time (us) a run's commands reach the plant within about
/// one plant period of sim2-novel (1 ms); a timer-triggered run's take two.
const ONE_PERIOD_P50_US: u64 = 1_900;

/// `cohort run sim2-novel --mode realtime` for DURATION into a new folder, with `extra`.
fn realtime_run(tag: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = scratch(tag);
    let status = Command::new(&*COHORT)
        .args(["run", "sim2-novel", "--mode", "realtime", "--quiet"])
        .args(["--duration", &DURATION.to_string()])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .args(["--run-id", &unique("rt")])
        .status()
        .expect("running cohort");
    assert!(
        status.success(),
        "cohort run --mode realtime {extra:?} failed: {status}"
    );
    out
}

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn figures_ok(v: &serde_json::Value, what: &str) {
    for key in ["count", "p50_us", "p99_us", "p999_us", "max_us"] {
        assert!(v[key].is_u64(), "{what}: {key} missing in {v}");
    }
    let (p50, p99, p999, max) = (
        v["p50_us"].as_u64().unwrap_or(0),
        v["p99_us"].as_u64().unwrap_or(0),
        v["p999_us"].as_u64().unwrap_or(0),
        v["max_us"].as_u64().unwrap_or(0),
    );
    assert!(p50 <= p99 && p99 <= p999 && p999 <= max, "{what}: {v}");
}

#[test]
fn sim2_novel_converges_in_realtime_and_reports_its_latency() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = realtime_run("rt-sim2", &[]);

    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["mode"], "realtime");
    assert_eq!(summary["outcome"], "completed");
    assert!(summary["realtime"]["granted"]["plant"]["sched_fifo"].is_boolean());

    cohort_tests::assert_in_realtime_band(&out, 10.0, cohort_launcher::band::RECOVERY_S);

    // latency.json: every process, the host loop, the links and the end-to-end figures.
    let lat = json(&out.join("latency.json"));
    assert_eq!(
        lat["missing"].as_array().map(Vec::len),
        Some(0),
        "{}",
        lat["missing"]
    );
    let mut roles = vec![
        "plant".to_string(),
        "leader".into(),
        "topology".into(),
        "recorder".into(),
    ];
    roles.extend((1..=5).map(|j| format!("agent-{j}")));
    for role in &roles {
        let p = &lat["processes"][role.as_str()];
        assert!(p.is_object(), "no part of {role}");
        figures_ok(&p["jitter"], role);
        figures_ok(&p["period"], role);
        assert!(p["deadline_misses"].is_u64(), "{role}");
        assert!(p["longest_stall_us"].is_u64(), "{role}");
        assert!(p["loops"].as_u64().unwrap_or(0) > 0, "{role} never ran");
    }
    figures_ok(&lat["host"]["jitter"], "host");
    assert!(lat["host"]["loops"].as_u64().unwrap_or(0) > 0);
    // The CPUs were kept awake (`--idle awake`, the default): the zero-latency request
    // is held (the tests run as root) or its refusal named; no spinner.
    let awake = &lat["host"]["awake"];
    assert!(
        awake["latency_request"] == true || awake["latency_error"].is_string(),
        "{awake}"
    );
    assert_eq!(
        awake["spinning_cpus"].as_array().map(Vec::len),
        Some(0),
        "{awake}"
    );
    figures_ok(&lat["end_to_end"], "end to end");
    assert!(lat["end_to_end"]["count"].as_u64().unwrap_or(0) > 0);
    figures_ok(&lat["response"], "response");
    // The sensor trigger's check fails on the timer (see the module doc).
    let e2e = lat["end_to_end"]["p50_us"].as_u64().unwrap_or(0);
    assert!(
        e2e >= ONE_PERIOD_P50_US,
        "a timer run's commands reached the plant within one period: {}",
        lat["end_to_end"]
    );
    // Every graph edge (sim2-novel: 2<-1, 3<-1, 4<-3, 5<-4, 2<-5), the leader link of
    // vehicle 1, and each vehicle's sensor and command.
    let links = lat["links"].as_object().expect("links");
    for link in [
        "vehicle/1 -> vehicle/2",
        "vehicle/5 -> vehicle/2",
        "vehicle/1 -> vehicle/3",
        "vehicle/3 -> vehicle/4",
        "vehicle/4 -> vehicle/5",
        "leader -> vehicle/1",
        "plant -> vehicle/3",
        "vehicle/3 -> plant",
    ] {
        let l = links.get(link).unwrap_or_else(|| panic!("no link {link}"));
        figures_ok(&l["age"], link);
        assert!(l["lost"].is_u64());
    }
    // `cohort report` draws the realtime figure from latency.json.
    let report = Command::new(&*COHORT)
        .arg("report")
        .arg(&out)
        .output()
        .expect("running cohort report");
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    for ext in ["png", "svg"] {
        let f = out.join("figures").join(format!("latency.{ext}"));
        let size = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        assert!(size > 10_000, "{} is missing or trivial", f.display());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn agents_woken_by_their_sensor_sample_answer_within_one_plant_period() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // With the CPUs left to idle as the OS does (the same hand-overs, a slower tail).
    let out = realtime_run("rt-sensor", &["--trigger", "sensor", "--idle", "os"]);
    let scenario = std::fs::read_to_string(out.join("scenario.toml")).unwrap_or_default();
    assert!(scenario.contains("trigger = \"sensor\""), "{scenario}");
    cohort_tests::assert_in_realtime_band(&out, 10.0, cohort_launcher::band::RECOVERY_S);
    let lat = json(&out.join("latency.json"));
    assert!(lat["host"]["awake"].is_null(), "{}", lat["host"]);
    figures_ok(&lat["response"], "response");
    figures_ok(&lat["end_to_end"], "end to end");
    // 14 s of 200 Hz for 5 agents, less the start and the odd skipped period.
    let count = lat["end_to_end"]["count"].as_u64().unwrap_or(0);
    assert!(count > 10_000, "{}", lat["end_to_end"]);
    let e2e = lat["end_to_end"]["p50_us"].as_u64().unwrap_or(u64::MAX);
    assert!(
        e2e < ONE_PERIOD_P50_US,
        "commands reached the plant {e2e} us after their state (median): {}",
        lat["end_to_end"]
    );
    // The response is part of the end-to-end time.
    let response = lat["response"]["p50_us"].as_u64().unwrap_or(u64::MAX);
    assert!(
        response <= e2e,
        "{} vs {}",
        lat["response"],
        lat["end_to_end"]
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_sensor_trigger_needs_an_agent_rate_that_divides_the_plant_rate() {
    let dir = scratch("rt-stride");
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let text = cohort_scenario::builtin("sim2-novel")
        .map(|b| b.toml.to_string())
        .unwrap_or_default();
    let write = |name: &str, rate: f64| {
        let path = dir.join(name);
        std::fs::write(
            &path,
            format!("{text}\n[realtime]\nagent_rate = {rate:?}\ntrigger = \"sensor\"\n"),
        )
        .expect("writing the scenario");
        path
    };
    let (odd, even) = (write("odd.toml", 300.0), write("even.toml", 250.0));
    let output = Command::new(&*COHORT)
        .arg("run")
        .arg(&odd)
        .args(["--mode", "realtime", "--duration", "0.5"])
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .expect("running cohort");
    assert_eq!(output.status.code(), Some(2));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(
        err.contains("odd.toml") && err.contains("realtime.trigger") && err.contains("divide"),
        "{err}"
    );
    assert!(!dir.join("out").exists());
    // The control: 1000 Hz / 250 Hz is every 4th sample, which the same check accepts.
    let validate = |path: &std::path::Path| {
        Command::new(&*COHORT)
            .arg("validate")
            .arg(path)
            .output()
            .expect("running cohort validate")
    };
    assert!(!validate(&odd).status.success());
    let output = validate(&even);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn realtime_needs_the_process_engine() {
    let out = scratch("rt-inproc");
    let output = Command::new(&*COHORT)
        .args([
            "run",
            "single-vehicle",
            "--engine",
            "in-process",
            "--mode",
            "realtime",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("running cohort");
    assert_eq!(output.status.code(), Some(2));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("--engine processes"), "{err}");
    assert!(!out.exists());
}
