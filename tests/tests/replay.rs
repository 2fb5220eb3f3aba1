//! `cohort replay`: a live lockstep run of the processes engine, changed while it ran (two
//! `cohort link` commands and a `kill -9` of an agent the scenario survives), replayed in
//! process from its folder, byte for byte. The files that legitimately differ: in
//! `summary.json` the `engine` (`replay`), `wall_time_s` and `ticks_per_second`; the
//! processes' `logs/` (a replay has no processes). Everything else is compared whole.

use std::path::Path;
use std::time::Duration;

use cohort_tests::{assert_no_shm, cohort, lines, scratch, text, unique, wait_output};

const TIMEOUT: Duration = Duration::from_secs(120);

/// Waits until the live run has recorded `ticks` ticks of its 5 followers.
fn wait_ticks(out: &Path, ticks: usize) {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while lines(&out.join("trajectory.csv")) < 1 + 6 * ticks {
        assert!(
            std::time::Instant::now() < deadline,
            "the run did not reach tick {ticks}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `cohort link` that must succeed; the tick it takes effect at.
fn link(id: &str, action: &str, receiver: &str, sender: &str) -> u64 {
    let o = cohort(&["link", id, action, receiver, sender]);
    assert!(o.status.success(), "cohort link {action}: {}", text(&o));
    String::from_utf8_lossy(&o.stdout)
        .split("from tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|k| k.parse().ok())
        .unwrap_or_else(|| panic!("the answer names the tick: {}", text(&o)))
}

/// summary.json without what legitimately differs.
fn comparable_summary(dir: &Path) -> serde_json::Value {
    let mut s = cohort_tests::summary(dir);
    let map = s.as_object_mut().expect("an object");
    for k in ["engine", "wall_time_s", "ticks_per_second"] {
        map.remove(k);
    }
    s
}

fn same(a: &Path, b: &Path, file: &str) -> bool {
    cohort_tests::read(&a.join(file)) == cohort_tests::read(&b.join(file))
}

#[test]
fn a_live_run_with_commands_and_a_death_replays_byte_for_byte() {
    let base = scratch("replay");
    let live = base.join("live");
    let id = unique("replay");
    // faults-vehicle-loss: on_vehicle_loss = "continue"; nobody hears 2; 3 hears 1.
    let child = cohort_tests::start_run(
        "faults-vehicle-loss",
        &live,
        &id,
        &["--duration", "10"],
        5,
        1000,
    );
    let down = link(&id, "disable", "3", "1");
    wait_ticks(&live, 3000);
    let up = link(&id, "enable", "3", "1");
    wait_ticks(&live, 5000);
    let agent = cohort_tests::find_child(child.id(), &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 is a child of the launcher");
    cohort_tests::signal(agent, libc::SIGKILL);
    let o = wait_output(child, TIMEOUT);
    assert!(o.status.success(), "the live run: {}", text(&o));
    assert_no_shm(&id);

    // What events.csv logged: both commands at the tick they took effect, the last
    // command of the dead agent's vehicle, and when the topology dropped it.
    let events = String::from_utf8_lossy(&cohort_tests::read(&live.join("events.csv"))).to_string();
    let logged = |tick: u64, kind: &str, detail: &str| {
        events.lines().any(|l| {
            l.starts_with(&format!("{tick},")) && l.contains(&format!(",{kind},\"{detail}"))
        })
    };
    assert!(logged(down, "command", "disable link=3<-1"), "{events}");
    assert!(logged(up, "command", "enable link=3<-1"), "{events}");
    assert!(
        events.contains(",vehicle-silent,\"vehicle=2 last_command_tick="),
        "{events}"
    );
    assert!(events.contains(",vehicle-lost,\"vehicle=2 "), "{events}");

    let again = base.join("again");
    let started = std::time::Instant::now();
    let o = cohort_tests::replay(&live, &again);
    assert!(o.status.success(), "cohort replay: {}", text(&o));
    eprintln!("replayed in {:.2} s", started.elapsed().as_secs_f64());
    // Nobody heard vehicle 2: nothing unlogged can matter.
    assert!(!text(&o).contains("warning: vehicle"), "{}", text(&o));
    for file in ["trajectory.csv", "events.csv", "scenario.toml"] {
        assert!(
            same(&live, &again, file),
            "{file} differs from the live run's"
        );
    }
    assert_eq!(comparable_summary(&live), comparable_summary(&again));
    assert_eq!(cohort_tests::summary(&again)["engine"], "replay");
    assert_eq!(
        cohort_tests::summary(&again)["process_failure"]["role"],
        "agent-2"
    );

    // Negative control: without the second command (the link stays down) the replay
    // differs from the live run.
    let edited = base.join("edited");
    std::fs::create_dir_all(&edited).expect("mkdir");
    for file in ["scenario.toml", "summary.json"] {
        std::fs::copy(live.join(file), edited.join(file)).expect("copy");
    }
    let without: String = events
        .lines()
        .filter(|l| !l.contains(",command,\"enable link=3<-1"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(edited.join("events.csv"), without).expect("write");
    let wrong = base.join("wrong");
    let o = cohort_tests::replay(&edited, &wrong);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        !same(&live, &wrong, "trajectory.csv"),
        "a lost command must show"
    );

    // A folder without what replay needs is refused, naming the file.
    std::fs::remove_file(edited.join("events.csv")).expect("rm");
    let o = cohort(&["replay", &edited.to_string_lossy(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("no events.csv"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&base);
}
