//! Collision avoidance end to end: the safety filter in both engines, bit for
//! bit, with the sensed vehicles going over the wire in the sensor samples; the crossing
//! scenario keeps `D` with the filter and collides without it (the negative control); the
//! closest approach, the body-size count and the filter's activity land in
//! `summary.json` and `events.csv`. Short durations: the transient is where it happens.
//!
//! Every run has its own run id; nothing but the runs these tests start is touched.

use std::path::Path;
use std::time::Duration;

use cohort_tests::{assert_no_shm, read, run_ok, scratch, summary, unique};

const TIMEOUT: Duration = Duration::from_secs(180);

fn closest(out: &Path) -> (f64, u64, f64) {
    let s = summary(out);
    let d = s["closest"]["distance"].as_f64().expect("closest.distance");
    let n = s["ticks_closer_than_body"]
        .as_u64()
        .expect("ticks_closer_than_body");
    let body = s["body_size"].as_f64().expect("body_size");
    (d, n, body)
}

/// The crossing swap in processes (lockstep) equals the in-process run byte for byte
/// (trajectory and events, which hold every `safety-on` / `safety-off`), keeps every
/// pair at least `D` apart at every tick, and the filter was what did it: without it the
/// same start collides.
#[test]
fn crossing_keeps_the_distance_in_both_engines_byte_identical_and_collides_without() {
    let base = scratch("safety-crossing");
    let short = ["--duration", "2.5"];
    let reference = base.join("in-process");
    run_ok("crossing", "in-process", &reference, &short, TIMEOUT);
    let id = unique("safe");
    let got = base.join("processes");
    let mut args = short.to_vec();
    args.extend(["--run-id", &id]);
    run_ok("crossing", "processes", &got, &args, TIMEOUT);
    assert_no_shm(&id);
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&reference.join(file)) == read(&got.join(file)),
            "{file} differs between the engines"
        );
    }
    for out in [&reference, &got] {
        let (d, n, body) = closest(out);
        assert_eq!(body, 0.2);
        assert!(d >= body, "{}: closest {d} m < {body} m", out.display());
        assert_eq!(n, 0);
        let s = summary(out);
        let active = s["safety"]["active_ticks"]
            .as_u64()
            .expect("safety.active_ticks");
        assert!(active > 0, "the filter never bit: {s}");
        assert_eq!(
            s["safety"],
            summary(&reference)["safety"],
            "the same activity in both engines"
        );
    }
    let events = String::from_utf8(read(&got.join("events.csv"))).expect("utf-8");
    assert!(events.contains(",safety-on,\"vehicle="), "{events}");
    assert!(events.contains(",safety-off,\"vehicle="), "{events}");
    // One row per stretch, not per tick.
    let rows = events.lines().filter(|l| l.contains(",safety-")).count() as u64;
    let intervals = summary(&got)["safety"]["intervals"].as_u64().unwrap_or(0);
    assert!(
        rows <= 2 * intervals,
        "{rows} rows for {intervals} stretches"
    );

    // The negative control: the same swap without the filter.
    let unsafe_out = base.join("unsafe");
    run_ok(
        "crossing-unsafe",
        "in-process",
        &unsafe_out,
        &short,
        TIMEOUT,
    );
    let (d, n, body) = closest(&unsafe_out);
    assert!(
        d < body,
        "without the filter the swap must collide: closest {d} m"
    );
    assert!(n > 0);
    assert!(summary(&unsafe_out)["safety"].is_null());
    let events = String::from_utf8(read(&unsafe_out.join("events.csv"))).expect("utf-8");
    assert!(!events.contains("safety-"), "{events}");
    let _ = std::fs::remove_dir_all(&base);
}

/// Sim. II with the filter keeps `D` through the transient where the unfiltered law
/// brings two vehicles within millimetres (in process; the engines' equality is the test
/// above).
#[test]
fn sim2_novel_safe_keeps_the_distance_through_the_transient() {
    let base = scratch("safety-sim2");
    let out = base.join("safe");
    run_ok(
        "sim2-novel-safe",
        "in-process",
        &out,
        &["--duration", "3"],
        TIMEOUT,
    );
    let (d, n, body) = closest(&out);
    assert!(d >= body, "closest {d} m < {body} m");
    assert_eq!(n, 0);
    let s = summary(&out);
    assert!(s["safety"]["active_ticks"].as_u64().unwrap_or(0) > 0, "{s}");
    // The thesis scenario, unchanged (no [safety]), has the close pass that
    // sim2-novel-safe.toml describes: vehicles 3 and 4 within 8 mm at t = 1.9 s.
    let thesis = base.join("thesis");
    run_ok(
        "sim2-novel",
        "in-process",
        &thesis,
        &["--duration", "3"],
        TIMEOUT,
    );
    let (d, n, _) = closest(&thesis);
    assert!(d < 0.01, "sim2-novel's closest approach: {d} m");
    assert!(n > 0);
    assert!(summary(&thesis)["safety"].is_null());
    let _ = std::fs::remove_dir_all(&base);
}
