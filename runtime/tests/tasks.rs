//! Each task driven alone from scripted inputs on the in-memory transport
//! (`cohort_runtime::testing`): no shared memory, no process, no other task. Every test
//! checks what a phase publishes (the recorder: writes) against the engine's steps
//! computed directly (the recorder: against the lockstep recorder's folder), with a
//! negative control that shows the check can fail: a phase not ready before its inputs
//! are in, a perturbed input giving another result, a refused command changing nothing.

use std::path::Path;

use cohort_engine::{
    AgentStep, LeaderStep, Model, Overrides, PlantStep, RuntimeChange, Stamped, TopologyCommand,
    TopologyStep, WriterTuning,
};
use cohort_ipc_schema::{
    Applied, Broadcast, Command, ControlRequest, ControlResponse, EventRecord, Frame, LeaderSample,
    Role, RunCommand, RunControl, SensorSample, Service, Topology, control, control_op,
    control_status, source,
};
use cohort_runtime::tasks::{
    AgentTask, LeaderTask, PlantTask, RecorderSetup, RecorderTask, TopologyTask,
};
use cohort_runtime::testing::{Capture, Feed, Harness, ready, step};
use cohort_runtime::wire::{self, CommandOut};
use cohort_runtime::{Ctx, End, Flow, Phase, Policies, Ready, Task};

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

/// Agent `j`'s task in lockstep on `h`, a feed of each of its inputs and a capture of
/// each of its outputs.
struct AgentRig {
    sensor: Feed<SensorSample>,
    leader: Feed<LeaderSample>,
    topo: Feed<Topology>,
    /// Per neighbour it may hear: its id and its broadcasts.
    neighbours: Vec<(usize, Feed<Broadcast>)>,
    commands: Capture<Command>,
    broadcasts: Capture<Broadcast>,
    task: AgentTask,
}

impl AgentRig {
    fn open(m: &Model, h: &Harness, j: usize) -> AgentRig {
        let wiring = cohort_runtime::Wiring::of(m);
        let neighbours = wiring
            .hears(j)
            .iter()
            .map(|&i| (i, h.feed(Service::Broadcast(i))))
            .collect();
        let ports = h.ports(Role::Agent(j), Policies::Lockstep);
        AgentRig {
            sensor: h.feed(Service::Sensor(j)),
            leader: h.feed(Service::Leader),
            topo: h.feed(Service::Topology),
            neighbours,
            commands: h.capture(Service::Command(j)),
            broadcasts: h.capture(Service::Broadcast(j)),
            task: AgentTask::open(m, &ports, j, m.dt()).expect("opening"),
        }
    }
}

#[test]
fn an_agent_commands_once_its_inputs_of_the_tick_are_in() {
    let m = model("sim1-cascade");
    let j = 2;
    let h = Harness::new(&m);
    let mut rig = AgentRig::open(&m, &h, j);
    let mut ctx = Ctx::unmetered();

    let plant = PlantStep::new(&m);
    let states = plant.states().to_vec();
    assert_eq!(
        ready(&mut rig.task, Phase::Broadcast, 0, &ctx),
        Ready::NotYet
    );
    rig.sensor
        .send(wire::sensor_msg(j, 0, 0.0, &states[j - 1], &[]));
    step(&mut rig.task, Phase::Broadcast, 0, &mut ctx);
    assert_eq!(rig.broadcasts.take().len(), 1);

    // Negative control: no leader, topology or neighbour yet.
    assert_eq!(ready(&mut rig.task, Phase::Command, 0, &ctx), Ready::NotYet);
    let lead = LeaderStep::new(&m).sample(0);
    rig.leader.send(wire::leader_msg(0, &lead));
    let topology_0 = topology(&m, 0);
    rig.topo.send(topology_0);
    let mut sent = Vec::new();
    for (i, feed) in &mut rig.neighbours {
        let values = AgentStep::new(&m, *i).broadcast(&states[*i - 1]);
        feed.send(wire::broadcast_msg(*i, 0, 0.0, values));
        sent.push((*i, values));
    }
    step(&mut rig.task, Phase::Command, 0, &mut ctx);
    let got = rig.commands.take();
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

/// `name` run for `ticks` ticks of its `dt`, every tick recorded, as CSV.
fn short_model(name: &str, ticks: u64) -> Model {
    let base = model(name);
    Model::load_with(
        name,
        &Overrides {
            duration: Some(ticks as f64 * base.dt()),
            record_every: Some(1),
            format: Some(cohort_scenario::OutputFormat::Csv),
            ..Overrides::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// What the recorder's producers publish for one tick.
struct TickSamples {
    /// The topology manager's events of the tick, published before its topology.
    events: Vec<EventRecord>,
    topology: Topology,
    leader: LeaderSample,
    applied: Applied,
    sensors: Vec<SensorSample>,
    commands: Vec<Command>,
}

/// Every tick's samples of a short run of `m`: the engine's leader, topology and plant,
/// the plant driven by scripted inputs that differ by vehicle and tick.
fn run_samples(m: &Model) -> Vec<TickSamples> {
    let n = m.vehicles();
    let leader = LeaderStep::new(m);
    let mut manager = TopologyStep::new(m);
    let mut plant = PlantStep::new(m);
    let mut out = Vec::new();
    for k in 0..=m.ticks() {
        let (active, events) = manager.at(k);
        let t = m.time(k);
        let inputs: Vec<[f64; 2]> = (1..=n)
            .map(|j| [0.1 * j as f64 + 0.01 * k as f64, -0.02 * j as f64])
            .collect();
        let mut applied = Applied {
            header: wire::header(source::PLANT, k, t),
            vehicles: n as u32,
            reserved: 0,
            saturations: 0,
            inputs: [[0.0; 2]; cohort_ipc_schema::MAX_VEHICLES],
        };
        applied.inputs[..n].copy_from_slice(&inputs);
        out.push(TickSamples {
            topology: wire::topology_msg(k, t, &active, events.len()),
            events: events
                .iter()
                .map(|e| wire::event_msg(source::TOPOLOGY, e, t).expect("an event"))
                .collect(),
            leader: wire::leader_msg(k, &leader.sample(k)),
            applied,
            sensors: (1..=n)
                .map(|j| wire::sensor_msg(j, k, t, &plant.states()[j - 1], &[]))
                .collect(),
            commands: (1..=n).map(|j| command(m, j, k, inputs[j - 1])).collect(),
        });
        plant
            .advance_with(&inputs, active.alive)
            .expect("no divergence");
    }
    out
}

/// The recorder's producers, scripted.
struct RecorderFeeds {
    events: Feed<EventRecord>,
    topology: Feed<Topology>,
    leader: Feed<LeaderSample>,
    applied: Feed<Applied>,
    sensors: Vec<Feed<SensorSample>>,
    commands: Vec<Feed<Command>>,
    clock: Feed<RunControl>,
}

impl RecorderFeeds {
    fn new(h: &Harness, n: usize) -> RecorderFeeds {
        RecorderFeeds {
            events: h.feed(Service::TopologyEvents),
            topology: h.feed(Service::Topology),
            leader: h.feed(Service::Leader),
            applied: h.feed(Service::Applied),
            sensors: (1..=n).map(|j| h.feed(Service::Sensor(j))).collect(),
            commands: (1..=n).map(|j| h.feed(Service::Command(j))).collect(),
            clock: h.feed(Service::Clock),
        }
    }

    /// One stream's sample of one tick: `stream` 0 the topology (after its events), 1 the
    /// leader, 2 the applied inputs, `3 + 2 (j-1)` vehicle `j`'s sensor sample, `4 + 2
    /// (j-1)` its command.
    fn send(&mut self, s: &TickSamples, stream: usize) {
        match stream {
            0 => {
                for e in &s.events {
                    self.events.send(*e);
                }
                self.topology.send(s.topology);
            }
            1 => self.leader.send(s.leader),
            2 => self.applied.send(s.applied),
            i if i % 2 == 1 => self.sensors[(i - 3) / 2].send(s.sensors[(i - 3) / 2]),
            i => self.commands[(i - 4) / 2].send(s.commands[(i - 4) / 2]),
        }
    }

    /// The stream of vehicle `j`'s sensor samples.
    fn sensor_stream(j: usize) -> usize {
        3 + 2 * (j - 1)
    }

    fn streams(n: usize) -> usize {
        3 + 2 * n
    }

    /// The plant's end of run after tick `last`.
    fn done(&mut self, m: &Model, last: u64) {
        self.clock.send(RunControl {
            header: wire::header(source::PLANT, last, m.time(last)),
            command: control::DONE,
            reserved: 0,
            arg: 0,
        });
    }
}

fn recorder(m: &Model, h: &Harness, policies: Policies, dir: &Path) -> RecorderTask {
    let setup = RecorderSetup {
        engine: "test",
        mode: "test",
        trajectory: true,
        writer: WriterTuning::default(),
        durable: false,
    };
    RecorderTask::open(m, &h.ports(Role::Recorder, policies), dir, setup).expect("opening")
}

/// The realtime driver's drain (`drive::realtime`): every tick from `next` on that is in
/// completely, skipping one that can no longer come in; the ticks recorded.
fn drain(task: &mut RecorderTask, next: &mut u64, last: u64, ctx: &mut Ctx) -> Vec<u64> {
    let mut recorded = Vec::new();
    while *next <= last {
        match ready(task, Phase::Record, *next, ctx) {
            Ready::Yes => {
                let flow = task
                    .process(Phase::Record, *next, ctx)
                    .unwrap_or_else(|e| panic!("recording tick {next}: {e:#}"));
                assert_eq!(flow, Flow::Next);
                recorded.push(*next);
            }
            Ready::NotYet => return recorded,
            Ready::Never => {}
        }
        *next += 1;
    }
    recorded
}

/// The rows of a run folder's `trajectory.csv` (the header line first).
fn trajectory(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv");
    text.lines().map(str::to_string).collect()
}

/// The folder the lockstep recorder writes from `samples`, every stream in tick order.
fn lockstep_folder(m: &Model, samples: &[TickSamples], dir: &Path) -> Vec<String> {
    let h = Harness::new(m);
    let n = m.vehicles();
    let mut feeds = RecorderFeeds::new(&h, n);
    let mut task = recorder(m, &h, Policies::Lockstep, dir);
    let mut ctx = Ctx::unmetered();
    for (k, s) in samples.iter().enumerate() {
        for stream in 0..RecorderFeeds::streams(n) {
            feeds.send(s, stream);
        }
        step(&mut task, Phase::Record, k as u64, &mut ctx);
    }
    feeds.done(m, m.ticks());
    assert_eq!(task.ready_to_finish(&ctx).ok(), Some(Ready::Yes));
    task.finish(&mut ctx, End::Done).expect("closing");
    trajectory(dir)
}

#[test]
fn the_recorder_hands_observers_each_row_it_writes_from_when_they_come() {
    let m = short_model("sim1-cascade", 12);
    let n = m.vehicles();
    let samples = run_samples(&m);
    let dir = tempfile::tempdir().expect("temp dir");
    let h = Harness::new(&m);
    let mut feeds = RecorderFeeds::new(&h, n);
    let mut task = recorder(&m, &h, Policies::Lockstep, dir.path());
    let mut ctx = Ctx::unmetered();
    let mut frames: Option<Capture<Frame>> = None;
    let mut events: Option<Capture<EventRecord>> = None;
    let mut seen = Vec::new();
    for (k, s) in samples.iter().enumerate() {
        // An observer comes at tick 3: nothing before it is kept for it.
        if k == 3 {
            frames = Some(h.capture(Service::Frame));
            events = Some(h.capture(Service::ObservedEvents));
        }
        for stream in 0..RecorderFeeds::streams(n) {
            feeds.send(s, stream);
        }
        step(&mut task, Phase::Record, k as u64, &mut ctx);
        if let Some(c) = &mut frames {
            seen.extend(c.take());
        }
    }
    feeds.done(&m, m.ticks());
    assert_eq!(task.ready_to_finish(&ctx).ok(), Some(Ready::Yes));
    task.finish(&mut ctx, End::Done).expect("closing");
    let rows = trajectory(dir.path());
    let ticks: Vec<u64> = seen.iter().map(|f| f.header.tick).collect();
    assert_eq!(ticks, (3..=m.ticks()).collect::<Vec<_>>());
    for f in &seen {
        assert_eq!(f.vehicles as usize, n);
        assert_eq!(f.last_tick, m.ticks());
        for j in 0..n {
            // The row of vehicle j+1 at this tick: x, y as trajectory.csv wrote them.
            let row = &rows[1 + f.header.tick as usize * (n + 1) + j + 1];
            let cells: Vec<&str> = row.split(',').collect();
            assert_eq!(cells[2], (j + 1).to_string());
            assert_eq!(
                cells[3],
                f.states[j][0].to_string(),
                "x of {j} at {}",
                f.header.tick
            );
            assert_eq!(cells[4], f.states[j][1].to_string());
        }
    }
    // The events of tick 0 came before the observer did; none after.
    assert!(events.expect("subscribed").take().is_empty());
    assert!(
        seen.iter()
            .all(|f| f.events == seen[0].events && f.events > 0)
    );
}

#[test]
fn the_realtime_recorder_reassembles_ticks_that_come_in_out_of_order() {
    let m = short_model("sim1-cascade", 12);
    let n = m.vehicles();
    let last = m.ticks();
    let samples = run_samples(&m);
    let dir = tempfile::tempdir().expect("temp dir");
    let want = lockstep_folder(&m, &samples, &dir.path().join("lockstep"));
    let per_tick = n + 1;
    assert_eq!(
        want.len(),
        1 + (last as usize + 1) * per_tick,
        "a header and a row per vehicle (the leader too) and tick"
    );

    // Realtime: each stream in its own tick order, but the streams lag each other by
    // different numbers of ticks (vehicle 2's sensor the most), so that later ticks of
    // one stream come in before earlier ticks of another.
    let h = Harness::new(&m);
    let mut feeds = RecorderFeeds::new(&h, n);
    let mut task = recorder(&m, &h, Policies::Realtime, &dir.path().join("realtime"));
    let mut ctx = Ctx::unmetered();
    let streams = RecorderFeeds::streams(n);
    let lag = |stream: usize| match stream {
        0 => 1,
        1 => 3,
        2 => 2,
        s if s == RecorderFeeds::sensor_stream(2) => 5,
        s => (s % 2) as u64,
    };
    let mut arrivals: Vec<(u64, usize, usize)> = (0..samples.len())
        .flat_map(|k| (0..streams).map(move |s| (k as u64 + lag(s), s, k)))
        .collect();
    // Within one arrival instant, the later streams first: ticks cross within it too.
    arrivals.sort_by_key(|&(at, s, _)| (at, std::cmp::Reverse(s)));
    let mut next = 0;
    let mut recorded = Vec::new();
    let mut instant = None;
    // Per stream: how many ticks it has delivered.
    let mut sent = vec![0u64; streams];
    let mut held_back = 0;
    for (at, s, k) in arrivals {
        if instant != Some(at) {
            recorded.extend(drain(&mut task, &mut next, last, &mut ctx));
            instant = Some(at);
        }
        feeds.send(&samples[k], s);
        sent[s] += 1;
        // Negative control: while vehicle 2's sensor sample of a tick lags, that tick is
        // not recorded, though every other stream has delivered it.
        let v2 = RecorderFeeds::sensor_stream(2);
        if next <= last && sent[v2] <= next && (0..streams).all(|x| x == v2 || sent[x] > next) {
            assert_eq!(ready(&mut task, Phase::Record, next, &ctx), Ready::NotYet);
            held_back += 1;
        }
    }
    assert!(held_back > 0, "the lagging stream held a tick back");
    recorded.extend(drain(&mut task, &mut next, last, &mut ctx));
    feeds.done(&m, last);
    task.serve(&ctx).expect("reading the clock");
    assert!(
        task.over(),
        "the plant's DONE is in and every tick recorded"
    );
    task.finish(&mut ctx, End::Done).expect("closing");

    // Each tick once, in tick order, with the very bytes of the lockstep recorder.
    assert_eq!(recorded, (0..=last).collect::<Vec<_>>());
    let got = trajectory(&dir.path().join("realtime"));
    assert_eq!(got, want);
    // Negative control: the rows are those of these samples, not of any others (the
    // inputs differ by tick, so a row of the wrong tick would differ).
    let mut shuffled = want.clone();
    shuffled.swap(1, 1 + per_tick);
    assert_ne!(shuffled, want);
    assert_ne!(got, shuffled);
}

#[test]
fn the_realtime_recorder_skips_a_tick_an_overflow_broke() {
    let m = short_model("sim1-cascade", 6);
    let n = m.vehicles();
    let last = m.ticks();
    let samples = run_samples(&m);
    let dir = tempfile::tempdir().expect("temp dir");
    let want = lockstep_folder(&m, &samples, &dir.path().join("lockstep"));

    let h = Harness::new(&m);
    let mut feeds = RecorderFeeds::new(&h, n);
    let mut task = recorder(&m, &h, Policies::Realtime, &dir.path().join("realtime"));
    let mut ctx = Ctx::unmetered();
    let broken = 3;
    for (k, s) in samples.iter().enumerate() {
        for stream in 0..RecorderFeeds::streams(n) {
            // Vehicle 3's sensor sample of tick 3 was overwritten before it was read.
            if !(k as u64 == broken && stream == RecorderFeeds::sensor_stream(3)) {
                feeds.send(s, stream);
            }
        }
    }
    let mut next = 0;
    let recorded = drain(&mut task, &mut next, last, &mut ctx);
    feeds.done(&m, last);
    assert_eq!(task.ready_to_finish(&ctx).ok(), Some(Ready::Yes));
    task.finish(&mut ctx, End::Done).expect("closing");

    // Every tick but the broken one, once each, in order; nothing invented for it.
    let expected: Vec<u64> = (0..=last).filter(|&k| k != broken).collect();
    assert_eq!(recorded, expected);
    let got = trajectory(&dir.path().join("realtime"));
    let rows: Vec<String> = want
        .iter()
        .filter(|row| !row.starts_with(&format!("{broken},")))
        .cloned()
        .collect();
    assert_eq!(
        rows.len(),
        want.len() - (n + 1),
        "tick {broken} had a row per vehicle"
    );
    assert_eq!(got, rows);
    // Negative control: the lockstep folder does have that tick's row.
    assert_ne!(got, want);
}

#[test]
fn a_realtime_recorder_waiting_for_a_late_stream_holds_no_more_than_its_buffers() {
    let buffer = cohort_ipc_schema::graph::RECORDER_BUFFER as u64;
    let m = short_model("sim1-cascade", 2 * buffer);
    let n = m.vehicles();
    let last = m.ticks();
    let samples = run_samples(&m);
    let dir = tempfile::tempdir().expect("temp dir");
    let h = Harness::new(&m);
    let mut feeds = RecorderFeeds::new(&h, n);
    let mut task = recorder(&m, &h, Policies::Realtime, dir.path());
    let mut ctx = Ctx::unmetered();
    let late = RecorderFeeds::sensor_stream(2);
    // Every stream but vehicle 2's sensor, tick by tick, while the recorder drains: it
    // can record nothing, since tick 0 is not complete.
    let mut next = 0;
    for s in &samples {
        for stream in (0..RecorderFeeds::streams(n)).filter(|&x| x != late) {
            feeds.send(s, stream);
        }
        assert!(drain(&mut task, &mut next, last, &mut ctx).is_empty());
    }
    // Then vehicle 2's whole stream at once.
    for s in &samples {
        feeds.send(s, late);
    }
    let recorded = drain(&mut task, &mut next, last, &mut ctx);
    // What it kept is the newest buffer's worth of every stream, as the transport's own
    // buffers would have: the ticks before are skipped, those after recorded in order.
    // (Unbounded queues would have recorded every tick: the ticks were all sent.)
    let first = last + 1 - buffer;
    assert_eq!(recorded, (first..=last).collect::<Vec<_>>());
    feeds.done(&m, last);
    task.finish(&mut ctx, End::Done).expect("closing");
    let rows = trajectory(dir.path()).len() - 1;
    assert_eq!(rows, buffer as usize * (n + 1));
}

/// A runtime-control request, as `cohort link` / `cohort vehicle` or the launcher send it.
fn request(op: u32, receiver: u32, sender: u32, vehicle: u32) -> ControlRequest {
    ControlRequest {
        header: wire::header(source::TOOL, 0, 0.0),
        op,
        receiver,
        sender,
        vehicle,
        // Set per request below.
        client: 0,
        sequence: 0,
    }
}

#[test]
fn the_topology_manager_applies_runtime_commands_from_the_next_tick_and_refuses_bad_ones() {
    let m = model("sim1-cascade");
    let h = Harness::new(&m);
    let mut out = h.capture::<Topology>(Service::Topology);
    let mut events = h.capture::<EventRecord>(Service::TopologyEvents);
    let mut lost = h.capture::<RunControl>(Service::Lost);
    let mut task =
        TopologyTask::open(&m, &h.ports(Role::Topology, Policies::Lockstep)).expect("opening");
    let mut requests_feed = h.feed::<ControlRequest>(Service::Requests);
    let mut answers_out = h.capture::<ControlResponse>(Service::Answers);
    let mut sent = 0u64;
    let mut ctx = Ctx::unmetered();
    let mut reference = TopologyStep::new(&m);
    // Without any command, for the negative control.
    let mut untouched = TopologyStep::new(&m);

    // Per batch: the requests served after tick `k`, each with the status and effective
    // tick the manager must answer, and the change the reference applies if accepted.
    let disable_2_1 = TopologyCommand::DisableLink {
        receiver: 2,
        sender: 1,
    };
    type Script = (u64, Vec<(ControlRequest, u32, u64, Option<RuntimeChange>)>);
    let script: Vec<Script> = vec![
        (
            4,
            vec![(
                request(control_op::DISABLE_LINK, 2, 1, 0),
                control_status::OK,
                5,
                Some(RuntimeChange::Command(disable_2_1)),
            )],
        ),
        (
            9,
            vec![
                // 2 <- 4 is in none of the scenario's graphs.
                (
                    request(control_op::DISABLE_LINK, 2, 4, 0),
                    control_status::NO_SUCH_LINK,
                    0,
                    None,
                ),
                (
                    request(control_op::DISABLE_VEHICLE, 0, 0, 9),
                    control_status::NO_SUCH_VEHICLE,
                    0,
                    None,
                ),
                (request(99, 0, 0, 0), control_status::BAD_REQUEST, 0, None),
                (
                    request(control_op::STATUS, 0, 0, 0),
                    control_status::OK,
                    0,
                    None,
                ),
            ],
        ),
        (
            14,
            vec![(
                request(control_op::VEHICLE_DIED, 0, 0, 4),
                control_status::OK,
                15,
                Some(RuntimeChange::VehicleLost(4)),
            )],
        ),
    ];
    let last = 19;
    let mut batches = script.into_iter().peekable();
    let mut published = Vec::new();
    for k in 0..=last {
        step(&mut task, Phase::Publish, k, &mut ctx);
        let (want, happened) = reference.at(k);
        let got = out.take();
        assert_eq!(got.len(), 1);
        let t = got[0];
        assert_eq!(
            (
                t.header.tick,
                t.graph,
                t.epoch,
                t.links,
                t.leader_links,
                t.alive
            ),
            (
                k,
                want.graph,
                want.epoch,
                want.links,
                want.leader_links,
                want.alive
            ),
            "tick {k}"
        );
        assert_eq!(t.events as usize, happened.len(), "tick {k}");
        let records = events.take();
        let texts: Vec<(u64, String, String)> = records
            .iter()
            .map(|e| {
                let kind = e.kind().expect("kind").to_string();
                (e.header.tick, kind, e.detail().expect("detail").to_string())
            })
            .collect();
        let wanted: Vec<(u64, String, String)> = happened
            .iter()
            .map(|e| (e.tick, e.kind.to_string(), e.detail.clone()))
            .collect();
        assert_eq!(texts, wanted, "tick {k}'s events");
        published.push((t, untouched.at(k).0));

        let Some((_, requests)) = batches.next_if(|(at, _)| *at == k) else {
            continue;
        };
        let mut asked = Vec::new();
        for (req, _, _, _) in &requests {
            // Two clients taking turns, each counting its own requests.
            sent += 1;
            let req = ControlRequest {
                client: 7 + sent % 2,
                sequence: sent,
                ..*req
            };
            requests_feed.send(req);
            asked.push(req);
        }
        task.serve(&ctx).expect("serving");
        let answers = answers_out.take();
        assert_eq!(answers.len(), requests.len());
        for (((_, status, effective, change), req), answer) in
            requests.iter().zip(&asked).zip(&answers)
        {
            assert_eq!(
                (answer.status, answer.effective_tick),
                (*status, *effective),
                "the answer to {req:?}"
            );
            // Each answer names the request it answers.
            assert_eq!((answer.client, answer.sequence), (req.client, req.sequence));
            // The answer tells the topology in force now, whatever the outcome.
            assert_eq!(answer.links, t.links);
            assert_eq!(answer.alive, t.alive);
            if let Some(change) = change {
                reference
                    .apply(k, *change)
                    .expect("the reference accepts it");
            }
        }
        // Clients repeat a request until answered: a repeat gets the same answer again and
        // is not applied twice (the reference, which applied each once, keeps matching).
        for req in &asked {
            requests_feed.send(*req);
        }
        task.serve(&ctx).expect("serving the repeats");
        assert_eq!(answers_out.take(), answers, "the repeats' answers");
    }
    assert!(batches.next().is_none(), "every batch was served");

    // The link 2 <- 1 is down from tick 5 on, not before; vehicle 4 is gone from 15.
    let link = |k: usize| wire::active_topology(&published[k].0).link(2, 1);
    assert!(link(4) && !link(5) && !link(last as usize));
    let alive = |k: usize| wire::active_topology(&published[k].0).is_alive(4);
    assert!(alive(14) && !alive(15));
    // The death's notice, as the plant, agents and recorder decode it.
    let notices: Vec<_> = lost.take().iter().map(RunCommand::of).collect();
    assert_eq!(
        notices,
        vec![Some(RunCommand::VehicleLost {
            tick: 15,
            vehicle: 4
        })]
    );
    // The refused requests changed nothing: ticks 10 to 14 are those of tick 9.
    for k in 10..=14 {
        assert_eq!(published[k].0.links, published[9].0.links, "tick {k}");
        assert_eq!(published[k].0.epoch, published[9].0.epoch, "tick {k}");
    }
    // Negative control: without the commands the topology differs from tick 5 on only.
    let same = |k: usize| published[k].0.links == published[k].1.links;
    assert!(same(4) && !same(5) && !same(12));
    assert_ne!(published[15].0.alive, published[15].1.alive);
}

/// One law family of the built-in scenarios, and a scenario that uses it.
struct Law {
    family: &'static str,
    scenario: &'static str,
    /// The agent driven (one that hears a neighbour, where the scenario has any).
    vehicle: usize,
    /// The safety filter must act on the command at least once in the ticks driven.
    filtered: bool,
}

const LAWS: [Law; 11] = [
    Law {
        family: "first-order (3.8)",
        scenario: "ex3.1-first-order",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "double integrator (3.20)",
        scenario: "ex3.2-double-integrator",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "single vehicle (Thm 4.4)",
        scenario: "single-vehicle",
        vehicle: 1,
        filtered: false,
    },
    Law {
        family: "cascade",
        scenario: "sim1-cascade",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "novel",
        scenario: "sim2-novel",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "car-like look-ahead",
        scenario: "sim2-car",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "cascade with exact torques",
        scenario: "sim3-exact",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "cascade with robust torques",
        scenario: "sim3-robust",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "novel with adaptive torques",
        scenario: "sim3-adaptive",
        vehicle: 2,
        filtered: false,
    },
    Law {
        family: "novel with the safety filter",
        scenario: "crossing",
        // Vehicle 3 starts within the filter's reach of another: it acts from tick 0.
        vehicle: 3,
        filtered: true,
    },
    Law {
        family: "car-like look-ahead with the safety filter",
        scenario: "crossing-car",
        // The filter first acts at 0.37 s, after the ticks driven: it runs, and passes
        // the law's command through.
        vehicle: 2,
        filtered: false,
    },
];

/// Ticks each law is driven for: enough for its internal states (estimators, adaptive
/// estimates, the filter's hold) to move away from their start.
const LAW_TICKS: u64 = 40;

/// Drives agent `law.vehicle` of `law`'s scenario through its task for [`LAW_TICKS`] ticks of a
/// closed loop (the engine's plant, leader and topology, every other vehicle by its own
/// engine step) and checks each command against `AgentStep::command` bit for bit.
/// Returns how many commands the safety filter changed, and how many commands a
/// reference fed a perturbed own state would have got equal (the negative control).
fn drive_law(law: &Law) -> (usize, usize) {
    let m = model(law.scenario);
    let n = m.vehicles();
    let j = law.vehicle;
    assert!((1..=n).contains(&j), "{}: vehicle {j}", law.family);
    let h = Harness::new(&m);
    let mut rig = AgentRig::open(&m, &h, j);
    let mut ctx = Ctx::unmetered();

    let mut plant = PlantStep::new(&m);
    let lead = LeaderStep::new(&m);
    let mut manager = TopologyStep::new(&m);
    let mut agents: Vec<AgentStep> = (1..=n).map(|i| AgentStep::new(&m, i)).collect();
    let mut sensed = Vec::new();
    let (mut filtered, mut equal_when_perturbed) = (0, 0);
    for k in 0..LAW_TICKS {
        let t = m.time(k);
        let states = plant.states().to_vec();
        let (active, events) = manager.at(k);
        let topology = wire::topology_msg(k, t, &active, events.len());
        let leader_msg = wire::leader_msg(k, &lead.sample(k));
        let leader_sample = wire::leader_sample(&leader_msg);
        let values: Vec<_> = (1..=n)
            .map(|i| agents[i - 1].broadcast(&states[i - 1]))
            .collect();

        cohort_engine::sense_for(&m, &states, j, &mut sensed);
        rig.sensor
            .send(wire::sensor_msg(j, k, t, &states[j - 1], &sensed));
        step(&mut rig.task, Phase::Broadcast, k, &mut ctx);
        let b = rig.broadcasts.take();
        assert_eq!(b.len(), 1, "{}: tick {k}", law.family);
        assert_eq!(b[0].values, values[j - 1], "{}: broadcast {k}", law.family);

        rig.leader.send(leader_msg);
        rig.topo.send(topology);
        for (i, feed) in &mut rig.neighbours {
            feed.send(wire::broadcast_msg(*i, k, t, values[*i - 1]));
        }
        step(&mut rig.task, Phase::Command, k, &mut ctx);
        let got = rig.commands.take();
        assert_eq!(got.len(), 1, "{}: tick {k}", law.family);

        let heard = |i: usize| Some(Stamped::new(k, values[i - 1]));
        let mut inputs = Vec::with_capacity(n);
        for (i, agent) in agents.iter_mut().enumerate() {
            cohort_engine::sense_for(&m, &states, i + 1, &mut sensed);
            if i + 1 == j {
                // The negative control: the same step from a state 1 mm off.
                let mut off = states[i];
                off[0] += 1e-3;
                let (perturbed, _) = agent.clone().command(
                    k,
                    &off,
                    Some(Stamped::new(k, &leader_sample)),
                    &active,
                    &heard,
                    &sensed,
                );
                equal_when_perturbed += usize::from(perturbed == got[0].input);
            }
            let (input, extras) = agent.command(
                k,
                &states[i],
                Some(Stamped::new(k, &leader_sample)),
                &active,
                &heard,
                &sensed,
            );
            if i + 1 == j {
                let c = &got[0];
                assert_eq!(
                    (c.header.tick, c.vehicle, c.kind),
                    (k, j as u32, wire::command_kind(&m)),
                    "{}: tick {k}",
                    law.family
                );
                // Bit for bit: `==` on f64 would let -0.0 pass for 0.0.
                assert_eq!(
                    c.input.map(f64::to_bits),
                    input.map(f64::to_bits),
                    "{}: the command of tick {k}",
                    law.family
                );
                assert_eq!(
                    c.extras.map(f64::to_bits),
                    extras.map(f64::to_bits),
                    "{}: the recorded internals of tick {k}",
                    law.family
                );
                assert_eq!(c.filter, agent.filtered(), "{}: tick {k}", law.family);
                assert_eq!(c.dropped, agent.dropped() + agent.stale());
                filtered += usize::from(c.filter != cohort_engine::FILTER_IDLE);
            }
            inputs.push(input);
        }
        plant
            .advance_with(&inputs, active.alive)
            .unwrap_or_else(|e| panic!("{}: {e}", law.family));
    }
    (filtered, equal_when_perturbed)
}

#[test]
fn every_law_family_commands_as_the_engine_step_bit_for_bit() {
    for law in &LAWS {
        let (filtered, equal_when_perturbed) = drive_law(law);
        assert_eq!(
            filtered > 0,
            law.filtered,
            "{} ({}): the safety filter acted on {filtered} of {LAW_TICKS} commands",
            law.family,
            law.scenario
        );
        // Negative control: the comparison tells commands apart, a reference fed a state
        // 1 mm off does not match the task on most ticks.
        assert!(
            equal_when_perturbed < LAW_TICKS as usize / 2,
            "{} ({}): a perturbed state matched {equal_when_perturbed} of {LAW_TICKS} commands",
            law.family,
            law.scenario
        );
    }
}

/// A scenario's law family: the law, its torque stage, whether the safety filter is on.
fn law_family(m: &Model) -> (&'static str, &'static str, bool) {
    use cohort_agents::{LawSpec, TorqueLaw, TorqueSpec};
    let torque = |t: &Option<TorqueSpec>| match t.as_ref().map(|t| &t.law) {
        None => "",
        Some(TorqueLaw::Exact) => "exact",
        Some(TorqueLaw::Robust { .. }) => "robust",
        Some(TorqueLaw::Adaptive { .. }) => "adaptive",
    };
    let (law, torque) = match &m.r.law {
        LawSpec::FirstOrder { .. } => ("first-order", ""),
        LawSpec::DoubleIntegrator { .. } => ("double-integrator", ""),
        LawSpec::SingleVehicle { .. } => ("single-vehicle", ""),
        LawSpec::Cascade { torque: t, .. } => ("cascade", torque(t)),
        LawSpec::Novel { torque: t, .. } => ("novel", torque(t)),
        LawSpec::LookAhead { .. } => ("look-ahead", ""),
    };
    (law, torque, m.r.safety.filter.is_some())
}

#[test]
fn the_law_table_covers_every_law_of_the_built_in_scenarios() {
    // Every `[law] kind` and `[law.torque] kind` a built-in scenario uses is one of the
    // table's scenarios' (so a new law family needs a row).
    let kinds = |name: &str| law_family(&model(name));
    let covered: std::collections::BTreeSet<_> = LAWS.iter().map(|l| kinds(l.scenario)).collect();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("the scenarios folder") {
        let path = entry.expect("an entry").path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let name = path.file_stem().and_then(|s| s.to_str()).expect("a name");
        assert!(
            covered.contains(&kinds(name)),
            "{name}: its law {:?} has no row in LAWS",
            kinds(name)
        );
        seen += 1;
    }
    assert!(seen >= LAWS.len(), "the scenarios were found: {seen}");
    // Negative control: a table without the car-like row misses sim2-car.
    let without: std::collections::BTreeSet<_> = LAWS
        .iter()
        .filter(|l| l.scenario != "sim2-car")
        .map(|l| kinds(l.scenario))
        .collect();
    assert!(!without.contains(&kinds("sim2-car")));
}
