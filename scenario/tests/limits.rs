//! Bounded input and enormous runs: oversized or deeply nested text, and keys of too
//! many segments, are refused before the TOML parser sees it, messages cut what they
//! echo of the file, and `validate` warns about runs too long or too large to record.

use std::time::{Duration, Instant};

use cohort_scenario::{
    ErrorKind, LONG_RUN_TICKS, MAX_KEY_SEGMENTS, MAX_NESTING_DEPTH, MAX_SCENARIO_BYTES,
    SHOWN_CHARS, ScenarioError, builtin, builtins, check_limits, load, novel_fleet_toml, parse,
    validate,
};

/// Generous: the scanner takes microseconds; the parser it guards took seconds and GBs.
const QUICK: Duration = Duration::from_secs(1);

fn refused(text: &str) -> (ScenarioError, Duration) {
    let start = Instant::now();
    let result = parse(text, "deep.toml");
    let took = start.elapsed();
    match result {
        Err(e) => (e, took),
        Ok(_) => panic!("expected the text to be refused"),
    }
}

/// A temporary file, removed when dropped.
struct TempFile(std::path::PathBuf);

impl TempFile {
    fn new(name: &str, contents: &[u8]) -> TempFile {
        let path = std::env::temp_dir().join(format!(
            "cohort-scenario-{}-{name}.toml",
            std::process::id()
        ));
        std::fs::write(&path, contents).expect("write the temporary file");
        TempFile(path)
    }

    fn spec(&self) -> String {
        self.0.display().to_string()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[test]
fn deeply_nested_arrays_are_refused_at_once() {
    // 20 KB: the probe's file, 1.2 GB in the TOML parser.
    let levels = 10_000;
    let text = format!(
        "name = \"a\"\nx = {}{}\n",
        "[".repeat(levels),
        "]".repeat(levels)
    );
    let (e, took) = refused(&text);
    assert!(took < QUICK, "took {took:?}");
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.origin(), Some("deep.toml"), "{e}");
    assert_eq!(e.key(), Some("x"), "{e}");
    // The first bracket past the limit: `x = ` is 4 columns.
    let column = 4 + MAX_NESTING_DEPTH + 1;
    assert_eq!(e.location(), Some((2, column)), "{e}");
    assert!(
        e.to_string()
            .starts_with(&format!("deep.toml:2:{column}: x: ")),
        "{e}"
    );
    assert!(
        e.message()
            .contains(&format!("more than {MAX_NESTING_DEPTH} levels")),
        "{e}"
    );

    // Through `load` too, from a file.
    let file = TempFile::new("deep", text.as_bytes());
    let start = Instant::now();
    let e = load(&file.spec()).expect_err("refused");
    assert!(start.elapsed() < QUICK);
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.origin(), Some(file.spec().as_str()), "{e}");
}

#[test]
fn deeply_nested_inline_tables_are_refused_at_once() {
    let levels = 10_000;
    let text = format!(
        "name = \"a\"\n[agents]\nx = {}1{}\n",
        "{a=".repeat(levels),
        "}".repeat(levels)
    );
    let (e, took) = refused(&text);
    assert!(took < QUICK, "took {took:?}");
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.key(), Some("agents.x"), "{e}");
    // `x = ` then 32 times `{a=`.
    assert_eq!(
        e.location(),
        Some((3, 4 + 3 * MAX_NESTING_DEPTH + 1)),
        "{e}"
    );
    assert!(e.message().contains("inline tables"), "{e}");
}

#[test]
fn nesting_at_the_limit_reaches_the_parser() {
    let text = format!(
        "name = \"a\"\nx = {}{}\n",
        "[".repeat(MAX_NESTING_DEPTH),
        "]".repeat(MAX_NESTING_DEPTH)
    );
    assert_eq!(check_limits(&text, "ok.toml"), Ok(()));
    // Not a scenario, but the error is the schema's, not the limit's.
    let e = parse(&text, "ok.toml").expect_err("not a scenario");
    assert_eq!(e.kind(), ErrorKind::Schema, "{e}");
}

#[test]
fn brackets_in_strings_and_comments_do_not_count() {
    let deep = "[".repeat(10_000);
    let base = builtin("sim2-novel").expect("builtin").toml;
    let with_description = base.replacen(
        "description = \"",
        &format!("description = \"{deep} {} ", "{".repeat(1000)),
        1,
    );
    assert_ne!(with_description, base);
    for text in [
        with_description,
        format!("# {deep}\n{base}"),
        format!("{base}\n# {deep}\n"),
        base.replacen("[timing]", &format!("[timing] # {deep}"), 1),
        base.replacen("thesis = ", &format!("# '''{deep}\nthesis = "), 1),
    ] {
        let r = parse(&text, "strings.toml").and_then(|l| l.resolve());
        assert!(r.is_ok(), "{:?}", r.err().map(|e| e.to_string()));
    }
    // All four string forms, and an escaped quote that does not end the string.
    for value in [
        format!("\"\\\"{deep}\""),
        format!("'{deep}'"),
        format!("\"\"\"\n{deep}\n\"\"\""),
        format!("'''\n{deep}\n'''"),
    ] {
        let text = format!("name = \"a\"\nx = {value}\n");
        assert_eq!(check_limits(&text, "strings.toml"), Ok(()), "{value}");
    }
}

/// `a.a.a...` of `segments` segments.
fn dotted(segments: usize) -> String {
    vec!["a"; segments].join(".")
}

/// The longest line of an error's Display: what the user reads.
fn longest_line(e: &ScenarioError) -> usize {
    e.to_string().lines().map(str::len).max().unwrap_or(0)
}

#[test]
fn a_deep_dotted_key_is_refused_at_once() {
    // 200 KB: the probe's 200 KB file passed 6 GB in the TOML parser.
    let key = dotted(100_000);
    let text = format!("name = \"a\"\n{key} = 1\n");
    assert!(text.len() > 200_000);
    let (e, took) = refused(&text);
    assert!(took < QUICK, "took {took:?}");
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.origin(), Some("deep.toml"), "{e}");
    assert_eq!(e.key(), Some(key.as_str()), "the key as written");
    // The first segment past the limit: `a.` is two columns.
    let column = 2 * MAX_KEY_SEGMENTS + 1;
    assert_eq!(e.location(), Some((2, column)), "{e}");
    let shown = format!(
        "deep.toml:2:{column}: {}…({} more bytes): a dotted key of more than \
         {MAX_KEY_SEGMENTS} segments (the limit; this one has 100000)",
        &key[..SHOWN_CHARS],
        key.len() - SHOWN_CHARS
    );
    assert!(e.to_string().starts_with(&shown), "{e}");
    assert!(longest_line(&e) < 400, "{e}");

    // Through `load` too, from a file.
    let file = TempFile::new("deep-key", text.as_bytes());
    let start = Instant::now();
    let e = load(&file.spec()).expect_err("refused");
    assert!(start.elapsed() < QUICK);
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.origin(), Some(file.spec().as_str()), "{e}");
}

#[test]
fn a_deep_table_header_is_refused_at_once() {
    for (open, close) in [("[", "]"), ("[[", "]]")] {
        let key = dotted(100_000);
        let text = format!("name = \"a\"\n\n{open}{key}{close}\nx = 1\n");
        let (e, took) = refused(&text);
        assert!(took < QUICK, "took {took:?}");
        assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
        assert_eq!(e.key(), Some(key.as_str()));
        let column = open.len() + 2 * MAX_KEY_SEGMENTS + 1;
        assert_eq!(e.location(), Some((3, column)), "{e}");
        assert!(
            e.message()
                .starts_with(&format!("a table header of more than {MAX_KEY_SEGMENTS}")),
            "{e}"
        );
        assert!(longest_line(&e) < 400, "{e}");
    }
    // Inside an inline table, the key of a pair.
    let text = format!("name = \"a\"\nx = {{ {} = 1 }}\n", dotted(100_000));
    let (e, _) = refused(&text);
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.location(), Some((2, 6 + 2 * MAX_KEY_SEGMENTS + 1)), "{e}");
}

#[test]
fn keys_at_the_limit_reach_the_parser() {
    let key = dotted(MAX_KEY_SEGMENTS);
    for text in [
        format!("name = \"a\"\n{key} = 1\n"),
        format!("name = \"a\"\n[{key}]\nx = 1\n"),
        format!("name = \"a\"\n[[{key}]]\nx = 1\n"),
        // Quoted segments with dots in them count once each.
        format!(
            "name = \"a\"\n{}.\"b.c.d\" = 1\n",
            dotted(MAX_KEY_SEGMENTS - 1)
        ),
    ] {
        assert_eq!(check_limits(&text, "ok.toml"), Ok(()), "{text}");
        // Valid TOML, not a scenario: the error is the schema's, not the limit's.
        let e = parse(&text, "ok.toml").expect_err("not a scenario");
        assert_eq!(e.kind(), ErrorKind::Schema, "{text}: {e}");
    }
    // One segment more is the limit's.
    let text = format!("name = \"a\"\n{} = 1\n", dotted(MAX_KEY_SEGMENTS + 1));
    let e = parse(&text, "ok.toml").expect_err("refused");
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert!(e.message().contains("this one has 33"), "{e}");
}

#[test]
fn long_keys_and_values_are_cut_in_every_message() {
    let long = "k".repeat(20_000);
    let base = builtin("sim2-novel").expect("builtin").toml;
    let cases = [
        // The toml parser's error about a key, and the key path of the error.
        (format!("{long} = 1\n{long} = 2\n"), ErrorKind::Syntax),
        // An unknown field of a section.
        (
            base.replacen("[timing]", &format!("[timing]\n{long} = 1"), 1),
            ErrorKind::Schema,
        ),
        // A string where a number belongs: serde quotes the value.
        (
            base.replacen("dt = 0.001", &format!("dt = \"{long}\""), 1),
            ErrorKind::Schema,
        ),
        // A bad edge: cohort's own message quotes it, twice.
        (
            base.replacen("\"2<-1\"", &format!("\"2<-{long}\""), 1),
            ErrorKind::Invalid,
        ),
        // An unknown kind: serde lists the variants after it.
        (
            base.replacen("kind = \"circle\"", &format!("kind = \"{long}\""), 1),
            ErrorKind::Schema,
        ),
    ];
    for (text, kind) in cases {
        let e = parse(&text, "long.toml")
            .and_then(|l| l.resolve())
            .expect_err("refused");
        assert_eq!(e.kind(), kind, "{e}");
        assert!(
            longest_line(&e) < 600,
            "{kind:?}: {} bytes: {e}",
            e.to_string().len()
        );
        assert!(e.to_string().contains("more bytes)"), "{kind:?}: {e}");
    }
    // A short key is shown whole (the negative control).
    let e = parse(
        &format!("{0} = 1\n{0} = 2\n", "k".repeat(SHOWN_CHARS)),
        "x.toml",
    )
    .expect_err("duplicate");
    assert!(!e.to_string().contains("more bytes"), "{e}");
    assert!(e.to_string().contains(&"k".repeat(SHOWN_CHARS)), "{e}");
}

#[test]
fn a_too_large_file_is_refused_naming_the_limit() {
    // 2 MiB of comments: valid TOML, so only the limit can refuse it.
    let line = format!("# {}\n", "x".repeat(61));
    let text = line.repeat(2 * 1024 * 1024 / line.len());
    assert!(text.len() as u64 > MAX_SCENARIO_BYTES);
    let file = TempFile::new("large", text.as_bytes());
    let start = Instant::now();
    let e = load(&file.spec()).expect_err("refused");
    assert!(start.elapsed() < QUICK);
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert_eq!(e.origin(), Some(file.spec().as_str()), "{e}");
    assert!(
        e.message().contains(&format!("({} bytes)", text.len())),
        "{e}"
    );
    assert!(
        e.message()
            .contains(&format!("{MAX_SCENARIO_BYTES} bytes (1 MiB)")),
        "{e}"
    );
    // The same limit on text given directly.
    let e = parse(&text, "large.toml").expect_err("refused");
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert!(e.to_string().starts_with("large.toml: "), "{e}");
    assert!(e.message().contains("1 MiB"), "{e}");
}

#[test]
fn an_endless_file_is_refused_at_once() {
    // A device reports no size: the read itself must stop.
    let zero = "/dev/zero";
    if !std::path::Path::new(zero).exists() {
        return;
    }
    let start = Instant::now();
    let e = load(zero).expect_err("refused");
    assert!(start.elapsed() < QUICK);
    assert_eq!(e.kind(), ErrorKind::Limit, "{e}");
    assert!(
        e.message()
            .contains(&format!("larger than the {MAX_SCENARIO_BYTES} bytes")),
        "{e}"
    );
}

#[test]
fn real_scenarios_are_within_the_limits() {
    let mut texts: Vec<(String, String)> = builtins()
        .iter()
        .map(|b| (b.name.to_owned(), b.toml.to_owned()))
        .collect();
    for b in builtins() {
        let written = load(b.name)
            .and_then(|l| l.scenario.to_toml())
            .unwrap_or_else(|e| panic!("{}: {e}", b.name));
        texts.push((format!("{} (written)", b.name), written));
    }
    texts.push(("novel fleet of 64".to_owned(), novel_fleet_toml(64)));
    for (name, text) in &texts {
        assert_eq!(check_limits(text, name), Ok(()), "{name}");
        assert!(
            parse(text, name).and_then(|l| l.resolve()).is_ok(),
            "{name}"
        );
    }
}

fn analysis_of(text: &str) -> cohort_scenario::Analysis {
    let r = parse(text, "big.toml")
        .and_then(|l| l.resolve())
        .unwrap_or_else(|e| panic!("{e}"));
    validate(&r)
}

fn sim2(from: &str, to: &str) -> String {
    let text = builtin("sim2-novel").expect("builtin").toml;
    assert!(text.contains(from), "sim2-novel has no {from:?}");
    text.replacen(from, to, 1)
}

fn message<'a>(a: &'a cohort_scenario::Analysis, code: &str) -> &'a str {
    a.warnings
        .iter()
        .find(|w| w.code == code)
        .map_or("", |w| w.message.as_str())
}

#[test]
fn an_enormous_duration_warns() {
    let a = analysis_of(&sim2("duration = 20.0", "duration = 1e12"));
    assert!(a.has("long-run"), "{a}");
    let m = message(&a, "long-run");
    assert!(m.contains("1000000000000000 ticks"), "{m}");
    assert!(m.contains(&LONG_RUN_TICKS.to_string()), "{m}");
    assert!(m.contains("--duration"), "{m}");
    assert!(a.has("large-recording"), "{a}");
    let m = message(&a, "large-recording");
    assert!(m.contains("record_every"), "{m}");
    assert!(m.contains("10 GB"), "{m}");
}

#[test]
fn a_tiny_dt_warns() {
    let a = analysis_of(&sim2("dt = 0.001", "dt = 1e-12"));
    assert!(a.has("long-run"), "{a}");
    assert!(
        message(&a, "long-run").contains("20000000000000 ticks"),
        "{a}"
    );
    assert!(a.has("large-recording"), "{a}");
}

#[test]
fn record_every_silences_the_size_warning() {
    // 1e9 ticks of 5 vehicles: about 1e9 * 6 rows, far past 10 GB.
    let text = sim2("duration = 20.0", "duration = 1e6");
    let a = analysis_of(&text);
    assert!(a.has("long-run") && a.has("large-recording"), "{a}");
    // The suggested record_every keeps it under; one tenth of it does not.
    let m = message(&a, "large-recording");
    let every: u64 = m
        .split("--record-every; ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no suggestion in {m}"));
    for (n, warns) in [(every, false), (every / 10, true)] {
        let text = text.replacen("record_every = 1 ", &format!("record_every = {n} "), 1);
        let a = analysis_of(&text);
        assert_eq!(a.has("large-recording"), warns, "record_every = {n}: {a}");
        // The tick count does not depend on what is recorded.
        assert!(a.has("long-run"), "{a}");
    }
}

#[test]
fn builtins_are_neither_long_nor_large() {
    for b in builtins() {
        let a = analysis_of(b.toml);
        assert!(
            !a.has("long-run") && !a.has("large-recording"),
            "{}: {a}",
            b.name
        );
    }
    // The threshold itself is not past it.
    let text = builtin("single-vehicle").expect("builtin").toml;
    let r = parse(text, "x.toml")
        .and_then(|l| l.resolve())
        .expect("resolves");
    let text = text.replacen(
        &format!("duration = {:?}", r.duration),
        &format!("duration = {:?}", LONG_RUN_TICKS as f64 * r.dt),
        1,
    );
    let a = analysis_of(&text);
    assert!(!a.has("long-run"), "{a}");
}

#[test]
fn a_tick_count_that_cannot_be_counted_is_an_error() {
    for (from, to) in [
        ("duration = 20.0", "duration = 1e300"),
        ("dt = 0.001", "dt = 1e-300"),
        ("duration = 20.0", "duration = 1e16"),
    ] {
        let e = parse(&sim2(from, to), "big.toml")
            .and_then(|l| l.resolve())
            .err()
            .unwrap_or_else(|| panic!("{to}: expected an error"));
        assert_eq!(e.kind(), ErrorKind::Invalid, "{e}");
        assert_eq!(e.key(), Some("timing.duration"), "{to}: {e}");
        assert!(e.message().contains("2^53"), "{e}");
        assert!(e.message().contains("timing.dt"), "{e}");
    }
}
