//! `cohort view RUN_DIR`: a finished run folder played back over the Foxglove WebSocket
//! protocol with a time slider (the server's `Time` and `PlaybackControl`), checked with
//! the plain protocol client of `cohort_tests::foxglove_client`. The run is
//! faults-link-outage cut to 12 s (its only leader link 1<-0 is down from 8 s to 11 s),
//! recorded every 10 ticks (10 ms) and played at `--rate 50` (a scene every 20 ms of
//! simulated time): played from the start at speed 10, every scene and every `/tf`
//! shows `trajectory.csv`'s positions bit for bit, and every 20 ms of the run has its
//! scene; a seek while paused sends the scene of that time next, which draws 1<-0 down
//! inside the outage and not before it. A folder that is not a run is refused, naming
//! the file. And a live view of the same run (`--run-dir` for its scenario) sends, for
//! the run's last tick, the very `/scene`, `/tf`, `/status` and `/vehicle/1/error`
//! messages the MCAP export of that run writes. With `[safety]` on (crossing) each
//! vehicle has its disc of the safety distance, and with it off (crossing-unsafe) none.

use std::collections::{BTreeSet, HashMap};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::LazyLock;
use std::time::Duration;

use cohort_tests::foxglove_client::*;
use cohort_tests::*;
use serde_json::Value;

/// The played run folder, made once for the tests of this file.
static RUN: LazyLock<PathBuf> = LazyLock::new(|| {
    let out = scratch("playback-run");
    run_ok(
        "faults-link-outage",
        "in-process",
        &out,
        &["--duration", "12", "--record-every", "10"],
        Duration::from_secs(300),
    );
    out
});

/// `cohort view TARGET --rate 50 <extra>` on a free port.
fn spawn_view(target: &Path, extra: &[&str]) -> Child {
    Command::new(bin("cohort"))
        .arg("view")
        .arg(target)
        .args(["--listen", "127.0.0.1:0", "--rate", "50"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort view")
}

/// The port `viewer` serves on, from its first line (once it serves).
fn port_of(viewer: &mut Child) -> u16 {
    let mut said = BufReader::new(viewer.stdout.take().expect("piped"));
    let mut first = String::new();
    said.read_line(&mut first).expect("the viewer's first line");
    // The rest is read too, so that its later lines never meet a closed pipe.
    std::thread::spawn(move || std::io::copy(&mut said, &mut std::io::sink()));
    first
        .split_once("ws://127.0.0.1:")
        .map(|(_, r)| r)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {first:?}"))
}

/// [`spawn_view`] of a run folder, and its port.
fn serve(dir: &Path, extra: &[&str]) -> (Child, u16) {
    let mut viewer = spawn_view(dir, extra);
    let port = port_of(&mut viewer);
    (viewer, port)
}

/// The `(x, y)` of each vehicle's arrow in a scene, by vehicle.
fn scene_positions(scene: &Value) -> Vec<(f64, f64)> {
    let vehicles = scene["entities"]
        .as_array()
        .and_then(|e| e.iter().find(|e| e["id"] == "vehicles"))
        .expect("the vehicles entity");
    vehicles["arrows"]
        .as_array()
        .expect("arrows")
        .iter()
        .map(|a| {
            let p = &a["pose"]["position"];
            (p["x"].as_f64().expect("x"), p["y"].as_f64().expect("y"))
        })
        .collect()
}

/// The points of the scene's links drawn down.
fn down_points(scene: &Value) -> usize {
    scene["entities"]
        .as_array()
        .and_then(|e| e.iter().find(|e| e["id"] == "links_down"))
        .expect("the links_down entity")["lines"][0]["points"]
        .as_array()
        .expect("points")
        .len()
}

/// dt = 1 ms: the log time (ns) names the tick.
fn tick_of(time: u64) -> u64 {
    (time as f64 / 1e6).round() as u64
}

fn bits(p: (f64, f64)) -> (u64, u64) {
    (p.0.to_bits(), p.1.to_bits())
}

#[test]
fn a_run_folder_plays_back_with_its_positions_bit_for_bit() {
    let rows = positions(&RUN);
    let (viewer, port) = serve(&RUN, &["--exit-at-end"]);
    let (mut ws, channels) = connect(port);
    for topic in [
        "/scene",
        "/tf",
        "/leader",
        "/topology",
        "/errors",
        "/status",
        "/vehicle/5/state",
        "/vehicle/5/input",
    ] {
        assert!(channels.contains_key(topic), "no {topic}: {channels:?}");
    }
    subscribe(&mut ws, &channels, &["/scene", "/tf", "/status"]);
    // From the start, ten times faster than the run.
    playback_request(&mut ws, true, 10.0, Some(0), "from-start");
    let mut scene_ticks = BTreeSet::new();
    let mut tfs = 0;
    let mut restarted = false;
    loop {
        match read_frame(&mut ws) {
            ServerFrame::Playback {
                request_id: Some(r),
                ..
            } if r == "from-start" => restarted = true,
            ServerFrame::Data(1, time, scene) => {
                let tick = tick_of(time);
                for (j, shown) in scene_positions(&scene).into_iter().enumerate() {
                    let row = rows[&(tick, j as u64 + 1)];
                    assert_eq!(bits(shown), bits(row), "vehicle {} at tick {tick}", j + 1);
                }
                if restarted {
                    scene_ticks.insert(tick);
                }
            }
            ServerFrame::Data(2, time, tf) => {
                let tick = tick_of(time);
                let list = tf["transforms"].as_array().expect("transforms");
                assert_eq!(list.len(), 6, "the leader and 5 vehicles");
                for t in list {
                    let name = t["child_frame_id"].as_str().expect("a frame");
                    let j: u64 = match name.strip_prefix("vehicle_") {
                        Some(j) => j.parse().expect("a vehicle"),
                        None => {
                            assert_eq!(name, "leader");
                            0
                        }
                    };
                    let p = &t["translation"];
                    let shown = (p["x"].as_f64().expect("x"), p["y"].as_f64().expect("y"));
                    assert_eq!(bits(shown), bits(rows[&(tick, j)]), "{name} at tick {tick}");
                }
                tfs += 1;
            }
            ServerFrame::Data(3, _, status) if status["ended"] == true && restarted => break,
            _ => {}
        }
    }
    // Every 20 ms of the run (every other recorded row) has its scene.
    let expected: BTreeSet<u64> = (0..=12000).step_by(20).collect();
    assert_eq!(scene_ticks, expected);
    assert!(tfs >= expected.len(), "only {tfs} /tf messages");
    let viewer = wait_output(viewer, Duration::from_secs(60));
    assert!(viewer.status.success(), "cohort view: {}", text(&viewer));
}

#[test]
fn a_seek_sends_the_scene_of_that_time_next() {
    let rows = positions(&RUN);
    let (mut viewer, port) = serve(&RUN, &[]);
    let (mut ws, channels) = connect(port);
    subscribe(&mut ws, &channels, &["/scene", "/topology"]);
    playback_request(&mut ws, false, 1.0, None, "pause");
    let paused_at = await_playback_state(&mut ws, "pause");
    let mut down = HashMap::new();
    // 5 s: before the outage; 9 s: inside it (1<-0 down from 8 s to 11 s).
    for seconds in [5u64, 9] {
        let target = seconds * 1_000_000_000;
        assert!(target > paused_at, "paused at {paused_at} ns");
        let id = format!("seek-{seconds}");
        playback_request(&mut ws, false, 1.0, Some(target), &id);
        let scene = loop {
            match read_frame(&mut ws) {
                ServerFrame::Data(1, time, scene) if time > paused_at => {
                    assert_eq!(
                        time, target,
                        "the first scene after the seek to {seconds} s"
                    );
                    break scene;
                }
                _ => {}
            }
        };
        for (j, shown) in scene_positions(&scene).into_iter().enumerate() {
            let row = rows[&(seconds * 1000, j as u64 + 1)];
            assert_eq!(bits(shown), bits(row), "vehicle {} at {seconds} s", j + 1);
        }
        down.insert(seconds, down_points(&scene));
    }
    // One segment (two points) down inside the outage, none before it.
    assert_eq!(down[&5], 0);
    assert_eq!(down[&9], 2);
    signal(viewer.id(), libc::SIGTERM);
    let _ = viewer.wait();
}

#[test]
fn a_folder_that_is_not_a_run_is_refused_naming_the_file() {
    let empty = scratch("playback-not-a-run");
    std::fs::create_dir_all(&empty).expect("a folder");
    let out = cohort(&[
        "view",
        empty.to_str().expect("UTF-8"),
        "--listen",
        "127.0.0.1:0",
    ]);
    let said = text(&out);
    assert!(!out.status.success(), "{said}");
    assert!(
        said.contains("is not a run folder") && said.contains("trajectory.csv"),
        "{said}"
    );
    // A path that is no folder at all.
    let missing = empty.join("nothing-here");
    let out = cohort(&["view", missing.to_str().expect("UTF-8")]);
    assert!(!out.status.success());
    assert!(text(&out).contains("no such run folder"), "{}", text(&out));
    // Control: the run folder itself is accepted (serves, and is stopped).
    let (mut viewer, port) = serve(&RUN, &[]);
    assert!(port > 0);
    signal(viewer.id(), libc::SIGTERM);
    let _ = viewer.wait();
}

#[test]
fn the_live_view_sends_the_mcap_exports_messages_for_the_last_tick() {
    let id = unique("view-mcap");
    let run_dir = RUN.to_str().expect("UTF-8").to_string();
    let mut viewer = spawn_view(
        Path::new(&id),
        &["--exit-at-end", "--wait", "120", "--run-dir", &run_dir],
    );
    let out = scratch("view-mcap-run");
    let run = run_cmd(
        "faults-link-outage",
        "processes",
        &out,
        &[
            "--run-id",
            &id,
            "--duration",
            "12",
            "--record-every",
            "10",
            "--mcap",
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn_guarded()
    .expect("spawning cohort run");
    let port = port_of(&mut viewer);
    let (mut ws, channels) = connect(port);
    let topics = ["/scene", "/tf", "/status", "/vehicle/1/error"];
    subscribe(&mut ws, &channels, &topics);
    let got = read_to_end(&mut ws, 3);
    let run = wait_output(run, Duration::from_secs(600));
    assert!(run.status.success(), "the viewed run: {}", text(&run));
    let viewer = wait_output(viewer, Duration::from_secs(60));
    assert!(viewer.status.success(), "cohort view: {}", text(&viewer));
    // The live scenes draw 1<-0 down inside the outage (8 s to 11 s), and only there.
    for (_, time, scene) in got.iter().filter(|m| m.0 == 1) {
        let tick = tick_of(*time);
        if (8100..=10900).contains(&tick) {
            assert_eq!(down_points(scene), 2, "tick {tick}");
        } else if !(7900..=11100).contains(&tick) {
            assert_eq!(down_points(scene), 0, "tick {tick}");
        }
    }
    let exported = mcap_messages(&out.join("run.mcap"));
    for (k, topic) in topics.iter().enumerate() {
        let live = got
            .iter()
            .rfind(|m| m.0 == k as u32 + 1)
            .unwrap_or_else(|| panic!("no live {topic}"));
        let (time, message) = exported[*topic].last().expect("exported messages");
        assert_eq!(tick_of(live.1), 12000, "{topic}: the run's last tick");
        assert_eq!(live.1, *time, "{topic}: the log time");
        assert_eq!(&live.2, message, "{topic} at the last tick");
    }
    assert_no_shm(&id);
}

/// The first scene of run folder `dir` once the playback is paused and sought to 0.
fn first_scene(dir: &Path) -> Value {
    let (mut viewer, port) = serve(dir, &[]);
    let (mut ws, channels) = connect(port);
    subscribe(&mut ws, &channels, &["/scene"]);
    playback_request(&mut ws, false, 1.0, Some(0), "start");
    await_playback_state(&mut ws, "start");
    // Data sent before the seek came first: the scene at 0 is the last at 0 to come,
    // and comes before any later one now that playback is paused.
    let scene = loop {
        if let ServerFrame::Data(1, 0, scene) = read_frame(&mut ws) {
            break scene;
        }
    };
    signal(viewer.id(), libc::SIGTERM);
    let _ = viewer.wait();
    scene
}

#[test]
fn with_safety_on_each_vehicle_has_its_disc_and_without_none() {
    let discs = |scenario: &str| {
        let out = scratch(scenario);
        run_ok(
            scenario,
            "in-process",
            &out,
            &["--duration", "0.2"],
            Duration::from_secs(300),
        );
        let scene = first_scene(&out);
        let safety = scene["entities"]
            .as_array()
            .and_then(|e| e.iter().find(|e| e["id"] == "safety"))
            .expect("the safety entity")["cylinders"]
            .as_array()
            .expect("cylinders")
            .clone();
        (safety, scene_positions(&scene))
    };
    // crossing: [safety] on, distance 0.2 m; crossing-unsafe: the same with it off.
    let (on, at) = discs("crossing");
    assert_eq!(on.len(), 5);
    for (disc, (x, y)) in on.iter().zip(at) {
        assert_eq!(disc["size"]["x"].as_f64(), Some(0.4));
        let p = &disc["pose"]["position"];
        assert_eq!((p["x"].as_f64(), p["y"].as_f64()), (Some(x), Some(y)));
    }
    let (off, _) = discs("crossing-unsafe");
    assert!(off.is_empty(), "{off:?}");
}
