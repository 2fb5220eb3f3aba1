//! Rewrites `scenarios/sim2-novel-64.toml` from the fleet generator, after a change to
//! `novel_fleet_toml`: `cargo run -p cohort-scenario --example regenerate_fleet`.

fn main() -> std::io::Result<()> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sim2-novel-64.toml");
    std::fs::write(&path, cohort_scenario::novel_fleet_toml(64))?;
    println!("wrote {}", path.display());
    Ok(())
}
