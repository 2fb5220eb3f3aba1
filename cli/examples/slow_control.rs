//! Measures what a slower control rate alone does to a scenario's error: runs it in one
//! process with the agents commanding every N-th plant tick (the realtime mode's timing
//! without its jitter). `cargo run -p cohort --example slow_control -- sim2-novel 1 5 10`

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map_or("sim2-novel", String::as_str);
    let m = cohort_engine::Model::load(spec)?;
    for every in args.iter().skip(1).filter_map(|a| a.parse::<u64>().ok()) {
        let dir = tempfile::tempdir()?;
        let s = cohort::realtime::emulate::run_slow_control(&m, dir.path(), every)?;
        println!(
            "{spec}: control every {every} tick(s) ({:.0} Hz): max position error after settle {:.4} m, final heading {:.4} rad, convergence {:?}",
            1.0 / (every as f64 * m.dt()),
            s.max_position_error_after_settle,
            s.final_errors.max_heading_error,
            s.convergence_time_s
        );
    }
    Ok(())
}
