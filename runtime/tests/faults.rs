//! Fault injection in the in-process engine: each `faults-*` built-in behaves as its
//! header says, runtime commands take effect one tick after they arrive, the agents'
//! loss model delays by exactly `delay` ticks, and disabled vehicles hold or brake.

use std::path::Path;

use cohort_engine::{
    ActiveTopology, AgentStep, BRAKE_TIME, CommandError, LeaderStep, Model, Overrides, PlantStep,
    Summary, TopologyCommand, TopologyStep,
};
use cohort_runtime::{run_in_process, run_in_process_with};
use cohort_topology::OnVehicleLoss;

fn load(name: &str, overrides: Overrides) -> Model {
    Model::load_with(name, &overrides).unwrap_or_else(|e| panic!("{e}"))
}

/// A built-in's text with some lines replaced, as a user's edited copy.
fn variant(name: &str, edits: &[(&str, &str)]) -> Model {
    let b = cohort_scenario::builtin(name).expect("built-in exists");
    let mut text = b.toml.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    let loaded = cohort_scenario::parse(&text, &format!("variant of {name}")).expect("parses");
    Model::from_loaded(&loaded, &Overrides::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn run(m: &Model, dir: &Path) -> Summary {
    run_in_process(m, dir, &mut |_| {}).expect("run completes")
}

/// `trajectory.csv` as a header and rows of fields.
struct Csv {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).expect("csv");
        let mut lines = text.lines();
        let head = lines
            .next()
            .expect("header")
            .split(',')
            .map(str::to_owned)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(str::to_owned).collect())
            .collect();
        Csv { head, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.head))
    }

    fn num(&self, row: &[String], name: &str) -> f64 {
        row[self.col(name)].parse().expect("number")
    }

    /// `(t, max position error over the vehicles not marked lost)` per tick.
    fn max_error_per_tick(&self) -> Vec<(f64, f64)> {
        let lost = self.head.iter().position(|c| c == "lost");
        let (t, v, e) = (
            self.col("t"),
            self.col("vehicle"),
            self.col("position_error"),
        );
        let mut out: Vec<(f64, f64)> = Vec::new();
        for r in &self.rows {
            let time: f64 = r[t].parse().expect("t");
            if r[v] == "0" {
                out.push((time, 0.0));
                continue;
            }
            if lost.is_some_and(|c| r[c] == "1") {
                continue;
            }
            let last = out.last_mut().expect("leader row first");
            last.1 = last.1.max(r[e].parse().expect("error"));
        }
        out
    }
}

fn events(dir: &Path) -> Vec<(u64, String, String)> {
    let text = std::fs::read_to_string(dir.join("events.csv")).expect("events.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let mut parts = l.splitn(4, ',');
            let tick = parts.next().expect("tick").parse().expect("tick number");
            let _t = parts.next();
            let kind = parts.next().expect("kind").to_owned();
            let detail = parts.next().expect("detail").trim_matches('"').to_owned();
            (tick, kind, detail)
        })
        .collect()
}

fn max_over(e: &[(f64, f64)], from: f64, to: f64) -> f64 {
    e.iter()
        .filter(|(t, _)| (from..to).contains(t))
        .map(|&(_, x)| x)
        .fold(0.0, f64::max)
}

fn at(e: &[(f64, f64)], t: f64) -> f64 {
    e.iter()
        .find(|(s, _)| (s - t).abs() < 1e-9)
        .expect("tick at t")
        .1
}

#[test]
fn link_outage_errors_rise_then_recover() {
    let m = load("faults-link-outage", Overrides::default());
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run(&m, dir.path());
    assert!(
        s.bound_met,
        "{:?} {}",
        s.final_errors, s.max_position_error_after_settle
    );
    let e = Csv::read(&dir.path().join("trajectory.csv")).max_error_per_tick();
    let before = at(&e, 8.0);
    let during = max_over(&e, 8.0, 11.0);
    let after = max_over(&e, 25.0, 30.001);
    eprintln!("outage: e(8) = {before}, max on [8, 11) = {during}, max from 25 s = {after}");
    assert!(during > 2.0 * before, "{during} vs {before}");
    assert!(during > 10.0 * s.tolerance, "{during}");
    assert!(after < s.tolerance, "{after}");
    // The fault-free run falls through the same three seconds.
    let free = variant(
        "faults-link-outage",
        &[(
            "[[faults.events]]\nat = 8.0",
            "[[faults.events]]\nat = 80.0",
        )],
    );
    let free_dir = tempfile::tempdir().expect("temp dir");
    run(&free, free_dir.path());
    let ef = Csv::read(&free_dir.path().join("trajectory.csv")).max_error_per_tick();
    assert!(
        at(&ef, 11.0) < 0.05 * during,
        "{} vs {during}",
        at(&ef, 11.0)
    );
    assert_eq!(at(&ef, 8.0), before, "identical up to the outage");

    // Events: the outage and the connectivity verdicts (window 1 s, the default for a
    // fixed graph).
    let ev = events(dir.path());
    let find = |tick: u64, kind: &str| {
        ev.iter()
            .find(|(k, x, _)| *k == tick && x == kind)
            .map(|(_, _, d)| d.clone())
            .unwrap_or_else(|| panic!("no {kind} at {tick}: {ev:?}"))
    };
    assert_eq!(find(8000, "link-down"), "link=1<-0 cause=event");
    assert_eq!(find(11000, "link-up"), "link=1<-0");
    assert!(find(8000, "connectivity").starts_with("spanning_tree=false union_spanning_tree=true"));
    assert!(
        find(8999, "connectivity").starts_with("spanning_tree=false union_spanning_tree=false")
    );
    assert!(find(11000, "connectivity").starts_with("spanning_tree=true union_spanning_tree=true"));
    // summary.json: the faults as structured entries, and the time connected.
    assert_eq!(s.faults.len(), 2, "{:?}", s.faults);
    assert_eq!(s.faults[0].tick, 8000);
    assert_eq!(s.faults[0].kind, "link-down");
    let f = s.fraction_connected.expect("recorded");
    assert!((f - 27001.0 / 30001.0).abs() < 1e-12, "{f}");
    assert!((s.longest_disconnected_s.expect("recorded") - 3.0).abs() < 1e-9);
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("summary.json")).expect("summary"),
    )
    .expect("JSON");
    assert_eq!(json["faults"][0]["kind"], "link-down");
    assert_eq!(json["faults"][0]["t"], 8.0);
    assert_eq!(json["faults"][1]["detail"], "link=1<-0");
    assert!(json["fraction_connected"].as_f64().is_some());
    assert_eq!(json["lost_vehicles"], serde_json::json!([]));
    // No vehicle can be lost: no `lost` column.
    let csv = Csv::read(&dir.path().join("trajectory.csv"));
    assert!(!csv.head.iter().any(|c| c == "lost"));
}

#[test]
fn vehicle_loss_survivors_converge_and_the_lost_one_is_marked() {
    let m = load("faults-vehicle-loss", Overrides::default());
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run(&m, dir.path());
    assert!(
        s.bound_met,
        "{} {}",
        s.max_position_error_after_settle, s.max_heading_error_after_settle
    );
    eprintln!(
        "vehicle loss: survivors after 12 s: {} m, {} rad",
        s.max_position_error_after_settle, s.max_heading_error_after_settle
    );
    assert_eq!(s.lost_vehicles, vec![5]);
    assert_eq!(s.faults.len(), 1);
    assert_eq!(s.faults[0].kind, "vehicle-disabled");
    assert_eq!(s.faults[0].tick, 8000);
    assert_eq!(s.faults[0].detail, "vehicle=5 cause=event on_disable=brake");
    assert_eq!(s.fraction_connected, Some(1.0));
    let csv = Csv::read(&dir.path().join("trajectory.csv"));
    let lost = csv.col("lost");
    assert_eq!(
        csv.head[lost - 1],
        "heading_error",
        "lost right after heading_error"
    );
    assert_eq!(
        csv.head[lost + 1],
        "zeta1",
        "before the law's extra columns"
    );
    let (t, v) = (csv.col("t"), csv.col("vehicle"));
    let mut fives = 0;
    for r in &csv.rows {
        let time: f64 = r[t].parse().expect("t");
        let want = if r[v] == "5" && time >= 8.0 { "1" } else { "0" };
        assert_eq!(r[lost], want, "t = {time}, vehicle {}", r[v]);
        if r[v] == "5" && time >= 8.0 {
            fives += 1;
            // Braked: the kinematic unicycle gets (0, 0) and stands still.
            assert_eq!((csv.num(r, "v"), csv.num(r, "w")), (0.0, 0.0));
        }
    }
    assert_eq!(fives, 17001);
    // Vehicle 5 alone is far off its slot by the end, and that is not in the errors.
    let last = csv.rows.last().expect("rows");
    assert_eq!(last[v], "5");
    assert!(csv.num(last, "position_error") > 1.0);
    assert!(s.final_errors.max_position_error < s.tolerance);
}

#[test]
fn random_links_follow_the_seed() {
    let short = |seed| Overrides {
        seed: Some(seed),
        duration: Some(20.0),
        ..Overrides::default()
    };
    let trajectory = |seed| {
        let dir = tempfile::tempdir().expect("temp dir");
        let s = run(&load("faults-random-links", short(seed)), dir.path());
        let text = std::fs::read_to_string(dir.path().join("trajectory.csv")).expect("csv");
        (s, text)
    };
    let (s0, a) = trajectory(0);
    let (_, b) = trajectory(0);
    let (s7, c) = trajectory(7);
    assert!(a == b, "same seed, same trajectory.csv");
    assert!(a != c, "another seed, another trajectory.csv");
    assert_ne!(s0.faults, s7.faults);
    let f = s0.fraction_connected.expect("recorded");
    assert!(f > 0.0 && f < 1.0, "{f}");
    assert!(s0.link_drops > 0);
    assert!(s0.bound_met, "{}", s0.max_position_error_after_settle);
}

#[test]
fn random_links_meet_their_check() {
    let m = load("faults-random-links", Overrides::default());
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run(&m, dir.path());
    eprintln!(
        "random links: fraction_connected {:?}, longest {:?} s, {} drops, after 15 s: {} m, {} rad",
        s.fraction_connected,
        s.longest_disconnected_s,
        s.link_drops,
        s.max_position_error_after_settle,
        s.max_heading_error_after_settle
    );
    assert!(s.bound_met);
    let f = s.fraction_connected.expect("recorded");
    assert!(f > 0.0 && f < 1.0, "{f}");
    // Every link fails and comes back: down and up events in pairs (or still down).
    let downs = s.faults.iter().filter(|f| f.kind == "link-down").count();
    let ups = s.faults.iter().filter(|f| f.kind == "link-up").count();
    assert!(
        downs >= ups && downs - ups <= 9 && ups > 10,
        "{downs} {ups}"
    );
    assert!(
        s.faults
            .iter()
            .all(|f| !f.detail.contains("cause=") || f.detail.ends_with("cause=random"))
    );
}

#[test]
fn a_runtime_command_takes_effect_at_the_next_tick() {
    let overrides = Overrides {
        duration: Some(6.0),
        ..Overrides::default()
    };
    let m = load("sim1-cascade", overrides);
    let plain = tempfile::tempdir().expect("temp dir");
    run(&m, plain.path());
    let cut = tempfile::tempdir().expect("temp dir");
    let s = run_in_process_with(
        &m,
        cut.path(),
        &mut |k, topo| {
            if k == 3000 {
                topo.command(
                    k,
                    TopologyCommand::DisableLink {
                        receiver: 1,
                        sender: 0,
                    },
                )
                .expect("a link of the graph");
            }
            if k == 4000 {
                topo.command(
                    k,
                    TopologyCommand::EnableLink {
                        receiver: 1,
                        sender: 0,
                    },
                )
                .expect("a link of the graph");
            }
        },
        &mut |_| {},
    )
    .expect("runs");
    let ev = events(cut.path());
    let kinds: Vec<(u64, &str, &str)> = ev
        .iter()
        .filter(|(_, k, _)| k != "warning")
        .map(|(t, k, d)| (*t, k.as_str(), d.as_str()))
        .collect();
    assert_eq!(
        kinds,
        [
            (0, "switch", "graph=G spanning_tree=true"),
            (
                0,
                "connectivity",
                "spanning_tree=true union_spanning_tree=true window=1s"
            ),
            (3001, "command", "disable link=1<-0"),
            (3001, "link-down", "link=1<-0 cause=command"),
            (
                3001,
                "connectivity",
                "spanning_tree=false union_spanning_tree=true window=1s unreachable=1,2,3,4,5"
            ),
            // The 1 s window (ticks 3001..=4000) now holds the outage only.
            (
                4000,
                "connectivity",
                "spanning_tree=false union_spanning_tree=false window=1s unreachable=1,2,3,4,5 \
                 union_unreachable=1,2,3,4,5"
            ),
            (4001, "command", "enable link=1<-0"),
            (4001, "link-up", "link=1<-0"),
            (
                4001,
                "connectivity",
                "spanning_tree=true union_spanning_tree=true window=1s"
            ),
        ],
        "{ev:?}"
    );
    assert_eq!(s.faults.len(), 4);
    assert_eq!(s.faults[0].tick, 3001);
    // The trajectories agree up to tick 3000 and differ from tick 3001 on (vehicle 1's
    // command there is computed without the leader).
    let a = std::fs::read_to_string(plain.path().join("trajectory.csv")).expect("csv");
    let b = std::fs::read_to_string(cut.path().join("trajectory.csv")).expect("csv");
    let first_diff = a
        .lines()
        .zip(b.lines())
        .find(|(x, y)| x != y)
        .map(|(x, _)| {
            x.split(',')
                .next()
                .expect("tick")
                .parse::<u64>()
                .expect("tick")
        });
    assert_eq!(first_diff, Some(3001));
}

#[test]
fn runtime_commands_are_checked_and_vehicle_loss_is_reported() {
    let m = load(
        "faults-vehicle-loss",
        Overrides {
            duration: Some(1.0),
            ..Overrides::default()
        },
    );
    let mut topo = TopologyStep::new(&m);
    let (t0, _) = topo.at(0);
    assert_eq!(t0.alive, 0b11111);
    assert_eq!(
        topo.command(
            0,
            TopologyCommand::DisableLink {
                receiver: 3,
                sender: 2
            }
        ),
        Err(CommandError::NoSuchLink {
            receiver: 3,
            sender: 2,
            m: 5
        })
    );
    assert!(topo.command(0, TopologyCommand::DisableVehicle(6)).is_err());
    assert!(topo.command(0, TopologyCommand::DisableVehicle(0)).is_err());
    assert!(topo.vehicle_lost(0, 9).is_err());
    assert_eq!(topo.on_vehicle_loss(), OnVehicleLoss::Continue);
    assert_eq!(topo.vehicle_lost(0, 4), Ok(OnVehicleLoss::Continue));
    topo.command(0, TopologyCommand::DisableVehicle(2))
        .expect("exists");
    let (t1, ev) = topo.at(1);
    assert_eq!(t1.alive, 0b10101);
    assert_eq!(t1.epoch, t0.epoch + 1);
    let kinds: Vec<&str> = ev.iter().map(|e| e.kind).collect();
    assert_eq!(
        kinds,
        [
            "command",
            "vehicle-disabled",
            "vehicle-lost",
            "connectivity"
        ]
    );
    assert_eq!(ev[1].detail, "vehicle=2 cause=command on_disable=brake");
    assert_eq!(
        ev[2].detail,
        "vehicle=4 on_vehicle_loss=continue on_disable=brake"
    );
    // 5 hears only 4: with 4 gone it is cut off; 2 is dead and does not count.
    assert_eq!(
        ev[3].detail,
        "spanning_tree=false union_spanning_tree=false window=1s unreachable=5 union_unreachable=5"
    );
    let (t2, ev) = topo.at(2);
    assert_eq!(t2.epoch, t1.epoch);
    assert!(ev.is_empty());
}

#[test]
fn a_delayed_link_uses_the_broadcast_of_exactly_d_ticks_ago() {
    let m = variant(
        "sim1-cascade",
        &[(
            "[graph]",
            "[faults.loss]\ndelay = 0\nlinks = [{ link = \"2<-1\", delay = 3 }, { link = \"1<-0\", delay = 5 }]\n\n[graph]",
        )],
    );
    let mut plant = PlantStep::new(&m);
    let leader = LeaderStep::new(&m);
    let mut topology = TopologyStep::new(&m);
    let mut agents: Vec<AgentStep> = (1..=m.vehicles()).map(|j| AgentStep::new(&m, j)).collect();
    let mut sent: Vec<Vec<cohort_engine::Broadcast>> = Vec::new();
    for k in 0..40u64 {
        let (active, _) = topology.at(k);
        let sample = leader.sample(k);
        let states = plant.states().to_vec();
        let b: Vec<_> = agents
            .iter()
            .zip(&states)
            .map(|(a, x)| a.broadcast(x))
            .collect();
        sent.push(b.clone());
        let mut commands = Vec::new();
        for (j, a) in agents.iter_mut().enumerate() {
            let lead = Some(cohort_engine::Stamped::new(k, &sample));
            let heard = |i: usize| Some(cohort_engine::Stamped::new(k, b[i - 1]));
            commands.push(a.command(k, &states[j], lead, &active, &heard, &[]).0);
        }
        // 2 hears 1 three ticks late, and nothing before tick 3.
        let want = k.checked_sub(3).map(|s| sent[s as usize][0]);
        assert_eq!(agents[1].sample_used(1), want, "k = {k}");
        // 2 hears 5 without delay.
        assert_eq!(agents[1].sample_used(5), Some(b[4]), "k = {k}");
        // 1 uses the leader sample of five ticks ago.
        let lead = agents[0].leader_sample_used().map(|s| s.t);
        assert_eq!(
            lead,
            k.checked_sub(5).map(|s| leader.sample(s).t),
            "k = {k}"
        );
        plant.advance_with(&commands, active.alive).expect("finite");
    }
}

/// Runs a model for `ticks` ticks with vehicle 1 disabled from tick `from` on (the
/// other vehicles driven by their agents) and returns vehicle 1's states and inputs.
fn disabled_run(
    m: &Model,
    from: u64,
    ticks: u64,
) -> Vec<(cohort_engine::State, cohort_engine::Input)> {
    let mut plant = PlantStep::new(m);
    let leader = LeaderStep::new(m);
    let mut topology = TopologyStep::new(m);
    let mut agents: Vec<AgentStep> = (1..=m.vehicles()).map(|j| AgentStep::new(m, j)).collect();
    let mut out = Vec::new();
    for k in 0..ticks {
        if k == from {
            topology
                .command(k - 1, TopologyCommand::DisableVehicle(1))
                .expect("exists");
        }
        let (active, _): (ActiveTopology, _) = topology.at(k);
        let sample = leader.sample(k);
        let states = plant.states().to_vec();
        let b: Vec<_> = agents
            .iter()
            .zip(&states)
            .map(|(a, x)| a.broadcast(x))
            .collect();
        let mut commands = Vec::new();
        for (j, a) in agents.iter_mut().enumerate() {
            let lead = Some(cohort_engine::Stamped::new(k, &sample));
            let heard = |i: usize| Some(cohort_engine::Stamped::new(k, b[i - 1]));
            commands.push(a.command(k, &states[j], lead, &active, &heard, &[]).0);
        }
        let applied = plant.inputs(&commands, active.alive);
        out.push((states[0], applied[0]));
        plant.advance_with(&commands, active.alive).expect("finite");
    }
    out
}

#[test]
fn a_disabled_dynamic_vehicle_brakes_smoothly() {
    // sim3-exact without a torque limit: v and w decay as (1 - dt/T)^k.
    let m = load("sim3-exact", Overrides::default());
    assert!(m.r.torque_limit.is_none());
    let run = disabled_run(&m, 2000, 3001);
    let (x0, _) = run[2000];
    assert!(
        x0[3].abs() > 0.1 && x0[4].abs() > 0.01,
        "moving when disabled: {x0:?}"
    );
    let decay = (1.0 - m.dt() / BRAKE_TIME).powi(1000);
    let (x1, u1) = run[3000];
    for i in [3, 4] {
        let want = x0[i] * decay;
        assert!(
            (x1[i] - want).abs() < 1e-9 * x0[i].abs().max(1.0),
            "{i}: {} vs {want}",
            x1[i]
        );
    }
    // The recorded input is the brake, not the controller's command.
    let p = match m.r.model {
        cohort_plant::Model::DynamicUnicycle(p) => p,
        _ => unreachable!("sim3-exact is dynamic"),
    };
    let f = -p.m * x1[3] / BRAKE_TIME;
    let g = -p.inertia * x1[4] / (p.b * BRAKE_TIME);
    assert_eq!(u1, [p.r1 * (f + g) / 2.0, p.r2 * (f - g) / 2.0]);
}

#[test]
fn a_disabled_kinematic_vehicle_holds_its_last_command() {
    let m = variant(
        "sim1-cascade",
        &[("[graph]", "[faults]\non_disable = \"hold\"\n\n[graph]")],
    );
    let run = disabled_run(&m, 1000, 1500);
    let last_alive = run[999].1;
    for (x, u) in &run[1000..] {
        assert_eq!(*u, last_alive);
        let _ = x;
    }
    // Holding (v, w) drives a circle of radius v / w: the heading turns at w.
    let dth = run[1499].0[2] - run[1000].0[2];
    assert!((dth - last_alive[1] * 0.499).abs() < 1e-9, "{dth}");
}

#[test]
fn fault_free_scenarios_are_unchanged_by_the_fault_machinery() {
    // A lossless, empty plan gives the very same bytes as no [faults] at all.
    let overrides = Overrides {
        duration: Some(2.0),
        ..Overrides::default()
    };
    let m = load("sim2-novel", overrides.clone());
    let text = format!(
        "{}\n[faults]\n[faults.loss]\ndrop = 0.0\ndelay = 0\n",
        cohort_scenario::builtin("sim2-novel").expect("exists").toml
    );
    let loaded = cohort_scenario::parse(&text, "with faults").expect("parses");
    let f = Model::from_loaded(&loaded, &overrides).expect("resolves");
    let (a, b) = (
        tempfile::tempdir().expect("dir"),
        tempfile::tempdir().expect("dir"),
    );
    run(&m, a.path());
    run(&f, b.path());
    let read = |d: &Path| std::fs::read_to_string(d.join("trajectory.csv")).expect("csv");
    assert!(read(a.path()) == read(b.path()));
}

#[test]
fn a_lost_process_marks_its_vehicle_lost_from_the_next_tick() {
    // on_vehicle_loss = "continue" alone gives the `lost` column.
    let m = variant(
        "sim1-cascade",
        &[
            (
                "[graph]",
                "[faults]\non_vehicle_loss = \"continue\"\n\n[graph]",
            ),
            ("duration = 20.0", "duration = 3.0"),
            (
                "settle_time = 20.0            # at the end of the run",
                "settle_time = 3.0",
            ),
        ],
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let s = run_in_process_with(
        &m,
        dir.path(),
        &mut |k, topo| {
            if k == 1000 {
                assert_eq!(topo.vehicle_lost(k, 2), Ok(OnVehicleLoss::Continue));
            }
        },
        &mut |_| {},
    )
    .expect("runs");
    assert_eq!(s.lost_vehicles, vec![2]);
    assert_eq!(s.faults.len(), 1);
    assert_eq!(s.faults[0].tick, 1001);
    assert_eq!(s.faults[0].kind, "vehicle-lost");
    let csv = Csv::read(&dir.path().join("trajectory.csv"));
    let (tick, v, lost) = (csv.col("tick"), csv.col("vehicle"), csv.col("lost"));
    for r in &csv.rows {
        let k: u64 = r[tick].parse().expect("tick");
        let want = if r[v] == "2" && k >= 1001 { "1" } else { "0" };
        assert_eq!(r[lost], want, "tick {k}, vehicle {}", r[v]);
    }
}

/// A campaign's run (`Options::trajectory = false`) writes no `trajectory.csv` and has
/// the summary and the events of the recorded run: every statistic comes from every
/// tick, not from the written rows.
#[test]
fn a_run_without_trajectory_has_the_same_summary_and_events() {
    let m = load(
        "faults-random-links",
        Overrides {
            duration: Some(3.0),
            ..Overrides::default()
        },
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let (with, without) = (dir.path().join("with"), dir.path().join("without"));
    let a = run(&m, &with);
    let options = cohort_runtime::Options {
        trajectory: false,
        ..cohort_runtime::Options::default()
    };
    let b =
        cohort_runtime::run_in_process_opts(&m, &without, &options, &mut |_, _| {}, &mut |_| {})
            .expect("run completes");
    assert!(with.join("trajectory.csv").is_file());
    assert!(!without.join("trajectory.csv").exists());
    let same = |mut s: Summary| {
        s.wall_time_s = 0.0;
        s.ticks_per_second = 0.0;
        s
    };
    assert_eq!(same(a), same(b));
    assert_eq!(
        std::fs::read(with.join("events.csv")).unwrap(),
        std::fs::read(without.join("events.csv")).unwrap()
    );
}
