//! The wire contract of cohort: every message that crosses a process boundary, the service
//! names they travel on, the schema version and the limits.
//!
//! Every message is `#[repr(C)]`, fixed size, self-contained (no pointers, no heap) and built
//! only from `u32`, `u64`, `f64` and arrays of them, so a controller written in C or Python can
//! read and write it through iceoryx2 with a plain struct. The byte layout of each type is
//! pinned by compile-time asserts below and documented field by field in `README.md`.
//!
//! With its `iceoryx2` feature (which the iceoryx2 transport turns on), the messages
//! derive iceoryx2's `ZeroCopySend`; without it the crate depends on nothing, so the pure
//! crates (the tasks, the in-process engine) speak the same messages without iceoryx2.
//! [`graph`] is the run's wiring: its roles and services.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

pub mod graph;
mod ids;
pub mod layout;

pub use graph::{Party, Priority, Role, Service};
pub use ids::{
    BadHostTag, BadRunId, check_domain_key, check_host_tag, check_run_id, domain_key,
    domain_of_file, domain_prefix, run_id_of_file,
};

/// What a message must be to travel on a service: with the `iceoryx2` feature, iceoryx2's
/// `ZeroCopySend` (so the transport can put it in shared memory); without it, nothing.
#[cfg(feature = "iceoryx2")]
pub trait Transferable: ZeroCopySend {}
#[cfg(feature = "iceoryx2")]
impl<T: ZeroCopySend> Transferable for T {}
/// What a message must be to travel on a service: with the `iceoryx2` feature, iceoryx2's
/// `ZeroCopySend` (so the transport can put it in shared memory); without it, nothing.
#[cfg(not(feature = "iceoryx2"))]
pub trait Transferable {}
#[cfg(not(feature = "iceoryx2"))]
impl<T> Transferable for T {}

/// A message with a [`Header`]: what every publish-subscribe service of a run carries.
pub trait Message: std::fmt::Debug + Copy + Transferable + 'static {
    /// The payload's documentation name (`SensorSample`); its iceoryx2 type name is
    /// `cohort::` followed by it.
    const NAME: &'static str;

    fn header(&self) -> &Header;

    fn header_mut(&mut self) -> &mut Header;

    /// The tick it belongs to.
    fn tick(&self) -> u64 {
        self.header().tick
    }
}

macro_rules! message {
    ($($t:ident),*) => {$(
        impl Message for $t {
            const NAME: &'static str = stringify!($t);

            fn header(&self) -> &Header {
                &self.header
            }

            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    )*};
}

message!(
    SensorSample,
    Command,
    Applied,
    LeaderSample,
    Broadcast,
    Topology,
    RunControl,
    EventRecord,
    ProcessExit,
    ControlRequest,
    ControlResponse,
    Hello,
    Frame
);

/// Version of this wire contract. Bump it whenever a layout, a meaning or a service changes.
/// Every service is created with it as the attribute [`SCHEMA_ATTRIBUTE`], and a process
/// speaking another version is refused when it opens the service.
pub const SCHEMA_VERSION: u32 = 7;

/// Key of the service attribute that carries [`SCHEMA_VERSION`] (decimal text).
pub const SCHEMA_ATTRIBUTE: &str = "cohort.schema_version";

/// Most followers a run can have: the topology masks are `u64` bit sets.
pub const MAX_VEHICLES: usize = 64;

/// Number of agent-internal values a [`Command`] carries for the recorder.
pub const EXTRAS_LEN: usize = 4;

/// Most vehicles a [`SensorSample`] reports as sensed (the nearest ones; the agents
/// crate's `safety::MAX_SENSED`).
pub const MAX_SENSED: usize = 16;

/// Number of values in a [`Broadcast`] (the agents crate's `BROADCAST_LEN`).
pub const BROADCAST_LEN: usize = 4;

/// Size of the fixed text fields of [`EventRecord`].
pub const EVENT_KIND_LEN: usize = 32;
/// Size of the detail text of [`EventRecord`].
pub const EVENT_DETAIL_LEN: usize = 448;

/// `Header::source` values for the roles that are not a vehicle; a vehicle's agent uses its
/// vehicle id `1..=64`, the virtual leader uses 0 (as everywhere in cohort).
pub mod source {
    /// The virtual leader (vehicle 0).
    pub const LEADER: u32 = 0;
    /// The plant (physics, the lockstep clock).
    pub const PLANT: u32 = 100;
    /// The topology manager.
    pub const TOPOLOGY: u32 = 101;
    /// The recorder.
    pub const RECORDER: u32 = 102;
    /// The launcher / supervisor (`cohort run`).
    pub const LAUNCHER: u32 = 103;
    /// Any external tool (`cohort link`, a test).
    pub const TOOL: u32 = 104;
}

/// `Command::kind`: how `Command::input` is to be read.
pub mod command_kind {
    /// `input = [v, w]` (kinematic unicycle or car-like vehicle: m/s, rad/s).
    pub const VELOCITIES: u32 = 1;
    /// `input = [tau1, tau2]` (dynamic unicycle: N m).
    pub const TORQUES: u32 = 2;
    /// `input = [u, 0]` (single or double integrator).
    pub const SCALAR: u32 = 3;
}

/// `RunControl::command` values.
pub mod control {
    /// The launcher starts the lockstep loop; `arg` = 0.
    pub const START: u32 = 1;
    /// The launcher asks every process to stop; `arg` = 0.
    pub const STOP: u32 = 2;
    /// The plant has the states of tick `header.tick` ready (clock service); `arg` = 0.
    pub const TICK: u32 = 3;
    /// The plant's integration diverged while advancing tick `header.tick`; no further
    /// tick follows. `arg` = the torque saturation count so far.
    pub const DIVERGED: u32 = 4;
    /// The plant has finished the last tick `header.tick`; no further tick follows.
    /// `arg` = the torque saturation count of the run.
    pub const DONE: u32 = 5;
    /// (`vehicle-lost` service, topology manager) The process of vehicle `arg` is gone: do
    /// not wait for its messages any more; from tick `header.tick` on the topology marks it
    /// not alive.
    pub const VEHICLE_LOST: u32 = 6;
}

/// A [`RunControl`] message decoded: every reader of `control`, `clock` and `vehicle-lost`
/// decodes through [`RunCommand::of`] instead of comparing [`control`] codes itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunCommand {
    /// The launcher starts the run.
    Start,
    /// The launcher stops every process.
    Stop,
    /// The plant has the states of this tick ready.
    Tick(u64),
    /// The plant's integration diverged at this tick, after `saturations` torque
    /// saturations.
    Diverged { tick: u64, saturations: u64 },
    /// The plant has finished its last tick, with `saturations` torque saturations.
    Done { tick: u64, saturations: u64 },
    /// Vehicle `vehicle`'s process is gone; from `tick` on it is not alive.
    VehicleLost { tick: u64, vehicle: usize },
}

impl RunCommand {
    /// The command `msg` carries; `None` for an unknown code or a vehicle out of range.
    pub fn of(msg: &RunControl) -> Option<RunCommand> {
        let tick = msg.header.tick;
        Some(match msg.command {
            control::START => RunCommand::Start,
            control::STOP => RunCommand::Stop,
            control::TICK => RunCommand::Tick(tick),
            control::DIVERGED => RunCommand::Diverged {
                tick,
                saturations: msg.arg,
            },
            control::DONE => RunCommand::Done {
                tick,
                saturations: msg.arg,
            },
            control::VEHICLE_LOST if (1..=MAX_VEHICLES as u64).contains(&msg.arg) => {
                RunCommand::VehicleLost {
                    tick,
                    vehicle: msg.arg as usize,
                }
            }
            _ => return None,
        })
    }
}

/// [`ControlRequest::op`] values: what a `cohort link` / `cohort vehicle` / `cohort status`
/// asks of the topology manager.
pub mod control_op {
    /// Disable link `receiver <- sender` (sender 0 = the leader) from the next tick on.
    pub const DISABLE_LINK: u32 = 1;
    /// Enable again a link disabled by [`DISABLE_LINK`].
    pub const ENABLE_LINK: u32 = 2;
    /// Disable vehicle `vehicle` for good from the next tick on.
    pub const DISABLE_VEHICLE: u32 = 3;
    /// Only report the state of the run.
    pub const STATUS: u32 = 4;
    /// (launcher) The process of vehicle `vehicle` died.
    pub const VEHICLE_DIED: u32 = 5;
}

/// [`ControlResponse::status`] values.
pub mod control_status {
    /// Done: the request takes effect at `effective_tick` (a status request: 0).
    pub const OK: u32 = 0;
    /// The link is in none of the scenario's graphs.
    pub const NO_SUCH_LINK: u32 = 1;
    /// The vehicle is not a follower of the scenario (`1..=vehicles`).
    pub const NO_SUCH_VEHICLE: u32 = 2;
    /// Unknown `op`, or a field out of range.
    pub const BAD_REQUEST: u32 = 3;
    /// The manager has already published the run's last tick: nothing can change any more.
    pub const RUN_OVER: u32 = 4;
}

/// Bits of [`ControlResponse::flags`].
pub mod topology_flags {
    /// The active graph has a spanning tree rooted at the leader.
    pub const SPANNING_TREE: u32 = 1;
}

/// Common header of every message.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::Header")
)]
#[repr(C)]
pub struct Header {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema_version: u32,
    /// Who sent it: a vehicle id `1..=64`, or one of [`source`].
    pub source: u32,
    /// Lockstep tick `k` the message belongs to (`t_k = k * dt`).
    pub tick: u64,
    /// Simulated time `t_k` of that tick, s.
    pub sim_time: f64,
    /// `CLOCK_MONOTONIC` of the sender when it published, ns.
    pub send_time_ns: u64,
}

impl Header {
    /// A header of this schema version.
    pub fn new(source: u32, tick: u64, sim_time: f64, send_time_ns: u64) -> Self {
        Header {
            schema_version: SCHEMA_VERSION,
            source,
            tick,
            sim_time,
            send_time_ns,
        }
    }
}

/// The plant's measurement of one vehicle at tick `k`: `vehicle/<j>/sensor`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::SensorSample")
)]
#[repr(C)]
pub struct SensorSample {
    pub header: Header,
    /// Vehicle id `j`, `1..=64`.
    pub vehicle: u32,
    /// 1 if the vehicle takes part at this tick, 0 if it was removed.
    pub alive: u32,
    /// Plant state at `t_k` (layout by model, see README).
    pub state: [f64; 5],
    /// How many entries of `sensed_vehicles` / `sensed_rel` hold a vehicle this one's
    /// range sensor sees at `t_k` (`[safety]` on; 0 otherwise), nearest first.
    pub sensed: u32,
    pub reserved: u32,
    /// The sensed vehicles' ids; unused slots are 0.
    pub sensed_vehicles: [u32; MAX_SENSED],
    /// Each sensed vehicle's look-ahead point minus this one's, world frame, m.
    pub sensed_rel: [[f64; 2]; MAX_SENSED],
}

/// An agent's control input for tick `k`: `vehicle/<j>/command`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::Command")
)]
#[repr(C)]
pub struct Command {
    pub header: Header,
    /// Vehicle id `j`, `1..=64`.
    pub vehicle: u32,
    /// One of [`command_kind`].
    pub kind: u32,
    /// The input held by the plant over `[t_k, t_k+1)`.
    pub input: [f64; 2],
    /// The agent's recorded internal values (e.g. `m_hat`, `I_hat`); unused slots are 0.
    pub extras: [f64; EXTRAS_LEN],
    /// Samples the links' loss model dropped at this agent so far (leader included).
    pub dropped: u64,
    /// What the safety filter did to `input`: 0 nothing (or off), 1 changed it, 2 no
    /// projection passed and the vehicle was stopped.
    pub filter: u32,
    pub reserved: u32,
}

/// The inputs the plant applies over `[t_k, t_k+1)`, once it has every command of tick
/// `k`: `plant/applied`. A disabled vehicle's entry is its hold or brake input, not its
/// controller's command.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::Applied")
)]
#[repr(C)]
pub struct Applied {
    pub header: Header,
    /// Number of vehicles `m`: entries `0..m` of `inputs` are used, the rest are 0.
    pub vehicles: u32,
    /// Always 0.
    pub reserved: u32,
    /// Wheel commands the torque limit clipped so far (before advancing tick `k`).
    pub saturations: u64,
    /// Entry `j-1`: the input applied to vehicle `j` (as `Command::input`).
    pub inputs: [[f64; 2]; MAX_VEHICLES],
}

/// The virtual leader's reference at tick `k`: `leader`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::LeaderSample")
)]
#[repr(C)]
pub struct LeaderSample {
    /// `header.sim_time` is the sample's `t`.
    pub header: Header,
    /// `[x, y, theta]` (m, m, rad); scalar leader: `[s0, 0, 0]`.
    pub pose: [f64; 3],
    /// `[v, w]` (m/s, rad/s); scalar leader: `[ds0/dt, 0]`.
    pub vel: [f64; 2],
    /// `[dv/dt, dw/dt]`; scalar leader: `[d2 s0/dt2, 0]`.
    pub acc: [f64; 2],
}

/// What an agent shares with its neighbours at tick `k`: `vehicle/<j>/broadcast`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::Broadcast")
)]
#[repr(C)]
pub struct Broadcast {
    pub header: Header,
    /// Vehicle id `j`, `1..=64`.
    pub vehicle: u32,
    /// Always 0; keeps `values` 8-byte aligned without implicit padding.
    pub reserved: u32,
    /// Law-specific values (chained state, estimator values).
    pub values: [f64; BROADCAST_LEN],
}

/// The topology in force at tick `k`: `topology`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::Topology")
)]
#[repr(C)]
pub struct Topology {
    pub header: Header,
    /// Index of the scenario graph in force.
    pub graph: u32,
    /// Number of [`EventRecord`]s published on `events/topology` for this tick, right
    /// before this message.
    pub events: u32,
    /// Increments whenever the active link set changes.
    pub epoch: u64,
    /// Row `j-1`: bit `i-1` set iff the link `j <- i` is enabled.
    pub links: [u64; MAX_VEHICLES],
    /// Bit `j-1` set iff `j` hears the leader.
    pub leader_links: u64,
    /// Bit `j-1` set iff vehicle `j` takes part.
    pub alive: u64,
}

/// A run-control message: `control` (launcher to all) and `clock` (plant to all).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::RunControl")
)]
#[repr(C)]
pub struct RunControl {
    pub header: Header,
    /// One of [`control`].
    pub command: u32,
    /// Always 0.
    pub reserved: u32,
    /// Command-specific argument (see [`control`]).
    pub arg: u64,
}

/// What a `cohort-tunnel` publishes every 100 ms on `tunnel/beacon`, relayed to every
/// other host's tunnel: who it is, which roles its host runs, and an echo of the last
/// beacon it heard, from which the other side estimates the clock offset between the hosts
/// (NTP's four time stamps) and learns that the link carries samples both ways.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::TunnelBeacon")
)]
#[repr(C)]
pub struct TunnelBeacon {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema_version: u32,
    /// [`beacon`] bits.
    pub flags: u32,
    /// The sender's host tag, NUL-padded (all NUL: an untagged host).
    pub host: [u8; 16],
    /// Random per tunnel process: tells two untagged hosts apart.
    pub instance: u64,
    /// Counts the sender's beacons from 1.
    pub seq: u64,
    /// Sender's own `CLOCK_MONOTONIC` at sending, ns.
    pub t_send_ns: u64,
    /// Instance whose beacon this one echoes; 0: none heard yet.
    pub echo_instance: u64,
    /// `seq` of the echoed beacon.
    pub echo_seq: u64,
    /// `t_send_ns` of the echoed beacon (its sender's clock), ns.
    pub echo_t_send_ns: u64,
    /// When the echoed beacon arrived here (this sender's clock), ns.
    pub echo_t_recv_ns: u64,
    /// Bit `i` set iff this host runs the role of process index `i` (see
    /// [`process_index`]).
    pub roles: [u64; 2],
}

/// [`TunnelBeacon::flags`] bits.
pub mod beacon {
    /// The sender's host runs the plant (the primary host, whose launcher starts the run).
    pub const PRIMARY: u32 = 1;
    /// The sender's roles have all ended; its tunnel is about to close.
    pub const DONE: u32 = 2;
}

/// A process of the run that ended without being asked to, seen by the launcher of its
/// host (as its child, or as a dead iceoryx2 node): `exits`, to the primary host's
/// launcher, which handles a death on another host as one on its own.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::ProcessExit")
)]
#[repr(C)]
pub struct ProcessExit {
    /// `header.tick`: the last tick of the plant's clock the sender had seen.
    pub header: Header,
    /// The process index of the role (see [`process_index`]).
    pub index: u32,
    /// Its process id on its host (0: unknown).
    pub pid: u32,
    /// Its exit status, or -1 if it did not exit normally (or is unknown).
    pub code: i32,
    /// The signal that ended it, 0 if none (or unknown).
    pub signal: i32,
    /// The tag of the host it ran on, NUL-padded (all NUL: untagged).
    pub host: [u8; 16],
}

/// Bytes of [`Hello::scenario`]: a longer scenario name is cut (the fingerprint still
/// covers it whole).
pub const HELLO_SCENARIO_LEN: usize = 64;
/// Bytes of [`Hello::run_id`]: the longest run id.
pub const HELLO_RUN_ID_LEN: usize = 40;

/// The start-up handshake of a process cohort did not start (`--external`): on
/// `vehicle/<j>/hello` the outside agent `j` says which contract it was given (sent with
/// every `ready` notification until `START`); on `vehicle/<j>/welcome` the launcher
/// answers each hello with the run's own values. Either side refuses a fingerprint that
/// differs and names the key fields that do.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("cohort::Hello"))]
#[repr(C)]
pub struct Hello {
    /// `source`: the vehicle (hello) or [`source::LAUNCHER`] (welcome); `tick` 0.
    pub header: Header,
    /// The vehicle the contract is for.
    pub vehicle: u32,
    /// One of [`hello_mode`].
    pub mode: u32,
    /// The contract's `fingerprint.value` (FNV-1a 64 of `fingerprint.text`).
    pub fingerprint: u64,
    /// The last tick `N` of the contract (ticks run `0..=N`).
    pub ticks: u64,
    /// Length in bytes of the UTF-8 text in `scenario`.
    pub scenario_len: u32,
    /// Length in bytes of the text in `run_id`; 0: a contract made without a run id,
    /// which fits any run id.
    pub run_id_len: u32,
    /// The scenario's `name`, UTF-8, zero padded.
    pub scenario: [u8; HELLO_SCENARIO_LEN],
    /// The run id of the contract, zero padded.
    pub run_id: [u8; HELLO_RUN_ID_LEN],
}

/// [`Hello::mode`] values.
pub mod hello_mode {
    pub const LOCKSTEP: u32 = 0;
    pub const REALTIME: u32 = 1;
}

/// One recorded tick as an observer sees it: `observe/frame`, published by the recorder
/// right after it wrote the tick to the run folder (every tick, also those
/// `record_every` leaves out of `trajectory.csv`). The values are the ones the tick's row
/// holds, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("cohort::Frame"))]
#[repr(C)]
pub struct Frame {
    /// `tick` and `sim_time` of the recorded tick.
    pub header: Header,
    /// Number of vehicles `m`: entries `0..m` of the per-vehicle arrays are used.
    pub vehicles: u32,
    /// Index of the scenario graph in force.
    pub graph: u32,
    /// The run's last tick (`duration / dt`).
    pub last_tick: u64,
    /// Rows in `events.csv` so far, this tick's included (each is also on
    /// `observe/events`).
    pub events: u64,
    /// Increments whenever the active link set changes (as `Topology::epoch`).
    pub epoch: u64,
    /// The virtual leader's `[x, y, theta]` (scalar leader: `[s0, 0, 0]`).
    pub leader_pose: [f64; 3],
    /// The virtual leader's `[v, w]` (scalar leader: `[ds0/dt, 0]`).
    pub leader_vel: [f64; 2],
    /// Entry `j-1`: vehicle `j`'s state (as `SensorSample::state`).
    pub states: [[f64; 5]; MAX_VEHICLES],
    /// Entry `j-1`: the input applied to vehicle `j` over the tick (as `Applied::inputs`).
    pub inputs: [[f64; 2]; MAX_VEHICLES],
    /// Entry `j-1`: vehicle `j`'s `[position error, heading error]` (m, rad), as
    /// `trajectory.csv`'s `e_pos_j`, `e_theta_j`.
    pub errors: [[f64; 2]; MAX_VEHICLES],
    /// Entry `j-1`: vehicle `j`'s formation reference `[x_ref, y_ref]` (the leader's
    /// position plus its offset; a scalar model: `[s0, 0]`), as its row's.
    pub references: [[f64; 2]; MAX_VEHICLES],
    /// Row `j-1`: bit `i-1` set iff the link `j <- i` is in force (as `Topology::links`).
    pub links: [u64; MAX_VEHICLES],
    /// Bit `j-1` set iff `j` hears the leader.
    pub leader_links: u64,
    /// Bit `j-1` set iff vehicle `j` takes part (a lost vehicle's bit is clear).
    pub alive: u64,
    /// Bit `j-1` set iff the safety filter changed vehicle `j`'s command of this tick.
    pub filtered: u64,
    /// 1 iff the links in force give every live vehicle a path from the leader.
    pub connected: u32,
    /// Always 0.
    pub reserved: u32,
}

/// One row for `events.csv` (topology switches, faults, warnings): `events`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::EventRecord")
)]
#[repr(C)]
pub struct EventRecord {
    pub header: Header,
    /// Length in bytes of the UTF-8 text in `kind`.
    pub kind_len: u32,
    /// Length in bytes of the UTF-8 text in `detail`.
    pub detail_len: u32,
    /// Event kind, UTF-8, zero padded.
    pub kind: [u8; EVENT_KIND_LEN],
    /// Free text, UTF-8, zero padded.
    pub detail: [u8; EVENT_DETAIL_LEN],
}

/// A runtime request to the topology manager, on `control/requests` (every client
/// publishes there; the tunnel relays it from every host to the manager's).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::ControlRequest")
)]
#[repr(C)]
pub struct ControlRequest {
    /// `header.tick` is 0 (the sender does not know the run's tick).
    pub header: Header,
    /// One of [`control_op`].
    pub op: u32,
    /// Link requests: the receiving vehicle `1..=m`; otherwise 0.
    pub receiver: u32,
    /// Link requests: the sending vehicle `0..=m` (0 = the leader); otherwise 0.
    pub sender: u32,
    /// Vehicle requests: the vehicle `1..=m`; otherwise 0.
    pub vehicle: u32,
    /// Who asks: a number the client draws at random once (unique across the hosts of a
    /// run), repeated in the answer.
    pub client: u64,
    /// The client's count of its requests, repeated in the answer: a client takes only the
    /// answer to the request it waits for.
    pub sequence: u64,
}

/// The topology manager's answer to a [`ControlRequest`], on `control/answers` (every
/// client reads them all and keeps its own): the outcome and the state of the run as the
/// manager sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("cohort::ControlResponse")
)]
#[repr(C)]
pub struct ControlResponse {
    /// `header.tick`: the last tick the manager has published (it runs ahead of the plant).
    pub header: Header,
    /// One of [`control_status`].
    pub status: u32,
    /// Number of followers `m`.
    pub vehicles: u32,
    /// The tick the request takes effect at, logged with it in `events.csv` (0 if none).
    pub effective_tick: u64,
    /// The run's last tick `N`.
    pub ticks: u64,
    /// The last tick the plant announced on the clock (every `CLOCK_BATCH` ticks).
    pub plant_tick: u64,
    /// The graph in force at `header.tick` (index into the scenario's graphs).
    pub graph: u32,
    /// Bits of [`topology_flags`] for the topology at `header.tick`.
    pub flags: u32,
    /// The epoch of the topology at `header.tick`.
    pub epoch: u64,
    /// Bit `j-1`: vehicle `j` alive at `header.tick`.
    pub alive: u64,
    /// Bit `j-1`: `j` hears the leader at `header.tick`.
    pub leader_links: u64,
    /// Row `j-1`, bit `i-1`: link `j <- i` enabled at `header.tick`.
    pub links: [u64; MAX_VEHICLES],
    /// Bytes of UTF-8 in `graph_name`.
    pub graph_name_len: u32,
    /// Always 0.
    pub reserved: u32,
    /// The name of the graph in force, UTF-8, zero padded (cut at 32 bytes).
    pub graph_name: [u8; GRAPH_NAME_LEN],
    /// The request's [`ControlRequest::client`].
    pub client: u64,
    /// The request's [`ControlRequest::sequence`].
    pub sequence: u64,
}

/// Size of [`ControlResponse::graph_name`].
pub const GRAPH_NAME_LEN: usize = 32;

impl ControlResponse {
    /// The graph's name.
    pub fn graph_name(&self) -> Result<&str, EventTextError> {
        unpack(&self.graph_name, self.graph_name_len, "graph_name")
    }

    /// Sets the graph's name, cut at a character boundary if it is longer than the field
    /// (it is only shown to a user).
    pub fn set_graph_name(&mut self, name: &str) {
        let mut end = name.len().min(GRAPH_NAME_LEN);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        self.graph_name = [0; GRAPH_NAME_LEN];
        self.graph_name[..end].copy_from_slice(&name.as_bytes()[..end]);
        self.graph_name_len = end as u32;
    }
}

/// Why an [`EventRecord`] could not be built or read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EventTextError {
    /// The text does not fit its fixed field.
    TooLong {
        field: &'static str,
        len: usize,
        max: usize,
    },
    /// The bytes received are not UTF-8 or claim a length past the field.
    Malformed { field: &'static str },
}

impl std::fmt::Display for EventTextError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventTextError::TooLong { field, len, max } => {
                write!(
                    f,
                    "event {field} is {len} bytes, the wire holds at most {max}"
                )
            }
            EventTextError::Malformed { field } => write!(f, "event {field} is not valid UTF-8"),
        }
    }
}

impl std::error::Error for EventTextError {}

impl EventRecord {
    /// Packs `kind` and `detail`; refuses text that does not fit rather than truncate it,
    /// since the recorded events must equal the in-process engine's.
    pub fn new(header: Header, kind: &str, detail: &str) -> Result<Self, EventTextError> {
        let mut record = EventRecord {
            header,
            kind_len: 0,
            detail_len: 0,
            kind: [0; EVENT_KIND_LEN],
            detail: [0; EVENT_DETAIL_LEN],
        };
        record.kind_len = pack(&mut record.kind, kind, "kind")?;
        record.detail_len = pack(&mut record.detail, detail, "detail")?;
        Ok(record)
    }

    /// The kind text.
    pub fn kind(&self) -> Result<&str, EventTextError> {
        unpack(&self.kind, self.kind_len, "kind")
    }

    /// The detail text.
    pub fn detail(&self) -> Result<&str, EventTextError> {
        unpack(&self.detail, self.detail_len, "detail")
    }
}

fn pack(field: &mut [u8], text: &str, name: &'static str) -> Result<u32, EventTextError> {
    let bytes = text.as_bytes();
    if bytes.len() > field.len() {
        return Err(EventTextError::TooLong {
            field: name,
            len: bytes.len(),
            max: field.len(),
        });
    }
    field[..bytes.len()].copy_from_slice(bytes);
    // The field is at most a few hundred bytes, so the length always fits a u32.
    Ok(bytes.len() as u32)
}

fn unpack<'a>(field: &'a [u8], len: u32, name: &'static str) -> Result<&'a str, EventTextError> {
    let bytes = field
        .get(..len as usize)
        .ok_or(EventTextError::Malformed { field: name })?;
    std::str::from_utf8(bytes).map_err(|_| EventTextError::Malformed { field: name })
}

// The layout is the contract: a change here must be a deliberate schema change.
const _: () = assert!(size_of::<Header>() == 32 && align_of::<Header>() == 8);
const _: () = assert!(size_of::<SensorSample>() == 408 && align_of::<SensorSample>() == 8);
const _: () = assert!(size_of::<Command>() == 104 && align_of::<Command>() == 8);
const _: () = assert!(size_of::<Applied>() == 1072 && align_of::<Applied>() == 8);
const _: () = assert!(core::mem::offset_of!(Applied, inputs) == 48);
const _: () = assert!(size_of::<LeaderSample>() == 88 && align_of::<LeaderSample>() == 8);
const _: () = assert!(size_of::<Broadcast>() == 72 && align_of::<Broadcast>() == 8);
const _: () = assert!(size_of::<Topology>() == 576 && align_of::<Topology>() == 8);
const _: () = assert!(size_of::<RunControl>() == 48 && align_of::<RunControl>() == 8);
const _: () = assert!(size_of::<TunnelBeacon>() == 96 && align_of::<TunnelBeacon>() == 8);
const _: () = assert!(size_of::<EventRecord>() == 520 && align_of::<EventRecord>() == 8);
const _: () = assert!(size_of::<ProcessExit>() == 64 && align_of::<ProcessExit>() == 8);
const _: () = assert!(size_of::<Hello>() == 168 && align_of::<Hello>() == 8);
const _: () = assert!(size_of::<Frame>() == 6280 && align_of::<Frame>() == 8);
const _: () = assert!(core::mem::offset_of!(Frame, states) == 104);
const _: () = assert!(size_of::<ControlRequest>() == 64 && align_of::<ControlRequest>() == 8);
const _: () = assert!(size_of::<ControlResponse>() == 664 && align_of::<ControlResponse>() == 8);
const _: () = assert!(core::mem::offset_of!(ControlResponse, links) == 96);
const _: () = assert!(core::mem::offset_of!(ControlResponse, graph_name) == 616);
const _: () = assert!(core::mem::offset_of!(Topology, links) == 48);
const _: () = assert!(core::mem::offset_of!(Topology, alive) == 568);
const _: () = assert!(core::mem::offset_of!(Command, extras) == 56);
const _: () = assert!(core::mem::offset_of!(EventRecord, detail) == 72);

/// Service names. Every run lives under `cohort/<run-id>/`; see README for who publishes
/// and who subscribes on each.
pub mod names {
    /// Root of one run's services.
    pub fn root(run_id: &str) -> String {
        format!("cohort/{run_id}")
    }
    /// Plant -> agent `j` and recorder: [`crate::SensorSample`].
    pub fn sensor(run_id: &str, vehicle: usize) -> String {
        format!("cohort/{run_id}/vehicle/{vehicle}/sensor")
    }
    /// Agent `j` -> plant and recorder: [`crate::Command`].
    pub fn command(run_id: &str, vehicle: usize) -> String {
        format!("cohort/{run_id}/vehicle/{vehicle}/command")
    }
    /// Plant -> recorder: [`crate::Applied`], the inputs applied at each tick.
    pub fn applied(run_id: &str) -> String {
        format!("cohort/{run_id}/plant/applied")
    }
    /// Agent `j` -> the agents that may hear it: [`crate::Broadcast`].
    pub fn broadcast(run_id: &str, vehicle: usize) -> String {
        format!("cohort/{run_id}/vehicle/{vehicle}/broadcast")
    }
    /// Leader -> agents and recorder: [`crate::LeaderSample`].
    pub fn leader(run_id: &str) -> String {
        format!("cohort/{run_id}/leader")
    }
    /// Topology manager -> agents, plant and recorder: [`crate::Topology`].
    pub fn topology(run_id: &str) -> String {
        format!("cohort/{run_id}/topology")
    }
    /// `who` (`topology` or `plant`) -> recorder: [`crate::EventRecord`] rows for
    /// `events.csv`.
    pub fn events(run_id: &str, who: &str) -> String {
        format!("cohort/{run_id}/events/{who}")
    }
    /// Launcher -> every process: [`crate::RunControl`] (start, stop).
    pub fn control(run_id: &str) -> String {
        format!("cohort/{run_id}/control")
    }
    /// Plant -> leader, topology manager, recorder: [`crate::RunControl`] (tick, done,
    /// diverged). The lockstep clock.
    pub fn clock(run_id: &str) -> String {
        format!("cohort/{run_id}/clock")
    }
    /// Runtime-control clients (`cohort link`, `cohort vehicle`, `cohort status`, the
    /// launcher's vehicle-death notices) -> topology manager: [`crate::ControlRequest`].
    pub fn control_requests(run_id: &str) -> String {
        format!("cohort/{run_id}/control/requests")
    }
    /// Topology manager -> every runtime-control client: [`crate::ControlResponse`].
    pub fn control_answers(run_id: &str) -> String {
        format!("cohort/{run_id}/control/answers")
    }
    /// Topology manager -> plant, agents, recorder: [`crate::RunControl`] with
    /// `VEHICLE_LOST`, one per vehicle whose process died.
    pub fn vehicle_lost(run_id: &str) -> String {
        format!("cohort/{run_id}/vehicle-lost")
    }
    /// Recorder -> observers: a [`crate::Frame`] per recorded tick.
    pub fn frame(run_id: &str) -> String {
        format!("cohort/{run_id}/observe/frame")
    }
    /// Recorder -> observers: every [`crate::EventRecord`] written to `events.csv`.
    pub fn observed_events(run_id: &str) -> String {
        format!("cohort/{run_id}/observe/events")
    }
    /// Event service: every process notifies it once with its process index when its ports
    /// are up. The launcher listens.
    pub fn ready(run_id: &str) -> String {
        format!("cohort/{run_id}/ready")
    }
    /// Event service a blocking process sleeps on; `who` is `plant`, `leader`, `topology`,
    /// `recorder` or `vehicle/<j>`.
    pub fn wake(run_id: &str, who: &str) -> String {
        format!("cohort/{run_id}/wake/{who}")
    }
    /// Every host's launcher -> the primary host's: [`crate::ProcessExit`], one per
    /// process of the run that died.
    pub fn exits(run_id: &str) -> String {
        format!("cohort/{run_id}/exits")
    }
    /// An outside agent `j` -> the launcher: [`crate::Hello`], the contract it was given.
    pub fn hello(run_id: &str, vehicle: usize) -> String {
        format!("cohort/{run_id}/vehicle/{vehicle}/hello")
    }
    /// The launcher -> an outside agent `j`: [`crate::Hello`], the run's own values.
    pub fn welcome(run_id: &str, vehicle: usize) -> String {
        format!("cohort/{run_id}/vehicle/{vehicle}/welcome")
    }
    /// The wake event of a host's `cohort-tunnel` (`wake/tunnel`): it exists only on a
    /// host whose tunnel runs (the tunnel makes it before any role starts).
    pub fn tunnel_wake(run_id: &str) -> String {
        wake(run_id, "tunnel")
    }
    /// Every host's `cohort-tunnel` -> the others: [`crate::TunnelBeacon`].
    pub fn tunnel_beacon(run_id: &str) -> String {
        format!("cohort/{run_id}/tunnel/beacon")
    }
}

/// Process indices used as event ids on the `ready` service: the leader 0, vehicles
/// `1..=64`, then the other roles.
pub mod process_index {
    pub const LEADER: usize = 0;
    pub const PLANT: usize = 65;
    pub const TOPOLOGY: usize = 66;
    pub const RECORDER: usize = 67;
    /// Largest index, the `ready` event's `event_id_max_value`.
    pub const MAX: usize = 67;
    /// The host's `cohort-tunnel`: its sleep flag (it never notifies `ready`, so it is past
    /// [`MAX`]). Every cohort publisher of a service that crosses hosts wakes it.
    pub const TUNNEL: usize = 68;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_text_round_trips() {
        let h = Header::new(source::TOPOLOGY, 3, 0.003, 1);
        let e = EventRecord::new(h, "switch", "graph 1 -> 2").expect("fits");
        assert_eq!(e.kind(), Ok("switch"));
        assert_eq!(e.detail(), Ok("graph 1 -> 2"));
    }

    #[test]
    fn too_long_event_text_is_refused() {
        let h = Header::new(source::TOPOLOGY, 0, 0.0, 0);
        let long = "x".repeat(EVENT_DETAIL_LEN + 1);
        assert!(matches!(
            EventRecord::new(h, "k", &long),
            Err(EventTextError::TooLong { .. })
        ));
    }

    #[test]
    fn names_follow_the_contract() {
        assert_eq!(sensor_name(), "cohort/r1/vehicle/3/sensor");
    }

    fn sensor_name() -> String {
        names::sensor("r1", 3)
    }
}
