//! A plain WebSocket client speaking the Foxglove protocol (`foxglove.sdk.v1`) to
//! `cohort view`: connect and collect the advertised channels, subscribe, read message
//! data (opcode 1: subscription id, log time, JSON payload), and for a played-back run
//! folder the playback requests (opcode 3) and the server's time (opcode 2) and playback
//! state (opcode 5); and every message of an MCAP file ([`mcap_messages`]). Shared by the
//! tests of the live view, of playback and of the MCAP export.

use std::collections::HashMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

pub type Socket = WebSocket<TcpStream>;

/// A client connected to `port` with Foxglove's subprotocol, and the channels the server
/// advertised (topic -> id).
pub fn connect(port: u16) -> (Socket, HashMap<String, u64>) {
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

/// The messages of a client until the status says the run ended: (subscription id, log
/// time in ns, payload).
pub fn read_to_end(ws: &mut Socket, status_sub: u32) -> Vec<(u32, u64, Value)> {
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
