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

use std::io::BufReader;
use std::process::{Child, ChildStdout, Stdio};
use std::time::Duration;

use cohort_tests::foxglove_client::*;
use cohort_tests::*;
use serde_json::{Value, json};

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
        .spawn_guarded()
        .expect("spawning cohort run");
    let (port, _said) = port_of(&mut viewer);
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
        .spawn_guarded()
        .expect("spawning cohort run");
    let (port, said) = port_of(&mut viewer);
    let (mut ws, advertised) = connect_advertised(port);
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
