//! The Python package's look-ahead law and safety filter against cohort's own, over real
//! processes and iceoryx2 (the package in `python/`, in the venv `python/setup-venv.sh`
//! makes), in lockstep:
//!
//! * `sim2-car`: a Python look-ahead law (`cohort.examples.look_ahead`, the car's
//!   turning-radius floor from the contract's `turn_radius`) as vehicle 1, which hears the
//!   leader and is heard by 2 and 3, gives `trajectory.csv` and `events.csv` byte for
//!   byte as the in-process engine; the same law without its floor does not.
//! * `crossing`: a Python novel law with its boundary layer (`cohort.examples.novel`)
//!   as vehicle 3, which hears 1 and is heard by 4, its command through the package's
//!   safety filter (`cohort.safety`, the contract's `safety`), gives both files byte for
//!   byte, the filter having bitten for vehicle 3; the same agent with the filter off
//!   does not, and its pairs come closer than `D`.
//! * `crossing-car`: a Python look-ahead car (`cohort.examples.look_ahead`) as vehicle 3,
//!   which hears 1 and is heard by 4, its command through the package's filter on the
//!   car's own step (the contract's `safety.car`), gives both files byte for byte, the
//!   filter having bitten for vehicle 3; with the filter off it does not, nor with the
//!   unicycle's prediction in the car's place.
//! * What a byte-for-byte match proves: `sim2-car` with a gain that is no power of two
//!   (1.7), its vehicle 1 in Python byte for byte; the control, the same vehicle
//!   commanding as it should but broadcasting garbage, keeps its own rows and changes
//!   those of the vehicles that hear it.

use std::path::{Path, PathBuf};

use cohort_tests::python_agent::{PythonRun, in_process_reference, run_with_python};
use cohort_tests::{assert_no_shm, python, read, skip, summary, text, unique};

/// The venv's interpreter, or `None` after recording why the test cannot run here.
fn venv_python(test: &str) -> Option<PathBuf> {
    python().map_err(|why| skip(test, &why)).ok()
}

/// Whether `file` of the two run folders is the same bytes.
fn same(file: &str, a: &Path, b: &Path) -> bool {
    read(&a.join(file)) == read(&b.join(file))
}

/// The run and its agent ended well, the agent having acted at every tick.
fn assert_ran(run: &PythonRun, j: usize, ticks: u64) {
    assert!(
        run.launcher.status.success(),
        "the run: {}",
        text(&run.launcher)
    );
    let said = text(&run.agent);
    assert!(run.agent.status.success(), "the Python agent: {said}");
    assert!(
        said.contains(&format!("agent-{j} done: {ticks} ticks")),
        "{said}"
    );
}

/// Runs `scenario` with vehicle `j` left to `python <args>` and checks it ran to its end.
fn python_run(py: &Path, scenario: &str, j: usize, ticks: u64, args: &[&str]) -> PythonRun {
    let id = unique("pylaw");
    let run = run_with_python(py, scenario, j, &id, args);
    assert_ran(&run, j, ticks);
    assert_no_shm(&id);
    run
}

/// A Python agent of vehicle `J` whose law or filter is changed by `setup` (Python code
/// run on the contract `c`, the law `law` and the agent `agent` before the run).
fn perturbed(example: &str, setup: &str) -> String {
    format!(
        "import sys\n\
         from cohort.agent import Agent\n\
         from cohort.contract import parse_args_contract\n\
         from cohort.examples.{example} import make\n\
         args, c = parse_args_contract(sys.argv[1:], 'a perturbed agent')\n\
         law = make(c)\n\
         agent = Agent(c, law)\n\
         {setup}\n\
         s = agent.run()\n\
         print(f'agent-{{c.vehicle}} done: {{s.ticks}} ticks', file=sys.stderr)\n"
    )
}

/// What [`against_in_process`] leaves to check further: the in-process run, vehicle
/// `j`'s contract and the run with the perturbed agent (folders the caller removes).
struct Compared {
    reference: PathBuf,
    contract: serde_json::Value,
    perturbed: PathBuf,
}

/// Vehicle `j` of `scenario` left to `cohort.examples.<example>` gives `trajectory.csv`
/// and `events.csv` of the in-process run byte for byte; the same agent changed by
/// `setup` (see [`perturbed`]), the negative control, does not.
fn against_in_process(
    py: &Path,
    scenario: &str,
    j: usize,
    ticks: u64,
    example: &str,
    setup: &str,
) -> Compared {
    let reference = in_process_reference(scenario);
    let module = format!("cohort.examples.{example}");
    let run = python_run(py, scenario, j, ticks, &["-m", &module]);
    let contract: serde_json::Value =
        serde_json::from_slice(&read(&run.out.join(format!("external/agent-{j}.json"))))
            .expect("the contract is JSON");
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            same(file, &run.out, &reference),
            "{file} of {scenario} with a Python vehicle {j} differs from the in-process run"
        );
    }
    let _ = std::fs::remove_dir_all(&run.out);
    let script = perturbed(example, setup);
    let bad = python_run(py, scenario, j, ticks, &["-c", &script]);
    assert!(
        !same("trajectory.csv", &bad.out, &reference),
        "{scenario} with vehicle {j}'s agent changed by `{setup}` gave the in-process run"
    );
    Compared {
        reference,
        contract: contract["vehicle"].clone(),
        perturbed: bad.out,
    }
}

#[test]
fn a_python_look_ahead_car_replaces_vehicle_1_of_sim2_car_bit_for_bit() {
    let Some(py) =
        venv_python("a_python_look_ahead_car_replaces_vehicle_1_of_sim2_car_bit_for_bit")
    else {
        return;
    };
    // The negative control: the same law without the car's floor (L.4).
    let c = against_in_process(
        &py,
        "sim2-car",
        1,
        20001,
        "look_ahead",
        "law.turn_radius = 0.0",
    );
    assert_car_floor(&c.contract);
    let _ = std::fs::remove_dir_all(&c.reference);
    let _ = std::fs::remove_dir_all(&c.perturbed);
}

/// The rows of each vehicle (the leader is 0) in a run folder's `trajectory.csv`.
fn rows_by_vehicle(out: &Path) -> std::collections::BTreeMap<usize, Vec<String>> {
    let text = String::from_utf8_lossy(&read(&out.join("trajectory.csv"))).into_owned();
    let mut by = std::collections::BTreeMap::<usize, Vec<String>>::new();
    for line in text.lines().skip(1) {
        let vehicle = line.split(',').nth(2).and_then(|v| v.parse().ok());
        by.entry(vehicle.expect("a vehicle column"))
            .or_default()
            .push(line.to_string());
    }
    by
}

/// `sim2-car` with a law gain that is no power of two (1.7 instead of 2.0; L = 0.3), so
/// that a law's operations in another order would not round the same by chance.
fn sim2_car_odd_gain() -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sim2-car.toml"),
    )
    .expect("scenarios/sim2-car.toml");
    let odd = text.replacen("gain = 2.0 ", "gain = 1.7 ", 1);
    assert_ne!(odd, text, "sim2-car.toml has no `gain = 2.0`");
    let dir = cohort_tests::scratch("odd-gain");
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    let path = dir.join("sim2-car.toml");
    std::fs::write(&path, odd).expect("writing the scenario");
    path
}

#[test]
fn a_python_vehicle_that_broadcasts_garbage_changes_the_vehicles_that_hear_it() {
    let Some(py) =
        venv_python("a_python_vehicle_that_broadcasts_garbage_changes_the_vehicles_that_hear_it")
    else {
        return;
    };
    let scenario = sim2_car_odd_gain();
    let scenario = scenario.to_str().expect("a UTF-8 path");
    let reference = in_process_reference(scenario);
    // Vehicle 1 hears the leader and is heard by 2 and 3: its law, gain 1.7, byte for byte.
    let good = python_run(
        &py,
        scenario,
        1,
        20001,
        &["-m", "cohort.examples.look_ahead"],
    );
    for file in ["trajectory.csv", "events.csv"] {
        assert!(
            same(file, &good.out, &reference),
            "{file} with a Python vehicle 1 (gain 1.7) differs from the in-process run"
        );
    }
    let script = perturbed(
        "look_ahead",
        "law.broadcast = lambda own: [7.0, -3.0, 1000.0, 0.5]",
    );
    let bad = python_run(&py, scenario, 1, 20001, &["-c", &script]);
    let (want, got) = (rows_by_vehicle(&reference), rows_by_vehicle(&bad.out));
    // Vehicle 1 hears only the leader: its own command, and rows, are right.
    assert!(got[&1] == want[&1], "vehicle 1's own rows changed");
    for j in [2, 3] {
        assert!(
            got[&j] != want[&j],
            "vehicle {j} hears vehicle 1's garbage and still matched"
        );
    }
    for out in [&reference, &good.out, &bad.out] {
        let _ = std::fs::remove_dir_all(out);
    }
}

/// The `safety-on` rows of `events.csv` for vehicle `j` (detail `vehicle=<j>`: the filter
/// started to bite).
fn safety_on(out: &Path, j: usize) -> usize {
    let events = String::from_utf8_lossy(&read(&out.join("events.csv"))).into_owned();
    events
        .lines()
        .filter(|l| {
            l.contains("safety-on")
                && l.split(',')
                    .any(|f| f.trim_matches('"') == format!("vehicle={j}"))
        })
        .count()
}

#[test]
fn a_python_vehicle_with_the_safety_filter_replaces_vehicle_3_of_crossing_bit_for_bit() {
    let Some(py) = venv_python(
        "a_python_vehicle_with_the_safety_filter_replaces_vehicle_3_of_crossing_bit_for_bit",
    ) else {
        return;
    };
    // The negative control: the same agent with its filter off.
    let c = against_in_process(&py, "crossing", 3, 25001, "novel", "agent.safety = None");
    // The filter bit for vehicle 3 (else the comparison would not see it), and not with
    // it off.
    assert!(
        safety_on(&c.reference, 3) > 0,
        "the filter never bit for vehicle 3"
    );
    assert_eq!(safety_on(&c.perturbed, 3), 0, "vehicle 3's filter was off");
    // Without vehicle 3's half of the barrier condition its pairs come closer than D
    // (measured: 2 and 3 at 0.185 m, 59 ticks), with it never.
    let closer = |out: &Path| summary(out)["ticks_closer_than_body"].as_u64();
    assert_eq!(closer(&c.reference), Some(0));
    assert!(closer(&c.perturbed) > Some(0), "{}", summary(&c.perturbed));
    assert_filter_on(&c.contract["safety"]);
    let _ = std::fs::remove_dir_all(&c.reference);
    let _ = std::fs::remove_dir_all(&c.perturbed);
}

#[test]
fn a_python_car_with_the_safety_filter_replaces_vehicle_3_of_crossing_car_bit_for_bit() {
    let Some(py) = venv_python(
        "a_python_car_with_the_safety_filter_replaces_vehicle_3_of_crossing_car_bit_for_bit",
    ) else {
        return;
    };
    // The negative control: the same agent with its filter off.
    let c = against_in_process(
        &py,
        "crossing-car",
        3,
        25001,
        "look_ahead",
        "agent.safety = None",
    );
    assert!(
        safety_on(&c.reference, 3) > 0,
        "the filter never bit for vehicle 3"
    );
    assert_eq!(safety_on(&c.perturbed, 3), 0, "vehicle 3's filter was off");
    assert_eq!(c.contract["safety"]["predicts"], "car_like");
    assert_eq!(
        c.contract["safety"]["car"],
        serde_json::json!({
            "wheelbase": 0.3, "phi_max": 0.6, "phi_rate_max": 3.0, "steer_lag": 0.05
        })
    );
    // The other negative control: the filter on, predicting a unicycle (what the package
    // did before it knew cars) instead of the car's step.
    let script = perturbed(
        "look_ahead",
        "import dataclasses; agent.safety = dataclasses.replace(agent.safety, car=None)",
    );
    let unicycle = python_run(&py, "crossing-car", 3, 25001, &["-c", &script]);
    assert!(
        safety_on(&unicycle.out, 3) > 0,
        "the unicycle's filter never bit"
    );
    assert!(
        !same("trajectory.csv", &unicycle.out, &c.reference),
        "crossing-car with a unicycle's filter on vehicle 3 gave the in-process run"
    );
    for out in [&c.reference, &c.perturbed, &unicycle.out] {
        let _ = std::fs::remove_dir_all(out);
    }
}

/// A `sim2-car` vehicle's contract gives the car's floor, `wheelbase / tan(phi_max)` =
/// `0.3 / tan(0.6)` (to a last-bit tolerance: this side's JSON parser is not
/// guaranteed to round the 17 digits correctly; Python's is).
fn assert_car_floor(vehicle: &serde_json::Value) {
    let r_min = vehicle["turn_radius"].as_f64().unwrap_or(f64::NAN);
    assert!((r_min - 0.3 / 0.6f64.tan()).abs() < 1e-15, "{vehicle}");
}

/// `crossing`'s `[safety]` in the contract: on, with the keys the Python filter reads.
fn assert_filter_on(safety: &serde_json::Value) {
    assert!(!filter_off(safety), "{safety}");
    for (key, value) in [
        ("distance", 0.2),
        ("gain", 500.0),
        ("radius", 1.0),
        ("lookahead", 0.05),
    ] {
        assert_eq!(safety[key].as_f64(), Some(value), "{key} in {safety}");
    }
}

/// The contract's `safety` says the filter is off (null, or `"filter": false`).
fn filter_off(safety: &serde_json::Value) -> bool {
    safety.is_null() || safety["filter"] == false
}

/// Vehicle `j`'s part of `scenario`'s contract (`cohort schema --json`).
fn vehicle_contract(scenario: &str, j: &str) -> serde_json::Value {
    let o = cohort_tests::cohort(&["schema", "--json", "--scenario", scenario, "--vehicle", j]);
    assert!(o.status.success(), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    c["vehicle"].clone()
}

#[test]
fn the_contract_gives_the_filter_the_speed_limit_and_the_turning_radius() {
    let crossing = vehicle_contract("crossing", "3");
    assert_filter_on(&crossing["safety"]);
    assert_eq!(crossing["speed_limit"], serde_json::Value::Null);
    assert_eq!(crossing["turn_radius"], 0.0);
    let car = vehicle_contract("sim2-car", "1");
    assert_eq!(
        car["speed_limit"],
        serde_json::json!({"v_max": 1.5, "w_max": 1.5})
    );
    assert_car_floor(&car);
    // Negative controls: without [safety] the filter is off, a unicycle has no floor.
    let novel = vehicle_contract("sim2-novel", "2");
    assert!(filter_off(&novel["safety"]), "{novel}");
    assert_eq!(novel["turn_radius"], 0.0);
    assert!(filter_off(&car["safety"]), "{car}");
}
