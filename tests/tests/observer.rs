//! Observers: processes that watch a live run through the `observe/*` services (the
//! Python package's `cohort.Observer` over iceoryx2's bindings, as any foreign monitor
//! would) without taking a role's place. A lockstep run watched by observers that read,
//! that stop reading and that die is byte for byte the in-process run, and the frames they
//! read are the rows of its `trajectory.csv`, bit for bit; a realtime run has room for
//! `OBSERVERS` of them and refuses the next with a clear error; and the control: a
//! process that subscribes to a role's service instead takes that role's slot, which the
//! run refuses. `cohort watch`, cohort's own observer, follows a run to its end and
//! says plainly when there is none.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use cohort_ipc_schema::graph::OBSERVERS;
use cohort_tests::*;

/// An observer that prints what it reads: `F <tick> <m>` then per vehicle `V <j> <x> <y>
/// <theta> <position error> <heading error> <x_ref> <y_ref>` (hex floats), `E <tick> <kind> <detail>` per
/// event, `OPEN` once subscribed, `END` at the run's last tick. `hold` seconds: sleep
/// that long after opening before reading (an observer that stops reading; SIGTERM ends
/// it cleanly); `die`: kill itself (no clean-up) after its first frames.
const OBSERVER: &str = r#"
import os, signal, sys, time
from cohort.observer import Observer, NoRun
run_id, hold, die = sys.argv[1], float(sys.argv[2]), sys.argv[3] == "die"
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
o = Observer(run_id, frame_buffer=64)
try:
    o.open(timeout=60)
except (NoRun, RuntimeError) as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
print("OPEN", flush=True)
try:
    time.sleep(hold)
except SystemExit:
    o.close()
    raise
deadline = time.monotonic() + 600
seen = 0
while time.monotonic() < deadline:
    for f in o.frames():
        seen += 1
        print(f"F {f.header.tick} {f.vehicles} {f.connected} {f.alive}")
        for j in range(f.vehicles):
            x = f.states[j]
            e = f.errors[j]
            r = f.references[j]
            print("V", j + 1, x[0].hex(), x[1].hex(), x[2].hex(), e[0].hex(), e[1].hex(),
                  r[0].hex(), r[1].hex())
    for tick, kind, detail in o.events():
        print("E", tick, kind, detail)
    sys.stdout.flush()
    if die and seen > 100:
        os.kill(os.getpid(), signal.SIGKILL)
    if o.ended():
        print("END", flush=True)
        break
    time.sleep(0.002)
o.close()
"#;

fn observer(python: &Path, run_id: &str, hold: f64, die: bool) -> Child {
    Command::new(python)
        .current_dir("/")
        .args(["-c", OBSERVER, run_id, &hold.to_string()])
        .arg(if die { "die" } else { "live" })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning a Python observer")
}

/// The lines a child prints, as they come.
fn lines_of(child: &mut Child) -> Receiver<String> {
    let out = child.stdout.take().expect("piped stdout");
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    rx
}

/// Waits for `child` to print `OPEN`; the lines it printed before come back too.
fn await_open(child: &mut Child, lines: &Receiver<String>, who: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        match lines.recv_timeout(Duration::from_millis(100)) {
            Ok(line) if line == "OPEN" => return,
            Ok(_) => {}
            Err(_) if Instant::now() > deadline || child.try_wait().ok().flatten().is_some() => {
                let _ = child.kill();
                panic!("{who} never opened the observer services");
            }
            Err(_) => {}
        }
    }
}

/// Every `(tick, vehicle)` row of `trajectory.csv`: x, y, theta, position and heading
/// error, the reference's x and y.
fn rows(out: &Path) -> HashMap<(u64, usize), [f64; 7]> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let cols = [
        col("x"),
        col("y"),
        col("theta"),
        col("position_error"),
        col("heading_error"),
        col("x_ref"),
        col("y_ref"),
    ];
    let (tick, vehicle) = (col("tick"), col("vehicle"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let key = (
                f[tick].parse().expect("tick"),
                f[vehicle].parse().expect("vehicle"),
            );
            (key, cols.map(|c| f[c].parse().expect("a number")))
        })
        .collect()
}

/// A Python hex float (`float.hex`).
fn from_hex(s: &str) -> f64 {
    let (neg, s) = s.strip_prefix('-').map_or((false, s), |r| (true, r));
    if s == "0x0.0p+0" {
        return if neg { -0.0 } else { 0.0 };
    }
    let (mantissa, exp) = s.split_once('p').expect("a hex float");
    let (int, frac) = mantissa
        .strip_prefix("0x")
        .expect("0x")
        .split_once('.')
        .unwrap_or((mantissa.trim_start_matches("0x"), ""));
    let bits = u64::from_str_radix(&format!("{int}{frac}"), 16).expect("hex digits");
    let exp = exp.parse::<i32>().expect("an exponent") - 4 * frac.len() as i32;
    // In two halves: 2^exp alone may be out of range where the value is not.
    let v = bits as f64 * 2f64.powi(exp / 2) * 2f64.powi(exp - exp / 2);
    if neg { -v } else { v }
}

/// What an observer's output says: its frames' rows, its events, whether it saw the end.
struct Seen {
    rows: Vec<((u64, usize), [f64; 7])>,
    ticks: Vec<u64>,
    events: Vec<(u64, String)>,
    ended: bool,
}

fn seen(lines: &Receiver<String>) -> Seen {
    let mut s = Seen {
        rows: Vec::new(),
        ticks: Vec::new(),
        events: Vec::new(),
        ended: false,
    };
    let mut tick = 0;
    for line in lines.try_iter() {
        let f: Vec<&str> = line.split(' ').collect();
        match f[0] {
            "F" => {
                tick = f[1].parse().expect("tick");
                s.ticks.push(tick);
            }
            "V" => {
                let j = f[1].parse().expect("vehicle");
                let v = [f[2], f[3], f[4], f[5], f[6], f[7], f[8]].map(from_hex);
                s.rows.push(((tick, j), v));
            }
            "E" => s
                .events
                .push((f[1].parse().expect("tick"), f[2..].join(" "))),
            "END" => s.ended = true,
            _ => {}
        }
    }
    s
}

#[test]
fn hex_floats_read_back() {
    for v in [
        0.0,
        -0.0,
        1.5,
        -3.25e-9,
        123456.789,
        f64::MIN_POSITIVE * 3.0,
    ] {
        // Python's float.hex form for normal numbers.
        let text = if v == 0.0 {
            format!("{}0x0.0p+0", if v.is_sign_negative() { "-" } else { "" })
        } else {
            let bits = v.to_bits();
            let exp = ((bits >> 52) & 0x7ff) as i32 - 1023;
            let frac = bits & ((1 << 52) - 1);
            format!("{}0x1.{frac:013x}p{exp:+}", if v < 0.0 { "-" } else { "" })
        };
        assert_eq!(from_hex(&text).to_bits(), v.to_bits(), "{text}");
    }
}

#[test]
fn observers_that_read_stop_reading_or_die_leave_a_lockstep_run_byte_for_byte() {
    let python = python().expect("the Python venv");
    let scenario = "faults-link-outage";
    let reference = cohort_tests::python_agent::in_process_reference(scenario);
    let id = unique("obs");
    // Observers may wait for a run that has not started.
    let mut reader = observer(&python, &id, 0.0, false);
    let mut stalled = observer(&python, &id, 3600.0, false);
    let mut dying = observer(&python, &id, 0.0, true);
    let reader_lines = lines_of(&mut reader);
    let stalled_lines = lines_of(&mut stalled);
    let _dying_lines = lines_of(&mut dying);
    let out = scratch("obs-run");
    let run = run_cmd(scenario, "processes", &out, &["--run-id", &id]);
    let run = output_timeout(run, Duration::from_secs(600));
    assert!(
        run.status.success(),
        "the watched run failed: {}",
        text(&run)
    );
    let reader = wait_output(reader, Duration::from_secs(60));
    signal(stalled.id(), libc::SIGTERM);
    let stalled = wait_output(stalled, Duration::from_secs(60));
    assert!(stalled.status.success(), "{}", text(&stalled));
    let dying = wait_output(dying, Duration::from_secs(60));
    assert_eq!(
        dying.status.code(),
        None,
        "the dying observer died by its signal"
    );
    // The run is the in-process run, byte for byte.
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&out.join(file)) == read(&reference.join(file)),
            "{file} of the watched run differs from the in-process run's"
        );
    }
    // Each frame the reader got is its tick's rows, bit for bit; it saw the last tick.
    let s = seen(&reader_lines);
    assert!(
        s.ended,
        "the reader never saw the last tick: {}",
        text(&reader)
    );
    assert!(
        s.ticks.windows(2).all(|w| w[0] < w[1]),
        "frames out of order"
    );
    assert!(
        s.rows.len() >= 5 * 100,
        "only {} rows observed",
        s.rows.len()
    );
    let csv = rows(&out);
    for (key, observed) in &s.rows {
        let row = csv.get(key).unwrap_or_else(|| panic!("no row {key:?}"));
        assert_eq!(
            observed.map(f64::to_bits),
            row.map(f64::to_bits),
            "frame of tick {} vehicle {} differs from trajectory.csv",
            key.0,
            key.1
        );
    }
    // Its events are the events.csv rows from when it came, in order.
    let written: Vec<(u64, String)> = std::fs::read_to_string(out.join("events.csv"))
        .expect("events.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.splitn(4, ',').collect();
            (f[0].parse().expect("tick"), f[2].to_string())
        })
        .collect();
    let kinds: Vec<(u64, String)> = s
        .events
        .iter()
        .map(|(t, e)| (*t, e.split(' ').next().unwrap_or("").to_string()))
        .collect();
    assert!(!kinds.is_empty(), "no event observed");
    assert!(
        written.ends_with(&kinds),
        "observed events {kinds:?} are not the last of {written:?}"
    );
    assert!(kinds.iter().any(|(t, k)| *t == 8000 && k == "link-down"));
    assert!(stalled_lines.try_iter().any(|l| l == "OPEN"));
    assert_no_shm(&id);
}

#[test]
fn a_realtime_run_has_room_for_its_observers_and_refuses_one_more() {
    let python = python().expect("the Python venv");
    let id = unique("obsrt");
    let out = scratch("obs-rt");
    let mut cmd = run_cmd(
        "faults-link-outage",
        "processes",
        &out,
        &["--run-id", &id, "--mode", "realtime", "--duration", "6"],
    );
    let run = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort run");
    let mut watching: Vec<(Child, Receiver<String>)> = (0..OBSERVERS)
        .map(|_| {
            let mut c = observer(&python, &id, 0.0, false);
            let l = lines_of(&mut c);
            (c, l)
        })
        .collect();
    for (i, (c, l)) in watching.iter_mut().enumerate() {
        await_open(c, l, &format!("observer {i}"));
    }
    let one_more = observer(&python, &id, 0.0, false);
    let one_more = wait_output(one_more, Duration::from_secs(60));
    assert_eq!(one_more.status.code(), Some(2), "{}", text(&one_more));
    assert!(
        text(&one_more).contains("no observer slot left"),
        "{}",
        text(&one_more)
    );
    let run = wait_output(run, Duration::from_secs(120));
    assert!(
        run.status.success(),
        "the watched run failed: {}",
        text(&run)
    );
    assert_eq!(summary(&out)["outcome"], "completed");
    for (c, l) in watching {
        let o = wait_output(c, Duration::from_secs(60));
        assert!(o.status.success(), "an observer failed: {}", text(&o));
        let s = seen(&l);
        assert!(
            s.ended && !s.rows.is_empty(),
            "an observer saw no frame or no end"
        );
    }
    assert_no_shm(&id);
}

/// The control: a monitor that subscribes to a role's own service (here vehicle 1's
/// sensor, as the recorder does) takes one of its exact slots, and the run is refused.
#[test]
fn a_subscriber_on_a_roles_service_takes_its_slot_and_the_run_fails() {
    let python = python().expect("the Python venv");
    let id = unique("obsrogue");
    let rogue = format!(
        r#"
import sys, time
import iceoryx2 as iox2
from cohort import wire
from cohort.agent import run_config
node = iox2.NodeBuilder.new().name(iox2.NodeName.new("observer")).config(run_config("{id}")).create(iox2.ServiceType.Ipc)
s = next(s for s in wire.SCHEMA["publish_subscribe"] if s["name"] == "vehicle/<j>/sensor")
m = 5
v = iox2.AttributeVerifier.new().require(iox2.AttributeKey.new(wire.SCHEMA["iceoryx2"]["attribute_key"]), iox2.AttributeValue.new(str(wire.SCHEMA_VERSION)))
svc = (node.service_builder(iox2.ServiceName.new("cohort/{id}/vehicle/1/sensor")).publish_subscribe(wire.SensorSample)
    .max_publishers(1).max_subscribers(s["max_subscribers"]["per_vehicle"] * m + s["max_subscribers"]["plus"])
    .max_nodes(s["max_nodes"]["per_vehicle"] * m + s["max_nodes"]["plus"])
    .subscriber_max_buffer_size(s["subscriber_max_buffer_size"]).subscriber_max_borrowed_samples(1)
    .history_size(0).enable_safe_overflow(False).open_or_create_with_attributes(v))
sub = svc.subscriber_builder().buffer_size(4).create()
print("OPEN", flush=True)
time.sleep(120)
"#
    );
    let mut rogue = Command::new(&python)
        .current_dir("/")
        .args(["-c", &rogue])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning the rogue subscriber");
    let lines = lines_of(&mut rogue);
    await_open(&mut rogue, &lines, "the rogue subscriber");
    let out = scratch("obs-rogue");
    let run = output_timeout(
        run_cmd(
            "faults-link-outage",
            "processes",
            &out,
            &["--run-id", &id, "--start-timeout", "60"],
        ),
        Duration::from_secs(300),
    );
    let _ = rogue.kill();
    let _ = rogue.wait();
    assert!(
        !run.status.success(),
        "a run whose slot a stranger took succeeded"
    );
    assert!(
        text(&run).contains("ExceedsMaxSupportedSubscribers"),
        "{}",
        text(&run)
    );
}

#[test]
fn cohort_watch_follows_a_run_to_its_last_tick_and_names_a_missing_one() {
    let id = unique("watch");
    // It may come first: it waits for the run.
    let watch = Command::new(bin("cohort"))
        .args(["watch", &id, "--period", "0.2", "--wait", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort watch");
    let out = scratch("watch-run");
    let run = output_timeout(
        run_cmd(
            "faults-link-outage",
            "processes",
            &out,
            &["--run-id", &id, "--duration", "12"],
        ),
        Duration::from_secs(300),
    );
    assert!(run.status.success(), "the watched run: {}", text(&run));
    let watch = wait_output(watch, Duration::from_secs(60));
    let said = String::from_utf8_lossy(&watch.stdout).into_owned();
    assert!(watch.status.success(), "cohort watch: {}", text(&watch));
    let mut lines = said.lines();
    let header = lines.next().expect("a header");
    for column in [
        "tick",
        "t [s]",
        "max e_pos [m]",
        "alive",
        "connected",
        "graph",
    ] {
        assert!(header.contains(column), "{header}");
    }
    assert!(
        said.contains("8000 event link-down: link=1<-0"),
        "no link-down event: {said}"
    );
    let last = said.lines().last().expect("a line");
    assert!(
        last.trim_start().starts_with("12000 ") && last.contains("5/5"),
        "its last line is not the run's last tick: {last}"
    );
    assert_no_shm(&id);

    let nobody = unique("nowatch");
    let none = output_timeout(
        {
            let mut c = Command::new(bin("cohort"));
            c.args(["watch", &nobody, "--wait", "0.5"]);
            c
        },
        Duration::from_secs(60),
    );
    assert!(!none.status.success());
    assert!(text(&none).contains("no live run"), "{}", text(&none));
    assert_no_shm(&nobody);
}
