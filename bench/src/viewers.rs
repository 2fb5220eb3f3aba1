//! The viewer cell of `cohort bench lockstep`: one run watched by real `cohort view`
//! processes, each with a Foxglove WebSocket client of this process that subscribes to
//! every channel the viewer advertises (or to the topics asked for) and reads everything
//! until the viewer closes. What
//! it costs the run is the plant's loop rate, as for every cell; what the clients got
//! (message data frames and their bytes) shows that the viewers did serve the run.

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use cohort_engine::Model;
use cohort_launcher::launch::{ProcessArgs, launch};
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

/// How long a viewer is given to start serving (`cohort view --wait`), and how long its
/// client waits for a frame before it calls the viewer stuck.
const WAIT_S: u64 = 60;

/// What the clients of one watched run received, summed over the clients.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Received {
    /// Message data frames (opcode 1).
    pub messages: u64,
    /// Bytes of those frames.
    pub bytes: u64,
    /// CPU time the viewer processes used, user and system, start to end, s.
    pub viewer_cpu_s: f64,
}

/// One run of `model` watched by `viewers` `cohort view` processes (the executable
/// `cohort`), started before the launch: each prints its port once the run sends its
/// first frame, and ends a second after the run's last tick (`--exit-at-end`). Each
/// client subscribes to `topics` (every channel if `None`).
pub fn viewed_run(
    model: &Model,
    out: &Path,
    process: &ProcessArgs,
    viewers: usize,
    cohort: &Path,
    topics: Option<&[String]>,
) -> Result<Received> {
    let run_id = cohort_ipc::housekeeping::fresh_run_id();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut children: Vec<Child> = Vec::new();
    let mut clients = Vec::new();
    let started = (|| -> Result<()> {
        for k in 0..viewers {
            let log = out.join(format!("viewer-{k}.log"));
            let mut child = Command::new(cohort)
                .args(["view", &run_id, "--listen", "127.0.0.1:0", "--exit-at-end"])
                .args(["--wait", &WAIT_S.to_string()])
                .stdout(Stdio::piped())
                .stderr(std::fs::File::create(&log)?)
                .spawn()
                .with_context(|| format!("starting {} view", cohort.display()))?;
            let stdout = child.stdout.take().context("the viewer's stdout")?;
            let name = format!("viewer {} (`cohort view {run_id}`, pid {})", k, child.id());
            children.push(child);
            let topics = topics.map(<[String]>::to_vec);
            clients.push(std::thread::spawn(move || {
                client(stdout, &name, &log, topics.as_deref())
            }));
        }
        Ok(())
    })();
    let launched = started.and_then(|()| {
        let process = ProcessArgs {
            run_id: Some(run_id.clone()),
            ..process.clone()
        };
        launch(model, out, &process, true)
    });
    if launched.is_err() {
        // The run failed: its viewers would wait for it until their --wait ran out.
        for child in &mut children {
            let _ = child.kill();
        }
    }
    let mut received = Received::default();
    let mut failed = None;
    for c in clients {
        match c.join().map_err(|_| anyhow!("a viewer client panicked"))? {
            Ok(r) => {
                received.messages += r.messages;
                received.bytes += r.bytes;
            }
            Err(e) => failed = failed.or(Some(e)),
        }
    }
    for child in &mut children {
        // A client that gave up leaves its viewer running: end it, by pid, before waiting.
        if failed.is_some() {
            let _ = child.kill();
        }
        received.viewer_cpu_s += cpu_of_ended(child);
    }
    launched.with_context(|| format!("running {} with {viewers} viewers", model.r.name))?;
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(received)
}

/// The client of one viewer: the port from the viewer's first line, then a Foxglove
/// connection that subscribes to each channel of `topics` (every channel if `None`) as it
/// is advertised and counts the message data until the viewer closes it. Keeps reading
/// the viewer's stdout to its end, so that its last lines never meet a closed pipe.
fn client(
    stdout: std::process::ChildStdout,
    name: &str,
    log: &Path,
    topics: Option<&[String]>,
) -> Result<Received> {
    let mut said = BufReader::new(stdout);
    let mut line = String::new();
    said.read_line(&mut line)
        .with_context(|| format!("reading the first line of {name}"))?;
    let port: Option<u16> = line
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok());
    let Some(port) = port else {
        let why = std::fs::read_to_string(log).unwrap_or_default();
        bail!(
            "{name} named no port within its {WAIT_S} s wait (its first line: {:?}; it said: \
             {})",
            line.trim(),
            why.trim()
        );
    };
    let received = read_all(port, topics).with_context(|| format!("the client of {name}"))?;
    let _ = said.read_to_end(&mut Vec::new());
    Ok(received)
}

/// Connects to `ws://127.0.0.1:port` with Foxglove's subprotocol and reads to the close.
fn read_all(port: u16, topics: Option<&[String]>) -> Result<Received> {
    let mut request = format!("ws://127.0.0.1:{port}/").into_client_request()?;
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let stream = TcpStream::connect(("127.0.0.1", port))?;
    stream.set_read_timeout(Some(Duration::from_secs(WAIT_S)))?;
    let (mut ws, _) =
        tungstenite::client(request, stream).map_err(|e| anyhow!("the handshake: {e}"))?;
    let mut got = Received::default();
    let mut next_id = 1u64;
    let mut advertised: Vec<String> = Vec::new();
    // A topic nobody advertised would measure a client that gets nothing: say so.
    let unknown = |advertised: &[String]| -> Result<()> {
        let missing: Vec<&String> = topics
            .into_iter()
            .flatten()
            .filter(|t| !advertised.contains(t))
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        bail!(
            "--viewer-topics: the viewer has no channel {} (it advertised: {})",
            missing
                .iter()
                .map(|t| t.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            advertised.join(", ")
        )
    };
    loop {
        let message = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                bail!(
                    "nothing came for {WAIT_S} s (after {} messages)",
                    got.messages
                )
            }
            // The viewer closed (a Close frame, or the connection once it has stopped).
            Err(_) => return unknown(&advertised).map(|()| got),
        };
        match message {
            Message::Binary(b) if b.first() == Some(&1) => {
                got.messages += 1;
                got.bytes += b.len() as u64;
            }
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t)?;
                if v["op"] != "advertise" {
                    continue;
                }
                let subscriptions: Vec<serde_json::Value> = v["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .inspect(|c| advertised.extend(c["topic"].as_str().map(str::to_string)))
                    .filter(|c| {
                        topics.is_none_or(|t| t.iter().any(|t| c["topic"].as_str() == Some(t)))
                    })
                    .filter_map(|c| c["id"].as_u64())
                    .map(|channel| {
                        next_id += 1;
                        serde_json::json!({"id": next_id - 1, "channelId": channel})
                    })
                    .collect();
                let op = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
                ws.send(Message::Text(op.to_string().into()))?;
            }
            _ => {}
        }
    }
}

/// Waits for `child` to end and returns the CPU time it used (user + system, s), which
/// `wait4` reports for a child it reaps.
fn cpu_of_ended(child: &mut Child) -> f64 {
    let Ok(pid) = i32::try_from(child.id()) else {
        let _ = child.wait();
        return 0.0;
    };
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to overwrite.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: reaps our own child, which `Child` has not waited for (so its pid is still
    // ours), into locals that outlive the call.
    let reaped = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if reaped != pid {
        return 0.0;
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}
