//! The realtime loop of each role (`--realtime`). Each process runs on its own [`Pacer`]
//! from the common origin `t = 0` (the launcher's `START` plus [`START_LEAD_NS`]) and uses
//! the newest sample it has:
//!
//! * plant (`plant_rate`, catching up after a stall so that simulated time keeps up with
//!   the wall clock): publishes every vehicle's sensor sample of tick `k`, takes the
//!   newest command of each vehicle (holding the last one), integrates one `dt`. A command
//!   carries the tick of the sensor sample it was computed from, so the plant measures the
//!   end-to-end time sensor published -> command received.
//! * agent (`agent_rate`): newest own state, leader sample, topology and neighbour
//!   broadcasts; a neighbour (or leader) sample older than `link_timeout` counts as lost
//!   and is left out of `e_j` (the link is cleared in the topology the law sees). The law's
//!   Euler step is the nominal control period `speed / agent_rate`, not the measured one:
//!   the thesis's discrete law has a fixed step, and a jittered step would only add noise.
//! * leader (`leader_rate`): the reference at the current simulated time.
//! * topology manager (`agent_rate`): steps the schedule through every plant tick passed
//!   and publishes only when the link set, graph or alive mask changes.
//! * recorder: a row per plant tick (sensor samples + the inputs the plant applied), the
//!   leader evaluated exactly at `t_k` (it is a pure function of time; the newest published
//!   sample would be up to a leader period old and bias the recorded error).

use std::collections::VecDeque;

use anyhow::Context;
use cohort_engine::{ActiveTopology, AgentRole, EXTRA_LEN, LeaderRole, Model, Outcome, PlantRole};
use cohort_engine::{RunWriter, TopologyRole};
use cohort_ipc_schema::{
    Applied, Broadcast, Command, EventRecord, LeaderSample, RunControl, SensorSample, Topology,
    control, names, process_index, source,
};

use super::{LinkAges, Pacer, Part, START_LEAD_NS, Sched, parse_cpus};
use crate::ipc::clock::monotonic_ns;
use crate::ipc::plant_ports::PlantPorts;
use crate::ipc::process::{CommonArgs, Handshake, header};
use crate::ipc::transport::{Kind, RECORDER_BUFFER, receive, send};
use crate::ipc::{Run, Sub, signals};

/// Subscriber buffer of a realtime consumer that only wants the newest sample.
const NEWEST: usize = 4;

/// `SCHED_FIFO` priorities: the plant above the controllers above the rest.
const PRIO_PLANT: i32 = 60;
const PRIO_AGENT: i32 = 50;
const PRIO_OTHER: i32 = 40;

fn sched(c: &CommonArgs, priority: Option<i32>) -> anyhow::Result<Sched> {
    let cpus = c.cpus.as_deref().map(parse_cpus).transpose()?;
    Ok(Sched::apply(priority, cpus.as_deref()))
}

/// Joins a realtime run.
fn join(c: &CommonArgs, role: &str, m: usize) -> anyhow::Result<Run> {
    Ok(Run::join_mode(&c.run_id, role, m, true)?)
}

fn origin(start: &RunControl) -> u64 {
    start.header.send_time_ns + START_LEAD_NS
}

/// Receives everything there is, keeping the newest.
fn newest<T: crate::ipc::transport::Ticked>(
    sub: &Sub<T>,
    name: &str,
    slot: &mut Option<T>,
) -> anyhow::Result<u64> {
    let mut n = 0;
    while let Some(v) = receive(sub, name)? {
        *slot = Some(v);
        n += 1;
    }
    Ok(n)
}

/// The plant's realtime loop.
pub fn plant(c: &CommonArgs, model: &Model) -> anyhow::Result<()> {
    let m = model.vehicles();
    let rt = model.r.realtime;
    let ticks = model.ticks();
    let run_id = c.run_id.as_str();
    let run = join(c, "plant", m)?;
    let handshake = Handshake::new(&run, process_index::PLANT)?;
    let mut sensors = Vec::with_capacity(m);
    let mut commands = Vec::with_capacity(m);
    for j in 1..=m {
        let s = names::sensor(run_id, j);
        sensors.push((run.publisher::<SensorSample>(&s, Kind::Sensor)?, s));
        let s = names::command(run_id, j);
        commands.push((run.subscriber::<Command>(&s, Kind::Command, NEWEST)?, s));
    }
    let topo_name = names::topology(run_id);
    let topology = run.subscriber::<Topology>(&topo_name, Kind::Topology, NEWEST)?;
    let ports = PlantPorts::open(&run)?;
    let granted = sched(c, Some(PRIO_PLANT))?;
    let start =
        handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!(
        vehicles = m,
        ticks,
        rate = rt.plant_rate,
        ?granted,
        "plant started (realtime)"
    );

    let mut pacer = Pacer::new(rt.plant_rate, origin(&start), true);
    let mut plant = PlantRole::new(model);
    let mut inputs = vec![[0.0; 2]; m];
    let mut last_cmd_tick: Vec<Option<u64>> = vec![None; m];
    let mut sent_ns = vec![0u64; ticks as usize + 1];
    let mut alive = u64::MAX;
    let mut e2e = super::Dist::new();
    let mut ages = LinkAges::default();
    let mut topo_slot: Option<Topology> = None;
    let mut diverged = false;
    let mut finished = false;
    for k in 0..=ticks {
        if pacer.wait().is_none() {
            break;
        }
        let t = model.time(k);
        if k % crate::ipc::transport::CLOCK_BATCH == 0 {
            ports.control(k, t, control::TICK, 0)?;
        }
        let now = monotonic_ns();
        sent_ns[k as usize] = now;
        for (j, (publisher, service)) in sensors.iter().enumerate() {
            let sample = SensorSample {
                header: header(source::PLANT, k, t),
                vehicle: (j + 1) as u32,
                alive: 1,
                state: plant.states()[j],
            };
            send(publisher, sample, service)?;
        }
        if newest(&topology, &topo_name, &mut topo_slot)? > 0
            && let Some(topo) = &topo_slot
        {
            alive = topo.alive;
        }
        // The newest command of each vehicle; without a new one the last is held.
        for (j, (subscriber, service)) in commands.iter().enumerate() {
            let mut slot = None;
            newest(subscriber, service, &mut slot)?;
            if let Some(cmd) = slot {
                let received = monotonic_ns();
                inputs[j] = cmd.input;
                ages.age(
                    &format!("vehicle/{} -> plant", j + 1),
                    received.saturating_sub(cmd.header.send_time_ns),
                );
                if last_cmd_tick[j] != Some(cmd.header.tick)
                    && let Some(&sent) = sent_ns.get(cmd.header.tick as usize)
                {
                    e2e.record_ns(received.saturating_sub(sent));
                    last_cmd_tick[j] = Some(cmd.header.tick);
                }
            }
        }
        ports.applied(&plant, k, t, &inputs, alive)?;
        if k < ticks
            && let Err(d) = plant.advance_with(&inputs, alive)
        {
            ports.diverged(&plant, k, t, &d)?;
            diverged = true;
            break;
        }
        finished = k == ticks;
    }
    if finished && !diverged {
        ports.control(ticks, model.time(ticks), control::DONE, plant.saturations())?;
    }
    let mut part = pacer.report("plant", rt.plant_rate, &granted);
    part.links = ages.figures();
    part.end_to_end = Some(e2e.figures());
    part.write(c.latency_out.as_deref())?;
    tracing::info!(misses = pacer.stats.misses, "plant done (realtime)");
    // Keep the ports up until the launcher stops us, so the recorder drains every sample.
    while !signals::stop_requested() && !handshake.stop_sent()? {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    Ok(())
}

/// One neighbour's broadcast service and the newest sample from it.
struct Neighbour {
    id: usize,
    link: String,
    sub: Sub<Broadcast>,
    name: String,
    latest: Option<Broadcast>,
}

/// An agent's realtime loop.
pub fn agent(c: &CommonArgs, model: &Model, j: usize, kind: u32) -> anyhow::Result<()> {
    let m = model.vehicles();
    let rt = model.r.realtime;
    let run_id = c.run_id.as_str();
    let run = join(c, &format!("agent-{j}"), m)?;
    let handshake = Handshake::new(&run, j)?;
    let mut role = AgentRole::new(model, j).with_control_period(rt.control_period());
    let sensor_name = names::sensor(run_id, j);
    let sensor = run.subscriber::<SensorSample>(&sensor_name, Kind::Sensor, NEWEST)?;
    let leader_name = names::leader(run_id);
    let leader = run.subscriber::<LeaderSample>(&leader_name, Kind::Leader, NEWEST)?;
    let topo_name = names::topology(run_id);
    let topology = run.subscriber::<Topology>(&topo_name, Kind::Topology, NEWEST)?;
    let mut neighbours = Vec::new();
    for i in role.listens_to() {
        let name = names::broadcast(run_id, i);
        neighbours.push(Neighbour {
            id: i,
            link: format!("vehicle/{i} -> vehicle/{j}"),
            sub: run.subscriber(&name, Kind::Broadcast, NEWEST)?,
            name,
            latest: None,
        });
    }
    let broadcast_name = names::broadcast(run_id, j);
    let broadcast = run.publisher::<Broadcast>(&broadcast_name, Kind::Broadcast)?;
    let command_name = names::command(run_id, j);
    let command = run.publisher::<Command>(&command_name, Kind::Command)?;
    let granted = sched(c, Some(PRIO_AGENT))?;
    let start =
        handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!(
        vehicle = j,
        rate = rt.agent_rate,
        ?granted,
        "agent started (realtime)"
    );

    let timeout_ns = (rt.link_timeout * 1e9) as u64;
    let leader_link = format!("leader -> vehicle/{j}");
    let sensor_link = format!("plant -> vehicle/{j}");
    // Two phases per period, every agent on the same deadlines: at the deadline (a little
    // after the plant's tick, so the sensor sample is fresh) take the own state and
    // broadcast it; a fifth of a period later, when every agent has broadcast, read the
    // neighbours and compute. Measured on sim2-novel, reading the neighbours in the same
    // instant as broadcasting left them a whole period old and tripled the error band.
    let plant_period = (1e9 / rt.plant_rate) as u64;
    let mut pacer = Pacer::new(rt.agent_rate, origin(&start) + plant_period / 4, false);
    let gather = pacer.period_ns() / 5;
    let mut ages = LinkAges::default();
    let (mut own, mut lead, mut topo) = (None, None, None);
    let mut lost = 0u64;
    let mut commands = 0u64;
    while let Some(n) = pacer.wait() {
        newest(&sensor, &sensor_name, &mut own)?;
        newest(&topology, &topo_name, &mut topo)?;
        // Nothing to control before the plant's first state and the first topology.
        let (Some(own), Some(topo)) = (own, topo) else {
            continue;
        };
        ages.age(
            &sensor_link,
            monotonic_ns().saturating_sub(own.header.send_time_ns),
        );
        let msg = Broadcast {
            header: header(j as u32, own.header.tick, own.header.sim_time),
            vehicle: j as u32,
            reserved: 0,
            values: role.broadcast(&own.state),
        };
        send(&broadcast, msg, &broadcast_name)?;
        if super::sleep_until(pacer.deadline(n) + gather).is_none() {
            break;
        }
        newest(&leader, &leader_name, &mut lead)?;
        for n in neighbours.iter_mut() {
            newest(&n.sub, &n.name, &mut n.latest)?;
        }
        let now = monotonic_ns();
        let age = |sent: u64| now.saturating_sub(sent);
        let mut active = ActiveTopology {
            graph: topo.graph,
            epoch: topo.epoch,
            links: topo.links,
            leader_links: topo.leader_links,
            alive: topo.alive,
        };
        // A link in force whose newest sample is too old (or missing) is left out of e_j
        // for this period, and counted.
        for i in role.hears(&active) {
            let Some(n) = neighbours.iter().find(|n| n.id == i) else {
                continue;
            };
            let fresh = n.latest.as_ref().is_some_and(|b| {
                let a = age(b.header.send_time_ns);
                ages.age(&n.link, a);
                a <= timeout_ns
            });
            if !fresh {
                ages.lost(&n.link);
                lost += 1;
                active.links[j - 1] &= !(1u64 << (i - 1));
            }
        }
        let leader_sample = match &lead {
            Some(l) if active.leader_links & (1 << (j - 1)) != 0 => {
                let a = age(l.header.send_time_ns);
                ages.age(&leader_link, a);
                if a > timeout_ns {
                    ages.lost(&leader_link);
                    lost += 1;
                    active.leader_links &= !(1u64 << (j - 1));
                }
                Some(l)
            }
            Some(l) => Some(l),
            None => {
                if active.leader_links & (1 << (j - 1)) != 0 {
                    ages.lost(&leader_link);
                    lost += 1;
                    active.leader_links &= !(1u64 << (j - 1));
                }
                None
            }
        };
        let leader_sample = leader_sample.map_or(
            cohort_engine::LeaderSample {
                t: own.header.sim_time,
                pose: [0.0; 3],
                vel: [0.0; 2],
                acc: [0.0; 2],
            },
            |l| cohort_engine::LeaderSample {
                t: l.header.sim_time,
                pose: l.pose,
                vel: l.vel,
                acc: l.acc,
            },
        );
        let lookup = |i: usize| {
            neighbours
                .iter()
                .find(|n| n.id == i)
                .and_then(|n| n.latest.as_ref())
                .map(|b| b.values)
                // Only fresh links are left in `active`, so this is never reached.
                .unwrap_or([f64::NAN; cohort_ipc_schema::BROADCAST_LEN])
        };
        let (input, extras) = role.command(&own.state, &leader_sample, &active, &lookup);
        let msg = Command {
            // The tick of the sensor sample this command was computed from: the plant's
            // end-to-end measurement.
            header: header(j as u32, own.header.tick, own.header.sim_time),
            vehicle: j as u32,
            kind,
            input,
            extras,
            dropped: role.dropped() + lost,
        };
        send(&command, msg, &command_name)?;
        commands += 1;
    }
    let mut part = pacer.report(&format!("agent-{j}"), rt.agent_rate, &granted);
    part.links = ages.figures();
    part.notes.insert("commands".into(), commands);
    part.notes.insert("lost_samples".into(), lost);
    part.write(c.latency_out.as_deref())?;
    tracing::info!(vehicle = j, commands, lost, "agent done (realtime)");
    Ok(())
}

/// The leader's realtime loop.
pub fn leader(c: &CommonArgs, model: &Model) -> anyhow::Result<()> {
    let m = model.vehicles();
    let rt = model.r.realtime;
    let run = join(c, "leader", m)?;
    let handshake = Handshake::new(&run, process_index::LEADER)?;
    let name = names::leader(&c.run_id);
    let publisher = run.publisher::<LeaderSample>(&name, Kind::Leader)?;
    let granted = sched(c, Some(PRIO_OTHER))?;
    let start =
        handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    let o = origin(&start);
    let role = LeaderRole::new(model);
    let mut pacer = Pacer::new(rt.leader_rate, o, false);
    while let Some(n) = pacer.wait() {
        let t = monotonic_ns().saturating_sub(o) as f64 * 1e-9 * rt.speed;
        let s = role.sample_at(t);
        let msg = LeaderSample {
            header: header(source::LEADER, n, s.t),
            pose: s.pose,
            vel: s.vel,
            acc: s.acc,
        };
        send(&publisher, msg, &name)?;
    }
    pacer
        .report("leader", rt.leader_rate, &granted)
        .write(c.latency_out.as_deref())?;
    Ok(())
}

/// The topology manager's realtime loop: steps through every plant tick passed and
/// publishes on change.
pub fn topology(c: &CommonArgs, model: &Model) -> anyhow::Result<()> {
    let m = model.vehicles();
    let rt = model.r.realtime;
    let run_id = c.run_id.as_str();
    let run = join(c, "topology", m)?;
    let handshake = Handshake::new(&run, process_index::TOPOLOGY)?;
    let topo_name = names::topology(run_id);
    let publisher = run.publisher::<Topology>(&topo_name, Kind::Topology)?;
    let events_name = names::events(run_id, "topology");
    let events = run.publisher::<EventRecord>(&events_name, Kind::Events)?;
    let granted = sched(c, Some(PRIO_OTHER))?;
    let start =
        handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    let o = origin(&start);
    let mut role = TopologyRole::new(model);
    let mut pacer = Pacer::new(rt.agent_rate, o, false);
    let mut next = 0u64;
    let mut last: Option<ActiveTopology> = None;
    let mut published = 0u64;
    while pacer.wait().is_some() {
        let now_tick = (monotonic_ns().saturating_sub(o) as f64 * 1e-9 * rt.plant_rate) as u64;
        while next <= now_tick.min(model.ticks()) {
            let k = next;
            next += 1;
            let t = model.time(k);
            let (active, happened) = role.at(k);
            for e in &happened {
                let record =
                    EventRecord::new(header(source::TOPOLOGY, e.tick, t), e.kind, &e.detail)?;
                send(&events, record, &events_name)?;
            }
            let changed = last.is_none_or(|l| {
                l.graph != active.graph
                    || l.links != active.links
                    || l.leader_links != active.leader_links
                    || l.alive != active.alive
            });
            if changed || !happened.is_empty() {
                let msg = Topology {
                    header: header(source::TOPOLOGY, k, t),
                    graph: active.graph,
                    events: happened.len() as u32,
                    epoch: active.epoch,
                    links: active.links,
                    leader_links: active.leader_links,
                    alive: active.alive,
                };
                send(&publisher, msg, &topo_name)?;
                published += 1;
                last = Some(active);
            }
        }
    }
    let mut part = pacer.report("topology", rt.agent_rate, &granted);
    part.notes.insert("published".into(), published);
    part.write(c.latency_out.as_deref())?;
    Ok(())
}

/// The recorder's realtime loop: a row per plant tick.
pub fn recorder(c: &CommonArgs, model: &Model, out: &std::path::Path) -> anyhow::Result<()> {
    let m = model.vehicles();
    let rt = model.r.realtime;
    let ticks = model.ticks();
    let run_id = c.run_id.as_str();
    let run = join(c, "recorder", m)?;
    let handshake = Handshake::new(&run, process_index::RECORDER)?;
    let topo_name = names::topology(run_id);
    let topology = run.subscriber::<Topology>(&topo_name, Kind::Topology, RECORDER_BUFFER)?;
    let applied_name = names::applied(run_id);
    let applied = run.subscriber::<Applied>(&applied_name, Kind::Applied, RECORDER_BUFFER)?;
    let mut sensors = Vec::with_capacity(m);
    let mut commands = Vec::with_capacity(m);
    for j in 1..=m {
        let s = names::sensor(run_id, j);
        sensors.push((
            run.subscriber::<SensorSample>(&s, Kind::Sensor, RECORDER_BUFFER)?,
            s,
        ));
        let s = names::command(run_id, j);
        commands.push((
            run.subscriber::<Command>(&s, Kind::Command, RECORDER_BUFFER)?,
            s,
        ));
    }
    let topo_events_name = names::events(run_id, "topology");
    let topo_events =
        run.subscriber::<EventRecord>(&topo_events_name, Kind::Events, RECORDER_BUFFER)?;
    let plant_events_name = names::events(run_id, "plant");
    let plant_events =
        run.subscriber::<EventRecord>(&plant_events_name, Kind::Events, RECORDER_BUFFER)?;
    let clock_name = names::clock(run_id);
    let clock = run.subscriber::<RunControl>(&clock_name, Kind::Clock, RECORDER_BUFFER)?;
    let mut writer = RunWriter::create(model, out, "processes", "realtime")
        .with_context(|| format!("creating the run folder {}", out.display()))?;
    // Not durable: a flush per row at 1 kHz would cost the host more than the run.
    let granted = sched(c, None)?;
    let start =
        handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    // A quarter of the plant's rate: every wake drains what came (the buffers hold 256).
    let mut pacer = Pacer::new(rt.plant_rate / 4.0, origin(&start), false);
    let leader = LeaderRole::new(model);
    let mut queues: Vec<VecDeque<SensorSample>> = vec![VecDeque::new(); m];
    let mut applied_q: VecDeque<Applied> = VecDeque::new();
    let mut topo: Option<Topology> = None;
    let mut pending_topo: VecDeque<Topology> = VecDeque::new();
    let mut extras = vec![[0.0; EXTRA_LEN]; m];
    let mut dropped = vec![0u64; m];
    let mut states = vec![[0.0; 5]; m];
    let mut inputs = vec![[0.0; 2]; m];
    let mut next = 0u64;
    let mut skipped = 0u64;
    let mut outcome: Option<Outcome> = None;
    let mut end: Option<(u32, u64, u64)> = None;
    loop {
        let stopped = pacer.wait().is_none();
        while let Some(msg) = receive(&clock, &clock_name)? {
            if msg.command == control::DONE || msg.command == control::DIVERGED {
                end = Some((msg.command, msg.header.tick, msg.arg));
            }
        }
        while let Some(t) = receive(&topology, &topo_name)? {
            pending_topo.push_back(t);
        }
        while let Some(e) = receive(&topo_events, &topo_events_name)? {
            writer.event(e.header.tick, e.kind()?, e.detail()?)?;
        }
        for (q, (sub, name)) in queues.iter_mut().zip(&sensors) {
            while let Some(s) = receive(sub, name)? {
                q.push_back(s);
            }
        }
        for (j, (sub, name)) in commands.iter().enumerate() {
            while let Some(cmd) = receive(sub, name)? {
                extras[j] = cmd.extras;
                dropped[j] = cmd.dropped;
            }
        }
        while let Some(a) = receive(&applied, &applied_name)? {
            applied_q.push_back(a);
        }
        // Record every plant tick complete in all queues, in order.
        while let Some(a) = applied_q.front().copied() {
            let k = a.header.tick;
            if k < next {
                applied_q.pop_front();
                continue;
            }
            if queues
                .iter()
                .any(|q| q.back().is_none_or(|s| s.header.tick < k))
            {
                break;
            }
            applied_q.pop_front();
            let mut complete = true;
            for (j, q) in queues.iter_mut().enumerate() {
                while q.front().is_some_and(|s| s.header.tick < k) {
                    q.pop_front();
                }
                match q.front() {
                    Some(s) if s.header.tick == k => states[j] = s.state,
                    _ => complete = false,
                }
            }
            // Samples the overflow dropped (the recorder fell 256 ticks behind) leave
            // holes; such ticks are counted, not invented.
            skipped += k - next;
            next = k + 1;
            if !complete {
                skipped += 1;
                continue;
            }
            while pending_topo.front().is_some_and(|t| t.header.tick <= k) {
                topo = pending_topo.pop_front();
            }
            let Some(t) = topo else {
                skipped += 1;
                continue;
            };
            for (slot, u) in inputs.iter_mut().zip(a.inputs.iter()) {
                *slot = *u;
            }
            let active = ActiveTopology {
                graph: t.graph,
                epoch: t.epoch,
                links: t.links,
                leader_links: t.leader_links,
                alive: t.alive,
            };
            let max_pos =
                writer.record_with(k, &leader.sample(k), &states, &inputs, &extras, &active)?;
            writer.set_saturations(a.saturations);
            if let Some(why) = model.divergence(k, max_pos) {
                writer.event(k, "diverged", &why)?;
                outcome = Some(Outcome::Diverged(why));
                break;
            }
            if k == ticks {
                outcome = Some(Outcome::Completed);
            }
        }
        if outcome.is_some() {
            break;
        }
        if let Some((command, tick, saturations)) = end {
            writer.set_saturations(saturations);
            if command == control::DIVERGED {
                let mut why = format!("the plant diverged at tick {tick}");
                while let Some(e) = receive(&plant_events, &plant_events_name)? {
                    why = e.detail()?.to_string();
                    writer.event(e.header.tick, e.kind()?, &why)?;
                }
                outcome = Some(Outcome::Diverged(why));
                break;
            }
            // DONE, and the queues are drained: the plant sent its last tick already.
            if applied_q.is_empty() && next <= ticks {
                outcome = Some(Outcome::Completed);
                break;
            }
        }
        if stopped {
            outcome = Some(Outcome::Aborted(format!(
                "stopped at tick {next} of {ticks} (signal {})",
                signals::stop_signal()
            )));
            break;
        }
    }
    writer.add_dropped(skipped);
    writer.add_link_drops(dropped.iter().sum());
    let outcome = outcome.unwrap_or(Outcome::Completed);
    let mut part = pacer.report("recorder", rt.plant_rate / 4.0, &granted);
    part.notes.insert("rows".into(), next - skipped.min(next));
    part.notes.insert("skipped_ticks".into(), skipped);
    part.write(c.latency_out.as_deref())?;
    let summary = writer.finish(outcome).context("writing summary.json")?;
    tracing::info!(outcome = %summary.outcome, skipped, "recorder done (realtime)");
    Ok(())
}

/// The part of a process that is gone before it could report (for tests).
pub fn empty_part(role: &str) -> Part {
    Part {
        role: role.to_string(),
        ..Default::default()
    }
}
