//! `cohort view`: a live run served over the Foxglove WebSocket protocol, checked with a
//! plain WebSocket client speaking that protocol (`foxglove.sdk.v1`: the server
//! advertises its channels, a client subscribes, each message comes as a binary frame of
//! opcode 1, subscription id, log time and the JSON payload). A lockstep run watched by
//! two clients and a third that never reads is byte for byte the in-process run, and the
//! vehicle positions the scene shows are those of `trajectory.csv` at the tick its log
//! time names, bit for bit.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use cohort_tests::foxglove_client::*;
use cohort_tests::*;
use serde_json::Value;

#[test]
fn two_foxglove_clients_see_a_lockstep_run_which_stays_byte_for_byte() {
    let scenario = "faults-link-outage";
    let reference = cohort_tests::python_agent::in_process_reference(scenario);
    let id = unique("view");
    let mut viewer = Command::new(bin("cohort"))
        .args([
            "view",
            &id,
            "--listen",
            "127.0.0.1:0",
            "--exit-at-end",
            "--wait",
            "120",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort view");
    let out = scratch("view-run");
    let run = run_cmd(scenario, "processes", &out, &["--run-id", &id])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run");
    // Its first line names the port, once it is attached and serving.
    let mut said = BufReader::new(viewer.stdout.take().expect("piped"));
    let mut line = String::new();
    said.read_line(&mut line).expect("the viewer's first line");
    let port: u16 = line
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"));
    let (mut a, channels) = connect(port);
    let (mut b, _) = connect(port);
    let (mut stalled, _) = connect(port);
    for topic in [
        "/scene",
        "/status",
        "/errors",
        "/events",
        "/vehicle/1/error",
    ] {
        assert!(
            channels.contains_key(topic),
            "no channel {topic}: {channels:?}"
        );
    }
    subscribe(&mut a, &channels, &["/scene", "/status"]);
    subscribe(&mut b, &channels, &["/scene", "/status"]);
    // Subscribes and never reads again.
    subscribe(&mut stalled, &channels, &["/scene", "/status", "/errors"]);
    let got_a = read_to_end(&mut a, 2);
    let got_b = read_to_end(&mut b, 2);
    let run = wait_output(run, Duration::from_secs(600));
    assert!(run.status.success(), "the viewed run: {}", text(&run));
    let viewer = wait_output(viewer, Duration::from_secs(60));
    assert!(viewer.status.success(), "cohort view: {}", text(&viewer));
    drop(stalled);
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&out.join(file)) == read(&reference.join(file)),
            "{file} of the viewed run differs from the in-process run's"
        );
    }
    let rows = positions(&out);
    for got in [&got_a, &got_b] {
        let scenes: Vec<&(u32, u64, Value)> = got.iter().filter(|m| m.0 == 1).collect();
        assert!(scenes.len() >= 3, "only {} scenes", scenes.len());
        for (_, time, scene) in scenes {
            // dt = 1 ms: the log time names the tick.
            let tick = (*time as f64 / 1e6).round() as u64;
            let vehicles = scene["entities"]
                .as_array()
                .and_then(|e| e.iter().find(|e| e["id"] == "vehicles"))
                .expect("the vehicles entity");
            let arrows = vehicles["arrows"].as_array().expect("arrows");
            assert_eq!(arrows.len(), 5);
            for (j, arrow) in arrows.iter().enumerate() {
                let p = &arrow["pose"]["position"];
                let shown = (p["x"].as_f64().expect("x"), p["y"].as_f64().expect("y"));
                let row = rows[&(tick, j as u64 + 1)];
                assert_eq!(
                    (shown.0.to_bits(), shown.1.to_bits()),
                    (row.0.to_bits(), row.1.to_bits()),
                    "vehicle {} at tick {tick}",
                    j + 1
                );
            }
        }
        let last = got.last().expect("a status");
        assert_eq!(last.2["tick"], 30000, "{}", last.2);
    }
    assert_no_shm(&id);
}
