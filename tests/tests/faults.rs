//! Faults with real processes: the switching scenarios, the death of an agent process that
//! the run survives (`on_vehicle_loss = "continue"`), and the runtime commands `cohort
//! link` / `cohort vehicle` / `cohort status` sent to a live run.
//!
//! Every run has its own run id (test process id + a counter); the tests signal only
//! processes they started or the children of those, by pid.

use std::path::Path;
use std::process::{Child, ExitStatus, Output};
use std::time::Duration;

use cohort_tests::{assert_no_shm, cohort, scratch, summary, text, unique, wait_output};

fn run_ok(scenario: &str, engine: &str, out: &Path, extra: &[&str]) {
    cohort_tests::run_ok(scenario, engine, out, extra, TIMEOUT);
}

const TIMEOUT: Duration = Duration::from_secs(120);

fn start(scenario: &str, out: &Path, id: &str, extra: &[&str], m: usize, ticks: usize) -> Child {
    cohort_tests::start_run(scenario, out, id, extra, m, ticks)
}

fn finish(child: Child) -> Output {
    wait_output(child, TIMEOUT)
}

fn assert_ok(status: ExitStatus, what: &str, o: &Output) {
    assert!(status.success(), "{what} failed:\n{}", text(o));
}

#[test]
fn the_switching_scenarios_behave_as_processes() {
    let base = scratch("switch");
    // sim3-switching: neither graph alone has a spanning tree, the union does.
    let out = base.join("switching");
    let id = unique("sw");
    run_ok("sim3-switching", "processes", &out, &["--run-id", &id]);
    let s = summary(&out);
    assert_eq!(s["bound_met"], true, "sim3-switching converges: {s}");
    assert_no_shm(&id);
    // The negative control: G1 only never converges.
    let out = base.join("g1-only");
    let id = unique("g1");
    run_ok(
        "sim3-switching-g1-only",
        "processes",
        &out,
        &["--run-id", &id],
    );
    let s = summary(&out);
    // A negative control: its check (bound_met) is that the error stays above 1.
    assert_eq!(s["expect"], "no-convergence");
    assert_eq!(s["bound_met"], true, "G1 alone must not converge: {s}");
    assert!(s["final"]["max_position_error"].as_f64().unwrap_or(0.0) > 1.0);
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn kill_9_of_an_agent_is_survived_when_the_scenario_says_continue() {
    survives_a_killed_agent(&["--duration", "14"], 1000);
}

#[test]
fn kill_9_of_an_agent_is_survived_in_realtime() {
    // The survivors meet the realtime bound: the band their 200 Hz control reaches, host
    // stalls named and excused.
    survives_a_killed_agent(&["--mode", "realtime", "--duration", "14"], 2000);
}

/// faults-vehicle-loss: 1<-0, 2<-1, 3<-1, 4<-3, 5<-4, 2<-5. Nobody hears 2, so without it
/// 1, 3, 4 (and 5 until its disable at 8 s) keep a spanning tree from the leader. Agent 2
/// is killed `after` ticks into a run with `extra` flags.
fn survives_a_killed_agent(extra: &[&str], after: usize) {
    let out = scratch("kill");
    let id = unique("kill");
    let child = start("faults-vehicle-loss", &out, &id, extra, 5, after);
    let agent = cohort_tests::find_child(child.id(), &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 is a child of the launcher");
    cohort_tests::signal(agent, libc::SIGKILL);
    let o = finish(child);
    assert_ok(o.status, "the run with a killed agent", &o);
    let said = text(&o);
    assert!(
        said.contains(&format!("agent-2 (pid {agent}")) && said.contains("the run goes on"),
        "the launcher names the dead agent: {said}"
    );
    let s = summary(&out);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["lost_vehicles"], serde_json::json!([2, 5]));
    assert_eq!(s["bound_met"], true, "the survivors meet their bound: {s}");
    assert_eq!(s["process_failure"]["role"], "agent-2", "{s}");
    assert_eq!(s["process_failure"]["survived"], true, "{s}");

    // Vehicle 2 is marked lost from its death on, and only from then.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut rows = csv.lines();
    let head: Vec<&str> = rows.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|c| *c == name).expect("column");
    let (tick, vehicle, lost) = (col("tick"), col("vehicle"), col("lost"));
    let marks: Vec<(u64, bool)> = rows
        .map(|r| r.split(',').collect::<Vec<_>>())
        .filter(|f| f[vehicle] == "2")
        .map(|f| (f[tick].parse().expect("tick"), f[lost] == "1"))
        .collect();
    let death = marks
        .iter()
        .find(|(_, l)| *l)
        .map(|(k, _)| *k)
        .expect("vehicle 2 is marked lost");
    assert!(
        death >= after as u64,
        "marked lost before it was killed: {death}"
    );
    assert!(
        marks.iter().all(|&(k, l)| l == (k >= death)),
        "vehicle 2 is lost from tick {death} on, and only from then"
    );
    let events = std::fs::read_to_string(out.join("events.csv")).expect("events.csv");
    let lost_at: u64 = events
        .lines()
        .find(|l| l.contains(",vehicle-lost,") && l.contains("vehicle=2 "))
        .and_then(|l| l.split(',').next())
        .and_then(|k| k.parse().ok())
        .expect("a vehicle-lost event for 2");
    assert!(
        lost_at >= death,
        "the topology drops it after its last command"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn runtime_commands_reach_a_live_run() {
    let base = scratch("link");
    let out = base.join("live");
    let id = unique("link");
    let child = start("sim2-novel", &out, &id, &["--duration", "8"], 5, 500);

    let st = cohort(&["status", &id]);
    assert_ok(st.status, "cohort status", &st);
    let table = String::from_utf8_lossy(&st.stdout).to_string();
    for want in [
        "tick",
        "graph",
        "spanning tree",
        "yes",
        "vehicles alive",
        "1<-0",
    ] {
        assert!(table.contains(want), "status shows {want:?}:\n{table}");
    }

    // Refusals: a link in no graph, a vehicle that does not exist.
    let bad = cohort(&["link", &id, "disable", "3", "2"]);
    assert!(!bad.status.success());
    assert!(
        text(&bad).contains("none of the scenario's graphs"),
        "{}",
        text(&bad)
    );
    let bad = cohort(&["vehicle", &id, "disable", "9"]);
    assert!(!bad.status.success());
    assert!(text(&bad).contains("does not exist"), "{}", text(&bad));

    let cmd = cohort(&["link", &id, "disable", "1", "0"]);
    assert_ok(cmd.status, "cohort link", &cmd);
    let said = String::from_utf8_lossy(&cmd.stdout).to_string();
    let tick: u64 = said
        .split("from tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|k| k.parse().ok())
        .unwrap_or_else(|| panic!("the answer names the tick: {said}"));
    let o = finish(child);
    assert_ok(o.status, "the commanded run", &o);

    let events = std::fs::read_to_string(out.join("events.csv")).expect("events.csv");
    let logged = format!("{tick},");
    assert!(
        events
            .lines()
            .any(|l| l.starts_with(&logged) && l.contains(",command,\"disable link=1<-0\"")),
        "events.csv logs the command at tick {tick}:\n{events}"
    );
    let reference = base.join("undisturbed");
    run_ok("sim2-novel", "in-process", &reference, &["--duration", "8"]);
    let (a, b) = (
        std::fs::read(out.join("trajectory.csv")).expect("csv"),
        std::fs::read(reference.join("trajectory.csv")).expect("csv"),
    );
    assert!(a != b, "disabling 1<-0 changes the trajectory");
    // Same up to the tick the command took effect (7 rows a tick with the header).
    let head = |t: &[u8]| -> Vec<u8> {
        t.split(|&c| c == b'\n')
            .take(1 + 6 * tick as usize)
            .flat_map(|l| l.iter().copied().chain([b'\n']))
            .collect()
    };
    assert!(
        head(&a) == head(&b),
        "the run is undisturbed before tick {tick}"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn commands_to_an_unknown_run_fail_clearly() {
    let id = unique("nosuch");
    for args in [
        vec!["status", id.as_str()],
        vec!["link", id.as_str(), "disable", "1", "0"],
        vec!["vehicle", id.as_str(), "disable", "2"],
    ] {
        let o = cohort(&args);
        assert!(!o.status.success(), "{args:?} must fail");
        assert!(
            text(&o).contains("no live run with id"),
            "{args:?}: {}",
            text(&o)
        );
    }
    assert_no_shm(&id);
    let o = cohort(&["status", "not_a_valid_id"]);
    assert!(!o.status.success());
}
