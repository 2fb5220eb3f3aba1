//! `cohort run ... --live`: the run starts its own viewer (`cohort view` in a process of
//! its own), a Foxglove protocol client follows the run to its end, the viewer keeps
//! serving after the run until `cohort run` is stopped, and then it is gone too. Where no
//! viewer could see the run (the in-process engine) `--live` is refused.

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::Duration;

use cohort_tests::foxglove_client::{connect, read_to_end, subscribe};
use cohort_tests::*;

#[test]
fn a_run_with_live_serves_itself_until_stopped() {
    let id = unique("live");
    let out = scratch("live-run");
    let mut run = run_cmd("sim2-novel", "processes", &out, &["--run-id", &id])
        .args([
            "--mode",
            "realtime",
            "--duration",
            "4",
            "--live",
            "127.0.0.1:0",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run --live");
    let mut said = BufReader::new(run.stdout.take().expect("piped"));
    let mut lines = Vec::new();
    let port: u16 = loop {
        let mut line = String::new();
        if said.read_line(&mut line).expect("cohort run's output") == 0 {
            panic!("no viewer address in {lines:?}");
        }
        if let Some(p) = line
            .split("ws://127.0.0.1:")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|p| p.parse().ok())
        {
            break p;
        }
        lines.push(line);
    };
    let (mut ws, channels) = connect(port);
    subscribe(&mut ws, &channels, &["/scene", "/status"]);
    let got = read_to_end(&mut ws, 2);
    assert!(
        got.iter().filter(|m| m.0 == 1).count() >= 10,
        "a 4 s run at 30 frames/s: {} scenes",
        got.iter().filter(|m| m.0 == 1).count()
    );
    // After the run: the summary table, then the viewer's pid, still serving.
    let pid: u32 = loop {
        let mut line = String::new();
        if said.read_line(&mut line).expect("cohort run's output") == 0 {
            panic!("cohort run did not say the viewer keeps serving: {lines:?}");
        }
        if let Some(p) = line
            .split("cohort view (pid ")
            .nth(1)
            .and_then(|r| r.split(')').next())
            .and_then(|p| p.parse().ok())
        {
            break p;
        }
        lines.push(line);
    };
    let proc_dir = std::path::PathBuf::from(format!("/proc/{pid}"));
    assert!(proc_dir.exists(), "the viewer {pid} serves after the run");
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        run.try_wait().expect("waiting").is_none(),
        "cohort run waits for Ctrl-C"
    );
    // Ctrl-C: `cohort run` stops its viewer and ends as the run did (completed: 0).
    signal(run.id(), libc::SIGINT);
    let done = wait_output(run, Duration::from_secs(60));
    assert!(done.status.success(), "cohort run --live: {}", text(&done));
    assert!(!proc_dir.exists(), "the viewer {pid} outlived cohort run");
    assert_eq!(summary(&out)["outcome"], "completed");
}

#[test]
fn live_is_refused_where_no_viewer_could_see_the_run() {
    let out = scratch("live-in-process");
    let o = run_cmd("sim2-novel", "in-process", &out, &["--live"])
        .output()
        .expect("running cohort");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--live needs --engine processes"),
        "{}",
        text(&o)
    );
    // Control: the same flags without --live run.
    let out = scratch("live-in-process-control");
    let o = run_cmd("sim2-novel", "in-process", &out, &["--duration", "1"])
        .output()
        .expect("running cohort");
    assert!(o.status.success(), "{}", text(&o));
}
