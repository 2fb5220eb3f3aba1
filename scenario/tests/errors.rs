//! Broken scenarios: each error names the key and, where the file has the text,
//! `line:column`; the validator's warnings explain themselves.

use cohort_scenario::{ErrorKind, ScenarioError, Severity, builtin, load, parse, validate};

/// A built-in's text with `from` replaced by `to` (which must occur).
fn edited(name: &str, from: &str, to: &str) -> String {
    let text = builtin(name).expect("builtin").toml;
    assert!(text.contains(from), "{name} has no {from:?}");
    text.replacen(from, to, 1)
}

/// `(line, column)` of the first occurrence of `needle`.
fn position(text: &str, needle: &str) -> (usize, usize) {
    let at = text.find(needle).expect("needle");
    let line = text[..at].matches('\n').count() + 1;
    let col = at - text[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

/// Parses and resolves, expecting an error.
fn error(text: &str) -> ScenarioError {
    match parse(text, "my.toml") {
        Err(e) => e,
        Ok(l) => match l.resolve() {
            Err(e) => e,
            Ok(_) => panic!("expected an error"),
        },
    }
}

fn check(e: &ScenarioError, kind: ErrorKind, key: &str, at: Option<(usize, usize)>, says: &str) {
    assert_eq!(e.kind(), kind, "{e}");
    assert_eq!(e.key(), Some(key), "{e}");
    assert_eq!(e.origin(), Some("my.toml"), "{e}");
    if let Some(at) = at {
        assert_eq!(e.location(), Some(at), "{e}");
        let prefix = format!("my.toml:{}:{}: {key}: ", at.0, at.1);
        assert!(
            e.to_string().starts_with(&prefix),
            "{e}\nexpected prefix {prefix}"
        );
    }
    assert!(
        e.message().contains(says),
        "{e}\nexpected to contain {says:?}"
    );
}

#[test]
fn misspelt_key() {
    let text = edited("sim2-novel", "alpha1 = 2.0", "alpah1 = 2.0");
    let e = error(&text);
    check(
        &e,
        ErrorKind::Schema,
        "law.alpah1",
        Some(position(&text, "alpah1")),
        "unknown field `alpah1`",
    );
    assert!(
        e.message()
            .contains("for law kind `novel`, expected one of `kind`, `alpha1`, `ku`"),
        "{e}"
    );
    assert!(e.message().contains("did you mean `alpha1`?"), "{e}");
    assert_eq!(e.location().map(|l| l.1), Some(1));

    let text = edited("sim2-novel", "[timing]\ndt", "[timing]\nd_t");
    check(
        &error(&text),
        ErrorKind::Schema,
        "timing.d_t",
        Some(position(&text, "d_t")),
        "unknown field `d_t`",
    );

    let text = edited("sim2-novel", "radius = 0.5", "radus = 0.5");
    let e = error(&text);
    check(
        &e,
        ErrorKind::Schema,
        "agents.formation.polygon.radus",
        Some(position(&text, "radus")),
        "did you mean `radius`?",
    );
}

#[test]
fn wrong_type() {
    let text = edited("sim2-novel", "count = 5", "count = \"five\"");
    check(
        &error(&text),
        ErrorKind::Schema,
        "agents.count",
        Some(position(&text, "\"five\"")),
        "invalid type",
    );

    let text = edited("sim2-novel", "[0.5, 1.0, -0.5]", "[0.5, \"y\", -0.5]");
    check(
        &error(&text),
        ErrorKind::Schema,
        "agents.initial[2][1]",
        Some(position(&text, "\"y\"")),
        "invalid type",
    );

    let text = edited("sim2-novel", "edges = [\"1<-0\"", "edges = [10");
    check(
        &error(&text),
        ErrorKind::Schema,
        "graph.edges[0]",
        Some(position(&text, "10,")),
        "invalid type",
    );
}

#[test]
fn unknown_kinds() {
    let text = edited("sim2-novel", "kind = \"novel\"", "kind = \"novl\"");
    let e = error(&text);
    check(
        &e,
        ErrorKind::Schema,
        "law.kind",
        Some(position(&text, "\"novl\"")),
        "unknown variant `novl`",
    );
    assert!(e.message().contains("did you mean `novel`?"), "{e}");

    let text = edited("sim2-novel", "model = \"unicycle\"", "model = \"bicycle\"");
    check(
        &error(&text),
        ErrorKind::Schema,
        "agents.model",
        Some(position(&text, "\"bicycle\"")),
        "unknown variant",
    );

    let text = edited("sim2-novel", "kind = \"circle\"", "kind = \"spiral\"");
    check(
        &error(&text),
        ErrorKind::Schema,
        "leader.kind",
        Some(position(&text, "\"spiral\"")),
        "unknown variant",
    );
}

#[test]
fn missing_key() {
    let text = edited("sim2-novel", "duration = 20.0 ", "");
    check(
        &error(&text),
        ErrorKind::Schema,
        "timing.duration",
        Some(position(&text, "[timing]")),
        "missing field `duration`",
    );

    let text = edited("sim2-novel", "rho2 = 2.0", "");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.rho2",
        Some(position(&text, "\"novel\"")),
        "needs `rho2`",
    );
}

#[test]
fn syntax_error() {
    let text = edited("sim2-novel", "dt = 0.001", "dt = 0.0.1");
    let e = error(&text);
    assert_eq!(e.kind(), ErrorKind::Syntax, "{e}");
    assert_eq!(
        e.location().map(|l| l.0),
        Some(position(&text, "dt = 0.0.1").0),
        "{e}"
    );
    assert_eq!(e.key(), Some("timing.dt"), "{e}");
}

#[test]
fn vehicle_count_mismatch() {
    let text = edited("sim2-novel", "count = 5", "count = 4");
    let (line, col) = position(&text, "initial = [");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.initial",
        Some((line, col + 10)),
        "5 start states for agents.count = 4",
    );

    let text = edited(
        "sim2-novel",
        "formation = { polygon = { radius = 0.5, phase = 1.5707963267948966 } }",
        "formation = { offsets = [[0.0, 0.5], [0.5, 0.0], [0.0, -0.5]] }",
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.formation.offsets",
        Some(position(&text, "[[0.0, 0.5]")),
        "3 offsets for agents.count = 5",
    );

    let text = edited(
        "sim3-exact",
        "[-1.5, -1.0, 0.5],",
        "[-1.5, -1.0, 0.5, 0.0, 0.0, 7.0],",
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.initial[1]",
        Some(position(&text, "[-1.5")),
        "6 values, but a dynamic-unicycle state has 5",
    );
}

#[test]
fn unknown_graph_in_schedule() {
    let text = edited("sim3-switching", "negative = \"G1\"", "negative = \"G3\"");
    let e = error(&text);
    check(
        &e,
        ErrorKind::Invalid,
        "schedule.negative",
        Some(position(&text, "\"G3\"")),
        "unknown graph `G3`",
    );
    assert!(e.message().contains("G1, G2"), "{e}");

    let text = edited("sim3-switching-g1-only", "graph = \"G1\"", "graph = \"g1\"");
    assert!(error(&text).message().contains("did you mean `G1`?"));
}

#[test]
fn edge_to_a_vehicle_that_does_not_exist() {
    let text = edited("sim2-novel", "\"5<-4\"", "\"6<-4\"");
    let e = error(&text);
    check(
        &e,
        ErrorKind::Invalid,
        "graph.edges[4]",
        Some(position(&text, "\"6<-4\"")),
        "names vehicle 6 as receiver, but there are only 5",
    );

    let text = edited("sim3-switching", "\"4<-3\"]", "\"4<-9\"]");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "graphs.G1.edges[2]",
        Some(position(&text, "\"4<-9\"")),
        "vehicle 9 as sender",
    );

    let text = edited("sim2-novel", "\"5<-4\"", "\"5-4\"");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "graph.edges[4]",
        Some(position(&text, "\"5-4\"")),
        "receiver <- sender",
    );

    let text = edited("sim2-novel", "\"5<-4\"", "\"2<-1\"");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "graph.edges[4]",
        None,
        "repeats edges[1]",
    );
}

#[test]
fn law_unfit_for_the_model() {
    // Novel law on single integrators.
    let text = edited(
        "ex3.1-first-order",
        "kind = \"first-order\"  # (3.8): u_j = -e_j(s) - p sign(e_j(s))\np = 1.5",
        "kind = \"novel\"\nalpha1 = 1.0\nku = 1.0\nrho1 = 1.0\nrho2 = 1.0",
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.kind",
        Some(position(&text, "\"novel\"")),
        "single-integrator agents need the first-order law",
    );

    // Torque section on a kinematic vehicle.
    let sim1 = builtin("sim1-cascade").unwrap().toml;
    let text = format!("{sim1}\n[law.torque]\nkind = \"exact\"\nk = 20.0\n");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.torque",
        Some(position(&text, "\"exact\"")),
        "kinematic unicycles take (v, w) directly",
    );

    // Dynamic vehicle without a torque section.
    let text = edited(
        "sim3-exact",
        "[law.torque]\nkind = \"exact\"",
        "[law_torque_removed]\nkind = \"exact\"",
    );
    let e = error(&text);
    // The renamed table is an unknown top-level key, which is caught first.
    assert_eq!(e.kind(), ErrorKind::Schema, "{e}");
    let start = text.find("[law_torque_removed]").unwrap();
    let end = text.find("[graph]").unwrap();
    let text = format!("{}{}", &text[..start], &text[end..]);
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.torque",
        Some(position(&text, "\"cascade\"")),
        "add a [law.torque] section",
    );

    // A parameter of another law.
    let text = edited("sim2-novel", "\n[graph]", "p = 1.0\n\n[graph]");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.p",
        Some(position(&text, "1.0\n\n[graph]")),
        "not a parameter of law kind `novel`",
    );

    // Analytic eta' for the novel law.
    let text = edited(
        "sim3-adaptive",
        "eta_derivative = \"filter\"",
        "eta_derivative = \"analytic\"",
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.torque.eta_derivative",
        Some(position(&text, "\"analytic\"")),
        "no analytic",
    );

    // Planar leader for scalar agents.
    let text = edited(
        "ex3.1-first-order",
        "kind = \"harmonic\"  ",
        "kind = \"circle\"\nradius = 2.0 #",
    );
    let text = text.replacen("a_sin = 1.0\na_cos = 0.0\n", "", 1);
    check(
        &error(&text),
        ErrorKind::Invalid,
        "leader.kind",
        Some(position(&text, "\"circle\"")),
        "scalar leader `harmonic`",
    );
}

#[test]
fn bad_timing_and_counts() {
    let text = edited("sim2-novel", "dt = 0.001", "dt = 0.0");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "timing.dt",
        Some(position(&text, "0.0 ")),
        "must be > 0",
    );

    let text = edited("sim2-novel", "dt = 0.001", "dt = nan");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "timing.dt",
        Some(position(&text, "nan")),
        "not a finite number",
    );

    let text = edited("sim2-novel", "duration = 20.0", "duration = -1.0");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "timing.duration",
        Some(position(&text, "-1.0")),
        "must be > 0",
    );

    let text = edited("sim2-novel", "duration = 20.0", "duration = 20.0005");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "timing.duration",
        Some(position(&text, "20.0005")),
        "not a whole number of steps",
    );

    let text = edited("sim2-novel", "record_every = 1", "record_every = 0");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "timing.record_every",
        Some(position(&text, "0      #")),
        "at least 1",
    );

    let mut initial = String::from("initial = [\n");
    for k in 0..65 {
        initial.push_str(&format!("    [{k}.0, 0.0, 0.0],\n"));
    }
    let text = builtin("sim2-novel").unwrap().toml;
    let start = text.find("initial = [").unwrap();
    let end = text[start..].find("]\nformation").unwrap() + start;
    let text = format!("{}{}{}", &text[..start], initial, &text[end..]).replacen(
        "count = 5",
        "count = 65",
        1,
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.count",
        Some(position(&text, "65")),
        "more than the 64 supported",
    );

    let text = edited("sim3-exact", "b = 0.25 ", "b = 0.0 ");
    let (line, col) = position(&text, "b = 0.0 ");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "plant.b",
        Some((line, col + 4)),
        "must be > 0",
    );
}

#[test]
fn not_found() {
    let e = load("sim2-novle").unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotFound);
    assert!(e.to_string().contains("did you mean `sim2-novel`?"), "{e}");
}

/// sim2-novel with a `[faults]` section appended.
fn with_faults(faults: &str) -> String {
    format!(
        "{}\n[faults]\n{faults}",
        builtin("sim2-novel").unwrap().toml
    )
}

#[test]
fn faults_resolve() {
    use cohort_topology::{FaultTarget, Link, OnDisable, OnVehicleLoss};
    // An empty table is no fault at all.
    let r = parse(&with_faults(""), "my.toml")
        .unwrap()
        .resolve()
        .unwrap();
    assert!(r.faults.is_empty());
    let text = with_faults(
        r#"on_disable = "hold"
on_vehicle_loss = "continue"
window = 2.0

[faults.random]
mean_up = 5.0
mean_down = 0.5
links = ["2<-1", "1<-0"]

[faults.loss]
drop = 0.1
delay = 3
links = [{ link = "2<-5", drop = 0.5 }, { link = "3<-1", delay = 7 }]

[[faults.events]]
at = 5.0
duration = 3.0
link = "1<-0"

[[faults.events]]
at = 8.0
vehicle = 4
"#,
    );
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    let f = &r.faults;
    assert_eq!(f.on_disable, OnDisable::Hold);
    assert_eq!(f.on_vehicle_loss, OnVehicleLoss::Continue);
    assert_eq!(r.connectivity_window(), 2.0);
    assert_eq!(f.events.len(), 2);
    assert_eq!(f.events[0].target, FaultTarget::Link(Link::new(1, 0)));
    assert_eq!(f.events[0].duration, Some(3.0));
    assert_eq!(f.events[1].target, FaultTarget::Vehicle(4));
    let random = f.random.as_ref().unwrap();
    assert_eq!(
        random.links.as_deref(),
        Some(&[Link::new(2, 1), Link::new(1, 0)][..])
    );
    assert_eq!(f.loss.for_link(Link::new(2, 5)).drop, 0.5);
    assert_eq!(
        f.loss.for_link(Link::new(2, 5)).delay,
        3,
        "delay from the default"
    );
    assert_eq!(f.loss.for_link(Link::new(3, 1)).delay, 7);
    assert_eq!(
        f.loss.for_link(Link::new(3, 1)).drop,
        0.1,
        "drop from the default"
    );
    assert_eq!(f.loss.for_link(Link::new(4, 3)).drop, 0.1);
    assert!(f.can_lose_vehicles());
    // The run folder's file repeats it, defaults written out.
    let written = parse(&text, "my.toml").unwrap().scenario.to_toml().unwrap();
    let again = parse(&written, "scenario.toml").unwrap().resolve().unwrap();
    assert_eq!(again, r, "{written}");
    assert!(written.contains("[[faults.events]]"), "{written}");
    // Without [faults] the window is the schedule's period, else 1 s.
    let plain = load("sim2-novel").unwrap().resolve().unwrap();
    assert_eq!(plain.connectivity_window(), 1.0);
    let a = validate(&r);
    assert!(
        a.overview
            .iter()
            .any(|(k, v)| k == "faults" && v.contains("vehicle 4 disabled from 8 s")),
        "{a}"
    );
}

#[test]
fn fault_errors_name_the_key_and_the_place() {
    let cases: &[(&str, ErrorKind, &str, &str, &str)] = &[
        // (faults text, kind, key, needle for the position, message)
        (
            "link = \"2<-1\"\n",
            ErrorKind::Schema,
            "faults.link",
            "link",
            "unknown field `link`",
        ),
        (
            "on_disable = \"stop\"\n",
            ErrorKind::Schema,
            "faults.on_disable",
            "\"stop\"",
            "unknown variant `stop`",
        ),
        (
            "[[faults.events]]\nat = 1.0\nlink = \"3<-2\"\n",
            ErrorKind::Invalid,
            "faults.events[0].link",
            "\"3<-2\"",
            "in none of the scenario's graphs (G)",
        ),
        (
            "[[faults.events]]\nat = 1.0\nlink = \"9<-1\"\n",
            ErrorKind::Invalid,
            "faults.events[0].link",
            "\"9<-1\"",
            "names vehicle 9 as receiver, but there are only 5",
        ),
        (
            "[[faults.events]]\nat = 1.0\nlink = \"2<-1:0.5\"\n",
            ErrorKind::Invalid,
            "faults.events[0].link",
            "\"2<-1:0.5\"",
            "without a weight",
        ),
        (
            "[[faults.events]]\nat = 1.0\nvehicle = 6\n",
            ErrorKind::Invalid,
            "faults.events[0].vehicle",
            "6\n",
            "vehicle 6 does not exist",
        ),
        (
            "[[faults.events]]\nat = 2.0\nvehicle = 2\nduration = 1.0\n",
            ErrorKind::Invalid,
            "faults.events[0].duration",
            "1.0\n",
            "a disabled vehicle stays disabled",
        ),
        (
            "[[faults.events]]\nat = 1.0\nvehicle = 2\nlink = \"2<-1\"\n",
            ErrorKind::Invalid,
            "faults.events[0].vehicle",
            "2\nlink",
            "either `link` or `vehicle`",
        ),
        (
            "[[faults.events]]\nat = 1.5\n",
            ErrorKind::Invalid,
            "faults.events[0]",
            "1.5",
            "what fails?",
        ),
        (
            "[[faults.events]]\nat = -1.5\nvehicle = 2\n",
            ErrorKind::Invalid,
            "faults.events[0].at",
            "-1.5",
            "must be finite and >= 0",
        ),
        (
            "[[faults.events]]\nat = 1.0\nduration = 0.0\nlink = \"2<-1\"\n",
            ErrorKind::Invalid,
            "faults.events[0].duration",
            "0.0\n",
            "must be finite and > 0",
        ),
        (
            "[[faults.events]]\nat = 1.0\nvehicel = 2\n",
            ErrorKind::Schema,
            "faults.events[0].vehicel",
            "vehicel",
            "did you mean `vehicle`?",
        ),
        (
            "[faults.random]\nmean_up = 0.0001\nmean_down = 1.0\n",
            ErrorKind::Invalid,
            "faults.random.mean_up",
            "0.0001",
            "shorter than one step",
        ),
        (
            "[faults.random]\nmean_up = 1.0\n",
            ErrorKind::Schema,
            "faults.random.mean_down",
            "[faults.random]",
            "missing field `mean_down`",
        ),
        (
            "[faults.random]\nmean_up = 1.0\nmean_down = 1.0\nlinks = [\"2<-1\", \"2<-1\"]\n",
            ErrorKind::Invalid,
            "faults.random.links[1]",
            "\"2<-1\"]",
            "repeats faults.random.links[0]",
        ),
        (
            "[faults.loss]\ndrop = 1.5\n",
            ErrorKind::Invalid,
            "faults.loss.drop",
            "1.5",
            "a drop probability is in [0, 1]",
        ),
        (
            "[faults.loss]\ndelay = 1000000\n",
            ErrorKind::Invalid,
            "faults.loss.delay",
            "1000000",
            "at most 100000",
        ),
        (
            "[faults.loss]\nlinks = [{ link = \"2<-1\", drop = -0.1 }]\n",
            ErrorKind::Invalid,
            "faults.loss.links[0].drop",
            "-0.1",
            "a drop probability",
        ),
        (
            "window = 0.0\n",
            ErrorKind::Invalid,
            "faults.window",
            "0.0\n",
            "must be finite and > 0",
        ),
    ];
    for (faults, kind, key, needle, says) in cases {
        let text = with_faults(faults);
        let section = text.find("\n[faults]\n").expect("faults");
        let at = section
            + text[section..]
                .find(needle)
                .expect("needle in the faults text");
        let line = text[..at].matches('\n').count() + 1;
        let col = at - text[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
        check(&error(&text), *kind, key, Some((line, col)), says);
    }
}

#[test]
fn fault_warnings() {
    // Disabling vehicle 1 cuts everybody off: only 1 hears the leader.
    let text = with_faults("[[faults.events]]\nat = 8.0\nvehicle = 1\n");
    let a = validate(&parse(&text, "my.toml").unwrap().resolve().unwrap());
    let w = a
        .warnings
        .iter()
        .find(|w| w.code == "vehicle-loss-cuts-off")
        .unwrap_or_else(|| panic!("{a}"));
    assert!(
        w.message.contains("once vehicle 1 is disabled")
            && w.message.contains("vehicles 2, 3, 4, 5"),
        "{}",
        w.message
    );
    // Vehicle 5 is not needed by anybody else to hear the leader.
    let text = with_faults("[[faults.events]]\nat = 8.0\nvehicle = 5\n");
    let a = validate(&parse(&text, "my.toml").unwrap().resolve().unwrap());
    assert!(a.warnings.is_empty(), "{a}");
    let text = with_faults("[[faults.events]]\nat = 20.0\nlink = \"2<-1\"\n");
    let a = validate(&parse(&text, "my.toml").unwrap().resolve().unwrap());
    assert!(a.has("fault-after-end"), "{a}");
}

#[test]
fn rho1_below_the_leader_rate_warns() {
    let text = edited("sim2-novel", "rho1 = 2.0", "rho1 = 0.6");
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    let a = validate(&r);
    let w = a
        .warnings
        .iter()
        .find(|w| w.code == "gain-below-rate")
        .unwrap_or_else(|| panic!("{a}"));
    assert!(
        w.message
            .starts_with("law.rho1 = 0.6 is below sup |dzeta10/dt|"),
        "{}",
        w.message
    );
    assert!(w.message.contains("= 1 over the run"), "{}", w.message);
    assert!(
        w.message.contains("cannot follow the leader"),
        "{}",
        w.message
    );
    assert_eq!(a.warnings.len(), 1, "{a}");
    assert!(a.to_string().contains("TOO SMALL"), "{a}");
}

#[test]
fn line_leader_with_the_novel_law_warns() {
    let text = edited("sim2-novel", "kind = \"circle\"", "kind = \"line\"").replacen(
        "center = [0.0, 0.0]\nradius = 2.0\nomega = 0.5",
        "start = [0.0, -2.0]\nheading = 0.0\nspeed = 1.0",
        1,
    );
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    let a = validate(&r);
    assert!(a.has("leader-not-turning"), "{a}");
    let w = a
        .warnings
        .iter()
        .find(|w| w.code == "leader-not-turning")
        .unwrap();
    assert!(w.message.contains("q3 is not steerable"), "{}", w.message);
    assert!(w.message.contains("straight line"), "{}", w.message);
}

#[test]
fn union_without_spanning_tree_says_tracking_is_impossible() {
    let text = edited(
        "sim3-switching",
        "edges = [\"1<-0\", \"3<-2\", \"4<-1\"]",
        "edges = [\"1<-0\", \"2<-1\"]",
    );
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    let a = validate(&r);
    let w = a
        .warnings
        .iter()
        .find(|w| w.code == "no-spanning-tree")
        .unwrap_or_else(|| panic!("{a}"));
    assert!(w.message.contains("even their union"), "{}", w.message);
    assert!(w.message.contains("vehicles 3, 4"), "{}", w.message);
    assert!(
        w.message.contains("tracking is impossible"),
        "{}",
        w.message
    );
    assert!(!a.has("union-spanning-tree-only"));

    // A "switching" schedule that only ever selects G1.
    let text = edited("sim3-switching", "otherwise = \"G2\"", "otherwise = \"G1\"");
    let a = validate(&parse(&text, "my.toml").unwrap().resolve().unwrap());
    let w = a
        .warnings
        .iter()
        .find(|w| w.code == "no-spanning-tree")
        .unwrap_or_else(|| panic!("{a}"));
    assert!(w.message.contains("vehicles 3, 4"), "{}", w.message);
    assert!(a.has("unused-graph"), "{a}");
}

#[test]
fn periodic_and_interval_schedules_resolve() {
    let text = edited(
        "sim3-switching",
        "kind = \"round-rule\"   # fixed | round-rule | periodic | intervals\nnegative = \"G1\"       # when t - round(t) < 0\notherwise = \"G2\"",
        "kind = \"periodic\"\nperiod = 1.0\nsequence = [\"G2\", \"G1\"]",
    );
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    assert_eq!(
        r.schedule,
        cohort_topology::Schedule::Periodic {
            period: 1.0,
            sequence: vec![1, 0]
        }
    );
    assert!(validate(&r).has("union-spanning-tree-only"));

    let text = edited(
        "sim3-switching",
        "kind = \"round-rule\"   # fixed | round-rule | periodic | intervals\nnegative = \"G1\"       # when t - round(t) < 0\notherwise = \"G2\"",
        "kind = \"intervals\"\nintervals = [{ from = 0.0, to = 5.0, graph = \"G1\" }, { from = 4.0, to = 6.0, graph = \"G2\" }]\notherwise = \"G2\"",
    );
    let e = error(&text);
    assert_eq!(e.key(), Some("schedule.intervals[1]"), "{e}");
    assert!(e.message().contains("overlap"), "{e}");

    let text = text.replacen("from = 4.0", "from = 5.0", 1);
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    let a = validate(&r);
    // G2 (no spanning tree) is in force at the end: that decides.
    assert!(a.has("final-graph-no-spanning-tree"), "{a}");
    // Round trip of an interval schedule.
    let l = parse(&text, "my.toml").unwrap();
    let again = parse(&l.scenario.to_toml().unwrap(), "x")
        .unwrap()
        .resolve()
        .unwrap();
    assert_eq!(again, r);
}

#[test]
fn defaults_are_filled_and_written() {
    // Minimal dynamic scenario: defaults for dt, record_every, phase, center, nominal
    // (exact), eta_derivative, and the single named graph's schedule.
    let text = r#"
name = "tiny"
[timing]
duration = 1
[check]
tolerance = 0.1
[leader]
kind = "circle"
radius = 2
omega = 0.5
[agents]
model = "dynamic-unicycle"
count = 2
initial = [[1, -3], [0, 0, 0.5]]
formation = { polygon = { radius = 0.5 } }
[plant]
m = 1
inertia = 1
r1 = 0.1
r2 = 0.1
b = 0.25
[law]
kind = "cascade"
k2 = 3
k3 = 9
p1 = 1
p2 = 1
[law.torque]
kind = "exact"
k = 20
[graphs.only]
edges = ["1<-0", "2<-1"]
"#;
    let l = parse(text, "tiny.toml").unwrap();
    let r = l.resolve().unwrap();
    assert_eq!((r.dt, r.ticks, r.record_every, r.seed), (0.001, 1000, 1, 0));
    assert_eq!(r.initial[0], [1.0, -3.0, 0.0, 0.0, 0.0]);
    assert_eq!(r.schedule, cohort_topology::Schedule::Fixed(0));
    let out = l.scenario.to_toml().unwrap();
    for needle in [
        "dt = 0.001",
        "phase = 1.5707963267948966",
        "center = [0.0, 0.0]",
        "eta_derivative = \"analytic\"",
        "kind = \"fixed\"",
        "graph = \"only\"",
        "[law.torque.nominal]",
    ] {
        assert!(out.contains(needle), "{needle} missing in\n{out}");
    }
    assert_eq!(parse(&out, "x").unwrap().resolve().unwrap(), r);
}

#[test]
fn to_toml_reports_errors_at_the_original_file() {
    let text = edited("sim2-novel", "count = 5", "count = 4");
    let e = parse(&text, "my.toml")
        .unwrap()
        .scenario
        .to_toml()
        .unwrap_err();
    let (line, col) = position(&text, "initial = [");
    check(
        &e,
        ErrorKind::Invalid,
        "agents.initial",
        Some((line, col + 10)),
        "5 start states",
    );

    // An override has no place in the file: key and origin, no line.
    let mut s = load("sim2-novel").unwrap().scenario;
    s.set_duration(20.0005);
    let e = s.to_toml().unwrap_err();
    assert_eq!(e.key(), Some("timing.duration"));
    assert_eq!(e.location(), None);
    assert!(
        e.to_string()
            .starts_with("builtin:sim2-novel: timing.duration: "),
        "{e}"
    );
}

#[test]
fn novel_boundary_layer_and_speed_limits_resolve() {
    let text = edited(
        "sim2-novel",
        "rho1 = 2.0",
        "rho1 = 2.0\nboundary_layer = 0.01",
    )
    .replacen("[agents]\n", "[agents]\nv_max = 1.5\n", 1);
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    match &r.law {
        cohort_agents::LawSpec::Novel { boundary_layer, .. } => assert_eq!(*boundary_layer, 0.01),
        other => panic!("{other:?}"),
    }
    let l = r.speed_limit.expect("speed limit");
    assert_eq!((l.v_max, l.w_max), (1.5, f64::INFINITY));
    let shown = validate(&r).to_string();
    assert!(
        shown.contains("|v| <= 1.5") && shown.contains("boundary layer 0.01"),
        "{shown}"
    );
    // Absent: no limit, pure sign.
    let plain = load("sim2-novel").unwrap().resolve().unwrap();
    assert!(plain.speed_limit.is_none());

    let text = edited(
        "sim2-novel",
        "rho1 = 2.0",
        "rho1 = 2.0\nboundary_layer = -1.25",
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "law.boundary_layer",
        Some(position(&text, "-1.25")),
        "must be >= 0",
    );
    let text =
        builtin("sim3-exact")
            .unwrap()
            .toml
            .replacen("[agents]\n", "[agents]\nw_max = 2.25\n", 1);
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.w_max",
        Some(position(&text, "2.25")),
        "plant.torque_limit",
    );
}

#[test]
fn car_sections_are_checked() {
    let car = builtin("sim2-car").unwrap().toml;
    let r = parse(car, "my.toml").unwrap().resolve().unwrap();
    match r.model {
        cohort_plant::Model::CarLike(c) => {
            assert_eq!((c.wheelbase, c.phi_max, c.steer_lag), (0.3, 0.6, 0.05));
        }
        other => panic!("{other:?}"),
    }
    // The look-ahead law takes the car's smallest turning radius from [car].
    match r.law {
        cohort_agents::LawSpec::LookAhead {
            distance,
            gain,
            turn_radius,
        } => assert_eq!(
            (distance, gain, turn_radius),
            (0.3, 2.0, 0.3 / 0.6f64.tan())
        ),
        other => panic!("{other:?}"),
    }
    // No [car].
    let start = car.find("[car]").unwrap();
    let end = car.find("[law]").unwrap();
    let text = format!("{}{}", &car[..start], &car[end..]);
    check(
        &error(&text),
        ErrorKind::Invalid,
        "car",
        Some(position(&text, "\"car-like\"")),
        "need a [car] section",
    );
    // phi_max at pi/2.
    let text = edited("sim2-car", "phi_max = 0.6", "phi_max = 1.75");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "car.phi_max",
        Some(position(&text, "1.75")),
        "must be below pi/2",
    );
    // A start steering angle beyond the limit.
    let text = edited("sim2-car", "[1.0, -3.0, 0.0],", "[1.0, -3.0, 0.0, 0.7],");
    check(
        &error(&text),
        ErrorKind::Invalid,
        "agents.initial",
        None,
        "outside car.phi_max",
    );
    // [car] on unicycles.
    let text = format!(
        "{}\n[car]\nwheelbase = 0.3\nphi_max = 0.6\nphi_rate_max = 1.0\nsteer_lag = 0.1\n",
        builtin("sim2-novel").unwrap().toml
    );
    check(
        &error(&text),
        ErrorKind::Invalid,
        "car",
        None,
        "only car-like vehicles",
    );
}

#[test]
fn look_ahead_law_keys_and_models_are_checked() {
    // A unicycle fleet takes it, with turning radius 0.
    let text = edited(
        "sim2-novel",
        "kind = \"novel\"",
        "kind = \"look-ahead\"\ndistance = 0.3\ngain = 2.0\n[dummy]",
    );
    let text = text.replacen("[dummy]", "", 1);
    let cut = |t: &str| {
        // Drop the novel gains that follow (alpha1 .. rho2).
        t.lines()
            .filter(|l| {
                !["alpha1", "ku ", "rho1", "rho2"]
                    .iter()
                    .any(|k| l.starts_with(k))
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let text = cut(&text);
    let r = parse(&text, "my.toml").unwrap().resolve().unwrap();
    assert!(matches!(
        r.law,
        cohort_agents::LawSpec::LookAhead { turn_radius, .. } if turn_radius == 0.0
    ));
    // A missing gain is named; a novel key is refused for it.
    let no_gain = text.replacen("gain = 2.0", "", 1);
    check(
        &error(&no_gain),
        ErrorKind::Invalid,
        "law.gain",
        None,
        "gain",
    );
    let e = error(&text.replacen("gain = 2.0", "gain = 2.0\nku = 1.0", 1));
    assert_eq!(e.key(), Some("law.ku"), "{e}");
    // Not for wheel torques.
    let text = cut(&edited(
        "sim3-adaptive",
        "kind = \"novel\"",
        "kind = \"look-ahead\"\ndistance = 0.3\ngain = 2.0",
    ));
    let e = error(&text);
    assert!(e.to_string().contains("look-ahead"), "{e}");
}

/// `[safety]` settings that defeat the formation or the bodies are named: `D + 2 l` beyond
/// the nearest two slots (`safety-formation`) and, for cars, `D` below the wheelbase
/// (`safety-car-body`, a note). The shipped settings are the negative controls.
#[test]
fn safety_settings_that_hold_the_formation_off_or_miss_a_cars_body_warn() {
    let analysed = |text: &str| validate(&parse(text, "my.toml").unwrap().resolve().unwrap());
    let ok = analysed(builtin("sim2-novel-safe").expect("builtin").toml);
    assert!(
        !ok.has("safety-formation") && !ok.has("safety-car-body"),
        "{ok}"
    );
    let a = analysed(&edited(
        "sim2-novel-safe",
        "\ndistance = 0.2",
        "\ndistance = 0.5",
    ));
    let finding = |a: &cohort_scenario::Analysis, code: &str| {
        a.warnings
            .iter()
            .find(|w| w.code == code)
            .cloned()
            .unwrap_or_else(|| panic!("no {code}: {a}"))
    };
    let w = finding(&a, "safety-formation");
    assert_eq!(w.severity, Severity::Warning);
    assert!(
        w.message.contains("0.587785 m apart, less than the 0.6 m"),
        "{}",
        w.message
    );
    // The cars: D = 0.2 m below the 0.3 m wheelbase is noted; D = 0.3 m is not.
    let car = analysed(builtin("crossing-car").expect("builtin").toml);
    let w = finding(&car, "safety-car-body");
    assert_eq!(w.severity, Severity::Note);
    assert!(w.message.contains("car.wheelbase = 0.3 m"), "{}", w.message);
    let wide = analysed(&edited(
        "crossing-car",
        "\ndistance = 0.2",
        "\ndistance = 0.3",
    ));
    assert!(!wide.has("safety-car-body"), "{wide}");
}
