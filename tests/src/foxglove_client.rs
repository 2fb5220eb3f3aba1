//! A plain WebSocket client speaking the Foxglove protocol (`foxglove.sdk.v1`) to
//! `cohort view`: connect and collect the advertised channels, subscribe, read message
//! data (opcode 1: subscription id, log time, JSON payload), and for a played-back run
//! folder the playback requests (opcode 3) and the server's time (opcode 2) and playback
//! state (opcode 5); and every message of an MCAP file ([`mcap_messages`]). Shared by the
//! tests of the live view, of playback and of the MCAP export.

use crate::SpawnGuarded;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

pub type Socket = WebSocket<TcpStream>;

/// What the server told a client on connecting: its capabilities, its channels (topic ->
/// id) and its services (name -> id).
pub struct Advertised {
    pub capabilities: Vec<String>,
    pub channels: HashMap<String, u64>,
    pub services: HashMap<String, u32>,
}

/// A client connected to `port` with Foxglove's subprotocol, and what the server
/// advertised (its services come after its channels, when it has any).
pub fn connect_advertised(port: u16) -> (Socket, Advertised) {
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

/// [`connect_advertised`], keeping the channels (topic -> id).
pub fn connect(port: u16) -> (Socket, HashMap<String, u64>) {
    let (ws, advertised) = connect_advertised(port);
    (ws, advertised.channels)
}

/// Subscribes to `topics` (subscription id = its index + 1).
pub fn subscribe(ws: &mut Socket, channels: &HashMap<String, u64>, topics: &[&str]) {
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
pub fn data(b: &[u8]) -> (u32, u64, Value) {
    assert_eq!(b[0], 1, "a message data frame");
    let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
    let time = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
    let v: Value = serde_json::from_slice(&b[13..]).expect("a JSON payload");
    (sub, time, v)
}

/// The messages of a client until the status says the run ended: (subscription id, log
/// time in ns, payload).
pub fn read_to_end(ws: &mut Socket, status_sub: u32) -> Vec<(u32, u64, Value)> {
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
pub fn call(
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
pub fn viewer(id: &str, extra: &[&str]) -> Child {
    Command::new(crate::bin("cohort"))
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
        .spawn_guarded()
        .expect("spawning cohort view")
}

/// The port the viewer serves on: its first line names it, once it is attached and
/// serving. Keep the reader until the viewer ends: it prints the run's end there.
pub fn port_of(viewer: &mut Child) -> (u16, BufReader<ChildStdout>) {
    let mut said = BufReader::new(viewer.stdout.take().expect("piped"));
    let port = value_after(&mut said, "ws://127.0.0.1:", &mut Vec::new());
    (port, said)
}

/// Reads `said` line by line to the first line that holds `before`, and parses what
/// follows it (up to a space or a `)`); the lines before go to `skipped`. Panics, with
/// them, at the end of the output.
pub fn value_after<T: std::str::FromStr>(
    said: &mut impl BufRead,
    before: &str,
    skipped: &mut Vec<String>,
) -> T {
    loop {
        let mut line = String::new();
        if said.read_line(&mut line).expect("reading a child's output") == 0 {
            panic!("no line with {before:?} in {skipped:?}");
        }
        if let Some(v) = line
            .split(before)
            .nth(1)
            .and_then(|r| r.split([' ', ')', '\n']).next())
            .and_then(|v| v.parse().ok())
        {
            return v;
        }
        skipped.push(line);
    }
}

/// Checks the scenes of `got` (subscription 1) against the `rows` of `trajectory.csv`
/// (5 vehicles, dt = 1 ms): the vehicle positions of each are those of the tick its log
/// time names, bit for bit.
pub fn scenes_are_the_trajectory(
    got: &[(u32, u64, Value)],
    rows: &HashMap<(u64, u64), (f64, f64)>,
) {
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
pub fn positions(out: &std::path::Path) -> HashMap<(u64, u64), (f64, f64)> {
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

/// A frame from the server, as [`read_frame`] tells it.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerFrame {
    /// Message data: subscription id, log time (ns), payload.
    Data(u32, u64, Value),
    /// The server's time (ns).
    Time(u64),
    /// A playback state: status (0 playing, 1 paused, 2 buffering, 3 ended), current
    /// time (ns), the request it answers.
    Playback {
        status: u8,
        current_time: u64,
        request_id: Option<String>,
    },
    /// Anything else (a text message, another opcode).
    Other,
}

/// The next frame from the server.
pub fn read_frame(ws: &mut Socket) -> ServerFrame {
    let msg = match ws.read() {
        Ok(m) => m,
        Err(e) => panic!("reading from cohort view: {e}"),
    };
    let Message::Binary(b) = msg else {
        return ServerFrame::Other;
    };
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    match b[0] {
        1 => ServerFrame::Data(
            u32::from_le_bytes(b[1..5].try_into().expect("4 bytes")),
            u64_at(5),
            serde_json::from_slice(&b[13..]).expect("a JSON payload"),
        ),
        2 => ServerFrame::Time(u64_at(1)),
        5 => {
            // status, current time, speed (f32), did_seek, request id (length + text).
            let len = u32::from_le_bytes(b[15..19].try_into().expect("4 bytes")) as usize;
            let id = String::from_utf8(b[19..19 + len].to_vec()).expect("UTF-8");
            ServerFrame::Playback {
                status: b[1],
                current_time: u64_at(2),
                request_id: (!id.is_empty()).then_some(id),
            }
        }
        _ => ServerFrame::Other,
    }
}

/// Sends a playback control request: play (else pause) at `speed`, seeking to `seek`
/// (ns) if given, with request id `id`.
pub fn playback_request(ws: &mut Socket, play: bool, speed: f32, seek: Option<u64>, id: &str) {
    let mut b = vec![3u8, if play { 0 } else { 1 }];
    b.extend_from_slice(&speed.to_le_bytes());
    b.push(u8::from(seek.is_some()));
    b.extend_from_slice(&seek.unwrap_or(0).to_le_bytes());
    b.extend_from_slice(&(id.len() as u32).to_le_bytes());
    b.extend_from_slice(id.as_bytes());
    ws.send(Message::Binary(b.into()))
        .expect("a playback request");
}

/// Reads until the playback state answering request `id`; its current time (ns).
pub fn await_playback_state(ws: &mut Socket, id: &str) -> u64 {
    loop {
        if let ServerFrame::Playback {
            current_time,
            request_id: Some(r),
            ..
        } = read_frame(ws)
            && r == id
        {
            return current_time;
        }
    }
}

/// Every message of `path`: topic -> (log time ns, JSON) in order.
pub fn mcap_messages(
    path: &std::path::Path,
) -> std::collections::BTreeMap<String, Vec<(u64, serde_json::Value)>> {
    let bytes = std::fs::read(path).expect("mcap");
    let mut out: std::collections::BTreeMap<String, Vec<(u64, serde_json::Value)>> =
        std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an mcap file") {
        let m = m.expect("a message");
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON");
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    out
}
