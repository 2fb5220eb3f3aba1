//! `cohort view`: a live run served over the Foxglove WebSocket protocol, checked with a
//! plain WebSocket client speaking that protocol (`foxglove.sdk.v1`: the server
//! advertises its channels, a client subscribes, each message comes as a binary frame of
//! opcode 1, subscription id, log time and the JSON payload). A lockstep run watched by
//! two clients and a third that never reads is byte for byte the in-process run, and the
//! vehicle positions the scene shows are those of `trajectory.csv` at the tick its log
//! time names, bit for bit.
//!
//! Steering (`--allow-control`): a client calls the services `/link` and `/vehicle`
//! (binary frames of opcode 2; answers of opcode 3 or `serviceCallFailure`) on a realtime
//! run and on a lockstep one; each answer is the CLI's text, each accepted change is
//! logged at the tick it names, and the lockstep run replays byte for byte. Without the
//! flag the server advertises no service and refuses the call, and nothing is logged.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use cohort_tests::*;
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<TcpStream>;

/// What the server told a client on connecting: its capabilities, its channels (topic ->
/// id) and its services (name -> id).
struct Advertised {
    capabilities: Vec<String>,
    channels: HashMap<String, u64>,
    services: HashMap<String, u32>,
}

/// A client connected to `port` with Foxglove's subprotocol, and what the server
/// advertised (its services come after its channels, when it has any).
fn connect(port: u16) -> (Socket, Advertised) {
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
    let mut got = Advertised {
        capabilities: Vec::new(),
        channels: HashMap::new(),
        services: HashMap::new(),
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    let services = |got: &Advertised| got.capabilities.iter().any(|c| c == "services");
    while !(got.channels.contains_key("/status") && (!services(&got) || !got.services.is_empty()))
        && Instant::now() < deadline
    {
        if let Message::Text(t) = ws.read().expect("the server's first messages") {
            let v: Value = serde_json::from_str(&t).expect("JSON");
            let list = |key: &str| v[key].as_array().cloned().unwrap_or_default();
            if v["op"] == "serverInfo" {
                got.capabilities = list("capabilities")
                    .iter()
                    .filter_map(|c| c.as_str().map(String::from))
                    .collect();
            } else if v["op"] == "advertise" {
                for c in list("channels") {
                    got.channels.insert(
                        c["topic"].as_str().expect("a topic").to_string(),
                        c["id"].as_u64().expect("an id"),
                    );
                }
            } else if v["op"] == "advertiseServices" {
                for c in list("services") {
                    got.services.insert(
                        c["name"].as_str().expect("a name").to_string(),
                        c["id"]
                            .as_u64()
                            .and_then(|i| u32::try_from(i).ok())
                            .expect("an id"),
                    );
                }
            }
        }
    }
    (ws, got)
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

/// A message data frame (opcode 1): (subscription id, log time in ns, payload).
fn data(b: &[u8]) -> (u32, u64, Value) {
    assert_eq!(b[0], 1, "a message data frame");
    let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
    let time = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
    let v: Value = serde_json::from_slice(&b[13..]).expect("a JSON payload");
    (sub, time, v)
}

/// The messages of a client until the status says the run ended: (subscription id, log
/// time in ns, payload).
fn read_to_end(ws: &mut Socket, status_sub: u32) -> Vec<(u32, u64, Value)> {
    let mut out: Vec<(u32, u64, Value)> = Vec::new();
    loop {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(e) => panic!(
                "reading from cohort view after {} messages (the last status: {:?}): {e}",
                out.len(),
                out.iter().rev().find(|m| m.0 == status_sub).map(|m| &m.2)
            ),
        };
        let Message::Binary(b) = msg else { continue };
        let m = data(&b);
        let ended = m.0 == status_sub && m.2["ended"] == true;
        out.push(m);
        if ended {
            return out;
        }
    }
}

/// Calls service `service` with the JSON `request` as call `call` (a binary frame of
/// opcode 2: service id, call id, encoding length, encoding, payload) and reads until its
/// answer, keeping the data messages that come meanwhile in `got`: the response's JSON
/// (opcode 3, laid out as the request) or the failure's message (`serviceCallFailure`).
fn call(
    ws: &mut Socket,
    service: u32,
    call: u32,
    request: &Value,
    got: &mut Vec<(u32, u64, Value)>,
) -> Result<Value, String> {
    let mut frame = vec![2u8];
    frame.extend(service.to_le_bytes());
    frame.extend(call.to_le_bytes());
    frame.extend(4u32.to_le_bytes());
    frame.extend(b"json");
    frame.extend(request.to_string().as_bytes());
    ws.send(Message::Binary(frame.into())).expect("calling");
    loop {
        match ws.read().expect("the answer to a service call") {
            Message::Binary(b) if b[0] == 1 => got.push(data(&b)),
            Message::Binary(b) if b[0] == 3 => {
                let word = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
                assert_eq!((word(1), word(5)), (service, call), "the answer's ids");
                let length = word(9) as usize;
                assert_eq!(&b[13..13 + length], b"json");
                return Ok(serde_json::from_slice(&b[13 + length..]).expect("a JSON response"));
            }
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).expect("JSON");
                if v["op"] == "serviceCallFailure" && v["callId"] == call {
                    return Err(v["message"].as_str().expect("a message").to_string());
                }
            }
            _ => {}
        }
    }
}

/// `cohort view RUN_ID` with `extra` flags, started before the run, ending at its end.
fn viewer(id: &str, extra: &[&str]) -> Child {
    Command::new(bin("cohort"))
        .args([
            "view",
            id,
            "--listen",
            "127.0.0.1:0",
            "--exit-at-end",
            "--wait",
            "120",
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort view")
}

/// The port the viewer serves on: its first line names it, once it is attached and
/// serving. Keep the reader until the viewer ends: it prints the run's end there.
fn port_of(viewer: &mut Child) -> (u16, BufReader<ChildStdout>) {
    let mut said = BufReader::new(viewer.stdout.take().expect("piped"));
    let mut line = String::new();
    said.read_line(&mut line).expect("the viewer's first line");
    let port = line
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"));
    (port, said)
}

/// Checks the scenes of `got` (subscription 1) against the `rows` of `trajectory.csv`
/// (5 vehicles, dt = 1 ms): the vehicle positions of each are those of the tick its log
/// time names, bit for bit.
fn scenes_are_the_trajectory(got: &[(u32, u64, Value)], rows: &HashMap<(u64, u64), (f64, f64)>) {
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
    let mut viewer = viewer(&id, &[]);
    let out = scratch("view-run");
    let run = run_cmd(scenario, "processes", &out, &["--run-id", &id])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run");
    let (port, _said) = port_of(&mut viewer);
    let (mut a, Advertised { channels, .. }) = connect(port);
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
    // Both read as they come: a client left unread falls behind the server's backlog, and
    // the server drops its oldest messages (only the stalled one may).
    let (got_a, got_b) = std::thread::scope(|s| {
        let b = s.spawn(|| read_to_end(&mut b, 2));
        (read_to_end(&mut a, 2), b.join().expect("client b"))
    });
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
        scenes_are_the_trajectory(got, &rows);
        let last = got.last().expect("a status");
        assert_eq!(last.2["tick"], 30000, "{}", last.2);
    }
    assert_no_shm(&id);
}

/// A run of `faults-vehicle-loss` (`1<-0 2<-1 3<-1 4<-3 5<-4 2<-5`) started with `extra`,
/// watched by `cohort view --allow-control` (when `allow`) and one client subscribed to
/// `/scene` (subscription 1) and `/status` (2).
struct Watched {
    id: String,
    out: std::path::PathBuf,
    run: Child,
    viewer: Child,
    said: BufReader<ChildStdout>,
    ws: Socket,
    advertised: Advertised,
}

fn watch(tag: &str, extra: &[&str], allow: bool) -> Watched {
    let id = unique(tag);
    let flags: &[&str] = if allow { &["--allow-control"] } else { &[] };
    let mut viewer = viewer(&id, flags);
    let out = scratch(tag);
    let run = run_cmd("faults-vehicle-loss", "processes", &out, &["--run-id", &id])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run");
    let (port, said) = port_of(&mut viewer);
    let (mut ws, advertised) = connect(port);
    subscribe(&mut ws, &advertised.channels, &["/scene", "/status"]);
    Watched {
        id,
        out,
        run,
        viewer,
        said,
        ws,
        advertised,
    }
}

impl Watched {
    /// Reads to the run's end (after `got`), waits for the run and the viewer; all the
    /// messages and the run's `events.csv`.
    fn finish(mut self, mut got: Vec<(u32, u64, Value)>) -> (Vec<(u32, u64, Value)>, String) {
        got.extend(read_to_end(&mut self.ws, 2));
        let run = wait_output(self.run, Duration::from_secs(300));
        assert!(run.status.success(), "the viewed run: {}", text(&run));
        let viewer = wait_output(self.viewer, Duration::from_secs(60));
        assert!(viewer.status.success(), "cohort view: {}", text(&viewer));
        drop(self.said);
        assert_no_shm(&self.id);
        let events = String::from_utf8_lossy(&read(&self.out.join("events.csv"))).to_string();
        (got, events)
    }
}

impl Watched {
    /// [`call`] of the service named `service`.
    fn call(
        &mut self,
        service: &str,
        id: u32,
        request: Value,
        got: &mut Vec<(u32, u64, Value)>,
    ) -> Result<Value, String> {
        let service = self.advertised.services[service];
        call(&mut self.ws, service, id, &request, got)
    }
}

/// Whether `events` has a `command` row `detail` at `tick`.
fn logged(events: &str, tick: u64, detail: &str) -> bool {
    events.lines().any(|l| {
        l.starts_with(&format!("{tick},")) && l.contains(&format!(",command,\"{detail}\""))
    })
}

/// The number of `command` rows of `events`.
fn commands(events: &str) -> usize {
    events.lines().filter(|l| l.contains(",command,")).count()
}

/// An accepted call: its answer is the text `cohort link`/`vehicle` prints; the tick it
/// names.
fn accepted(answer: Result<Value, String>, starts: &str) -> u64 {
    let answer = answer.expect("an accepted call");
    let tick = answer["tick"].as_u64().expect("the tick");
    let text = answer["answer"].as_str().expect("the answer's text");
    eprintln!("answered: {answer}");
    assert!(
        text.starts_with(&format!("{starts} from tick {tick} (t = ")) && text.ends_with(" s)"),
        "{text}"
    );
    tick
}

#[test]
fn a_realtime_run_steered_from_foxglove_logs_each_call_at_the_tick_it_answered() {
    let mut w = watch("viewctl", &["--mode", "realtime", "--duration", "6"], true);
    let a = &w.advertised;
    assert!(
        a.capabilities.iter().any(|c| c == "services"),
        "{:?}",
        a.capabilities
    );
    assert!(a.services.contains_key("/link") && a.services.contains_key("/vehicle"));
    let id = w.id.clone();
    let mut got = Vec::new();
    // Refused with the CLI's text: a link in none of the graphs, and a malformed request.
    let refused = w.call(
        "/link",
        1,
        json!({"action": "disable", "receiver": 2, "sender": 4}),
        &mut got,
    );
    let refused = refused.expect_err("a link in none of the graphs");
    eprintln!("refused: {refused}");
    assert!(
        refused.starts_with(&format!(
            "run {id}: link 2<-4 is in none of the scenario's graphs"
        )),
        "{refused}"
    );
    let malformed = w.call(
        "/vehicle",
        2,
        json!({"action": "remove", "vehicle": 2}),
        &mut got,
    );
    let malformed = malformed.expect_err("an unknown action");
    assert!(
        malformed.contains(r#"the request is {"action": "disable", "vehicle": J}"#),
        "{malformed}"
    );
    // An id the server did not advertise: the crate refuses it.
    let unknown = call(
        &mut w.ws,
        999,
        4,
        &json!({"action": "disable", "vehicle": 2}),
        &mut got,
    );
    assert_eq!(unknown.expect_err("an unknown service"), "Unknown service");
    let down = w.call(
        "/link",
        3,
        json!({"action": "disable", "receiver": 3, "sender": 1}),
        &mut got,
    );
    let down = accepted(down, &format!("run {id}: link 3<-1 disabled"));
    let out = w.out.clone();
    let (got, events) = w.finish(got);
    assert!(logged(&events, down, "disable link=3<-1"), "{events}");
    assert_eq!(commands(&events), 1, "{events}");
    scenes_are_the_trajectory(&got, &positions(&out));
    assert_eq!(summary(&out)["mode"], "realtime");
    // A realtime run's changes landed by the wall clock: replay says so and refuses.
    let o = cohort(&["replay", &out.to_string_lossy(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("realtime"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_lockstep_run_steered_from_foxglove_and_the_cli_replays_byte_for_byte() {
    let mut w = watch("viewctl-ls", &["--duration", "15"], true);
    let id = w.id.clone();
    let mut got = Vec::new();
    let down = w.call(
        "/link",
        1,
        json!({"action": "disable", "receiver": 3, "sender": 1}),
        &mut got,
    );
    let down = accepted(down, &format!("run {id}: link 3<-1 disabled"));
    // Nobody hears vehicle 2.
    let off = w.call(
        "/vehicle",
        2,
        json!({"action": "disable", "vehicle": 2}),
        &mut got,
    );
    let off = accepted(off, &format!("run {id}: vehicle 2 disabled"));
    // The CLI beside it, answering in the same words.
    let o = cohort(&["link", &id, "enable", "3", "1"]);
    assert!(o.status.success(), "cohort link: {}", text(&o));
    let said = String::from_utf8_lossy(&o.stdout).trim_end().to_string();
    let up = accepted(
        Ok(
            json!({"answer": said, "tick": said.split("from tick ").nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|k| k.parse::<u64>().ok())}),
        ),
        &format!("run {id}: link 3<-1 enabled"),
    );
    let live = w.out.clone();
    let (got, events) = w.finish(got);
    assert!(logged(&events, down, "disable link=3<-1"), "{events}");
    assert!(logged(&events, off, "disable vehicle=2"), "{events}");
    assert!(logged(&events, up, "enable link=3<-1"), "{events}");
    assert_eq!(commands(&events), 3, "{events}");
    scenes_are_the_trajectory(&got, &positions(&live));
    let again = scratch("viewctl-replay");
    let o = replay(&live, &again);
    assert!(o.status.success(), "cohort replay: {}", text(&o));
    for file in ["trajectory.csv", "events.csv", "scenario.toml"] {
        assert!(
            read(&live.join(file)) == read(&again.join(file)),
            "{file} of the replay differs from the steered run's"
        );
    }
    let _ = std::fs::remove_dir_all(&live);
    let _ = std::fs::remove_dir_all(&again);
}

#[test]
fn without_allow_control_a_viewer_offers_no_service_and_refuses_a_call() {
    let mut w = watch("viewctl-no", &["--duration", "3"], false);
    let a = &w.advertised;
    assert!(
        !a.capabilities.iter().any(|c| c == "services"),
        "{:?}",
        a.capabilities
    );
    assert!(a.services.is_empty(), "{:?}", a.services);
    let mut got = Vec::new();
    // The id /link has in a viewer allowed to steer (the first service it makes).
    let refused = call(
        &mut w.ws,
        1,
        1,
        &json!({"action": "disable", "receiver": 3, "sender": 1}),
        &mut got,
    );
    assert_eq!(
        refused.expect_err("no services"),
        "Server does not support services"
    );
    let out = w.out.clone();
    let (got, events) = w.finish(got);
    assert_eq!(commands(&events), 0, "{events}");
    scenes_are_the_trajectory(&got, &positions(&out));
    let _ = std::fs::remove_dir_all(&out);
}
