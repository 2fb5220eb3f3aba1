//! The fleet across hosts, on one machine: two iceoryx2 domains (`cohort_<run>.a_` and
//! `cohort_<run>.b_`) stand for two hosts, joined only by two `cohort-tunnel`s over Zenoh
//! on loopback. Host A runs the plant, leader, topology manager and recorder, host B the
//! five agents of `sim2-novel`, in realtime mode.
//!
//! Runtime control (`cohort status`, `cohort link`) works from either host, in both modes.
//!
//! Nothing crosses except through the tunnel:
//! * the negative control runs the same two launches without tunnels, and the primary
//!   times out naming the agents it never heard from;
//! * during the run, no process of one host has a mapping of the other's domain (its
//!   `/proc/<pid>/maps`), while each has mappings of its own (so the check can fail).
//!
//! Needs the root workspace's binaries (`cargo build --workspace`, or the root test
//! command, which builds them) next to `cohort-tunnel` in the shared target directory.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;
use common::*;

use cohort_tests::{scratch, summary as json_summary, tree, unique};

/// The realtime runs share two cores: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// A realtime run of sim2-novel split over two "hosts": a (plant, leader, topology
/// manager, recorder; its tunnel listens) and b (the agents, with `env_b`).
fn split(tag: &str, env_b: &[(&str, String)]) -> Hosts<2> {
    Hosts::realtime(
        tag,
        "sim2-novel",
        DURATION,
        [PRIMARY, "agents"],
        [&[], env_b],
    )
}

#[test]
fn sim2_novel_converges_with_its_agents_behind_the_tunnel() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = split("split", &[]);
    let (run_id, [out_a, out_b]) = (run.run_id.clone(), run.outs.clone());

    // While it runs: neither host's processes touch the other's domain.
    let (dom_a, dom_b) = (format!("cohort_{run_id}.a_"), format!("cohort_{run_id}.b_"));
    let (pid_a, pid_b) = (run.children[0].id(), run.children[1].id());
    let t0 = Instant::now();
    // Runtime control from either host, in realtime: `enable` of a link in force changes
    // nothing but is logged at the tick the manager answers.
    tunnel_up(&out_a, Duration::from_secs(1));
    status_on_hosts(&run_id, &["a", "b"]);
    let enabled = link_from("b", &run_id, "enable", "2", "1");
    let (mut checks, mut own_a_max, mut own_b_max) = (0, 0, 0);
    while t0.elapsed() < Duration::from_secs_f64(DURATION - 2.0) {
        std::thread::sleep(Duration::from_millis(500));
        let (own_a, foreign_a) = mappings(&tree(pid_a), &dom_a, &dom_b);
        let (own_b, foreign_b) = mappings(&tree(pid_b), &dom_b, &dom_a);
        assert!(
            foreign_a.is_empty(),
            "host a maps host b's memory: {foreign_a:?}"
        );
        assert!(
            foreign_b.is_empty(),
            "host b maps host a's memory: {foreign_b:?}"
        );
        own_a_max = own_a_max.max(own_a);
        own_b_max = own_b_max.max(own_b);
        checks += 1;
    }
    run.finish();
    // The launcher and its tunnel, plant, leader, topology manager, recorder map their own
    // domain; on b the launcher, the tunnel and five agents.
    assert!(
        checks > 0 && own_a_max >= 6 && own_b_max >= 7,
        "{own_a_max} {own_b_max}"
    );

    assert!(
        commands(&out_a).contains(&(enabled, "enable link=2<-1".to_string())),
        "events.csv logs the link command from host b at tick {enabled}: {:?}",
        commands(&out_a)
    );

    // The run folder is on the primary host only.
    let summary = json(&out_a.join("summary.json"));
    assert_eq!(summary["mode"], "realtime");
    assert_eq!(summary["outcome"], "completed");
    assert_eq!(summary["vehicles"], 5);
    assert!(!out_b.join("summary.json").exists() && !out_b.join("trajectory.csv").exists());
    for (out, peer) in [(&out_a, "b"), (&out_b, "a")] {
        let t = json(&out.join("tunnel.json"));
        assert_eq!(t["up"], true, "{t}");
        assert_eq!(t["peers"][0]["host"], peer, "{t}");
        // 3 per vehicle, leader, topology, control, clock, vehicle-lost, exits,
        // control/requests, control/answers, and the ready and beacon services.
        assert_eq!(t["services"], 3 * 5 + 8 + 2, "{t}");
    }
    // On one machine the clocks agree: the estimate's error is at most half the round
    // trip it comes from.
    let tb = json(&out_b.join("tunnel.json"));
    let (offset, rtt) = (
        tb["offset_ns"].as_i64().expect("offset"),
        tb["rtt_ns"].as_i64().expect("rtt"),
    );
    assert!(
        offset.abs() <= rtt / 2 + 100_000,
        "offset {offset} ns, round trip {rtt} ns"
    );

    converged(
        &out_a,
        &[&out_b],
        &format!("clock offset {offset} ns (round trip {rtt} ns)"),
    );

    // Both hosts cleaned up after themselves.
    no_leftovers(&run_id);
}

#[test]
fn without_the_tunnel_nothing_crosses() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run_id = unique("apart");
    let (out_a, out_b) = (scratch("a"), scratch("b"));
    let timeout = ["--ready-timeout".to_string(), "6".to_string()];
    let b = host(&run_id, "b", "agents", &out_b, &timeout);
    let a = host(&run_id, "a", PRIMARY, &out_a, &timeout);
    let (status_a, text_a) = finish(a, Duration::from_secs(60));
    assert!(
        !status_a.success(),
        "the primary started a run it cannot reach:\n{text_a}"
    );
    for j in 1..=5 {
        assert!(
            text_a.contains(&format!("agent-{j} (no host runs it)")),
            "agent-{j} not named:\n{text_a}"
        );
    }
    // Host b's agents are up but never got START: stop its launcher (our child, by pid);
    // it stops them in order.
    let pid_b = b.id();
    let agents_b = tree(pid_b).len();
    cohort_tests::signal(pid_b, libc::SIGTERM);
    let (status_b, text_b) = finish(b, Duration::from_secs(30));
    assert!(agents_b >= 6, "host b ran {agents_b} processes:\n{text_b}");
    assert!(!status_b.success(), "{text_b}");
    assert!(text_b.contains("interrupted by signal"), "{text_b}");
    let log = std::fs::read_to_string(out_b.join("logs").join("agent-1.log")).unwrap_or_default();
    assert!(
        log.contains("before the start"),
        "agent 1 ran without a plant: {log}"
    );
}

#[test]
fn a_secondary_host_on_another_clock_runs_on_the_primary_s() {
    // Host b's CLOCK_MONOTONIC reads 7 s ahead of a's (as two machines' do: each counts
    // from its own boot). Its tunnel must measure that and its agents stamp and schedule
    // on a's clock; uncorrected, every sample a sends would look 7 s old to b (past the
    // 50 ms link timeout) and b's control deadlines would be 7 s off.
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let skew: i64 = 7_000_000_000;
    let run = split("skew", &[("COHORT_TEST_CLOCK_SKEW_NS", skew.to_string())]);
    let (run_id, [out_a, out_b]) = (run.run_id.clone(), run.outs.clone());
    run.finish();
    let tb = json(&out_b.join("tunnel.json"));
    let (offset, rtt) = (
        tb["offset_ns"].as_i64().expect("offset"),
        tb["rtt_ns"].as_i64().expect("rtt"),
    );
    assert!(
        (offset + skew).abs() <= rtt / 2 + 100_000,
        "offset {offset} ns for a skew of {skew} ns (round trip {rtt} ns)"
    );
    converged(
        &out_a,
        &[&out_b],
        &format!("skew {skew} ns, estimated offset {offset} ns"),
    );
    // No sample went unused as too old: the links' ages are on one clock.
    let lat = json(&out_a.join("latency.json"));
    for (link, fig) in lat["processes"]["plant"]["links"]
        .as_object()
        .expect("plant links")
    {
        assert_eq!(fig["lost"], 0, "{link}: {fig}");
    }
    no_leftovers(&run_id);
}

#[test]
fn lockstep_across_hosts_equals_the_in_process_engine_byte_for_byte() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    lockstep_across_hosts("yield");
}

/// With every process asleep between its samples, what crosses hosts wakes someone twice:
/// a role's publish wakes its host's tunnel, and the far tunnel wakes the sleeping roles of
/// its host after relaying it. Without either wake-up the run would still finish, a
/// sleep slice (20 ms) or a relay period late at every hop: the tunnels' counts tell.
#[test]
fn lockstep_across_hosts_with_sleeping_processes_is_woken_by_the_tunnels() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (out_a, out_b) = lockstep_across_hosts("block");
    for (host, out) in [("a", &out_a), ("b", &out_b)] {
        let path = out.join("logs").join("tunnel.log");
        let log = std::fs::read_to_string(&path).expect("the tunnel's log");
        let count = |key: &str| -> u64 {
            let at = log
                .rfind(&format!("{key}="))
                .unwrap_or_else(|| panic!("host {host}'s tunnel logged no {key}:\n{log}"));
            log[at + key.len() + 1..]
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("host {host}'s {key} is no number:\n{log}"))
        };
        let (publishers, sleepers) = (count("woken_by_publishers"), count("sleepers_woken"));
        eprintln!(
            "host {host}: tunnel woken by its publishers {publishers} times, woke its sleepers {sleepers} times"
        );
        // 2 000 ticks, each a sample out of either host and one into it.
        assert!(
            publishers >= 1000,
            "host {host}'s publishers woke its tunnel {publishers} times"
        );
        assert!(
            sleepers >= 1000,
            "host {host}'s tunnel woke its sleeping roles {sleepers} times"
        );
    }
}

/// A lockstep run split over two hosts (plant side / agents), its processes waiting by
/// `wait`, compared byte for byte with the in-process engine; the two run folders.
fn lockstep_across_hosts(wait: &str) -> (PathBuf, PathBuf) {
    let t0 = Instant::now();
    let run = Hosts::lockstep("lock", [PRIMARY, "agents"], wait);
    let (run_id, [out_a, out_b]) = (run.run_id.clone(), run.outs.clone());
    // Mid-run (the run takes 5-7 s once the tunnel is up; cohort status only reads).
    tunnel_up(&out_a, Duration::from_millis(1500));
    status_on_hosts(&run_id, &["a", "b"]);
    run.finish();
    let wall = t0.elapsed();
    same_as_in_process(&out_a);
    let summary = json(&out_a.join("summary.json"));
    assert_eq!(summary["mode"], "lockstep");
    eprintln!(
        "lockstep across the tunnel (--wait {wait}): {} ticks in {:.1} s with start-up",
        summary["ticks"],
        wall.as_secs_f64()
    );
    no_leftovers(&run_id);
    (out_a, out_b)
}

/// Runtime control from the agents' host in lockstep: a `cohort link` issued on host b
/// reaches the topology manager on a through the tunnels, takes effect at the tick it
/// answers, is logged there, and the run replays byte for byte in process (the replay
/// applies the logged change at that tick). Negative control: the same run without the
/// change differs.
#[test]
fn a_link_cut_on_the_agents_host_takes_effect_and_the_run_replays_byte_for_byte() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = Hosts::lockstep("steer", [PRIMARY, "agents"], "yield");
    let (run_id, out_a) = (run.run_id.clone(), run.out_a());
    tunnel_up(&out_a, Duration::from_millis(300));
    let tick = link_from("b", &run_id, "disable", "2", "1");
    run.finish();
    assert!(
        commands(&out_a).contains(&(tick, "disable link=2<-1".to_string())),
        "events.csv logs the link command from host b at tick {tick}: {:?}",
        commands(&out_a)
    );
    replays_and_differs_from_the_plain_run(&out_a);
    no_leftovers(&run_id);
}

#[test]
fn a_dead_agent_on_a_secondary_host_is_reported_to_the_primary() {
    // faults-vehicle-loss: nobody hears 2, and the scenario says the run goes on.
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let scenario = "faults-vehicle-loss";
    let run = Hosts::realtime("death", scenario, 14.0, [PRIMARY, "agents"], [&[], &[]]);
    let (run_id, out_a) = (run.run_id.clone(), run.out_a());
    // Three seconds in, agent 2 (on host b, a child of b's launcher) dies.
    cohort_tests::wait_recorded(&out_a, 3.0, Duration::from_secs(60), "the split run");
    let agent = cohort_tests::find_child(run.children[1].id(), &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 on host b");
    cohort_tests::signal(agent, libc::SIGKILL);
    let [text_a, text_b] = run.finish();
    assert!(
        text_a.contains(&format!("agent-2 (pid {agent}, host b)"))
            && text_a.contains("the run goes on"),
        "the primary names the secondary's dead agent:\n{text_a}"
    );
    assert!(text_b.contains("reported to the primary host"), "{text_b}");
    let s = json_summary(&out_a);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["lost_vehicles"], serde_json::json!([2, 5]), "{s}");
    assert_eq!(s["process_failure"]["host"], "b", "{s}");
    assert_eq!(s["process_failure"]["survived"], true, "{s}");
    no_leftovers(&run_id);
}
