//! `cohort run ... --live`: the run starts its own viewer (`cohort view` in a process of
//! its own), a Foxglove protocol client follows the run to its end, the viewer keeps
//! serving after the run until `cohort run` is stopped, and then it is gone too. Where no
//! viewer could see the run (the in-process engine) or serve it (an address it cannot
//! listen on) `--live` is refused before the run.

use std::io::BufReader;
use std::process::Stdio;
use std::time::Duration;

use cohort_tests::foxglove_client::{connect, read_to_end, subscribe, value_after};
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
        .spawn_guarded()
        .expect("spawning cohort run --live");
    let mut said = BufReader::new(run.stdout.take().expect("piped"));
    let mut lines = Vec::new();
    let port: u16 = value_after(&mut said, "ws://127.0.0.1:", &mut lines);
    let (mut ws, channels) = connect(port);
    subscribe(&mut ws, &channels, &["/scene", "/status"]);
    let got = read_to_end(&mut ws, 2);
    assert!(
        got.iter().filter(|m| m.0 == 1).count() >= 10,
        "a 4 s run at 30 frames/s: {} scenes",
        got.iter().filter(|m| m.0 == 1).count()
    );
    // After the run: the summary table, then the viewer's pid, still serving.
    let pid: u32 = value_after(&mut said, "cohort view (pid ", &mut lines);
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

#[test]
fn live_is_refused_before_the_run_on_an_address_it_could_not_serve() {
    // A port another process holds, then an address that is not ADDR:PORT.
    let held = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let taken = held.local_addr().expect("its address").to_string();
    for (listen, says) in [
        (taken.as_str(), "the viewer could not listen there"),
        ("8765", "give ADDR:PORT"),
    ] {
        let out = scratch("live-bad-address");
        let o = run_cmd("sim2-novel", "processes", &out, &["--live", listen])
            .output()
            .expect("running cohort");
        assert_eq!(o.status.code(), Some(2), "--live {listen}: {}", text(&o));
        assert!(text(&o).contains(says), "--live {listen}: {}", text(&o));
        assert!(
            !out.join("trajectory.csv").exists(),
            "--live {listen}: refused before the run"
        );
    }
    // Control: a_run_with_live_serves_itself_until_stopped (port 0); `live::check`'s
    // unit tests accept the same port once it is free.
}
