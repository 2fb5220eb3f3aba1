//! The generated 64-vehicle fleet (`sim2-novel-64`) meets its own `[check]` with the
//! in-process engine: the deep chain of blocks converges, and stays within the bound
//! from `settle_time` on.

use cohort_engine::{Model, Overrides};
use cohort_runtime::run_in_process;

#[test]
fn sim2_novel_64_meets_its_check_in_process() {
    let dir = tempfile::tempdir().expect("temp dir");
    let m = Model::load_with("sim2-novel-64", &Overrides::default()).expect("built-in loads");
    assert_eq!(m.vehicles(), 64);
    let s = run_in_process(&m, &dir.path().join("run"), &mut |_| {}).expect("runs");
    assert!(!s.diverged, "{}", s.outcome);
    assert!(
        s.bound_met,
        "max position error after settle {} (tolerance {}), convergence at {:?} s",
        s.max_position_error_after_settle, s.tolerance, s.convergence_time_s
    );
}
