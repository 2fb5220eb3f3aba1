//! `cohort replay` of a tampered run folder: a bad `events.csv` is refused before
//! anything runs, naming the file and line, read in bounded memory, with what it echoes
//! cut short, and counts as bad input (`cohort replay` exits 2); the neighbouring good
//! folder replays (the negative controls).

use std::path::PathBuf;

use cohort_engine::{Model, Overrides};
use cohort_runtime::replay::{ReplayError, replay};
use cohort_runtime::run_in_process;

/// The longest line replay reads (`MAX_EVENT_LINE_BYTES`), without its line end.
const MAX_LINE: usize = 64 * 1024;

/// A finished run of `faults-vehicle-loss` (1<-0, 2<-1, 3<-1, 4<-3, 5<-4, 2<-5).
struct Folder {
    _tmp: tempfile::TempDir,
    run: PathBuf,
    out: PathBuf,
    m: Model,
    /// The run's own `events.csv`.
    events: Vec<u8>,
}

fn folder(duration: f64) -> Folder {
    let overrides = Overrides {
        duration: Some(duration),
        ..Default::default()
    };
    let m = Model::load_with("faults-vehicle-loss", &overrides).unwrap_or_else(|e| panic!("{e}"));
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = tmp.path().join("run");
    run_in_process(&m, &run, &mut |_| {}).expect("the run completes");
    let events = std::fs::read(run.join("events.csv")).expect("events.csv");
    Folder {
        out: tmp.path().join("out"),
        _tmp: tmp,
        run,
        m,
        events,
    }
}

impl Folder {
    /// Replays with `events.csv` replaced by `bytes`.
    fn replay_file(&self, bytes: &[u8]) -> Result<(), ReplayError> {
        std::fs::write(self.run.join("events.csv"), bytes).expect("write events.csv");
        let _ = std::fs::remove_dir_all(&self.out);
        replay(&self.run, &self.out, &mut |_| {}).map(|_| ())
    }

    /// Replays with `lines` after the run's own events.
    fn replay_with(&self, lines: &[u8]) -> Result<(), ReplayError> {
        let mut bytes = self.events.clone();
        bytes.extend_from_slice(lines);
        self.replay_file(&bytes)
    }

    /// The error of a refused folder (`events.csv` replaced by `bytes`): bad input, and
    /// its message.
    fn refused_file(&self, bytes: &[u8]) -> String {
        let e = self.replay_file(bytes).expect_err("refused");
        assert!(e.is_bad_input(), "not counted as bad input: {e}");
        assert!(!self.out.exists(), "a refused folder is not replayed: {e}");
        e.to_string()
    }

    fn refused(&self, lines: &[u8]) -> String {
        let mut bytes = self.events.clone();
        bytes.extend_from_slice(lines);
        self.refused_file(&bytes)
    }

    /// The line number of the first line after the run's own events.
    fn next_line(&self) -> usize {
        self.events.iter().filter(|&&c| c == b'\n').count() + 1
    }

    /// `path:line: ` of an error about line `line` of `events.csv`.
    fn at(&self, line: usize) -> String {
        format!("{}:{line}: ", self.run.join("events.csv").display())
    }
}

fn row(tick: u64, kind: &str, detail: &str) -> Vec<u8> {
    format!("{tick},0.001,{kind},\"{detail}\"\n").into_bytes()
}

#[test]
fn changes_at_ticks_the_run_never_had_are_refused() {
    let f = folder(0.05);
    let ticks = f.m.ticks();
    let line = f.next_line();
    for tick in [ticks + 1, 99_999_999, u64::MAX] {
        for (kind, detail) in [
            ("command", "disable link=3<-1"),
            (
                "vehicle-lost",
                "vehicle=2 on_vehicle_loss=continue on_disable=brake",
            ),
            ("vehicle-silent", "vehicle=2 last_command_tick=1"),
        ] {
            let e = f.refused(&row(tick, kind, detail));
            assert!(e.starts_with(&f.at(line)), "{e}");
            assert!(
                e.contains(&format!("tick {tick} is past the run's last tick, {ticks}")),
                "{e}"
            );
        }
    }
    // Tick 0: a change takes effect at tick 1 at the earliest.
    let e = f.refused(&row(0, "command", "disable link=3<-1"));
    assert!(e.starts_with(&f.at(line)), "{e}");
    assert!(e.contains("tick 1 at the earliest"), "{e}");
    // The run's last tick and its first are the run's (the negative control).
    f.replay_with(&row(ticks, "command", "disable link=3<-1"))
        .unwrap_or_else(|e| panic!("{e}"));
    f.replay_with(&row(1, "command", "disable link=3<-1"))
        .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn vehicles_and_links_the_scenario_lacks_are_refused() {
    let f = folder(0.05);
    let line = f.next_line();
    for (kind, detail, says) in [
        ("command", "disable vehicle=9", "vehicle 9 does not exist"),
        ("command", "disable vehicle=0", "vehicle 0 does not exist"),
        (
            "vehicle-lost",
            "vehicle=9 on_vehicle_loss=continue",
            "vehicle 9 does not exist",
        ),
        (
            "vehicle-silent",
            "vehicle=9 last_command_tick=4",
            "vehicle 9 does not exist",
        ),
        (
            "command",
            "disable link=9<-0",
            "link 9<-0 is in none of the scenario's graphs",
        ),
        (
            "command",
            "enable link=2<-4",
            "link 2<-4 is in none of the scenario's graphs",
        ),
    ] {
        let e = f.refused(&row(5, kind, detail));
        assert!(e.starts_with(&f.at(line)), "{e}");
        assert!(
            e.contains("a logged runtime change does not fit the scenario: at tick 5: "),
            "{e}"
        );
        assert!(e.contains(says), "{e}");
    }
    // The same changes of a vehicle and a link it has replay.
    for (kind, detail) in [
        ("command", "disable vehicle=3"),
        ("command", "disable link=3<-1"),
        ("command", "enable link=2<-5"),
    ] {
        f.replay_with(&row(5, kind, detail))
            .unwrap_or_else(|e| panic!("{detail}: {e}"));
    }
}

#[test]
fn more_events_than_the_run_can_log_are_refused() {
    let f = folder(0.005);
    let (ticks, m) = (f.m.ticks(), f.m.vehicles() as u64);
    // At every tick: every link, vehicle and safety filter, and 8 more.
    let bound = (ticks + 1) * (m * m + 2 * m + 8);
    let own = (f.next_line() - 2) as u64;
    let filler = row(1, "switch", "graph=G spanning_tree=true");
    let at_bound = filler.repeat((bound - own) as usize);
    f.replay_with(&at_bound).unwrap_or_else(|e| panic!("{e}"));
    let mut past = at_bound;
    past.extend_from_slice(&filler);
    let e = f.refused(&past);
    assert!(e.starts_with(&f.at(bound as usize + 2)), "{e}");
    assert!(
        e.contains(&format!(
            "more than {bound} events: a run of {ticks} ticks and {m} vehicles logs at most"
        )),
        "{e}"
    );
}

#[test]
fn a_long_line_is_refused_without_being_read_whole() {
    let f = folder(0.05);
    let line = f.next_line();
    // 20 MB in one field.
    let huge = row(5, "command", &"x".repeat(20 << 20));
    let e = f.refused(&huge);
    assert!(e.starts_with(&f.at(line)), "{e}");
    assert!(
        e.contains(&format!("the line is longer than {MAX_LINE} bytes")),
        "{e}"
    );
    assert!(e.len() < 400, "{} bytes: {e}", e.len());
    // A line of exactly the limit is read (an unknown kind is the run's own and ignored).
    let head = "5,0.005,note,\"";
    let exact = format!("{head}{}\"\r\n", "y".repeat(MAX_LINE - head.len() - 1));
    assert_eq!(exact.len(), MAX_LINE + 2);
    f.replay_with(exact.as_bytes())
        .unwrap_or_else(|e| panic!("{e}"));
    // A bad change with a long detail within the limit: the message cuts it.
    let e = f.refused(&row(
        5,
        "command",
        &format!("toggle {}", "z".repeat(60_000)),
    ));
    assert!(e.starts_with(&f.at(line)), "{e}");
    assert!(e.contains("not enable or disable"), "{e}");
    assert!(e.contains("more bytes)"), "{e}");
    assert!(e.len() < 400, "{} bytes: {e}", e.len());
    // So does a line that is not a row.
    let e = f.refused(format!("{}\n", "w".repeat(60_000)).as_bytes());
    assert!(e.contains("not a row tick,t,kind,\"detail\""), "{e}");
    assert!(e.len() < 400, "{} bytes: {e}", e.len());
}

#[test]
fn binary_data_is_named_as_such_with_its_line() {
    let f = folder(0.05);
    let line = f.next_line();
    let e = f.refused(b"\0\0\0\0\n");
    assert!(e.starts_with(&f.at(line)), "{e}");
    assert!(
        e.contains("binary data, not text: the control character U+0000 at column 1"),
        "{e}"
    );
    let e = f.refused(b"5,0.005,note,\"a\xff\xfe\"\n");
    assert!(e.starts_with(&f.at(line)), "{e}");
    assert!(
        e.contains("not UTF-8 text (binary data?): byte 0xff at column 16"),
        "{e}"
    );
    // A whole file of binary data: its first line.
    let noise: Vec<u8> = (0..4096u32).map(|i| (i * 7919 % 251) as u8).collect();
    let e = f.refused_file(&noise);
    assert!(e.starts_with(&f.at(1)), "{e}");
    assert!(e.contains("binary data") || e.contains("not UTF-8"), "{e}");
    // A wrong header is quoted, cut.
    let e = f.refused_file(format!("{}\n", "h".repeat(10_000)).as_bytes());
    assert!(e.starts_with(&f.at(1)), "{e}");
    assert!(e.contains("not tick,t,kind,detail"), "{e}");
    assert!(e.len() < 400, "{e}");
    let e = f.refused_file(b"");
    assert!(e.contains("empty: no header"), "{e}");
    // Tabs are text; the run's own file replays (the negative control).
    f.replay_with(b"5,0.005,note,\"a\tb\"\n")
        .unwrap_or_else(|e| panic!("{e}"));
    f.replay_file(&f.events).unwrap_or_else(|e| panic!("{e}"));
}
