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

use cohort_tests::{COHORT, percentile, scratch, unique};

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

    // The tolerance: the run's own, three times the band of the same control timing
    // emulated in process without jitter (at least 0.15 m and 0.03 rad, as always).
    let rt = &summary["realtime"];
    assert_eq!(rt["tolerance_source"], "emulated", "{rt}");
    let band = rt["emulated_band"].as_array().expect("the emulated band");
    let (band_pos, band_head) = (
        band[0].as_f64().unwrap_or(f64::NAN),
        band[1].as_f64().unwrap_or(f64::NAN),
    );
    let tolerance = summary["tolerance"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (tolerance - (3.0 * band_pos).max(0.03)).abs() < 1e-12,
        "tolerance {tolerance} is 3x the emulated band {band_pos}"
    );
    let pos_tol = tolerance.max(0.15);
    let head_tol = (3.0 * band_head).max(0.03);
    // Stalls (the host's, seen by the launcher's bare timer loop, and those of the run's
    // own loops) hold processes for their length, and the error takes up to RECOVERY_S
    // to settle again: the band is measured outside those windows.
    let stalls = cohort_tests::stall_windows(&out, cohort_runtime::band::RECOVERY_S);
    let (rows, excused) = cohort_tests::errors_after(&out, 10.0, &stalls);
    assert!(
        rows.len() > 1000,
        "too few rows after the settle time outside host stalls"
    );
    let mut pos: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let mut head: Vec<f64> = rows.iter().map(|r| r.2).collect();
    let (pos99, head99) = (percentile(&mut pos, 99), percentile(&mut head, 99));
    let pos_max = pos.last().copied().unwrap_or(f64::NAN);
    eprintln!(
        "realtime: position p99 {pos99:.4} m, max {pos_max:.4} m (tolerance {pos_tol:.4}, 3x the emulated band); heading p99 {head99:.4} rad (tolerance {head_tol:.4}); {} stalls, {excused} rows in their windows left out",
        stalls.len()
    );
    assert!(
        pos99 < pos_tol,
        "position error p99 after settle {pos99} m >= {pos_tol} m"
    );
    assert!(
        head99 < head_tol,
        "heading error p99 after settle {head99} rad >= {head_tol} rad"
    );
    // Not a convergence bound but a "did not lose the leader" one; 2 m is the leader's
    // circle radius, beyond which the formation has lost it.
    assert!(
        pos_max < 2.0,
        "position error after settle reached {pos_max} m outside host stalls"
    );
    // The run's verdict agrees: met, unless an excursion did not follow a host stall.
    let excursions = summary["excursions"].as_array().expect("excursions");
    let unexplained = excursions
        .iter()
        .filter(|e| e["after_host_stall"].is_null())
        .count();
    assert_eq!(
        summary["bound_met"].as_bool(),
        Some(
            unexplained == 0
                && summary["excursion_count"].as_u64() == Some(excursions.len() as u64)
        ),
        "{summary}"
    );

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
