//! The wire contract has one source: `cohort schema` (built from the definitions the
//! processes use). These tests hold `ipc-schema/README.md` (what a person reads) and
//! `python/cohort/schema.json` (what the Python package builds its ctypes from) to it, so
//! neither can drift again; and check `cohort schema` itself end to end.

use std::path::Path;

use cohort_ipc::contract::{CONTROL_CLIENTS, event_settings, pubsub_services};
use cohort_ipc_schema::layout::layouts;
use cohort_launcher::Mode;
use cohort_launcher::schema::contract;
use cohort_tests::{cohort, text};

fn readme() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ipc-schema/README.md");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn cells(line: &str) -> Vec<String> {
    line.trim()
        .trim_matches('|')
        .split('|')
        .map(|c| {
            let c = c.trim();
            // `code` cells lose their backticks; text with code inside keeps them.
            match c.strip_prefix('`').and_then(|c| c.strip_suffix('`')) {
                Some(inner) if !inner.contains('`') => inner.to_string(),
                _ => c.to_string(),
            }
        })
        .collect()
}

/// The rows of the table whose header line starts with `header`.
fn table(text: &str, header: &str) -> Vec<Vec<String>> {
    let mut lines = text.lines().skip_while(|l| !l.starts_with(header));
    assert!(lines.next().is_some(), "README has no table {header:?}");
    lines
        .skip(1) // |---|
        .take_while(|l| l.starts_with('|'))
        .map(cells)
        .collect()
}

#[test]
fn the_readme_documents_every_message_as_the_schema_lays_it_out() {
    let text = readme();
    for l in layouts() {
        let title = format!("### `{}` ({} bytes, `{}`)", l.name, l.size, l.type_name);
        let at = text
            .find(&title)
            .unwrap_or_else(|| panic!("README has no section starting {title:?}"));
        let rows = table(&text[at..], "| offset | field | type |");
        let documented: Vec<(usize, String, String)> = rows
            .iter()
            .map(|r| {
                let offset = r[0]
                    .parse()
                    .unwrap_or_else(|_| panic!("{}: offset {:?}", l.name, r[0]));
                (offset, r[1].clone(), r[2].clone())
            })
            .collect();
        let actual: Vec<(usize, String, String)> = l
            .fields
            .iter()
            .map(|f| (f.offset, f.name.to_string(), f.ty.text()))
            .collect();
        assert_eq!(documented, actual, "README's {} table", l.name);
    }
}

#[test]
fn the_readme_gives_every_service_with_its_settings() {
    let text = readme();
    let rows = table(
        &text,
        "| service | type | publisher | subscribers | subscribers (max) | max buffer |",
    );
    let actual: Vec<Vec<String>> = pubsub_services()
        .iter()
        .map(|s| {
            vec![
                s.name.to_string(),
                s.payload.to_string(),
                s.publisher.to_string(),
                s.subscribers.to_string(),
                s.max_subscribers.text(),
                s.subscriber_max_buffer_size.to_string(),
            ]
        })
        .collect();
    assert_eq!(rows, actual, "README's services table");
    let roles_nodes = pubsub_services()[0].max_nodes;
    let nodes_at_5 = roles_nodes.at(5);
    assert!(text.contains(&format!("| `max_nodes` | `{}`;", roles_nodes.text())));
    let e = event_settings();
    for setting in [
        format!("`max_notifiers = {}`", e.max_notifiers.text()),
        format!("`max_listeners = {}`", e.max_listeners),
        format!("`max_nodes = {}`", e.max_nodes.text()),
        format!("`event_id_max_value = {}`", e.event_id_max_value),
    ] {
        assert!(
            text.contains(&setting),
            "README lacks the event setting {setting}"
        );
    }
    // Runtime control: a client's publisher and node beside the roles'.
    for s in pubsub_services() {
        let control = matches!(s.name, "control/requests" | "control/answers");
        let publishers = if s.name == "control/requests" {
            CONTROL_CLIENTS
        } else {
            1
        };
        assert_eq!(s.max_publishers, publishers, "{}", s.name);
        let extra = if control { CONTROL_CLIENTS } else { 0 };
        assert_eq!(s.max_nodes.at(5), nodes_at_5 + extra, "{}", s.name);
    }
    assert!(text.contains(&format!(
        "`m + {}` on `control/requests` and `control/answers`",
        8 + CONTROL_CLIENTS
    )));
    assert!(text.contains(&format!(
        "Schema version: **{}**",
        cohort_ipc_schema::SCHEMA_VERSION
    )));
    assert!(text.contains(&format!(
        "`cohort.schema_version = \"{}\"`",
        cohort_ipc_schema::SCHEMA_VERSION
    )));
}

#[test]
fn the_readme_says_what_each_law_broadcasts() {
    let c = contract(None, None, Mode::Lockstep).expect("the contract");
    let rows = table(&readme(), "| law | `Broadcast.values` | `Command.extras` |");
    let actual: Vec<Vec<String>> = c
        .laws
        .iter()
        .map(|l| {
            vec![
                l.law.to_string(),
                format!("[{}]", l.broadcast.join(", ")),
                format!(
                    "`[{}]`, adaptive torque: `[{}]`",
                    l.extras.join(", "),
                    l.extras_adaptive.join(", ")
                ),
            ]
        })
        .collect();
    assert_eq!(rows, actual, "README's law table");
}

#[test]
fn the_python_package_is_built_from_the_current_schema() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../python/cohort/schema.json");
    let shipped: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .expect("JSON");
    let current = serde_json::to_value(contract(None, None, Mode::Lockstep).expect("contract"))
        .expect("serialising");
    assert!(
        shipped == current,
        "{} is out of date: regenerate it with `cohort schema --json > python/cohort/schema.json`",
        path.display()
    );
}

#[test]
fn cohort_schema_prints_a_vehicles_part_with_its_weights_and_ports() {
    let o = cohort(&[
        "schema",
        "--json",
        "--scenario",
        "sim2-novel",
        "--vehicle",
        "2",
        "--run-id",
        "demo",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let v = &c["vehicle"];
    assert_eq!(v["node_name"], "agent-2");
    assert_eq!(v["law"]["kind"], "novel");
    assert_eq!(v["broadcast"], serde_json::json!(["zeta1", "z2", "0", "0"]));
    // Sim. II: vehicle 2 hears 1 and 5, with weight 1, and not the leader.
    assert_eq!(
        v["graphs"][0]["neighbours"],
        serde_json::json!([[1, 1.0], [5, 1.0]])
    );
    assert_eq!(v["graphs"][0]["leader_weight"], 0.0);
    let ports: Vec<&str> = v["ports"]
        .as_array()
        .expect("ports")
        .iter()
        .filter_map(|p| p["service"].as_str())
        .collect();
    for service in [
        "cohort/demo/vehicle/2/sensor",
        "cohort/demo/vehicle/1/broadcast",
        "cohort/demo/vehicle/5/broadcast",
        "cohort/demo/vehicle/2/command",
        "cohort/demo/topology",
    ] {
        assert!(ports.contains(&service), "{service} in {ports:?}");
    }
    assert_eq!(c["iceoryx2"]["prefix"], "cohort_demo_");
    // The tables, and the errors a user meets.
    let o = cohort(&["schema"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("Command (cohort::Command): 104 bytes"));
    let o = cohort(&["schema", "--scenario", "sim2-novel", "--vehicle", "9"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--vehicle 9"), "{}", text(&o));
    let o = cohort(&["schema", "--scenario", "no-such-scenario", "--vehicle", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn a_vehicles_contract_carries_a_fingerprint_of_what_its_behaviour_depends_on() {
    let fingerprint = |extra: &[&str]| -> String {
        let mut args = vec!["schema", "--json", "--vehicle", "3"];
        args.extend_from_slice(extra);
        let o = cohort(&args);
        assert!(o.status.success(), "{}", text(&o));
        let c: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        let f = &c["vehicle"]["fingerprint"];
        assert_eq!(f["algorithm"], "FNV-1a 64");
        assert!(f["covers"].as_array().is_some_and(|c| !c.is_empty()));
        assert_eq!(
            c["vehicle"]["scenario_name"].as_str().map(|s| s.is_empty()),
            Some(false)
        );
        let v = f["value"].as_str().expect("a value").to_string();
        assert_eq!(v.len(), 16, "{v}");
        v
    };
    let base = ["--scenario", "sim1-cascade", "--run-id", "r1"];
    let ours = fingerprint(&base);
    // Stable: the same contract twice is the same fingerprint.
    assert_eq!(fingerprint(&base), ours);
    // Negative controls: each key field changes it.
    for other in [
        vec!["--scenario", "sim1-cascade-ring", "--run-id", "r1"],
        vec!["--scenario", "sim1-cascade", "--run-id", "r2"],
        vec!["--scenario", "sim1-cascade"],
        vec![
            "--scenario",
            "sim1-cascade",
            "--run-id",
            "r1",
            "--mode",
            "realtime",
        ],
    ] {
        assert_ne!(fingerprint(&other), ours, "{other:?}");
    }
    let o = cohort(&[
        "schema",
        "--scenario",
        "sim1-cascade",
        "--vehicle",
        "3",
        "--run-id",
        "r1",
    ]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(&format!("fingerprint {ours} (FNV-1a 64")),
        "{}",
        text(&o)
    );
}

/// A vehicle's contract says whether cohort's agent runs the safety filter behind its law
/// and with what: the plant it predicts and the command components it may change (a car
/// only brakes). Without `[safety]` (the negative control) the filter is off and only the
/// body size is given.
#[test]
fn a_vehicles_contract_says_whether_the_safety_filter_runs_and_how() {
    let safety = |scenario: &str| -> serde_json::Value {
        let o = cohort(&["schema", "--json", "--scenario", scenario, "--vehicle", "1"]);
        assert!(o.status.success(), "{}", text(&o));
        let c: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        c["vehicle"]["safety"].clone()
    };
    assert_eq!(
        safety("crossing-car"),
        serde_json::json!({
            "filter": true, "distance": 0.2, "gain": 30.0, "radius": 1.0,
            "lookahead": 0.05, "predicts": "car_like", "changes": "v",
            "car": {"wheelbase": 0.3, "phi_max": 0.6, "phi_rate_max": 3.0, "steer_lag": 0.05}
        })
    );
    assert_eq!(
        safety("crossing"),
        serde_json::json!({
            "filter": true, "distance": 0.2, "gain": 500.0, "radius": 1.0,
            "lookahead": 0.05, "predicts": "unicycle", "changes": "v, w"
        })
    );
    for off in ["sim2-car", "crossing-car-unsafe"] {
        let s = safety(off);
        assert_eq!(s["filter"], false, "{off}: {s}");
        assert!(
            s.get("gain").is_none() && s.get("predicts").is_none(),
            "{off}: {s}"
        );
    }
    let o = cohort(&["schema", "--scenario", "crossing-car", "--vehicle", "2"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(
            "safety filter on: D = 0.2 m, gamma = 30 1/s, radius 1 m, lookahead 0.05 m, \
             predicts car_like, changes [v]"
        ),
        "{}",
        text(&o)
    );
    let o = cohort(&["schema", "--scenario", "sim2-car", "--vehicle", "2"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("safety filter off (body size D = 0.2 m)"),
        "{}",
        text(&o)
    );
}
