//! End-to-end test of `cohort run --mode realtime`: real processes on their own timers.
//!
//! No timing assertions (the CI host is a shared 2-vCPU VM that stalls for tens of ms now
//! and then): the test checks the structure of `latency.json` and that the formation still
//! converges, with a tolerance set from measurement.
//!
//! Tolerance. The remaining error of sim2-novel is the sign-chattering band of its
//! sliding-mode estimators, which grows linearly with the control period. Emulated in one
//! process without jitter (`cohort::realtime::emulate`, also `cargo run --example
//! slow_control -- sim2-novel 1 5 10`), the band after t = 10 s is 0.019 m at 1 kHz, 0.094 m
//! at 200 Hz and 0.188 m at 100 Hz (heading 0.0019 / 0.0088 / 0.0188 rad at the end). The
//! realtime run adds delay: each agent reads its neighbours a fifth of a period after they
//! broadcast (~1 ms), the plant picks a command up at its next tick (sensor -> command at
//! the plant: ~2 ms), plus jitter and, when the host stalls, a command held for the stall.
//! Measured on this VM (2026-12-12): 0.165 m at 14 s, with the agents phase-aligned; 0.33 m
//! before that, when they read neighbours a whole period old. The test runs the same
//! emulation and allows three times its band (about what a 67 Hz controller gives without
//! any delay), at least 0.15 m; heading likewise, at least 0.03 rad. The 20 s scenario is
//! cut to 14 s (the bound holds from 10 s): 4 s of settled run is 800 control periods,
//! plenty to see the band, and keeps the test at about 15 s of wall time.

use std::process::Command;

mod common;
use common::{COHORT, scratch, unique};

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
    let status = Command::new(COHORT)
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

    // The tolerance from the same control timing without jitter.
    let model = cohort_engine::Model::load_with(
        "sim2-novel",
        &cohort_engine::Overrides {
            duration: Some(DURATION),
            ..Default::default()
        },
    )
    .expect("loading sim2-novel");
    let every = (model.r.realtime.plant_rate / model.r.realtime.agent_rate).round() as u64;
    assert_eq!(
        every, 5,
        "sim2-novel runs its agents at 200 Hz against a 1 kHz plant"
    );
    let emulated_dir = scratch("rt-emulated");
    let (pos_tol, head_tol) = cohort::realtime::emulate::realtime_tolerance(&model, &emulated_dir)
        .expect("emulating 200 Hz control");
    // The band: the 99th percentile of every follower's error after the settle time. A
    // host stall (this VM stalls for 10-40 ms now and then, which the launcher's bare
    // timer loop shows as well) holds a command for the stall's length and leaves a
    // short transient; those are bounded separately, by a "no divergence" limit.
    let (mut pos, mut head) = (Vec::new(), Vec::new());
    let mut rows = csv::Reader::from_path(out.join("trajectory.csv")).expect("trajectory.csv");
    let headers = rows.headers().expect("header").clone();
    let col = |name: &str| headers.iter().position(|h| h == name).expect(name);
    let (c_t, c_v, c_p, c_h) = (
        col("t"),
        col("vehicle"),
        col("position_error"),
        col("heading_error"),
    );
    for r in rows.records() {
        let r = r.expect("row");
        let num = |c: usize| r[c].parse::<f64>().unwrap_or(f64::NAN);
        if &r[c_v] != "0" && num(c_t) >= 10.0 {
            pos.push(num(c_p));
            head.push(num(c_h).abs());
        }
    }
    assert!(!pos.is_empty(), "no rows after the settle time");
    let p99 = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[(v.len() - 1) * 99 / 100]
    };
    let (pos99, head99) = (p99(&mut pos), p99(&mut head));
    let pos_max = pos.last().copied().unwrap_or(f64::NAN);
    eprintln!(
        "realtime: position p99 {pos99:.4} m, max {pos_max:.4} m (tolerance {pos_tol:.4}, 3x the emulated band); heading p99 {head99:.4} rad (tolerance {head_tol:.4})"
    );
    assert!(
        pos99 < pos_tol,
        "position error p99 after settle {pos99} m >= {pos_tol} m"
    );
    assert!(
        head99 < head_tol,
        "heading error p99 after settle {head99} rad >= {head_tol} rad"
    );
    // Not a convergence bound but a "did not lose the leader" one: a host stall holds the
    // plant's commands for the stall's length. Measured 2026-12-12: a 64 ms stall (the
    // bare timer loop saw 29 ms in the same run) left a 1.06 m transient that settled
    // again; 2 m is the leader's circle radius, beyond which the formation has lost it.
    assert!(
        pos_max < 2.0,
        "position error after settle reached {pos_max} m"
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
    let report = Command::new(COHORT)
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
    let _ = std::fs::remove_dir_all(&emulated_dir);
}

#[test]
fn realtime_needs_the_process_engine() {
    let out = scratch("rt-inproc");
    let output = Command::new(COHORT)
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
