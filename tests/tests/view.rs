//! `cohort view`: a live run served over the Foxglove WebSocket protocol, checked with a
//! plain WebSocket client speaking that protocol (`foxglove.sdk.v1`: the server
//! advertises its channels, a client subscribes, each message comes as a binary frame of
//! opcode 1, subscription id, log time and the JSON payload). A lockstep run watched by
//! two clients and a third that never reads is byte for byte the in-process run, and the
//! vehicle positions the scene shows are those of `trajectory.csv` at the tick its log
//! time names, bit for bit.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cohort_tests::*;
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<TcpStream>;

/// A client connected to `port` with Foxglove's subprotocol, and the channels the server
/// advertised (topic -> id).
fn connect(port: u16) -> (Socket, HashMap<String, u64>) {
    let mut request = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .expect("a request");
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.sdk.v1".parse().expect("a header"),
    );
    let stream = TcpStream::connect(("127.0.0.1", port)).expect("connecting to cohort view");
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .expect("a timeout");
    let (mut ws, _) = tungstenite::client(request, stream).expect("the WebSocket handshake");
    let mut channels = HashMap::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !channels.contains_key("/status") && Instant::now() < deadline {
        if let Message::Text(t) = ws.read().expect("the server's first messages") {
            let v: Value = serde_json::from_str(&t).expect("JSON");
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().expect("channels") {
                    channels.insert(
                        c["topic"].as_str().expect("a topic").to_string(),
                        c["id"].as_u64().expect("an id"),
                    );
                }
            }
        }
    }
    (ws, channels)
}

/// Subscribes to `topics` (subscription id = its index + 1).
fn subscribe(ws: &mut Socket, channels: &HashMap<String, u64>, topics: &[&str]) {
    let subs: Vec<Value> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"id": i + 1, "channelId": channels[*t]}))
        .collect();
    ws.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": subs})
            .to_string()
            .into(),
    ))
    .expect("subscribing");
}

/// The messages of a client until the status says the run ended: (subscription id, log
/// time in ns, payload).
fn read_to_end(ws: &mut Socket, status_sub: u32) -> Vec<(u32, u64, Value)> {
    let mut out = Vec::new();
    loop {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(e) => panic!("reading from cohort view: {e}"),
        };
        let Message::Binary(b) = msg else { continue };
        assert_eq!(b[0], 1, "a message data frame");
        let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
        let time = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
        let v: Value = serde_json::from_slice(&b[13..]).expect("a JSON payload");
        let ended = sub == status_sub && v["ended"] == true;
        out.push((sub, time, v));
        if ended {
            return out;
        }
    }
}

/// `(x, y)` of each vehicle row of `trajectory.csv`, by `(tick, vehicle)`.
fn positions(out: &std::path::Path) -> HashMap<(u64, u64), (f64, f64)> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (tick, vehicle, x, y) = (col("tick"), col("vehicle"), col("x"), col("y"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().expect("a number");
            (
                (
                    f[tick].parse().expect("tick"),
                    f[vehicle].parse().expect("vehicle"),
                ),
                (n(x), n(y)),
            )
        })
        .collect()
}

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
