//! Each task driven alone from scripted inputs on the in-memory transport
//! (`cohort_runtime::testing`): no shared memory, no process, no other task. Every test
//! checks what a phase publishes against the engine's steps computed directly, and that a
//! phase is not ready before its inputs are in (the negative control of each).

use cohort_engine::{AgentStep, LeaderStep, Model, Overrides, PlantStep, Stamped, TopologyStep};
use cohort_ipc_schema::{Broadcast, Command, LeaderSample, Role, SensorSample, Service, Topology};
use cohort_runtime::tasks::{AgentTask, LeaderTask, PlantTask, TopologyTask};
use cohort_runtime::testing::{Harness, ready, step};
use cohort_runtime::wire::{self, CommandOut};
use cohort_runtime::{Ctx, Phase, Policies, Ready};

fn model(name: &str) -> Model {
    Model::load_with(name, &Overrides::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// The topology of tick `k` as the topology manager computes it.
fn topology(m: &Model, k: u64) -> Topology {
    let mut manager = TopologyStep::new(m);
    let mut last = None;
    for tick in 0..=k {
        last = Some(manager.at(tick).0);
    }
    let active = last.expect("tick 0 at least");
    wire::topology_msg(k, m.time(k), &active, 0)
}

/// A command of vehicle `j` at tick `k` with input `u`.
fn command(m: &Model, j: usize, k: u64, u: [f64; 2]) -> Command {
    let out = CommandOut {
        kind: wire::command_kind(m),
        input: u,
        extras: [0.0; cohort_engine::EXTRA_LEN],
        dropped: 0,
        filter: 0,
    };
    wire::command_msg(j, k, m.time(k), &out)
}

#[test]
fn the_plant_senses_its_states_and_integrates_once_every_command_is_in() {
    let m = model("sim1-cascade");
    let n = m.vehicles();
    let h = Harness::new(&m);
    let mut sensors: Vec<_> = (1..=n)
        .map(|j| h.capture::<SensorSample>(Service::Sensor(j)))
        .collect();
    let mut topo = h.feed::<Topology>(Service::Topology);
    let mut commands: Vec<_> = (1..=n)
        .map(|j| h.feed::<Command>(Service::Command(j)))
        .collect();
    let mut task =
        PlantTask::open(&m, &h.ports(Role::Plant, Policies::Lockstep), false).expect("opening");
    let mut ctx = Ctx::unmetered();
    let mut reference = PlantStep::new(&m);

    step(&mut task, Phase::Sense, 0, &mut ctx);
    for (j, s) in sensors.iter_mut().enumerate() {
        let got = s.take();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].header.tick, 0);
        assert_eq!(got[0].state, reference.states()[j]);
    }

    // Negative control: neither the topology nor any command is in.
    assert_eq!(ready(&mut task, Phase::Actuate, 0, &ctx), Ready::NotYet);
    topo.send(topology(&m, 0));
    let inputs: Vec<[f64; 2]> = (1..=n).map(|j| [0.1 * j as f64, -0.05]).collect();
    for (j, c) in commands.iter_mut().enumerate().skip(1) {
        c.send(command(&m, j + 1, 0, inputs[j]));
    }
    // Every command but vehicle 1's: still not ready.
    assert_eq!(ready(&mut task, Phase::Actuate, 0, &ctx), Ready::NotYet);
    commands[0].send(command(&m, 1, 0, inputs[0]));
    step(&mut task, Phase::Actuate, 0, &mut ctx);
    step(&mut task, Phase::Sense, 1, &mut ctx);

    reference
        .advance_with(&inputs, topology(&m, 0).alive)
        .expect("no divergence");
    for (j, s) in sensors.iter_mut().enumerate() {
        let got = s.take();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].header.tick, 1);
        // Bit for bit: the task integrates with the engine's own step.
        assert_eq!(got[0].state, reference.states()[j], "vehicle {}", j + 1);
    }
}

#[test]
fn the_plant_does_not_wait_for_a_lost_vehicle() {
    let m = model("sim1-cascade");
    let n = m.vehicles();
    let h = Harness::new(&m);
    let mut topo = h.feed::<Topology>(Service::Topology);
    let mut commands: Vec<_> = (1..=n)
        .map(|j| h.feed::<Command>(Service::Command(j)))
        .collect();
    let mut task =
        PlantTask::open(&m, &h.ports(Role::Plant, Policies::Lockstep), false).expect("opening");
    let mut ctx = Ctx::unmetered();
    step(&mut task, Phase::Sense, 0, &mut ctx);
    topo.send(topology(&m, 0));
    for (j, c) in commands.iter_mut().enumerate().skip(1) {
        c.send(command(&m, j + 1, 0, [0.0, 0.0]));
    }
    assert_eq!(ready(&mut task, Phase::Actuate, 0, &ctx), Ready::NotYet);
    // Vehicle 1's process is gone: its command will not come.
    ctx.lost = 1;
    assert_eq!(ready(&mut task, Phase::Actuate, 0, &ctx), Ready::Yes);
}

#[test]
fn the_leader_publishes_the_reference_of_each_tick() {
    let m = model("sim1-cascade");
    let h = Harness::new(&m);
    let mut out = h.capture::<LeaderSample>(Service::Leader);
    let mut task =
        LeaderTask::open(&m, &h.ports(Role::Leader, Policies::Lockstep)).expect("opening");
    let mut ctx = Ctx::unmetered();
    let reference = LeaderStep::new(&m);
    for k in 0..5 {
        step(&mut task, Phase::Publish, k, &mut ctx);
    }
    let got = out.take();
    assert_eq!(got.len(), 5);
    for (k, s) in got.iter().enumerate() {
        let want = wire::leader_msg(k as u64, &reference.sample(k as u64));
        assert_eq!(s.header.tick, k as u64);
        assert_eq!(s.pose, want.pose);
        assert_eq!(s.vel, want.vel);
    }
    // Negative control: a different tick's sample differs.
    let other = wire::leader_msg(9, &reference.sample(9));
    assert_ne!(got[1].pose, other.pose);
}

#[test]
fn the_topology_manager_publishes_the_links_in_force() {
    let m = model("sim3-switching");
    let h = Harness::new(&m);
    let mut out = h.capture::<Topology>(Service::Topology);
    let mut task =
        TopologyTask::open(&m, &h.ports(Role::Topology, Policies::Lockstep)).expect("opening");
    let mut ctx = Ctx::unmetered();
    let mut reference = TopologyStep::new(&m);
    let ticks = m.ticks().min(4000);
    for k in 0..ticks {
        step(&mut task, Phase::Publish, k, &mut ctx);
    }
    let got = out.take();
    assert_eq!(got.len() as u64, ticks);
    let mut graphs = std::collections::BTreeSet::new();
    for (k, t) in got.iter().enumerate() {
        let want = wire::topology_msg(k as u64, m.time(k as u64), &reference.at(k as u64).0, 0);
        assert_eq!(
            (t.header.tick, t.graph, t.links),
            (k as u64, want.graph, want.links)
        );
        graphs.insert(t.graph);
    }
    // The switching scenario switches: more than one graph is in force over the run.
    assert!(graphs.len() > 1, "graphs in force: {graphs:?}");
}

#[test]
fn an_agent_commands_once_its_inputs_of_the_tick_are_in() {
    let m = model("sim1-cascade");
    let j = 2;
    let h = Harness::new(&m);
    let wiring = cohort_runtime::Wiring::of(&m);
    let mut sensor = h.feed::<SensorSample>(Service::Sensor(j));
    let mut leader = h.feed::<LeaderSample>(Service::Leader);
    let mut topo = h.feed::<Topology>(Service::Topology);
    let mut neighbours: Vec<_> = wiring
        .hears(j)
        .iter()
        .map(|&i| (i, h.feed::<Broadcast>(Service::Broadcast(i))))
        .collect();
    let mut commands = h.capture::<Command>(Service::Command(j));
    let mut broadcasts = h.capture::<Broadcast>(Service::Broadcast(j));
    let ports = h.ports(Role::Agent(j), Policies::Lockstep);
    let mut task = AgentTask::open(&m, &ports, j, m.dt()).expect("opening");
    let mut ctx = Ctx::unmetered();

    let plant = PlantStep::new(&m);
    let states = plant.states().to_vec();
    assert_eq!(ready(&mut task, Phase::Broadcast, 0, &ctx), Ready::NotYet);
    sensor.send(wire::sensor_msg(j, 0, 0.0, &states[j - 1], &[]));
    step(&mut task, Phase::Broadcast, 0, &mut ctx);
    assert_eq!(broadcasts.take().len(), 1);

    // Negative control: no leader, topology or neighbour yet.
    assert_eq!(ready(&mut task, Phase::Command, 0, &ctx), Ready::NotYet);
    let lead = LeaderStep::new(&m).sample(0);
    leader.send(wire::leader_msg(0, &lead));
    let topology_0 = topology(&m, 0);
    topo.send(topology_0);
    let mut sent = Vec::new();
    for (i, feed) in &mut neighbours {
        let values = AgentStep::new(&m, *i).broadcast(&states[*i - 1]);
        feed.send(wire::broadcast_msg(*i, 0, 0.0, values));
        sent.push((*i, values));
    }
    step(&mut task, Phase::Command, 0, &mut ctx);
    let got = commands.take();
    assert_eq!(got.len(), 1);

    // The engine's agent step, computed directly from the same inputs.
    let mut reference = AgentStep::new(&m, j);
    let active = wire::active_topology(&topology_0);
    let heard = |i: usize| {
        sent.iter()
            .find(|(s, _)| *s == i)
            .map(|(_, b)| Stamped::new(0, *b))
    };
    let leader_sample = wire::leader_sample(&wire::leader_msg(0, &lead));
    let (input, _) = reference.command(
        0,
        &states[j - 1],
        Some(Stamped::new(0, &leader_sample)),
        &active,
        &heard,
        &[],
    );
    assert_eq!(got[0].input, input);
    assert_eq!((got[0].header.tick, got[0].vehicle), (0, j as u32));
}
