//! What lockstep runs can do, realtime runs do too, over real processes: runtime control
//! (`cohort status`, `cohort link`, `cohort vehicle`) and a stalled controller met by the
//! plant's command timeout. (The death of an agent the run survives is
//! `faults.rs`'s, in both modes.)
//!
//! No timing is asserted (the host is a shared 2-vCPU VM): the tests check what happened
//! and when, in ticks of the run's own record.

use std::path::Path;
use std::time::{Duration, Instant};

use cohort_tests::{
    assert_no_shm, cohort, find_child, lines, loud_run_cmd, scratch, signal, start, start_run,
    summary, text, unique, wait_output,
};

const TIMEOUT: Duration = Duration::from_secs(120);

/// The tick of the first `events.csv` row of `kind` whose detail holds `detail`.
fn event_tick(out: &Path, kind: &str, detail: &str) -> Option<u64> {
    let events = std::fs::read_to_string(out.join("events.csv")).ok()?;
    events
        .lines()
        .find(|l| l.contains(&format!(",{kind},")) && l.contains(detail))
        .and_then(|l| l.split(',').next())
        .and_then(|k| k.parse().ok())
}

/// The number after `from tick ` in a `cohort link` / `cohort vehicle` answer.
fn answered_tick(said: &str) -> u64 {
    said.split("from tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|k| k.parse().ok())
        .unwrap_or_else(|| panic!("the answer names the tick: {said}"))
}

/// A field of the `cohort status` table.
fn status_field(table: &str, field: &str) -> u64 {
    table
        .lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| {
            l[field.len()..]
                .split_whitespace()
                .find_map(|w| w.parse::<u64>().ok())
        })
        .unwrap_or_else(|| panic!("no {field} in the status:\n{table}"))
}

#[test]
fn runtime_control_reaches_a_realtime_run() {
    let out = scratch("rt-control");
    let id = unique("rtctl");
    // About two seconds in (the realtime run records as it goes).
    let child = start_run(
        "sim2-novel",
        &out,
        &id,
        &["--mode", "realtime", "--duration", "8"],
        5,
        2000,
    );
    let st = cohort(&["status", &id]);
    assert!(st.status.success(), "cohort status: {}", text(&st));
    let table = String::from_utf8_lossy(&st.stdout).to_string();
    for want in [
        "graph",
        "spanning tree",
        "yes",
        "vehicles alive",
        "5 of 5",
        "1<-0",
    ] {
        assert!(table.contains(want), "status shows {want:?}:\n{table}");
    }
    // In realtime the manager publishes up to the wall clock's tick, no further: it is
    // within a topology period and the clock's batch of the plant's tick.
    let (plant, published) = (
        status_field(&table, "tick"),
        status_field(&table, "topology published to"),
    );
    assert!(
        published <= plant + 16 + 5 + 50,
        "the topology runs ahead of the plant in realtime: published to {published}, plant at {plant}"
    );

    let cut = cohort(&["link", &id, "disable", "1", "0"]);
    assert!(cut.status.success(), "cohort link: {}", text(&cut));
    let link_tick = answered_tick(&String::from_utf8_lossy(&cut.stdout));
    assert!(
        link_tick > plant && link_tick <= published + 200,
        "the command takes effect at the manager's next tick: {link_tick} (plant {plant}, published {published})"
    );
    let off = cohort(&["vehicle", &id, "disable", "4"]);
    assert!(off.status.success(), "cohort vehicle: {}", text(&off));
    let vehicle_tick = answered_tick(&String::from_utf8_lossy(&off.stdout));
    // Refusals work as in lockstep.
    let bad = cohort(&["link", &id, "disable", "3", "2"]);
    assert!(!bad.status.success());
    assert!(
        text(&bad).contains("none of the scenario's graphs"),
        "{}",
        text(&bad)
    );

    let o = wait_output(child, TIMEOUT);
    assert!(
        o.status.success(),
        "the commanded realtime run: {}",
        text(&o)
    );
    assert_eq!(
        event_tick(&out, "command", "disable link=1<-0"),
        Some(link_tick),
        "events.csv logs the link command at the tick the answer named"
    );
    assert_eq!(
        event_tick(&out, "command", "disable vehicle=4"),
        Some(vehicle_tick),
        "events.csv logs the vehicle command at the tick the answer named"
    );
    assert_eq!(
        event_tick(&out, "vehicle-disabled", "vehicle=4 cause=command"),
        Some(vehicle_tick)
    );
    let s = summary(&out);
    assert_eq!(s["lost_vehicles"], serde_json::json!([4]), "{s}");
    // Without the leader link nobody tracks the leader: the formation drifts off.
    assert_eq!(s["bound_met"], false, "{s}");
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_stalled_controller_meets_the_plants_command_timeout() {
    let out = scratch("rt-stop");
    let id = unique("rtstop");
    // Not quiet: the end-of-run table is part of what is checked.
    let cmd = loud_run_cmd(
        "sim2-novel",
        "processes",
        &out,
        &["--run-id", &id, "--mode", "realtime", "--duration", "6"],
    );
    let child = start(cmd, &out, &id, 5, 1500);
    let agent = find_child(child.id(), &["cohort-agent", "--vehicle", "3"])
        .expect("agent 3 is a child of the launcher");
    signal(agent, libc::SIGSTOP);
    // A second of wall time, as the run records it.
    let from = lines(&out.join("trajectory.csv"));
    let deadline = Instant::now() + Duration::from_secs(20);
    while lines(&out.join("trajectory.csv")) < from + 6 * 1000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(agent, libc::SIGCONT);
    let o = wait_output(child, TIMEOUT);
    assert!(o.status.success(), "the run: {}", text(&o));

    let s = summary(&out);
    assert!(s["command_timeouts"].as_u64().unwrap_or(0) >= 1, "{s}");
    // The end-of-run table names them, and whose they were.
    let said = String::from_utf8_lossy(&o.stderr);
    let line = said
        .lines()
        .find(|l| l.starts_with("command timeouts: "))
        .unwrap_or_else(|| panic!("a command timeouts line:\n{said}"));
    assert!(line.contains("vehicle 3: "), "{line}");
    assert!(!line.contains("none"), "{line}");
    let events = std::fs::read_to_string(out.join("events.csv")).expect("events.csv");
    let timeout = events
        .lines()
        .find(|l| l.contains(",command-timeout,") && l.contains("vehicle=3 "))
        .unwrap_or_else(|| panic!("a command-timeout of vehicle 3:\n{events}"));
    let field = |line: &str, key: &str| -> u64 {
        line.split([' ', '"'])
            .find_map(|w| w.strip_prefix(key))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{key} in {line}"))
    };
    let at: u64 = timeout
        .split(',')
        .next()
        .and_then(|k| k.parse().ok())
        .expect("tick");
    let last = field(timeout, "command_tick=");
    let limit = field(timeout, "timeout_ticks=");
    assert_eq!(limit, 20, "4 control periods of 200 Hz: 20 ms at 1 kHz");
    // Braked once the last command was older than the timeout, not later.
    assert_eq!(at, last + limit + 1, "{timeout}");
    let resumed = event_tick(&out, "command-resumed", "vehicle=3 ").expect("command-resumed");
    assert!(
        resumed > at + 500,
        "resumed after the stop: {resumed} vs {at}"
    );
    // In between vehicle 3 was braked: (v, w) = (0, 0) is what the plant applied.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut rows = csv.lines();
    let head: Vec<&str> = rows.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|c| *c == name).expect("column");
    let (tick, vehicle, v, w) = (col("tick"), col("vehicle"), col("v"), col("w"));
    for f in rows.map(|r| r.split(',').collect::<Vec<_>>()) {
        let k: u64 = f[tick].parse().expect("tick");
        if f[vehicle] == "3" && k >= at && k < resumed {
            assert!(
                f[v] == "0" && f[w] == "0",
                "vehicle 3 braked at tick {k}: {f:?}"
            );
        }
    }
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}
