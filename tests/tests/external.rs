//! `cohort run --external`: a vehicle left to a process cohort does not start.
//!
//! * Python agents (the package in `python/`, over iceoryx2's official Python bindings, in
//!   the virtual environment `python/setup-venv.sh` makes): the novel law for vehicle 2 of
//!   `sim2-novel` and the first-order law for vehicle 5 of `ex3.1` reproduce the
//!   in-process run byte for byte in lockstep; in realtime at 200 Hz the Python agent
//!   keeps `sim2-novel` within the band every realtime run is held to, on its timer and
//!   triggered by its sensor sample (then answering within a plant period, where the
//!   timer takes two).
//! * The launcher's side, with cohort's own agent binary started by hand as the outside
//!   process (no Python needed): one that attached first is accepted; one killed, one that
//!   leaves early and one that never comes are named; one that attached and failed to
//!   open its ports (a Python process) is named as that at once; a live process that is not an
//!   external role makes the run id "in use".
//! * A run that diverges with a Python agent ends (status 3) and the agent leaves.
//! * The contract handshake: a Python agent brought a contract of another scenario, run id,
//!   duration or mode is refused before the start with exit status 2 and what differs, on
//!   both sides; cohort's own agent started by hand with another duration too. A Python
//!   agent that passed the handshake and then leaves early is a death.

use cohort_tests::SpawnGuarded;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cohort_ipc_schema::Service;
use cohort_tests::{
    COHORT, assert_no_shm, bin, lines, python, read, run_cmd, scratch, signal, skip, text, unique,
    wait_output,
};

const TIMEOUT: Duration = Duration::from_secs(240);

/// Waits for `path` to exist (the launcher writes the contract after spawning the roles).
fn wait_file(path: &Path, launcher: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !path.is_file() {
        if Instant::now() > deadline || launcher.try_wait().ok().flatten().is_some() {
            let _ = launcher.kill();
            panic!("no {} from the launcher", path.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `cohort run SCENARIO --external ROLES` in the background.
fn launch(scenario: &str, out: &Path, id: &str, external: &str, extra: &[&str]) -> Child {
    run_cmd(
        scenario,
        "processes",
        out,
        &["--run-id", id, "--external", external],
    )
    .args(extra)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn_guarded()
    .expect("spawning cohort run")
}

/// The in-process run of `scenario` (the reference), with `extra` flags.
fn reference(scenario: &str, extra: &[&str]) -> PathBuf {
    let out = scratch("ext-ref");
    let o = run_cmd(scenario, "in-process", &out, extra)
        .output()
        .expect("running in-process");
    assert!(o.status.success(), "{}", text(&o));
    out
}

/// A Python example agent, `python -m cohort.examples.<example> <args>`.
fn python_agent(python: &Path, example: &str, args: &[&str]) -> Child {
    Command::new(python)
        .current_dir("/")
        .args(["-m", &format!("cohort.examples.{example}")])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning the Python agent")
}

/// What a Python process runs, given a contract's path.
enum Py<'a> {
    /// A shipped example, `python -m cohort.examples.<name> --contract PATH`.
    Example(&'a str),
    /// A script given inline, `python -c SCRIPT PATH`.
    Script(&'a str),
}

/// `cohort run SCENARIO --external agent:J EXTRA` in the background and, once the launcher
/// has written agent `j`'s contract, a Python process given it: the launcher and the
/// Python process.
fn launch_with_python(
    python: &Path,
    what: Py,
    scenario: &str,
    out: &Path,
    id: &str,
    j: usize,
    extra: &[&str],
) -> (Child, Child) {
    let mut launcher = launch(scenario, out, id, &format!("agent:{j}"), extra);
    let contract = out.join(format!("external/agent-{j}.json"));
    wait_file(&contract, &mut launcher);
    let path = contract.to_str().expect("utf-8");
    let agent = match what {
        Py::Example(name) => python_agent(python, name, &["--contract", path]),
        Py::Script(script) => Command::new(python)
            .current_dir("/")
            .args(["-c", script, path])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn_guarded()
            .expect("spawning the Python process"),
    };
    (launcher, agent)
}

/// The venv's interpreter, or `None` after recording why the test cannot run here.
fn python_or_skip(test: &str) -> Option<PathBuf> {
    match python() {
        Ok(p) => Some(p),
        Err(why) => {
            skip(test, &why);
            None
        }
    }
}

/// Waits until a node named `name` is alive in run `id`'s domain.
fn wait_node(id: &str, name: &str, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let nodes =
            cohort_ipc::housekeeping::nodes(&cohort_ipc::domain::domain_of(id)).unwrap_or_default();
        if nodes.iter().any(|n| n.name == name && !n.dead) {
            return;
        }
        if Instant::now() > deadline || child.try_wait().ok().flatten().is_some() {
            let _ = child.kill();
            let mut said = String::new();
            if let Some(e) = child.stderr.as_mut() {
                let _ = std::io::Read::read_to_string(e, &mut said);
            }
            panic!("{name} never attached to {id}: {said}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn assert_same_run(out: &Path, reference: &Path) {
    for file in ["trajectory.csv", "events.csv"] {
        let (a, b) = (read(&out.join(file)), read(&reference.join(file)));
        assert!(
            a == b,
            "{file} differs from the in-process run ({} vs {} bytes)",
            a.len(),
            b.len()
        );
    }
}

#[test]
fn a_python_novel_agent_replaces_vehicle_2_of_sim2_bit_for_bit() {
    let Some(py) = python_or_skip("a_python_novel_agent_replaces_vehicle_2_of_sim2_bit_for_bit")
    else {
        return;
    };
    let reference = reference("sim2-novel", &[]);
    let out = scratch("ext-novel");
    let id = unique("extnovel");
    let (launcher, agent) =
        launch_with_python(&py, Py::Example("novel"), "sim2-novel", &out, &id, 2, &[]);
    let o = wait_output(launcher, TIMEOUT);
    assert!(o.status.success(), "the run: {}", text(&o));
    let a = wait_output(agent, Duration::from_secs(30));
    assert!(a.status.success(), "the Python agent: {}", text(&a));
    assert!(
        text(&a).contains("agent-2 done: 20001 ticks"),
        "{}",
        text(&a)
    );
    assert_same_run(&out, &reference);
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&reference);
}

#[test]
fn a_python_first_order_agent_that_attached_first_replaces_vehicle_5_bit_for_bit() {
    let Some(py) = python_or_skip(
        "a_python_first_order_agent_that_attached_first_replaces_vehicle_5_bit_for_bit",
    ) else {
        return;
    };
    let reference = reference("ex3.1-first-order", &[]);
    let out = scratch("ext-first");
    let id = unique("extfirst");
    // The agent first, from `cohort schema`'s contract, before any launcher exists.
    let contract = scratch("ext-first-contract");
    std::fs::create_dir_all(&contract).expect("scratch");
    let file = contract.join("agent-5.json");
    let schema = Command::new(&*COHORT)
        .args([
            "schema",
            "--json",
            "--scenario",
            "ex3.1-first-order",
            "--vehicle",
            "5",
        ])
        .args(["--run-id", &id])
        .output()
        .expect("cohort schema");
    assert!(schema.status.success(), "{}", text(&schema));
    std::fs::write(&file, &schema.stdout).expect("writing the contract");
    let mut agent = python_agent(
        &py,
        "first_order",
        &["--contract", file.to_str().expect("utf-8")],
    );
    wait_node(&id, "agent-5", &mut agent);
    let launcher = launch("ex3.1-first-order", &out, &id, "agent:5", &[]);
    let o = wait_output(launcher, TIMEOUT);
    assert!(o.status.success(), "the run: {}", text(&o));
    let a = wait_output(agent, Duration::from_secs(30));
    assert!(a.status.success(), "the Python agent: {}", text(&a));
    assert_same_run(&out, &reference);
    // The layouts the package was built from are the binary's.
    let check = Command::new(&py)
        .current_dir("/")
        .args(["-m", "cohort.wire"])
        .arg(&file)
        .output()
        .expect("python -m cohort.wire");
    assert!(check.status.success(), "{}", text(&check));
    assert_no_shm(&id);
    for dir in [&out, &reference, &contract] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The realtime runs of this file, one at a time.
static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A realtime run of `sim2-novel` with the Python novel agent as vehicle 2 (`extra`:
/// more flags, e.g. `--trigger sensor`), held to what every such run must do: in the
/// realtime band, no brake at the start, its loop in latency.json and the summary. Returns
/// the run's latency.json (the run folder is removed).
fn python_realtime_run(test: &str, extra: &[&str]) -> Option<serde_json::Value> {
    // Two realtime runs at once on two cores would hold each other's loops.
    let _serial = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let py = python_or_skip(test)?;
    let out = scratch("ext-rt");
    let id = unique("extrt");
    let mut flags = vec!["--mode", "realtime", "--duration", "14"];
    flags.extend_from_slice(extra);
    let (launcher, agent) = launch_with_python(
        &py,
        Py::Example("novel"),
        "sim2-novel",
        &out,
        &id,
        2,
        &flags,
    );
    let o = wait_output(launcher, TIMEOUT);
    assert!(o.status.success(), "the run: {}", text(&o));
    let a = wait_output(agent, Duration::from_secs(30));
    assert!(a.status.success(), "the Python agent: {}", text(&a));
    let said = text(&a);
    eprintln!("{said}");
    // 200 Hz for 14 s: about 2800 periods (a few lost to start-up and stalls).
    let ticks: u64 = said
        .split("agent-2 done: ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(ticks > 2000, "the Python agent ran {ticks} periods: {said}");
    cohort_tests::assert_in_realtime_band(&out, 10.0, cohort_launcher::band::RECOVERY_S);
    // Ready only once it can meet its first deadline: no brake at the start.
    let early = command_timeouts_before(&out, 1.0);
    assert!(
        early.is_empty(),
        "command timeouts in the first second: {early:?}"
    );
    // Its loop is in latency.json and the summary like cohort's own agents'.
    let (part, rt) = timing_of(&out, "agent-2");
    let part = part.expect("agent-2 in latency.json");
    assert!(part["loops"].as_u64().unwrap_or(0) > 2000, "{part}");
    assert!(
        part["jitter"]["count"].as_u64().unwrap_or(0) > 2000,
        "{part}"
    );
    assert!(
        part["links"]["plant -> vehicle/2"]["age"]["count"]
            .as_u64()
            .unwrap_or(0)
            > 2000,
        "{part}"
    );
    assert!(rt["granted"]["agent-2"].is_object(), "{rt}");
    assert!(rt["granted"]["agent-1"].is_object(), "{rt}");
    assert!(
        !rt["missing_reports"].to_string().contains("agent-2"),
        "{rt}"
    );
    let latency: serde_json::Value =
        serde_json::from_slice(&read(&out.join("latency.json"))).expect("latency.json");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
    Some(latency)
}

/// A plant period of `sim2-novel` (1 kHz), us.
const PLANT_PERIOD_US: u64 = 1000;
/// Between one plant period (the plant applies a command computed at once from its
/// sample at its next tick) and two (a timer a quarter period after the tick, then a
/// fifth of the control period for the broadcasts: applied two ticks after its state).
const ONE_PERIOD_END_TO_END_US: u64 = 1900;

/// The end-to-end p50 of a run's latency.json (every agent's commands), and the p50 age
/// of vehicle 2's own sensor sample when the Python agent computed its command from it;
/// both printed.
fn answer_figures(latency: &serde_json::Value, run: &str) -> (u64, u64) {
    let p50 = |v: &serde_json::Value| v["p50_us"].as_u64().expect("a p50_us");
    let e2e = &latency["end_to_end"];
    let own = &latency["processes"]["agent-2"]["links"]["plant -> vehicle/2"]["age"];
    eprintln!(
        "{run}: response {}, end to end {}, the Python agent's sensor sample at use {own}",
        latency["response"], e2e
    );
    (p50(e2e), p50(own))
}

#[test]
fn a_python_agent_in_realtime_keeps_sim2_in_the_realtime_band() {
    let Some(latency) = python_realtime_run(
        "a_python_agent_in_realtime_keeps_sim2_in_the_realtime_band",
        &[],
    ) else {
        return;
    };
    // The timer's loop, by construction two plant periods from state to command applied:
    // the negative control of the sensor trigger's figures.
    let (e2e, own) = answer_figures(&latency, "timer");
    assert!(e2e > ONE_PERIOD_END_TO_END_US, "end to end p50 {e2e} us");
    assert!(own > PLANT_PERIOD_US, "its sample at use p50 {own} us");
}

#[test]
fn a_python_agent_triggered_by_its_sensor_answers_within_a_plant_period() {
    let Some(latency) = python_realtime_run(
        "a_python_agent_triggered_by_its_sensor_answers_within_a_plant_period",
        &["--trigger", "sensor"],
    ) else {
        return;
    };
    let (e2e, own) = answer_figures(&latency, "sensor");
    assert!(e2e < ONE_PERIOD_END_TO_END_US, "end to end p50 {e2e} us");
    // The Python agent's own share (the run's end to end is mostly cohort's agents'):
    // its command is computed within a plant period of its sample, not on its timer.
    assert!(own < PLANT_PERIOD_US, "its sample at use p50 {own} us");
    let notes = &latency["processes"]["agent-2"]["notes"];
    eprintln!("sensor: the Python agent's notes {notes}");
}

/// `role`'s entry in a realtime run's latency.json (if any), and the summary's `realtime`.
fn timing_of(out: &Path, role: &str) -> (Option<serde_json::Value>, serde_json::Value) {
    let latency: serde_json::Value =
        serde_json::from_slice(&read(&out.join("latency.json"))).expect("latency.json");
    let part = latency["processes"].get(role).cloned();
    (part, cohort_tests::summary(out)["realtime"].clone())
}

/// The plant's `command-timeout` events before `t_max` (s) of a run folder.
fn command_timeouts_before(out: &Path, t_max: f64) -> Vec<String> {
    String::from_utf8_lossy(&read(&out.join("events.csv")))
        .lines()
        .filter(|l| l.split(',').nth(2) == Some("command-timeout"))
        .filter(|l| {
            l.split(',')
                .nth(1)
                .and_then(|t| t.parse::<f64>().ok())
                .is_some_and(|t| t < t_max)
        })
        .map(str::to_string)
        .collect()
}

/// The novel example's agent, but one that arms its loop only a while after START, as
/// locking memory after START would: the plant has to brake its vehicle.
/// It writes no timing report either (its contract's file name dropped).
const LATE_AGENT: &str = "
import dataclasses, sys, time
from cohort.agent import Agent
from cohort.contract import Contract
from cohort.examples.novel import make
class Late(Agent):
    def wait_start(self):
        start = super().wait_start()
        time.sleep(0.15)
        return start
c = dataclasses.replace(Contract.load(sys.argv[1]), timing_report=None)
Late(c, make(c)).run()
";

#[test]
fn a_python_agent_late_after_start_is_braked_which_the_start_check_sees() {
    let _serial = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) =
        python_or_skip("a_python_agent_late_after_start_is_braked_which_the_start_check_sees")
    else {
        return;
    };
    let out = scratch("ext-rt-late");
    let id = unique("extrtlate");
    let (launcher, agent) = launch_with_python(
        &py,
        Py::Script(LATE_AGENT),
        "sim2-novel",
        &out,
        &id,
        2,
        &["--mode", "realtime", "--duration", "3"],
    );
    let o = wait_output(launcher, TIMEOUT);
    let a = wait_output(agent, Duration::from_secs(30));
    assert!(a.status.success(), "the Python agent: {}", text(&a));
    // The run may end outside the band (it braked); what matters is what events.csv says.
    let early = command_timeouts_before(&out, 1.0);
    assert!(
        early.iter().any(|l| l.contains("vehicle=2 ")),
        "a vehicle whose agent starts 150 ms late must time out: {early:?}\n{}",
        text(&o)
    );
    // And an agent that writes no timing report is listed as missing, not left out.
    let (part, rt) = timing_of(&out, "agent-2");
    assert!(part.is_none(), "{part:?}");
    assert!(
        rt["missing_reports"].to_string().contains("agent-2"),
        "{rt}"
    );
    assert!(rt["granted"]["agent-1"].is_object(), "{rt}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// cohort's own agent binary, started by hand as the outside process of run `id`.
fn hand_agent(j: usize, scenario: &Path, id: &str, extra: &[&str]) -> Child {
    Command::new(bin("cohort-agent"))
        .args(["--vehicle", &j.to_string(), "--scenario"])
        .arg(scenario)
        .args(["--run-id", id])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort-agent")
}

#[test]
fn an_external_leader_started_by_hand_gives_the_in_process_run() {
    let reference = reference("ex3.1-first-order", &["--duration", "3"]);
    let out = scratch("ext-leader");
    let id = unique("extleader");
    let mut launcher = launch(
        "ex3.1-first-order",
        &out,
        &id,
        "leader",
        &["--duration", "3"],
    );
    // The leader has no contract file: the scenario and run id are all it needs.
    let scenario = out.join("scenario.toml");
    wait_file(&scenario, &mut launcher);
    let leader = Command::new(bin("cohort-leader"))
        .arg("--scenario")
        .arg(&scenario)
        .args(["--run-id", &id])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort-leader");
    let o = wait_output(launcher, TIMEOUT);
    assert!(o.status.success(), "the run: {}", text(&o));
    assert!(text(&o).contains("leader is external"), "{}", text(&o));
    let l = wait_output(leader, Duration::from_secs(30));
    assert!(l.status.success(), "the leader: {}", text(&l));
    assert_same_run(&out, &reference);
    assert_eq!(
        cohort_tests::summary(&out)["external"],
        serde_json::json!(["leader"])
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&reference);
}

#[test]
fn an_external_agent_killed_mid_run_is_named_and_nothing_is_left_behind() {
    let out = scratch("ext-kill");
    let id = unique("extkill");
    let mut launcher = launch("sim2-novel", &out, &id, "agent:3", &[]);
    wait_file(&out.join("external/agent-3.json"), &mut launcher);
    let agent = hand_agent(3, &out.join("scenario.toml"), &id, &[]);
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines(&out.join("trajectory.csv")) < 6 * 500 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(agent.id(), libc::SIGKILL);
    let o = wait_output(launcher, TIMEOUT);
    let said = text(&o);
    assert!(!o.status.success(), "the run must fail: {said}");
    assert!(
        said.contains("agent-3") && said.contains("node is dead"),
        "the launcher names the dead outside process: {said}"
    );
    let _ = wait_output(agent, Duration::from_secs(10));
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// A Python agent holding the run's contract that stops after tick 1000 of 2000 (the
/// contract's document, which its hello repeats, is left as it is).
const EARLY_AGENT: &str = "
import dataclasses, sys
from cohort.agent import Agent
from cohort.contract import Contract
from cohort.laws import FirstOrderLaw
c = Contract.load(sys.argv[1])
c = dataclasses.replace(c, ticks=1000)
Agent(c, FirstOrderLaw(float(c.law['p']))).run()
";

#[test]
fn an_external_agent_that_leaves_early_is_a_death() {
    let Some(py) = python_or_skip("an_external_agent_that_leaves_early_is_a_death") else {
        return;
    };
    let out = scratch("ext-leave");
    let id = unique("extleave");
    let (launcher, agent) = launch_with_python(
        &py,
        Py::Script(EARLY_AGENT),
        "ex3.1-first-order",
        &out,
        &id,
        5,
        &["--duration", "2"],
    );
    let o = wait_output(launcher, TIMEOUT);
    let said = text(&o);
    assert!(!o.status.success(), "the run must fail: {said}");
    assert!(
        said.contains("agent-5") && said.contains("left the run before its end"),
        "{said}"
    );
    // Negative control: it passed the handshake.
    assert!(!said.contains("contract mismatch"), "{said}");
    let a = wait_output(agent, Duration::from_secs(30));
    assert!(a.status.success(), "{}", text(&a));
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn cohort_agent_started_by_hand_with_another_duration_is_refused_before_the_start() {
    let out = scratch("ext-hand-dur");
    let id = unique("exthanddur");
    let started = Instant::now();
    let mut launcher = launch(
        "ex3.1-first-order",
        &out,
        &id,
        "agent:5",
        &["--duration", "2"],
    );
    wait_file(&out.join("external/agent-5.json"), &mut launcher);
    // It believes the run lasts 1 s.
    let agent = hand_agent(5, &out.join("scenario.toml"), &id, &["--duration", "1"]);
    let o = wait_output(launcher, TIMEOUT);
    let said = text(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert!(
        said.contains("agent-5 (external) was given a contract that does not fit this run")
            && said.contains("the contract is for 1000 ticks, this run has 2000"),
        "{said}"
    );
    let a = wait_output(agent, Duration::from_secs(30));
    let theirs = text(&a);
    assert!(!a.status.success(), "{theirs}");
    assert!(
        theirs.contains("the launcher refused this process's contract")
            && theirs.contains("the contract is for 1000 ticks, this run has 2000"),
        "{theirs}"
    );
    assert!(started.elapsed() < Duration::from_secs(60));
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// A Python agent over the examples' `main` for a law of kind `argv[1]` that is never
/// stepped: what a refused contract does to an agent, and how the examples end.
const PROBE_AGENT: &str = "
import sys
from cohort.examples import main
sys.exit(main(sys.argv[2:], 'a handshake probe', sys.argv[1], lambda c: None))
";

/// What one refused handshake said: the launcher's and the agent's output.
struct Refusal {
    launcher: std::process::Output,
    agent: std::process::Output,
    /// From the agent's start to the launcher's exit.
    took: Duration,
}

/// `sim1-cascade` with vehicle 3 external (and `run_extra`), and the probe agent given
/// `cohort schema --json --vehicle 3 <schema>` as its contract (and `agent_extra`).
fn refused_handshake(
    py: &Path,
    run_extra: &[&str],
    schema: &[&str],
    agent_extra: &[&str],
) -> Refusal {
    let out = scratch("ext-refuse");
    let id = unique("extrefuse");
    let mut extra = vec!["--start-timeout", "120"];
    extra.extend_from_slice(run_extra);
    let mut launcher = launch("sim1-cascade", &out, &id, "agent:3", &extra);
    wait_file(&out.join("external/agent-3.json"), &mut launcher);
    let dir = scratch("ext-refuse-contract");
    std::fs::create_dir_all(&dir).expect("scratch");
    let file = dir.join("agent-3.json");
    let schema = Command::new(&*COHORT)
        .args(["schema", "--json", "--vehicle", "3"])
        .args(schema.iter().map(|a| a.replace("{id}", &id)))
        .output()
        .expect("cohort schema");
    assert!(schema.status.success(), "{}", text(&schema));
    std::fs::write(&file, &schema.stdout).expect("writing the contract");
    let started = Instant::now();
    let agent = Command::new(py)
        .current_dir("/")
        .args(["-c", PROBE_AGENT, "cascade", "--contract"])
        .arg(&file)
        .args(agent_extra.iter().map(|a| a.replace("{id}", &id)))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning the Python agent");
    let launcher = wait_output(launcher, Duration::from_secs(120));
    let took = started.elapsed();
    let agent = wait_output(agent, Duration::from_secs(30));
    assert_no_shm(&id);
    for d in [&out, &dir] {
        let _ = std::fs::remove_dir_all(d);
    }
    Refusal {
        launcher,
        agent,
        took,
    }
}

/// Both sides refused with exit status 2, naming `what`, long before the start timeout.
fn assert_refused(r: &Refusal, what: &str) {
    let (ours, theirs) = (text(&r.launcher), text(&r.agent));
    eprintln!("refused after {:?}: {ours}", r.took);
    assert_eq!(r.launcher.status.code(), Some(2), "the launcher: {ours}");
    assert!(
        ours.contains("agent-3 (external) was given a contract that does not fit this run")
            && ours.contains(what),
        "the launcher names {what:?}: {ours}"
    );
    assert_eq!(r.agent.status.code(), Some(2), "the agent: {theirs}");
    assert!(
        theirs.contains("the launcher refused this contract: contract mismatch")
            && theirs.contains(what),
        "the agent names {what:?}: {theirs}"
    );
    assert!(!theirs.contains("Traceback"), "{theirs}");
    // A bound to catch a hang only: the start timeout is 120 s.
    assert!(
        r.took < Duration::from_secs(60),
        "refused after {:?}",
        r.took
    );
}

#[test]
fn a_contract_of_another_scenario_is_refused_on_both_sides() {
    let Some(py) = python_or_skip("a_contract_of_another_scenario_is_refused_on_both_sides") else {
        return;
    };
    let r = refused_handshake(
        &py,
        &[],
        &["--scenario", "sim1-cascade-ring", "--run-id", "{id}"],
        &[],
    );
    assert_refused(
        &r,
        "the contract is for scenario sim1-cascade-ring, this run is sim1-cascade",
    );
}

#[test]
fn a_contract_of_another_run_id_is_refused_on_both_sides() {
    let Some(py) = python_or_skip("a_contract_of_another_run_id_is_refused_on_both_sides") else {
        return;
    };
    // Made for run wrong1, brought to this run with --run-id.
    let r = refused_handshake(
        &py,
        &[],
        &["--scenario", "sim1-cascade", "--run-id", "wrong1"],
        &["--run-id", "{id}"],
    );
    assert_refused(&r, "the contract is for run wrong1, this run is t");
}

#[test]
fn a_contract_of_another_duration_is_refused_on_both_sides() {
    let Some(py) = python_or_skip("a_contract_of_another_duration_is_refused_on_both_sides") else {
        return;
    };
    let r = refused_handshake(
        &py,
        &["--duration", "3"],
        &["--scenario", "sim1-cascade", "--run-id", "{id}"],
        &[],
    );
    assert_refused(&r, "the contract is for 20000 ticks, this run has 3000");
}

#[test]
fn a_contract_of_another_mode_is_refused_on_both_sides() {
    let Some(py) = python_or_skip("a_contract_of_another_mode_is_refused_on_both_sides") else {
        return;
    };
    let r = refused_handshake(
        &py,
        &[],
        &[
            "--scenario",
            "sim1-cascade",
            "--run-id",
            "{id}",
            "--mode",
            "realtime",
        ],
        &[],
    );
    assert_refused(&r, "the contract is for realtime, this run is lockstep");
}

#[test]
fn a_missing_contract_file_is_one_line_and_status_2() {
    let Some(py) = python_or_skip("a_missing_contract_file_is_one_line_and_status_2") else {
        return;
    };
    let missing = scratch("ext-missing").join("agent-3.json");
    let o = Command::new(&py)
        .current_dir("/")
        .args([
            "-m",
            "cohort.examples.novel",
            "--contract-wait",
            "0",
            "--contract",
        ])
        .arg(&missing)
        .output()
        .expect("python");
    let said = text(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert!(
        said.contains("error: cannot read the contract") && said.contains("agent-3.json"),
        "{said}"
    );
    assert!(!said.contains("Traceback"), "{said}");
    // Negative control: a file that exists but is no contract is its own line.
    let dir = scratch("ext-notjson");
    std::fs::create_dir_all(&dir).expect("scratch");
    let bad = dir.join("agent-3.json");
    std::fs::write(&bad, "not json").expect("writing");
    let o = Command::new(&py)
        .current_dir("/")
        .args(["-m", "cohort.examples.novel", "--contract"])
        .arg(&bad)
        .output()
        .expect("python");
    let said = text(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert!(
        said.contains("is not JSON") && !said.contains("Traceback"),
        "{said}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_contract_written_after_the_agent_started_is_waited_for() {
    let Some(py) = python_or_skip("a_contract_written_after_the_agent_started_is_waited_for")
    else {
        return;
    };
    let dir = scratch("ext-late-contract");
    std::fs::create_dir_all(&dir).expect("scratch");
    let path = dir.join("agent-2.json");
    let id = unique("extlatec");
    // No launcher: the agent, once it has its contract, waits for a START that never
    // comes and says so with the contract's run id.
    let mut agent = Command::new(&py)
        .current_dir("/")
        .args([
            "-m",
            "cohort.examples.novel",
            "--start-timeout",
            "1",
            "--contract",
        ])
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning the Python agent");
    // Its stderr, line by line: the contract is written only once it said it waits.
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = agent.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)).map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let waiting = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("a first line from the agent");
    assert!(
        waiting.contains("waiting up to 30 s for the contract"),
        "{waiting}"
    );
    let schema = cohort_tests::cohort(&[
        "schema",
        "--json",
        "--scenario",
        "sim2-novel",
        "--vehicle",
        "2",
        "--run-id",
        &id,
    ]);
    assert!(schema.status.success(), "{}", text(&schema));
    let tmp = dir.join("agent-2.json.tmp");
    std::fs::write(&tmp, &schema.stdout).expect("writing");
    std::fs::rename(&tmp, &path).expect("renaming");
    let status = wait_output(agent, Duration::from_secs(60)).status;
    let said = reader.join().expect("the reader");
    assert_eq!(status.code(), Some(1), "{said}");
    assert!(said.contains(&format!("no START from run {id}")), "{said}");
    assert!(!said.contains("Traceback"), "{said}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_that_diverges_with_a_python_agent_ends_with_status_3() {
    let Some(py) = python_or_skip("a_run_that_diverges_with_a_python_agent_ends_with_status_3")
    else {
        return;
    };
    // faults-vehicle-loss with a divergence bound its transient passes (4 m near t = 0.2 s).
    let dir = scratch("ext-diverge");
    std::fs::create_dir_all(&dir).expect("scratch");
    let toml = cohort_scenario::builtin("faults-vehicle-loss")
        .expect("built-in")
        .toml;
    let from = "[check]\n";
    assert!(toml.contains(from), "faults-vehicle-loss has no [check]");
    let file = dir.join("diverging.toml");
    let diverging = toml.replacen(from, "[check]\ndivergence_bound = 4.0\n", 1);
    std::fs::write(&file, diverging).expect("writing");
    let path = file.to_str().expect("utf-8");
    let out = dir.join("run");
    let id = unique("extdiv");
    let (launcher, agent) = launch_with_python(&py, Py::Example("novel"), path, &out, &id, 2, &[]);
    let o = wait_output(launcher, TIMEOUT);
    let said = text(&o);
    assert_eq!(o.status.code(), Some(3), "{said}");
    assert!(said.contains("passed check.divergence_bound"), "{said}");
    assert_eq!(cohort_tests::summary(&out)["diverged"], true);
    // The agent is told the run is over and leaves with one line.
    let a = wait_output(agent, Duration::from_secs(60));
    let told = text(&a);
    assert_eq!(a.status.code(), Some(1), "{told}");
    assert!(
        told.contains("agent-2: stopped") && !told.contains("Traceback"),
        "{told}"
    );
    assert_no_shm(&id);
    // Negative control: the same scenario without the bound completes.
    let plain = dir.join("plain");
    let o = run_cmd("faults-vehicle-loss", "in-process", &plain, &[])
        .output()
        .expect("running in-process");
    assert!(o.status.success(), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `ex3.1` with vehicle 5 external and a 2 s start timeout, which must fail: what it said.
fn failed_external_run(out: &Path, id: &str) -> String {
    let o = run_cmd(
        "ex3.1-first-order",
        "processes",
        out,
        &[
            "--run-id",
            id,
            "--external",
            "agent:5",
            "--start-timeout",
            "2",
        ],
    )
    .output()
    .expect("cohort run");
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    said
}

#[test]
fn an_external_agent_that_never_comes_is_named_after_the_start_timeout() {
    let out = scratch("ext-never");
    let id = unique("extnever");
    let started = Instant::now();
    let said = failed_external_run(&out, &id);
    assert!(
        said.contains("not ready after 2.0 s")
            && said.contains("agent-5 (external: no process attached"),
        "{said}"
    );
    assert!(started.elapsed() < Duration::from_secs(60));
    // What to start was said before the wait.
    assert!(
        said.contains(&format!("cohort/{id}/vehicle/5/command")),
        "{said}"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// A Python process that joins as vehicle 5 with a realtime contract's settings in a
/// lockstep run: its first open fails; it says so and holds on for a second, as a slow
/// interpreter does, before it leaves.
const MISMATCHED_AGENT: &str = "
import sys, time
from cohort.agent import Agent
from cohort.contract import Contract
agent = Agent(Contract.load(sys.argv[1]), law=None, realtime=True)
try:
    agent.open()
except Exception as e:
    print(f'open failed: {e}', file=sys.stderr, flush=True)
    time.sleep(1.0)
    sys.exit(1)
sys.exit(3)
";

#[test]
fn an_external_agent_that_fails_to_open_its_ports_is_named_at_once() {
    let Some(py) =
        python_or_skip("an_external_agent_that_fails_to_open_its_ports_is_named_at_once")
    else {
        return;
    };
    let out = scratch("ext-mismatch");
    let id = unique("extmism");
    let started = Instant::now();
    let (launcher, agent) = launch_with_python(
        &py,
        Py::Script(MISMATCHED_AGENT),
        "ex3.1-first-order",
        &out,
        &id,
        5,
        &["--duration", "2", "--start-timeout", "120"],
    );
    let a = wait_output(agent, Duration::from_secs(60));
    assert_eq!(a.status.code(), Some(1), "its open must fail: {}", text(&a));
    let o = wait_output(launcher, TIMEOUT);
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    assert!(
        said.contains("agent-5 (external: attached as pid")
            && said.contains("before it notified ready")
            && said.contains("agent-5.json"),
        "{said}"
    );
    // Negative control: not the words of a process that never came, and well before the
    // 120 s start timeout.
    assert!(!said.contains("no process attached"), "{said}");
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "named after {:?}",
        started.elapsed()
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_service_a_foreign_process_made_with_another_layout_is_named_with_what_differs() {
    let out = scratch("ext-layout");
    let id = unique("extlayout");
    // Vehicle 5's process attached first and made its command service with the
    // broadcast's layout: the first of cohort's processes to open that service (the
    // recorder or the plant) must say what differs.
    let foreign = cohort_ipc::Run::join(&id, "agent-5", 5).expect("joining");
    let service = Service::Command(5);
    let _wrong = foreign
        .publisher_named::<cohort_ipc_schema::Broadcast>(
            &service.name(&id),
            foreign.limits(service),
        )
        .expect("a publisher of the wrong type");
    let said = failed_external_run(&out, &id);
    assert!(
        said.contains(&service.name(&id)) && said.contains("exists with other settings"),
        "{said}"
    );
    // What differs, in words: the type and its size.
    for word in ["Broadcast", "Command", "bytes"] {
        assert!(said.contains(word), "names {word}: {said}");
    }
    // Negative control: not the words of a process that never came.
    assert!(!said.contains("no process attached"), "{said}");
    drop(_wrong);
    drop(foreign);
    let _ = cohort_ipc::housekeeping::remove_domain_counter(&id);
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn only_external_roles_may_attach_before_the_launcher() {
    let out = scratch("ext-inuse");
    let id = unique("extinuse");
    let squatter = cohort_ipc::Run::join(&id, "agent-4", 5).expect("joining");
    let said = failed_external_run(&out, &id);
    assert!(
        said.contains("is in use") && said.contains("agent-4 (pid") && said.contains("--external"),
        "{said}"
    );
    drop(squatter);
    let _ = cohort_ipc::housekeeping::remove_domain_counter(&id);
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn external_refuses_roles_cohort_must_run_itself() {
    let out = scratch("ext-bad");
    for (roles, expect) in [
        ("plant", "only agents and the leader"),
        ("agent:9", "vehicle 9 does not exist"),
        ("agent:x", "unknown role"),
    ] {
        let o = run_cmd(
            "ex3.1-first-order",
            "processes",
            &out,
            &["--external", roles],
        )
        .output()
        .expect("cohort run");
        let said = text(&o);
        assert!(!o.status.success(), "{roles}: {said}");
        assert!(
            said.contains("--external") && said.contains(expect),
            "{roles}: {said}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
