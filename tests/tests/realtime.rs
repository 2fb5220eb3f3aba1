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

use std::process::Command;

use cohort_tests::{COHORT, scratch, unique};

const DURATION: f64 = 14.0;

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
    let out = scratch("rt-sim2");
    let status = Command::new(&*COHORT)
        .args(["run", "sim2-novel", "--mode", "realtime", "--quiet"])
        .args(["--duration", &DURATION.to_string()])
        .arg("--out")
        .arg(&out)
        .args(["--run-id", &unique("rt")])
        .status()
        .expect("running cohort");
    assert!(
        status.success(),
        "cohort run --mode realtime failed: {status}"
    );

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
    figures_ok(&lat["end_to_end"], "end to end");
    assert!(lat["end_to_end"]["count"].as_u64().unwrap_or(0) > 0);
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
