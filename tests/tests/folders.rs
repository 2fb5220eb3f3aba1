//! A run folder belongs to one run, with the real `cohort` binary and its processes: two
//! runs started together without `--out` get two folders; a second run on a live run's
//! `--out` is refused (exit 2, naming the holder) and the first run's folder stays the
//! in-process run's byte for byte; `--out /` is refused; a scenario name with `../` stays
//! inside the runs folder.

use cohort_tests::SpawnGuarded;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use cohort_tests::{COHORT, read, run_cmd, scratch, start_run, text, unique, wait_output};

const TIMEOUT: Duration = Duration::from_secs(240);

/// `cohort run ARGS` in `cwd`, to its end.
fn run_in(cwd: &Path, args: &[&str]) -> std::process::Output {
    let child = Command::new(&*COHORT)
        .current_dir(cwd)
        .arg("run")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort run");
    wait_output(child, TIMEOUT)
}

/// The folders directly under `dir`.
fn folders(dir: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found
}

#[test]
fn two_runs_started_together_without_out_get_two_complete_folders() {
    let cwd = scratch("folders-pair");
    std::fs::create_dir_all(&cwd).expect("scratch");
    let start = || {
        Command::new(&*COHORT)
            .current_dir(&cwd)
            .args([
                "run",
                "sim2-novel",
                "--duration",
                "1",
                "--engine",
                "processes",
            ])
            .args(["--quiet", "--run-id", &unique("pair")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn_guarded()
            .expect("spawning cohort run")
    };
    let (a, b) = (start(), start());
    let (a, b) = (wait_output(a, TIMEOUT), wait_output(b, TIMEOUT));
    assert!(a.status.success(), "{}", text(&a));
    assert!(b.status.success(), "{}", text(&b));
    let runs = folders(&cwd.join("runs"));
    assert_eq!(runs.len(), 2, "two folders: {runs:?}");
    for run in &runs {
        assert!(
            run.join("summary.json").is_file(),
            "{} is complete",
            run.display()
        );
        // 1 s at 1 kHz, 5 followers and the leader: a header and 1001 ticks of 6 rows.
        let rows = String::from_utf8_lossy(&read(&run.join("trajectory.csv")))
            .lines()
            .count();
        assert_eq!(rows, 1 + 1001 * 6, "{}", run.display());
    }
    let _ = std::fs::remove_dir_all(&cwd);
}

#[test]
fn a_second_run_on_a_live_runs_out_is_refused_and_the_first_is_intact() {
    let out = scratch("folders-live");
    let id = unique("live");
    let first = start_run("sim2-novel", &out, &id, &["--duration", "20"], 5, 200);
    let second = run_cmd("sim2-novel", "in-process", &out, &["--duration", "1"])
        .output()
        .expect("cohort run");
    let said = text(&second);
    assert_eq!(second.status.code(), Some(2), "{said}");
    assert!(
        said.contains("is in use by") && said.contains(&first.id().to_string()),
        "names the launcher holding it (pid {}): {said}",
        first.id()
    );
    let first = wait_output(first, TIMEOUT);
    assert!(first.status.success(), "{}", text(&first));
    let reference = scratch("folders-live-ref");
    let o = run_cmd(
        "sim2-novel",
        "in-process",
        &reference,
        &["--duration", "20"],
    )
    .output()
    .expect("in-process run");
    assert!(o.status.success(), "{}", text(&o));
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&out.join(file)) == read(&reference.join(file)),
            "{file} of the first run is the in-process run's"
        );
    }
    // Negative control: once the first run has ended, its finished folder is refused
    // still (it holds a run), and --force replaces it.
    let again = run_cmd("sim2-novel", "in-process", &out, &["--duration", "1"])
        .output()
        .expect("cohort run");
    assert_eq!(again.status.code(), Some(2), "{}", text(&again));
    let forced = run_cmd(
        "sim2-novel",
        "in-process",
        &out,
        &["--duration", "1", "--force"],
    )
    .output()
    .expect("cohort run");
    assert!(forced.status.success(), "{}", text(&forced));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&reference);
}

#[test]
fn out_slash_is_refused_and_a_dotted_name_stays_in_the_runs_folder() {
    let cwd = scratch("folders-names");
    std::fs::create_dir_all(&cwd).expect("scratch");
    let o = run_in(&cwd, &["sim2-novel", "--duration", "0.01", "--out", "/"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains('/'), "{}", text(&o));

    let scenario = cwd.join("dotted.toml");
    let builtin = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sim2-novel.toml");
    let toml = std::fs::read_to_string(&builtin).expect("the built-in's file");
    assert!(toml.contains("\nname = \"sim2-novel\""), "{toml}");
    let toml = toml.replace("\nname = \"sim2-novel\"", "\nname = \"../../x\"");
    std::fs::write(&scenario, toml).expect("writing the scenario");
    let o = run_in(
        &cwd,
        &[
            &scenario.display().to_string(),
            "--duration",
            "0.01",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let runs = folders(&cwd.join("runs"));
    assert_eq!(runs.len(), 1, "{runs:?}");
    // Negative control: nothing was written beside or above the runs folder.
    assert!(!cwd.join("x").exists() && !cwd.parent().is_some_and(|p| p.join("x").exists()));
    assert_eq!(folders(&cwd), [cwd.join("runs")]);
    let _ = std::fs::remove_dir_all(&cwd);
}
