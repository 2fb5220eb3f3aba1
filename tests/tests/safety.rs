//! Collision avoidance end to end: the safety filter in both engines, bit for
//! bit, with the sensed vehicles going over the wire in the sensor samples; the crossing
//! scenario keeps `D` with the filter and collides without it (the negative control); the
//! closest approach, the body-size count and the filter's activity land in
//! `summary.json` and `events.csv`. Short durations: the transient is where it happens
//! (one full run: crossing-car settling after its filter lets go).
//!
//! Every run has its own run id; nothing but the runs these tests start is touched.

use std::path::Path;
use std::time::Duration;

use cohort_tests::{
    assert_no_shm, output_timeout, read, run_cmd, run_ok, scratch, summary, unique,
};

const TIMEOUT: Duration = Duration::from_secs(180);

/// How much of `crossing-car` the engine test runs, s: the cars have passed each other
/// and the filter has let go (its last active tick is near 7 s).
const CAR_CROSSING: &str = "8";

fn closest(out: &Path) -> (f64, u64, f64) {
    let s = summary(out);
    let d = s["closest"]["distance"].as_f64().expect("closest.distance");
    let n = s["ticks_closer_than_body"]
        .as_u64()
        .expect("ticks_closer_than_body");
    let body = s["body_size"].as_f64().expect("body_size");
    (d, n, body)
}

/// `safe` in processes (lockstep) equals the in-process run byte for byte (trajectory and
/// events, which hold every `safety-on` / `safety-off`), keeps every pair at least `body`
/// apart at every tick, and the filter was what did it: `unsafe_twin`, the same start
/// without it, collides. The first `duration` seconds (the crossing).
fn crossing_in_both_engines(safe: &str, unsafe_twin: &str, duration: &str, body: f64) {
    let base = scratch(&format!("safety-{safe}"));
    let short = ["--duration", duration];
    let reference = base.join("in-process");
    run_ok(safe, "in-process", &reference, &short, TIMEOUT);
    let id = unique("safe");
    let got = base.join("processes");
    let mut args = short.to_vec();
    args.extend(["--run-id", &id]);
    run_ok(safe, "processes", &got, &args, TIMEOUT);
    assert_no_shm(&id);
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&reference.join(file)) == read(&got.join(file)),
            "{safe}: {file} differs between the engines"
        );
    }
    for out in [&reference, &got] {
        let (d, n, b) = closest(out);
        assert_eq!(b, body);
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

    // The negative control: the same crossing without the filter.
    let unsafe_out = base.join("unsafe");
    run_ok(unsafe_twin, "in-process", &unsafe_out, &short, TIMEOUT);
    let (d, n, b) = closest(&unsafe_out);
    assert_eq!(b, body);
    assert!(
        d < body,
        "{unsafe_twin}: without the filter the crossing must collide: closest {d} m"
    );
    assert!(n > 0);
    assert!(summary(&unsafe_out)["safety"].is_null());
    let events = String::from_utf8(read(&unsafe_out.join("events.csv"))).expect("utf-8");
    assert!(!events.contains("safety-"), "{events}");
    let _ = std::fs::remove_dir_all(&base);
}

/// The unicycles' formation swap.
#[test]
fn crossing_keeps_the_distance_in_both_engines_byte_identical_and_collides_without() {
    crossing_in_both_engines("crossing", "crossing-unsafe", "2.5", 0.2);
}

/// The cars' crossing: the filter predicts the car's own plant (steering lag and rate
/// limit) and brakes; the processes engine carries it bit for bit.
#[test]
fn crossing_car_keeps_the_distance_in_both_engines_byte_identical_and_collides_without() {
    crossing_in_both_engines("crossing-car", "crossing-car-unsafe", CAR_CROSSING, 0.2);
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

/// `crossing-car` in full (in process): the filter lets go within 10 s and the formation
/// meets sim2-car's bound from 20 s, with no pair ever closer than `D`. The negative
/// control: the same with the unicycles' `gamma = 500 1/s` keeps the distance as well,
/// but braking alone jams the crossing and the bound is missed.
#[test]
fn crossing_car_reaches_the_formation_after_the_filter_lets_go_and_jams_with_gamma_500() {
    let base = scratch("safety-car-bound");
    let out = base.join("safe");
    run_ok("crossing-car", "in-process", &out, &[], TIMEOUT);
    let s = summary(&out);
    assert_eq!(s["bound_met"], true, "{s}");
    let last = s["safety"]["last_t"].as_f64().expect("safety.last_t");
    assert!(last < 10.0, "the filter still active at {last} s");
    let (d, n, body) = closest(&out);
    assert!(d >= body && n == 0, "closest {d} m, {n} ticks");

    std::fs::create_dir_all(&base).expect("scratch dir");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/crossing-car.toml");
    let text = String::from_utf8(read(&file)).expect("utf-8");
    let from = "gain = 30.0         # 1/s";
    assert!(text.contains(from), "{}", file.display());
    let jam = base.join("jam.toml");
    std::fs::write(&jam, text.replacen(from, "gain = 500.0        # 1/s", 1)).expect("write");
    let jammed = base.join("jammed");
    let path = jam.to_str().expect("utf-8 path");
    output_timeout(run_cmd(path, "in-process", &jammed, &[]), TIMEOUT);
    let s = summary(&jammed);
    assert_eq!(s["bound_met"], false, "gamma = 500 did not jam: {s}");
    let (d, n, body) = closest(&jammed);
    assert!(d >= body && n == 0, "closest {d} m, {n} ticks");
    let _ = std::fs::remove_dir_all(&base);
}
