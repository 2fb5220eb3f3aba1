//! The `cohort` command line as a user meets it: listing, validating, running in
//! process, and the exit status and message of each kind of broken scenario.

use std::path::Path;
use std::process::{Command, Output};

fn cohort(args: &[&str]) -> Output {
    Command::new(&*cohort_tests::COHORT)
        .args(args)
        .output()
        .expect("cohort runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Writes `sim2-novel` with one edit into `dir/name.toml` and returns its path.
fn broken(dir: &Path, name: &str, from: &str, to: &str) -> String {
    let base = cohort_scenario::builtin("sim2-novel")
        .expect("built-in")
        .toml;
    assert!(base.contains(from), "sim2-novel has no `{from}`");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, base.replacen(from, to, 1)).expect("write");
    path.display().to_string()
}

#[test]
fn scenarios_lists_every_builtin() {
    let o = cohort(&["scenarios"]);
    assert!(o.status.success());
    let out = text(&o);
    for b in cohort_scenario::builtins() {
        assert!(out.contains(b.name), "{} missing from\n{out}", b.name);
    }
}

#[test]
fn validate_reports_graphs_and_gains() {
    let o = cohort(&["validate", "sim1-cascade-ring"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(
        out.contains("0.143"),
        "ring's min Re eig(H) missing:\n{out}"
    );
    let o = cohort(&["validate", "sim3-switching-g1-only"]);
    assert!(o.status.success());
    assert!(text(&o).contains("no-spanning-tree"), "{}", text(&o));
}

#[test]
fn run_in_process_prints_what_summary_json_holds() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let o = cohort(&[
        "run",
        "ex3.1-first-order",
        "--engine",
        "in-process",
        "--duration",
        "3",
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("JSON");
    let printed = format!(
        "{:.6e}",
        summary["final"]["max_position_error"]
            .as_f64()
            .expect("number")
    );
    assert!(
        text(&o).contains(&printed),
        "{printed} not in\n{}",
        text(&o)
    );
    assert_eq!(summary["duration_s"].as_f64(), Some(3.0));
    // The override reached the resolved scenario.toml of the run folder.
    let resolved = std::fs::read_to_string(out.join("scenario.toml")).expect("scenario.toml");
    assert!(resolved.contains("duration = 3.0"), "{resolved}");
}

#[test]
fn broken_scenarios_exit_2_naming_the_key() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cases = [
        ("misspelt", "alpha1 = 2.0", "alpah1 = 2.0", "alpah1"),
        (
            "wrong-type",
            "count = 5",
            "count = \"five\"",
            "agents.count",
        ),
        (
            "unknown-law",
            "kind = \"novel\"",
            "kind = \"nouvelle\"",
            "law.kind",
        ),
        ("count-mismatch", "count = 5", "count = 6", "agents"),
        ("bad-edge", "\"5<-4\"", "\"9<-4\"", "graph.edges"),
    ];
    for (name, from, to, key) in cases {
        let path = broken(dir.path(), name, from, to);
        for cmd in ["validate", "run"] {
            let mut args = vec![cmd, path.as_str()];
            if cmd == "run" {
                args.extend(["--engine", "in-process"]);
            }
            let o = cohort(&args);
            let out = text(&o);
            assert_eq!(o.status.code(), Some(2), "{name} {cmd}: {out}");
            assert!(
                out.contains(key),
                "{name} {cmd}: `{key}` not named in {out}"
            );
            assert!(out.contains(&path), "{name} {cmd}: file not named in {out}");
        }
    }
}

#[test]
fn a_misspelt_key_gets_line_and_column() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = broken(dir.path(), "misspelt", "alpha1 = 2.0", "alpah1 = 2.0");
    let o = cohort(&["validate", &path]);
    let out = text(&o);
    let line = cohort_scenario::builtin("sim2-novel")
        .expect("built-in")
        .toml
        .lines()
        .position(|l| l.starts_with("alpha1"))
        .expect("line")
        + 1;
    assert!(
        out.contains(&format!("{path}:{line}:")),
        "no {path}:{line}: in {out}"
    );
}

#[test]
fn unknown_scenario_names_the_builtins() {
    let o = cohort(&["run", "sim2-novle", "--engine", "in-process"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("sim2-novel"), "{}", text(&o));
}

/// docs/scenarios.md's ill-conditioned negative control, run from the command line: exit
/// status 3, a message saying it diverged, `diverged` in summary.json, and no non-finite
/// number in the CSV.
#[test]
fn a_diverging_run_exits_3_and_writes_no_nan() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut toml = cohort_scenario::builtin("sim3-exact")
        .expect("built-in")
        .toml
        .to_string();
    for (from, to) in [
        ("m = 1.0               # kg", "m = 10.0"),
        ("inertia = 1.0         # kg m^2", "inertia = 0.5"),
        ("k = 20.0", "k = 5.0"),
        (
            "nominal = { m = 1.0, inertia = 1.0 }",
            "nominal = { m = 10.0, inertia = 0.5 }",
        ),
        (
            "settle_time = 20.0",
            "divergence_bound = 10.0\nsettle_time = 20.0",
        ),
    ] {
        assert!(toml.contains(from), "sim3-exact has no `{from}`");
        toml = toml.replacen(from, to, 1);
    }
    let path = dir.path().join("ill.toml");
    std::fs::write(&path, toml).expect("write");
    let out = dir.path().join("run");
    let o = cohort(&[
        "run",
        path.to_str().expect("utf-8"),
        "--engine",
        "in-process",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("diverged"), "{}", text(&o));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("JSON");
    assert_eq!(summary["diverged"], true);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("csv");
    assert!(
        !csv.contains("NaN") && !csv.contains("inf"),
        "non-finite in CSV"
    );
}
