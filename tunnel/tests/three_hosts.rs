//! The fleet over three hosts, on one machine: domains `a`, `b` and `c` joined only by
//! three `cohort-tunnel`s over Zenoh on loopback (b's and c's connect to a's). Host a runs
//! the plant, leader, topology manager and recorder; the five agents of `sim2-novel` are
//! split over b and c, so that some links cross from b to c without touching a's roles.
//!
//! * lockstep: byte for byte the in-process engine's; and with a link cut from c (the
//!   third host), byte for byte its own replay, and not the run without the cut;
//! * realtime: `cohort status` answers on all three hosts and a `cohort link` from c is
//!   logged at the tick the manager answered, and every agent's commands reach the plant
//!   (its band is printed, not held: see the test);
//! * a `kill -9` of an agent on c is handled as the scenario's `on_vehicle_loss` says.
//!
//! Needs the root workspace's binaries next to `cohort-tunnel`, as `across_hosts.rs`.

use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use cohort_tests::summary as json_summary;

mod common;
use common::*;

/// The realtime runs share two cores: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Agents 1 and 2 on b, 3 to 5 on c: `sim2-novel`'s links 3<-1 and 2<-5 cross between
/// them.
const ON_B: &str = "agent:1-2";
const ON_C: &str = "agent:3-5";

/// Three hosts' shares of one run.
type Three = Hosts<3>;

fn lockstep(tag: &str) -> Three {
    Three::lockstep(tag, [PRIMARY, ON_B, ON_C], "yield")
}

/// A realtime run of `scenario` over the three hosts.
fn realtime(tag: &str, scenario: &str, duration: f64, only: [&str; 3]) -> Three {
    Three::realtime(tag, scenario, duration, only, [&[], &[], &[]])
}

/// The host tags' peers in the primary's tunnel status: both secondaries were heard.
fn peers_of_a(out_a: &Path) -> Vec<String> {
    let t = json(&out_a.join("tunnel.json"));
    let mut peers: Vec<String> = t["peers"]
        .as_array()
        .expect("peers")
        .iter()
        .map(|p| p["host"].as_str().unwrap_or("?").to_string())
        .collect();
    peers.sort();
    peers
}

#[test]
fn three_hosts_in_lockstep_equal_the_in_process_engine_byte_for_byte() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = lockstep("three");
    let (run_id, out_a) = (run.run_id.clone(), run.outs[0].clone());
    let t0 = Instant::now();
    run.finish();
    same_as_in_process(&out_a);
    assert_eq!(peers_of_a(&out_a), ["b", "c"]);
    eprintln!(
        "lockstep over three hosts: {} ticks in {:.1} s with start-up",
        json_summary(&out_a)["ticks"],
        t0.elapsed().as_secs_f64()
    );
    no_leftovers(&run_id);
}

/// A `cohort link` issued on the third host, for a link between its agents and b's,
/// reaches the manager on a through two tunnels and takes effect at the tick it answers.
#[test]
fn three_hosts_in_lockstep_obey_a_link_cut_from_the_third_and_replay_byte_for_byte() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = lockstep("three-steer");
    let (run_id, out_a) = (run.run_id.clone(), run.outs[0].clone());
    tunnel_up(&out_a, Duration::from_millis(300));
    let tick = link_from("c", &run_id, "disable", "2", "5");
    run.finish();
    assert!(
        commands(&out_a).contains(&(tick, "disable link=2<-5".to_string())),
        "events.csv logs the link command from host c at tick {tick}: {:?}",
        commands(&out_a)
    );
    replays_and_differs_from_the_plain_run(&out_a);
    no_leftovers(&run_id);
}

#[test]
fn three_hosts_in_realtime_are_steered_from_every_host() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = realtime("three-rt", "sim2-novel", DURATION, [PRIMARY, ON_B, ON_C]);
    let run_id = run.run_id.clone();
    let out_a = run.outs[0].clone();
    tunnel_up(&out_a, Duration::from_secs(1));
    status_on_hosts(&run_id, &["a", "b", "c"]);
    // `enable` of a link in force changes nothing, but is logged when it takes effect.
    let enabled = link_from("c", &run_id, "enable", "2", "5");
    run.finish();
    assert!(
        commands(&out_a).contains(&(enabled, "enable link=2<-5".to_string())),
        "events.csv logs the link command from host c at tick {enabled}: {:?}",
        commands(&out_a)
    );
    assert_eq!(peers_of_a(&out_a), ["b", "c"]);
    let summary = json_summary(&out_a);
    assert_eq!(summary["outcome"], "completed", "{summary}");
    // Every agent's commands reached the plant, through one tunnel or two.
    let lat = json(&out_a.join("latency.json"));
    assert!(
        lat["end_to_end"]["count"].as_u64().unwrap_or(0) > 1000,
        "{}",
        lat["end_to_end"]
    );
    // The band is not asserted here: three hosts' processes (three Zenoh tunnels among
    // them) on this test bed's two cores starve the relays, whose inboxes then overflow
    // (see docs/multi-host.md); on machines of their own each host has its cores. What it
    // reached is printed for the record; the two-host test holds its band.
    let figure = |key: &str| summary[key].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "realtime over three hosts: max position error after settle {:.3} m (tolerance {:.3}), \
         {} command timeouts, {} dropped samples, end to end {}",
        figure("max_position_error_after_settle"),
        figure("tolerance"),
        summary["command_timeouts"],
        summary["dropped_samples"],
        lat["end_to_end"]
    );
    no_leftovers(&run_id);
}

#[test]
fn a_kill_9_on_the_third_host_is_handled_as_the_scenario_says() {
    // faults-vehicle-loss: nobody hears 2, and the scenario says the run goes on.
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let scenario = "faults-vehicle-loss";
    let run = realtime(
        "three-death",
        scenario,
        14.0,
        [PRIMARY, "agent:1,agent:3-5", "agent:2"],
    );
    let run_id = run.run_id.clone();
    let out_a = run.outs[0].clone();
    // Three seconds in, agent 2 (on host c, a child of c's launcher) dies.
    cohort_tests::wait_recorded(
        &out_a,
        3.0,
        Duration::from_secs(60),
        "the run over three hosts",
    );
    let agent = cohort_tests::find_child(run.children[2].id(), &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 on host c");
    cohort_tests::signal(agent, libc::SIGKILL);
    let [text_a, ..] = run.finish();
    assert!(
        text_a.contains(&format!("agent-2 (pid {agent}, host c)"))
            && text_a.contains("the run goes on"),
        "the primary names the third host's dead agent:\n{text_a}"
    );
    let s = json_summary(&out_a);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["lost_vehicles"], serde_json::json!([2, 5]), "{s}");
    assert_eq!(s["process_failure"]["host"], "c", "{s}");
    assert_eq!(s["process_failure"]["survived"], true, "{s}");
    no_leftovers(&run_id);
}
