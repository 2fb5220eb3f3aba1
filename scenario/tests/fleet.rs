//! The generated fleets (`novel_fleet_toml`): the shipped `sim2-novel-64` is exactly the
//! generator's output, and generated fleets of several sizes load, resolve and validate
//! without warnings, with a spanning tree rooted at the leader.

use cohort_scenario::{builtin, novel_fleet_toml, parse, validate};

const SHIPPED: &str = "sim2-novel-64";

fn shipped_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{SHIPPED}.toml"))
}

#[test]
fn shipped_file_is_the_generators_output() {
    let b = builtin(SHIPPED).expect("registered as a built-in");
    assert!(
        b.toml == novel_fleet_toml(64),
        "scenarios/{SHIPPED}.toml differs from novel_fleet_toml(64); regenerate it with \
         `cargo test -p cohort-scenario --test fleet -- --ignored regenerate`"
    );
}

#[test]
fn generated_fleets_validate_without_warnings() {
    for n in [1, 5, 7, 16, 33, 64] {
        let text = novel_fleet_toml(n);
        let loaded =
            parse(&text, &format!("novel_fleet_toml({n})")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.scenario.name, format!("sim2-novel-{n}"));
        let r = loaded.resolve().unwrap_or_else(|e| panic!("{n}: {e}"));
        assert_eq!(r.vehicles, n);
        let a = validate(&r);
        assert!(a.warnings.is_empty(), "{n}: {a}");
    }
}

/// Rewrites the shipped file from the generator (run by hand after changing it).
#[test]
#[ignore = "writes scenarios/sim2-novel-64.toml"]
fn regenerate() {
    std::fs::write(shipped_path(), novel_fleet_toml(64)).expect("write the scenario");
}
