//! End-to-end tests of the process engine: they run the real `cohort` binary and the real
//! role binaries (`cohort-plant`, `cohort-agent`, ...), built by cargo for this test.
//!
//! Every test uses its own run ids (test process id + a counter), and checks only the
//! shared-memory files of its own runs, so test binaries running at once never collide.
//! Tests signal only processes they started (or the children of those), by pid.

use cohort_tests::SpawnGuarded;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use cohort_ipc::housekeeping;
use cohort_ipc::{IpcError, Run};
use cohort_ipc_schema::Service;
use cohort_ipc_schema::{Command as CommandMsg, SensorSample, names};

use cohort_tests::{
    assert_no_shm, children_of, find_child, lines, output_timeout, read, run_cmd, scratch, unique,
};

fn run_ok(scenario: &str, engine: &str, out: &Path, extra: &[&str]) {
    cohort_tests::run_ok(scenario, engine, out, extra, RUN_TIMEOUT);
}

static AGENT: std::sync::LazyLock<std::path::PathBuf> =
    std::sync::LazyLock::new(|| cohort_tests::bin("cohort-agent"));
/// A run that takes longer than this is stuck.
const RUN_TIMEOUT: Duration = Duration::from_secs(600);

/// Simulated seconds per scenario in the equality test: the full scenario unless
/// `COHORT_TEST_DURATION` says otherwise.
fn test_duration() -> Option<String> {
    std::env::var("COHORT_TEST_DURATION").ok()
}

/// Waits for `child` with a timeout, killing it (our own child, by pid) if it hangs.
fn wait_timeout(child: &mut Child, timeout: Duration) -> ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("waiting for a child") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("process {} did not end within {timeout:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn every_builtin_scenario_matches_the_in_process_engine_byte_for_byte() {
    let base = scratch("equal");
    let duration = test_duration();
    let mut extra: Vec<&str> = Vec::new();
    if let Some(d) = &duration {
        extra.extend(["--duration", d.as_str()]);
    }
    for b in cohort_scenario::builtins() {
        let mut extra = extra.clone();
        // 66 debug processes run a few hundred ticks/s on 2 cores: a full 30 s of the
        // 64-vehicle fleet would take minutes, and equality needs no convergence (its
        // in-process convergence is tests/fleet.rs's).
        if b.name == "sim2-novel-64" && duration.is_none() {
            extra.extend(["--duration", "1"]);
        }
        // The car fleets: 2 s covers the steering actuator, the speed clips and the
        // car's state slot phi in both engines; their bounds are engine/tests/builtins.rs's.
        if b.name.contains("car") && duration.is_none() {
            extra.extend(["--duration", "2"]);
        }
        let reference = base.join(format!("{}-in-process", b.name));
        run_ok(b.name, "in-process", &reference, &extra);
        let id = unique("eq");
        let got = base.join(format!("{}-processes", b.name));
        let mut with_id = extra.clone();
        with_id.extend(["--run-id", id.as_str()]);
        run_ok(b.name, "processes", &got, &with_id);
        for file in ["trajectory.csv", "events.csv", "scenario.toml"] {
            assert!(
                read(&reference.join(file)) == read(&got.join(file)),
                "{}: {file} of --engine processes differs from --engine in-process",
                b.name
            );
        }
        let summary: serde_json::Value =
            serde_json::from_slice(&read(&got.join("summary.json"))).expect("summary.json");
        assert_eq!(summary["engine"], "processes");
        assert_eq!(summary["dropped_samples"], 0);
        assert_no_shm(&id);
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let base = scratch("two");
    let reference = base.join("in-process");
    run_ok("sim2-novel", "in-process", &reference, &["--duration", "2"]);
    let ids = [unique("a"), unique("b")];
    let outs = [base.join("a"), base.join("b")];
    let mut children: Vec<Child> = ids
        .iter()
        .zip(&outs)
        .map(|(id, out)| {
            run_cmd(
                "sim2-novel",
                "processes",
                out,
                &["--duration", "2", "--run-id", id],
            )
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn_guarded()
            .expect("spawning cohort run")
        })
        .collect();
    for child in children.iter_mut() {
        let status = wait_timeout(child, RUN_TIMEOUT);
        assert!(status.success(), "a concurrent run failed: {status}");
    }
    let want = read(&reference.join("trajectory.csv"));
    for (id, out) in ids.iter().zip(&outs) {
        assert!(
            want == read(&out.join("trajectory.csv")),
            "run {id} differs"
        );
        assert_no_shm(id);
    }
    let _ = std::fs::remove_dir_all(&base);
}

/// Starts a long processes run and waits until it has recorded `ticks` ticks.
fn start_long_run(out: &Path, id: &str, ticks: usize) -> Child {
    let child = run_cmd("sim2-novel", "processes", out, &["--run-id", id])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort run");
    let deadline = Instant::now() + Duration::from_secs(120);
    // sim2-novel: 5 followers, so one tick is 6 rows (the leader's and each vehicle's).
    while lines(&out.join("trajectory.csv")) < 1 + 6 * ticks {
        assert!(Instant::now() < deadline, "the run did not get going");
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

/// `got` must be the in-process trajectory cut at a tick boundary, with at least
/// `at_least` lines.
fn assert_prefix_of_reference(got: &[u8], at_least: usize, out: &Path) {
    let reference = out.with_extension("reference");
    run_ok("sim2-novel", "in-process", &reference, &[]);
    let want = read(&reference.join("trajectory.csv"));
    assert!(
        want.starts_with(got),
        "the recorded rows are not those of the in-process run"
    );
    let n = got.iter().filter(|&&c| c == b'\n').count();
    assert!(
        n >= at_least,
        "rows recorded before the end were lost: {n} < {at_least}"
    );
    assert_eq!((n - 1) % 6, 0, "the trajectory ends inside a tick");
    assert!(got.len() < want.len(), "the run was not cut short");
    let _ = std::fs::remove_dir_all(&reference);
}

#[test]
fn kill_9_of_an_agent_ends_the_run_with_every_row_on_disk() {
    let out = scratch("kill");
    let id = unique("kill");
    let mut child = start_long_run(&out, &id, 300);
    let cli = child.id();
    let agent = find_child(cli, &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 is a child of the launcher");
    let before = lines(&out.join("trajectory.csv"));
    // SAFETY: `agent` is a child of our own child, found by its parent pid just now.
    unsafe {
        libc::kill(agent as libc::pid_t, libc::SIGKILL);
    }
    let status = wait_timeout(&mut child, Duration::from_secs(60));
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut stderr);
    }
    assert!(!status.success(), "a crashed run must fail");
    assert!(
        stderr.contains("agent-2") && stderr.contains("signal 9"),
        "the message names the culprit and how it ended: {stderr}"
    );
    assert_prefix_of_reference(&read(&out.join("trajectory.csv")), before, &out);
    let summary: serde_json::Value =
        serde_json::from_slice(&read(&out.join("summary.json"))).expect("summary.json");
    assert!(summary["outcome"].as_str().unwrap_or("").contains("abort"));
    assert_no_shm(&id);
    // The next start with the same run id is clean too.
    run_ok(
        "sim2-novel",
        "processes",
        &out.join("again"),
        &["--duration", "0.2", "--run-id", &id],
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn sigterm_to_the_launcher_stops_the_run_in_order() {
    let out = scratch("term");
    let id = unique("term");
    let mut child = start_long_run(&out, &id, 200);
    let before = lines(&out.join("trajectory.csv"));
    // SAFETY: our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    let status = wait_timeout(&mut child, Duration::from_secs(60));
    assert!(!status.success(), "an interrupted run must fail");
    assert_prefix_of_reference(&read(&out.join("trajectory.csv")), before, &out);
    assert!(
        out.join("summary.json").is_file(),
        "the recorder wrote the summary"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// Waits until the process with `index` has notified the run's ready event.
fn await_ready(
    run: &Run,
    listener: &iceoryx2::port::listener::Listener<cohort_ipc::transport::Svc>,
    index: usize,
) {
    let _ = run;
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = false;
    while !seen {
        assert!(Instant::now() < deadline, "process {index} did not come up");
        let _ = listener.timed_wait(
            |event| seen |= event.id.as_value() == index,
            Duration::from_millis(50),
        );
    }
}

fn agent_cmd(id: &str, vehicle: usize) -> Command {
    let mut cmd = Command::new(&*AGENT);
    cmd.args(["--scenario", "sim2-novel", "--run-id", id, "--vehicle"])
        .arg(vehicle.to_string());
    cmd
}

fn end_run(run: Run, id: &str) {
    drop(run);
    housekeeping::cleanup_dead_nodes(id).expect("cleanup");
    housekeeping::remove_domain_counter(id).expect("cleanup");
    assert_no_shm(id);
}

#[test]
fn a_second_publisher_on_a_command_service_is_refused() {
    let id = unique("pub");
    let run = Run::join(&id, "test", 5).expect("joining the run");
    let ready = run.listener(&names::ready(&id)).expect("ready listener");
    let mut first = agent_cmd(&id, 2)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn_guarded()
        .expect("spawning agent 2");
    await_ready(&run, &ready, 2);

    // In this process: the command service of vehicle 2 already has its publisher.
    let refused = run.publisher::<CommandMsg>(Service::Command(2));
    assert!(
        matches!(refused, Err(IpcError::PublisherTaken { .. })),
        "expected PublisherTaken, got {:?}",
        refused.err()
    );
    // A second agent process for the same vehicle is refused with a clear message.
    let o = output_timeout(agent_cmd(&id, 2), Duration::from_secs(60));
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("already has its publisher"), "{stderr}");

    // SAFETY: our own child.
    unsafe {
        libc::kill(first.id() as libc::pid_t, libc::SIGTERM);
    }
    wait_timeout(&mut first, Duration::from_secs(30));
    drop(ready);
    end_run(run, &id);
}

#[test]
fn a_process_of_another_schema_version_is_refused() {
    let id = unique("schema");
    // This process pretends to be built from schema version 999 and creates vehicle 1's
    // sensor service first.
    let run = Run::join(&id, "old-build", 5)
        .expect("joining the run")
        .speaking_schema(999);
    let _sensor = run
        .subscriber::<SensorSample>(Service::Sensor(1), 2)
        .expect("creating the service as version 999");
    let o = output_timeout(agent_cmd(&id, 1), Duration::from_secs(60));
    assert!(!o.status.success(), "the agent must refuse the service");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("schema version 999")
            && stderr.contains(&format!("version {}", cohort_ipc_schema::SCHEMA_VERSION)),
        "the message names both versions: {stderr}"
    );
    // And the other way round, in process.
    let current = Run::join(&id, "new-build", 5).expect("joining the run");
    let err = current
        .subscriber::<SensorSample>(Service::Sensor(1), 2)
        .err();
    assert!(
        matches!(err, Some(IpcError::SchemaMismatch { .. })),
        "{err:?}"
    );
    drop(_sensor);
    drop(current);
    end_run(run, &id);
}

fn gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
    }
}

#[test]
fn kill_9_of_the_launcher_stops_its_children_and_the_next_start_sweeps_the_rest() {
    let out = scratch("orphan");
    let id = unique("orphan");
    let mut child = start_long_run(&out, &id, 100);
    let roles = children_of(child.id());
    assert_eq!(roles.len(), 9, "4 roles and 5 agents: {roles:?}");
    child.kill().expect("killing our own child");
    let _ = child.wait();
    // Every role notices its launcher is gone (parent-death signal) and ends itself.
    let deadline = Instant::now() + Duration::from_secs(30);
    while !roles.iter().all(|&p| gone(p)) {
        assert!(
            Instant::now() < deadline,
            "orphaned role processes: {roles:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // What is left is the launcher's own bookkeeping; the next launcher sweeps it (runs
    // older than 10 s; here 1 s, so that a run another test is just starting is safe).
    std::thread::sleep(Duration::from_millis(1500));
    let swept = housekeeping::sweep_dead_runs(Duration::from_secs(1));
    assert!(swept.contains(&id), "run {id} not swept: {swept:?}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// A folder of the real role binaries (symbolic links) in which `cohort-recorder` is a
/// script that never joins the run: a start that never completes, whatever the machine's
/// speed.
fn bin_dir_without_a_recorder(tag: &str) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch(tag);
    std::fs::create_dir_all(&dir).expect("creating the folder");
    for b in cohort_tests::BINARIES {
        if b != "cohort-recorder" {
            std::os::unix::fs::symlink(cohort_tests::bin(b), dir.join(b)).expect("linking");
        }
    }
    let stub = dir.join("cohort-recorder");
    std::fs::write(&stub, "#!/bin/sh\nexec sleep 600\n").expect("writing the stub");
    std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    dir
}

#[test]
fn a_start_that_times_out_says_who_is_missing_and_leaves_no_shared_memory() {
    // Control: the leak check does see a file of a run id.
    let id = unique("abort-control");
    let probe =
        Path::new("/dev/shm").join(format!("{}probe", cohort_ipc_schema::domain_prefix(&id)));
    std::fs::write(&probe, b"").expect("writing a probe file");
    let seen = std::panic::catch_unwind(|| assert_no_shm(&id)).is_err();
    std::fs::remove_file(&probe).expect("removing the probe file");
    assert!(seen, "assert_no_shm misses a file of the run");

    // 64 vehicles: when the start times out, the roles are caught at every stage of their
    // start-up (joining, opening ports, waiting for START), each a way for shared memory to
    // stay behind.
    let bins = bin_dir_without_a_recorder("abort-bins");
    for timeout in ["1", "3"] {
        let id = unique("abort");
        let out = scratch("abort");
        let mut cmd = run_cmd(
            "sim2-novel-64",
            "processes",
            &out,
            &[
                "--duration",
                "1",
                "--run-id",
                &id,
                "--start-timeout",
                timeout,
            ],
        );
        cmd.arg("--bin-dir").arg(&bins);
        let o = output_timeout(cmd, RUN_TIMEOUT);
        let said = cohort_tests::text(&o);
        assert_eq!(
            o.status.code(),
            Some(1),
            "--start-timeout {timeout}: {said}"
        );
        assert!(
            said.contains(&format!("run {id}: not ready after {timeout}.0 s: "))
                && said.contains("recorder (pid "),
            "--start-timeout {timeout}: the error names the role that never came: {said}"
        );
        assert_no_shm(&id);
        let _ = std::fs::remove_dir_all(&out);
    }
    let _ = std::fs::remove_dir_all(&bins);
}
