//! The generated fleets (`novel_fleet_toml`): the shipped `sim2-novel-64` is exactly the
//! generator's output, and generated fleets of several sizes load, resolve and validate
//! without warnings, with a spanning tree rooted at the leader.

use cohort_scenario::{builtin, novel_fleet_toml, parse, validate};

const SHIPPED: &str = "sim2-novel-64";

#[test]
fn shipped_file_is_the_generators_output() {
    let b = builtin(SHIPPED).expect("registered as a built-in");
    assert!(
        b.toml == novel_fleet_toml(64),
        "scenarios/{SHIPPED}.toml differs from novel_fleet_toml(64); regenerate it with \
         `cargo run -p cohort-scenario --example regenerate_fleet`"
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
