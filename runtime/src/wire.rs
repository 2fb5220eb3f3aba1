//! The conversions between the engine's values and the wire's messages, each written
//! once: every task builds and reads its messages through these.

use cohort_agents::safety::Sensed;
use cohort_engine::{ActiveTopology, Event, Input, Model, State};
use cohort_ipc_schema::{
    Broadcast, Command, EventRecord, EventTextError, Frame, Header, MAX_SENSED, MAX_VEHICLES,
    SensorSample, Topology, command_kind, source,
};

/// A header for a message of `src` at `tick`. Its send time is the transport's to stamp,
/// when it publishes.
pub fn header(src: u32, tick: u64, sim_time: f64) -> Header {
    Header::new(src, tick, sim_time, 0)
}

/// The topology a `Topology` message carries.
pub fn active_topology(msg: &Topology) -> ActiveTopology {
    ActiveTopology {
        graph: msg.graph,
        epoch: msg.epoch,
        links: msg.links,
        leader_links: msg.leader_links,
        alive: msg.alive,
    }
}

/// An empty `Frame` of a run of `vehicles` followers ending at `last_tick`, to be filled
/// by [`fill_frame`].
pub fn frame_msg(vehicles: usize, last_tick: u64) -> Frame {
    Frame {
        header: header(source::RECORDER, 0, 0.0),
        vehicles: vehicles as u32,
        graph: 0,
        last_tick,
        events: 0,
        epoch: 0,
        leader_pose: [0.0; 3],
        leader_vel: [0.0; 2],
        states: [[0.0; 5]; MAX_VEHICLES],
        inputs: [[0.0; 2]; MAX_VEHICLES],
        errors: [[0.0; 2]; MAX_VEHICLES],
        references: [[0.0; 2]; MAX_VEHICLES],
        links: [0; MAX_VEHICLES],
        leader_links: 0,
        alive: 0,
        filtered: 0,
        connected: 0,
        reserved: 0,
    }
}

/// What an observer sees of tick `k` (the values its rows hold).
pub struct FrameRow<'a> {
    pub tick: u64,
    pub leader: &'a cohort_engine::LeaderSample,
    pub states: &'a [State],
    pub inputs: &'a [Input],
    pub errors: &'a [[f64; 2]],
    pub references: &'a [[f64; 2]],
    pub topology: &'a ActiveTopology,
    /// Per vehicle: the safety filter's verdict (`cohort_engine::FILTER_*`).
    pub filter: &'a [u32],
    pub connected: bool,
    pub events: u64,
}

/// Writes `row` into `frame`, whose per-vehicle arrays are as long as the run.
pub fn fill_frame(frame: &mut Frame, row: &FrameRow) {
    let m = row.states.len();
    frame.header = header(source::RECORDER, row.tick, row.leader.t);
    frame.graph = row.topology.graph;
    frame.epoch = row.topology.epoch;
    frame.events = row.events;
    frame.leader_pose = row.leader.pose;
    frame.leader_vel = row.leader.vel;
    frame.states[..m].copy_from_slice(row.states);
    frame.inputs[..m].copy_from_slice(row.inputs);
    frame.errors[..m].copy_from_slice(row.errors);
    frame.references[..m].copy_from_slice(row.references);
    frame.links = row.topology.links;
    frame.leader_links = row.topology.leader_links;
    frame.alive = row.topology.alive;
    frame.filtered = row
        .filter
        .iter()
        .enumerate()
        .filter(|(_, f)| **f != cohort_engine::FILTER_IDLE)
        .fold(0, |bits, (j, _)| bits | 1 << j);
    frame.connected = u32::from(row.connected);
}

/// The `Topology` message of tick `k`, after `events` event records.
pub fn topology_msg(k: u64, t: f64, active: &ActiveTopology, events: usize) -> Topology {
    Topology {
        header: header(source::TOPOLOGY, k, t),
        graph: active.graph,
        events: events as u32,
        epoch: active.epoch,
        links: active.links,
        leader_links: active.leader_links,
        alive: active.alive,
    }
}

/// The leader's reference a `LeaderSample` message carries.
pub fn leader_sample(msg: &cohort_ipc_schema::LeaderSample) -> cohort_engine::LeaderSample {
    cohort_engine::LeaderSample {
        t: msg.header.sim_time,
        pose: msg.pose,
        vel: msg.vel,
        acc: msg.acc,
    }
}

/// The `LeaderSample` message of tick `k`.
pub fn leader_msg(k: u64, s: &cohort_engine::LeaderSample) -> cohort_ipc_schema::LeaderSample {
    cohort_ipc_schema::LeaderSample {
        header: header(source::LEADER, k, s.t),
        pose: s.pose,
        vel: s.vel,
        acc: s.acc,
    }
}

/// Vehicle `j`'s `SensorSample` of tick `k`.
/// `sensed`: what its range sensor sees (`cohort_engine::sense_for`; empty without
/// `[safety]`), at most `MAX_SENSED` entries.
pub fn sensor_msg(j: usize, k: u64, t: f64, state: &State, sensed: &[Sensed]) -> SensorSample {
    let mut msg = SensorSample {
        header: header(source::PLANT, k, t),
        vehicle: j as u32,
        alive: 1,
        state: *state,
        sensed: 0,
        reserved: 0,
        sensed_vehicles: [0; MAX_SENSED],
        sensed_rel: [[0.0; 2]; MAX_SENSED],
    };
    for (slot, s) in sensed.iter().take(MAX_SENSED).enumerate() {
        msg.sensed_vehicles[slot] = s.vehicle as u32;
        msg.sensed_rel[slot] = s.rel;
        msg.sensed += 1;
    }
    msg
}

/// What a `SensorSample` says its vehicle's range sensor sees (into `out`).
pub fn sensed_of(msg: &SensorSample, out: &mut Vec<Sensed>) {
    out.clear();
    let n = (msg.sensed as usize).min(MAX_SENSED);
    out.extend((0..n).map(|slot| Sensed {
        vehicle: msg.sensed_vehicles[slot] as usize,
        rel: msg.sensed_rel[slot],
    }));
}

// The wire carries exactly as many sensed vehicles as the filter can be handed.
const _: () = assert!(MAX_SENSED == cohort_agents::safety::MAX_SENSED);

/// Agent `j`'s `Broadcast` of tick `k`.
pub fn broadcast_msg(j: usize, k: u64, t: f64, values: cohort_engine::Broadcast) -> Broadcast {
    Broadcast {
        header: header(j as u32, k, t),
        vehicle: j as u32,
        reserved: 0,
        values,
    }
}

/// How `Command::input` is to be read for this model.
pub fn command_kind(model: &Model) -> u32 {
    match model.r.model {
        cohort_plant::Model::SingleIntegrator | cohort_plant::Model::DoubleIntegrator => {
            command_kind::SCALAR
        }
        cohort_plant::Model::Unicycle | cohort_plant::Model::CarLike(_) => command_kind::VELOCITIES,
        cohort_plant::Model::DynamicUnicycle(_) => command_kind::TORQUES,
    }
}

/// What agent `j` sends for tick `k`: the tick of the state it acted on (the plant's
/// end-to-end measurement and command freshness use it).
pub struct CommandOut {
    pub kind: u32,
    pub input: Input,
    pub extras: [f64; cohort_engine::EXTRA_LEN],
    pub dropped: u64,
    /// `AgentStep::filtered`.
    pub filter: u32,
}

/// Agent `j`'s `Command` of tick `k`.
pub fn command_msg(j: usize, k: u64, t: f64, c: &CommandOut) -> Command {
    Command {
        header: header(j as u32, k, t),
        vehicle: j as u32,
        kind: c.kind,
        input: c.input,
        extras: c.extras,
        dropped: c.dropped,
        filter: c.filter,
        reserved: 0,
    }
}

/// An event for `events.csv`, as `src` publishes it.
pub fn event_msg(src: u32, e: &Event, t: f64) -> Result<EventRecord, EventTextError> {
    EventRecord::new(header(src, e.tick, t), e.kind, &e.detail)
}
