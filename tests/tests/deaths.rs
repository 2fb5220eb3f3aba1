//! Deaths and interruptions, over real processes: a death the launcher sees without
//! being the dead process's parent (iceoryx2 node liveness), the recorder's death, a
//! Ctrl-C, an aborted realtime run, and many `cohort status` at once. Each names what
//! happened in `summary.json`.

use cohort_tests::SpawnGuarded;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cohort_tests::{
    assert_no_shm, bin, cohort, find_child, lines, scratch, signal, start_run, summary, text,
    unique, wait_output,
};

const TIMEOUT: Duration = Duration::from_secs(120);

/// `cohort run <scenario> --only <roles>` in the background, and an agent for vehicle 5
/// started by hand (a child of this test, not of the launcher) once the run has begun
/// waiting for it.
fn split_with_hand_started_agent(
    scenario: &str,
    out: &Path,
    id: &str,
    duration: &str,
) -> (std::process::Child, std::process::Child) {
    let launcher = cohort_tests::run_cmd(
        scenario,
        "processes",
        out,
        &[
            "--run-id",
            id,
            "--duration",
            duration,
            "--only",
            "plant,leader,topology,recorder,agent:1-4",
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn_guarded()
    .expect("spawning cohort run");
    // The launcher checks the run id is free before it starts anyone: start the agent
    // once its roles are up.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !out.join("logs").join("agent-4.log").is_file() {
        assert!(Instant::now() < deadline, "the launcher did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let agent = Command::new(bin("cohort-agent"))
        .args(["--scenario", scenario, "--run-id", id, "--vehicle", "5"])
        .args(["--duration", duration])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn_guarded()
        .expect("spawning agent 5");
    (launcher, agent)
}

#[test]
fn a_death_is_seen_without_being_the_parent() {
    let out = scratch("notparent");
    let id = unique("notparent");
    let (launcher, mut agent) = split_with_hand_started_agent("sim2-novel", &out, &id, "20");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines(&out.join("trajectory.csv")) < 1 + 6 * 500 {
        assert!(Instant::now() < deadline, "the run did not get going");
        std::thread::sleep(Duration::from_millis(10));
    }
    let pid = agent.id();
    agent.kill().expect("killing our own agent");
    let _ = agent.wait();
    let o = wait_output(launcher, TIMEOUT);
    assert!(
        !o.status.success(),
        "a death ends a run with on_vehicle_loss = abort"
    );
    let said = text(&o);
    assert!(
        said.contains(&format!("agent-5 (pid {pid}")) && said.contains("at tick"),
        "the launcher names the process it did not start: {said}"
    );
    let s = summary(&out);
    assert_eq!(s["process_failure"]["role"], "agent-5", "{s}");
    assert_eq!(s["process_failure"]["pid"], pid, "{s}");
    assert!(
        s["outcome"]
            .as_str()
            .unwrap_or("")
            .starts_with("aborted: agent-5"),
        "{s}"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_death_without_being_the_parent_is_survived_when_the_scenario_says_continue() {
    let out = scratch("notparent-go");
    let id = unique("notparentgo");
    let (launcher, mut agent) =
        split_with_hand_started_agent("faults-vehicle-loss", &out, &id, "4");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines(&out.join("trajectory.csv")) < 1 + 6 * 500 {
        assert!(Instant::now() < deadline, "the run did not get going");
        std::thread::sleep(Duration::from_millis(10));
    }
    agent.kill().expect("killing our own agent");
    let _ = agent.wait();
    let o = wait_output(launcher, TIMEOUT);
    assert!(
        o.status.success(),
        "the run goes on without vehicle 5: {}",
        text(&o)
    );
    let s = summary(&out);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["lost_vehicles"], serde_json::json!([5]), "{s}");
    assert_eq!(s["process_failure"]["role"], "agent-5", "{s}");
    assert_eq!(s["process_failure"]["survived"], true, "{s}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_recorders_death_still_leaves_a_summary_naming_it() {
    let out = scratch("recorder-death");
    let id = unique("recdeath");
    let child = start_run("sim2-novel", &out, &id, &[], 5, 300);
    let recorder = find_child(child.id(), &["cohort-recorder"]).expect("the recorder");
    signal(recorder, libc::SIGKILL);
    let o = wait_output(child, TIMEOUT);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(
        said.contains("recorder (pid") && said.contains("signal 9"),
        "{said}"
    );
    let s = summary(&out);
    assert_eq!(s["process_failure"]["role"], "recorder", "{s}");
    assert!(
        s["outcome"]
            .as_str()
            .unwrap_or("")
            .starts_with("aborted: recorder"),
        "{s}"
    );
    assert_eq!(s["scenario"], "sim2-novel");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn ctrl_c_is_an_interruption_not_a_failure_of_a_process() {
    // A long enough run each: 5 vehicles as processes, the 64-vehicle fleet in process
    // (whose rows reach the disk in buffer-sized chunks).
    for (engine, scenario, rows) in [
        ("processes", "sim2-novel", 6 * 200),
        ("in-process", "sim2-novel-64", 65 * 20),
    ] {
        let out = scratch("sigint");
        let id = unique("sigint");
        let mut cmd = cohort_tests::run_cmd(scenario, engine, &out, &["--run-id", &id]);
        let child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn_guarded()
            .expect("spawning cohort run");
        let deadline = Instant::now() + Duration::from_secs(60);
        while lines(&out.join("trajectory.csv")) < 1 + rows {
            assert!(
                Instant::now() < deadline,
                "{engine}: the run did not get going"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        signal(child.id(), libc::SIGINT);
        let o = wait_output(child, TIMEOUT);
        assert!(
            !o.status.success(),
            "{engine}: an interrupted run must fail"
        );
        let s = summary(&out);
        let outcome = s["outcome"].as_str().unwrap_or("");
        assert!(
            outcome.starts_with("interrupted: signal 2"),
            "{engine}: {outcome}"
        );
        assert!(
            !text(&o).contains("another process of the run ended"),
            "{}",
            text(&o)
        );
        assert_no_shm(&id);
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn an_aborted_realtime_run_still_merges_its_timing() {
    let out = scratch("rt-abort");
    let id = unique("rtabort");
    let child = start_run(
        "sim2-novel",
        &out,
        &id,
        &["--mode", "realtime", "--duration", "10"],
        5,
        1000,
    );
    let agent = find_child(child.id(), &["cohort-agent", "--vehicle", "2"]).expect("agent 2");
    signal(agent, libc::SIGKILL);
    let o = wait_output(child, TIMEOUT);
    assert!(!o.status.success(), "sim2-novel does not survive a death");
    let latency: serde_json::Value =
        serde_json::from_slice(&cohort_tests::read(&out.join("latency.json"))).expect("JSON");
    assert_eq!(
        latency["missing"],
        serde_json::json!(["agent-2"]),
        "{latency}"
    );
    assert!(latency["processes"]["plant"]["loops"].as_u64().unwrap_or(0) > 0);
    let s = summary(&out);
    assert_eq!(s["process_failure"]["role"], "agent-2", "{s}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn many_status_calls_at_once_all_get_an_answer() {
    let out = scratch("status-flood");
    let id = unique("flood");
    let child = start_run("sim2-novel", &out, &id, &[], 5, 200);
    let calls: Vec<_> = (0..30)
        .map(|_| {
            Command::new(&*cohort_tests::COHORT)
                .args(["status", &id, "--timeout", "30"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn_guarded()
                .expect("spawning cohort status")
        })
        .collect();
    for c in calls {
        let o = wait_output(c, TIMEOUT);
        assert!(o.status.success(), "cohort status: {}", text(&o));
        assert!(!text(&o).contains("ExceedsMax"), "{}", text(&o));
    }
    signal(child.id(), libc::SIGTERM);
    let _ = wait_output(child, TIMEOUT);
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
    // And a run that is over says so.
    let o = cohort(&["status", &id]);
    assert!(
        !o.status.success() && text(&o).contains("no live run"),
        "{}",
        text(&o)
    );
}
