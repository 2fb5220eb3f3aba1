//! Every built-in scenario, run by the in-process engine, meets the bound its `[check]`
//! states (docs/scenarios.md), and each negative control fails the way docs/scenarios.md
//! says.

use cohort_engine::{Model, Overrides, Summary};
use cohort_runtime::run_in_process;

fn run(name: &str, overrides: Overrides) -> Summary {
    let m = Model::load_with(name, &overrides).expect("built-in scenario loads");
    let dir = tempfile::tempdir().expect("temp dir");
    run_in_process(&m, dir.path(), &mut |_| {}).expect("run completes")
}

fn check(name: &str) -> Summary {
    let s = run(name, Overrides::default());
    assert!(
        s.bound_met,
        "{name}: bound not met: final {:?}, after settle pos {} head {}, min after settle {}, outcome {}",
        s.final_errors,
        s.max_position_error_after_settle,
        s.max_heading_error_after_settle,
        s.min_position_error_after_settle,
        s.outcome
    );
    s
}

#[test]
fn ex3_1_first_order() {
    check("ex3.1-first-order");
}

#[test]
fn ex3_2_double_integrator() {
    check("ex3.2-double-integrator");
}

#[test]
fn sim1_cascade() {
    let s = check("sim1-cascade");
    assert!(s.final_errors.max_position_error < 1e-3);
    assert!(s.final_errors.max_heading_error < 1e-4);
}

#[test]
fn sim1_cascade_ring_converges_slower_than_the_tree() {
    let ring = check("sim1-cascade-ring");
    let tree = run(
        "sim1-cascade",
        Overrides {
            duration: Some(30.0),
            ..Overrides::default()
        },
    );
    // Smallest Re eig(H): ring 0.143, tree 1: the ring must settle later.
    let ring_t = ring.convergence_time_s.expect("ring converges");
    let tree_t = tree.convergence_time_s.expect("tree converges");
    assert!(ring_t > tree_t, "ring {ring_t} s vs tree {tree_t} s");
}

#[test]
fn sim2_novel() {
    check("sim2-novel");
}

#[test]
fn single_vehicle() {
    check("single-vehicle");
}

#[test]
fn summary_json_matches_the_returned_summary() {
    let m = Model::load("ex3.1-first-order").expect("loads");
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run_in_process(&m, dir.path(), &mut |_| {}).expect("runs");
    let text = std::fs::read_to_string(dir.path().join("summary.json")).expect("summary");
    let json: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    assert_eq!(
        json["final"]["max_position_error"].as_f64(),
        Some(s.final_errors.max_position_error)
    );
    assert_eq!(json["scenario"], "ex3.1-first-order");
    assert_eq!(json["engine"], "in-process");
    for key in [
        "mode",
        "vehicles",
        "duration_s",
        "ticks",
        "wall_time_s",
        "convergence_time_s",
        "tolerance",
        "dropped_samples",
        "faults",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).expect("csv");
    // 5 followers + the leader per tick, ticks 0..=N, plus the header.
    assert_eq!(csv.lines().count(), 1 + 6 * (m.ticks() as usize + 1));
}

/// Loads a built-in scenario's text with some lines replaced, as a user's edited copy.
fn variant(name: &str, edits: &[(&str, &str)]) -> Model {
    let b = cohort_scenario::builtin(name).expect("built-in exists");
    let mut text = b.toml.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    let loaded = cohort_scenario::parse(&text, &format!("variant of {name}")).expect("parses");
    Model::from_loaded(&loaded, &Overrides::default()).expect("resolves")
}

fn run_model(m: &Model) -> Summary {
    let dir = tempfile::tempdir().expect("temp dir");
    run_in_process(m, dir.path(), &mut |_| {}).expect("run completes")
}

#[test]
fn sim2_novel_negative_control_rho1_below_leader_rate() {
    let m = variant("sim2-novel", &[("rho1 = 2.0", "rho1 = 0.6")]);
    let s = run_model(&m);
    // docs/scenarios.md: the heading error stays near 0.8 rad.
    let h = s.final_errors.max_heading_error;
    assert!((0.6..1.0).contains(&h), "heading error {h}");
    assert!(!s.bound_met);
    assert!(
        s.warnings.iter().any(|w| w.starts_with("gain-below-rate")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn sim3_exact() {
    check("sim3-exact");
}

#[test]
fn sim3_robust() {
    check("sim3-robust");
}

#[test]
fn sim3_adaptive_tracks_and_estimates_the_mass() {
    let m = Model::load("sim3-adaptive").expect("loads");
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run_in_process(&m, dir.path(), &mut |_| {}).expect("runs");
    assert!(s.bound_met, "{:?}", s.final_errors);
    // m_hat -> 1.0 +- 0.05 (docs/scenarios.md), read back from the last rows of the CSV.
    let text = std::fs::read_to_string(dir.path().join("trajectory.csv")).expect("csv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = head
        .iter()
        .position(|c| *c == "m_hat")
        .expect("m_hat column");
    let vehicle = head
        .iter()
        .position(|c| *c == "vehicle")
        .expect("vehicle column");
    let last: Vec<Vec<&str>> = text
        .lines()
        .rev()
        .take(5)
        .map(|l| l.split(',').collect())
        .collect();
    for row in last {
        assert_ne!(row[vehicle], "0");
        let m_hat: f64 = row[col].parse().expect("number");
        assert!((m_hat - 1.0).abs() < 0.05, "m_hat = {m_hat}");
    }
}

#[test]
fn sim3_switching_converges_on_the_union() {
    check("sim3-switching");
}

#[test]
fn sim3_switching_g1_only_does_not_converge() {
    let s = check("sim3-switching-g1-only");
    assert!(s.final_errors.max_position_error > 1.0);
    assert!(
        s.warnings.iter().any(|w| w.starts_with("no-spanning-tree")),
        "{:?}",
        s.warnings
    );
}

/// docs/scenarios.md's ill-conditioned negative control: a scalar `k = 5` on a vehicle with
/// `m = 10, I = 0.5` (badly conditioned `M`) runs away; the run says so instead of
/// writing the runaway into the CSV as if it were a result.
#[test]
fn sim3_exact_ill_conditioned_negative_control_diverges() {
    let m = variant(
        "sim3-exact",
        &[
            ("m = 1.0               # kg", "m = 10.0"),
            ("inertia = 1.0         # kg m^2", "inertia = 0.5"),
            ("k = 20.0", "k = 5.0"),
            (
                "nominal = { m = 1.0, inertia = 1.0 }",
                "nominal = { m = 10.0, inertia = 0.5 }",
            ),
            (
                "settle_time = 20.0    # at the end of the run",
                "settle_time = 20.0\ndivergence_bound = 10.0",
            ),
        ],
    );
    let s = run_model(&m);
    assert!(s.diverged, "{}", s.outcome);
    assert!(!s.bound_met);
    assert!(s.outcome.contains("divergence_bound"), "{}", s.outcome);
    // The well-conditioned original with the same bound does not trip it.
    let ok = variant(
        "sim3-exact",
        &[(
            "settle_time = 20.0    # at the end of the run",
            "settle_time = 20.0\ndivergence_bound = 10.0",
        )],
    );
    let s = run_model(&ok);
    assert!(!s.diverged && s.bound_met, "{}", s.outcome);
}

#[test]
fn sim2_novel_under_a_speed_limit_clips_and_counts() {
    // Lab-robot limits, 1.5 m/s and 3 rad/s: the smooth law (boundary layer 0.003) is
    // clipped only in the transient and still meets the bound; the count is reported as
    // speed clips, not torque saturations.
    let m = variant(
        "sim2-novel",
        &[
            ("rho1 = 2.0", "rho1 = 2.0\nboundary_layer = 0.003"),
            ("[agents]\n", "[agents]\nv_max = 1.5\nw_max = 3.0\n"),
        ],
    );
    let s = run_model(&m);
    eprintln!(
        "sim2-novel, layer 0.003, v_max 1.5, w_max 3: {} clips, after settle pos {} head {}",
        s.speed_clips, s.max_position_error_after_settle, s.max_heading_error_after_settle
    );
    assert!(s.bound_met, "{}", s.max_heading_error_after_settle);
    assert!(s.speed_clips > 0 && s.torque_saturations == 0);
    // Without limits nothing is counted.
    let free = variant(
        "sim2-novel",
        &[("rho1 = 2.0", "rho1 = 2.0\nboundary_layer = 0.003")],
    );
    assert_eq!(run_model(&free).speed_clips, 0);
}

#[test]
fn sim2_car_meets_its_bound_with_steering_lag_and_limits() {
    // The look-ahead law on cars with a 0.05 s steering lag and a 3 rad/s servo.
    let s = check("sim2-car");
    eprintln!(
        "sim2-car after 10 s: pos {}, head {}, speed clips {}",
        s.max_position_error_after_settle, s.max_heading_error_after_settle, s.speed_clips
    );
    assert!(s.max_position_error_after_settle < 0.005);
    assert!(s.max_heading_error_after_settle < 0.005);
    // The transient asks for more than 1.5 m/s: the plant clips and counts it.
    assert!(s.speed_clips > 0);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
}

/// sim2-car's cars under the thesis's novel law instead of the look-ahead law.
fn sim2_car_with_novel_law(boundary_layer: f64) -> Model {
    let law = format!(
        "kind = \"novel\"\nalpha1 = 2.0\nku = 4.0\nrho1 = 2.0\nrho2 = 2.0\n\
         boundary_layer = {boundary_layer}\n"
    );
    let b = cohort_scenario::builtin("sim2-car").expect("built-in exists");
    let start = b
        .toml
        .find("kind = \"look-ahead\"")
        .expect("sim2-car's law");
    let end = b.toml[start..].find("\n\n").expect("end of [law]") + start + 1;
    variant("sim2-car", &[(&b.toml[start..end], &law)])
}

#[test]
fn sim2_car_negative_controls() {
    // phi_max = 0.1 rad: turning radius 2.99 m > the 2 m circle; validate warns.
    let s = check("sim2-car-tight-steering");
    assert!(
        s.min_position_error_after_settle > 2.0,
        "{}",
        s.min_position_error_after_settle
    );
    assert!(
        s.warnings
            .iter()
            .any(|w| w.starts_with("turn-below-car-radius")),
        "{:?}",
        s.warnings
    );
    // The thesis's law on the same cars, pure sign and with a boundary layer: the
    // chattering v flips phi_des = atan(w l / v), the 0.05 s lag averages it out and the
    // fleet does not track.
    for layer in [0.0, 0.01] {
        let s = run_model(&sim2_car_with_novel_law(layer));
        eprintln!(
            "sim2-car, novel law, boundary layer {layer}: after 10 s min {} max {}",
            s.min_position_error_after_settle, s.max_position_error_after_settle
        );
        assert!(!s.bound_met && s.min_position_error_after_settle > 0.1);
    }
}
