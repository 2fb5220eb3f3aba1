//! The run graph: who takes part in a run ([`Role`], [`Party`]) and every publish-subscribe
//! service between them ([`Service`]), as one table. Everything that depends on the wiring
//! is derived from it: a service's name, payload, publisher and subscribers, whom a
//! publisher wakes, the subscriber limits (counted here, not written by hand), which
//! services cross hosts, each role's ports and `cohort schema`'s service table.
//!
//! Roles are the five kinds of process of a run; parties add the others that open a
//! service: the launcher, a host's Zenoh tunnel, and observers: any process that watches
//! a run (`cohort`'s own tools, a monitor in another language) through the `observe/*`
//! services, which have slots for [`OBSERVERS`] of them and never hold their publisher.

/// One of the processes of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The virtual leader (vehicle 0).
    Leader,
    /// The controller of follower `j`, `1..=m`.
    Agent(usize),
    /// The physics of every vehicle and the run's clock.
    Plant,
    /// The topology manager: which links are in force at each tick.
    Topology,
    /// Writes the run folder.
    Recorder,
}

/// How a role's process is scheduled in a realtime run (the numbers are the process
/// engine's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Priority {
    /// The plant: the highest, it integrates every tick.
    Plant,
    /// An agent's control loop.
    Agent,
    /// The leader and the topology manager.
    Other,
    /// The normal scheduler (the recorder, which writes files).
    Normal,
}

impl Role {
    /// Every role of a run of `m` followers, in process-index order.
    pub fn all(m: usize) -> impl Iterator<Item = Role> {
        std::iter::once(Role::Leader)
            .chain((1..=m).map(Role::Agent))
            .chain([Role::Plant, Role::Topology, Role::Recorder])
    }

    /// Its index on the `ready` event (see [`crate::process_index`]).
    pub fn index(self) -> usize {
        use crate::process_index as p;
        match self {
            Role::Leader => p::LEADER,
            Role::Agent(j) => j,
            Role::Plant => p::PLANT,
            Role::Topology => p::TOPOLOGY,
            Role::Recorder => p::RECORDER,
        }
    }

    /// The role of process index `index`, if it is one.
    pub fn from_index(index: usize) -> Option<Role> {
        use crate::process_index as p;
        match index {
            p::LEADER => Some(Role::Leader),
            p::PLANT => Some(Role::Plant),
            p::TOPOLOGY => Some(Role::Topology),
            p::RECORDER => Some(Role::Recorder),
            j if (1..=crate::MAX_VEHICLES).contains(&j) => Some(Role::Agent(j)),
            _ => None,
        }
    }

    /// The node name of process index `index` (`plant`, `agent-3`, ...), or `process N`
    /// for an index no role has.
    pub fn node_of(index: usize) -> String {
        Role::from_index(index).map_or_else(|| format!("process {index}"), Role::node)
    }

    /// Its iceoryx2 node name and its name in every report: `plant`, `agent-3`, ...
    pub fn node(self) -> String {
        match self {
            Role::Agent(j) => format!("agent-{j}"),
            other => other.kind().to_string(),
        }
    }

    /// The role a node name names (`plant`, `agent-3`), if any.
    pub fn from_node(name: &str) -> Option<Role> {
        match name {
            "leader" => Some(Role::Leader),
            "plant" => Some(Role::Plant),
            "topology" => Some(Role::Topology),
            "recorder" => Some(Role::Recorder),
            _ => name
                .strip_prefix("agent-")
                .and_then(|j| j.parse().ok())
                .filter(|j| (1..=crate::MAX_VEHICLES).contains(j))
                .map(Role::Agent),
        }
    }

    /// The kind of role: `leader`, `agent`, `plant`, `topology`, `recorder`.
    pub fn kind(self) -> &'static str {
        match self {
            Role::Leader => "leader",
            Role::Agent(_) => "agent",
            Role::Plant => "plant",
            Role::Topology => "topology",
            Role::Recorder => "recorder",
        }
    }

    /// The name of its wake event (`wake/<name>`): `plant`, `vehicle/3`, ...
    pub fn wake(self) -> String {
        match self {
            Role::Agent(j) => format!("vehicle/{j}"),
            other => other.kind().to_string(),
        }
    }

    /// The role whose wake event is `wake/<name>`.
    pub fn from_wake(name: &str) -> Option<Role> {
        match name.strip_prefix("vehicle/") {
            Some(j) => j
                .parse()
                .ok()
                .filter(|j| (1..=crate::MAX_VEHICLES).contains(j))
                .map(Role::Agent),
            None => Role::from_node(name).filter(|r| !matches!(r, Role::Agent(_))),
        }
    }

    /// The binary that runs it.
    pub fn binary(self) -> &'static str {
        match self {
            Role::Leader => "cohort-leader",
            Role::Agent(_) => "cohort-agent",
            Role::Plant => "cohort-plant",
            Role::Topology => "cohort-topology",
            Role::Recorder => "cohort-recorder",
        }
    }

    /// How it is scheduled in a realtime run.
    pub fn priority(self) -> Priority {
        match self {
            Role::Plant => Priority::Plant,
            Role::Agent(_) => Priority::Agent,
            Role::Leader | Role::Topology => Priority::Other,
            Role::Recorder => Priority::Normal,
        }
    }

    /// `Header::source` of what it publishes.
    pub fn source(self) -> u32 {
        use crate::source as s;
        match self {
            Role::Leader => s::LEADER,
            Role::Agent(j) => j as u32,
            Role::Plant => s::PLANT,
            Role::Topology => s::TOPOLOGY,
            Role::Recorder => s::RECORDER,
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.node())
    }
}

/// Whoever opens a service: a role, or a process of the run that is not one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Party {
    Role(Role),
    /// `cohort run`: START and STOP, the clock for its progress bar, deaths on other hosts.
    Launcher,
    /// A host's `cohort-tunnel`.
    Tunnel,
    /// A process that watches the run: it subscribes to the `observe/*` services only,
    /// whose [`OBSERVERS`] slots are for observers alone.
    Observer,
    /// A runtime-control client (`cohort link`, `cohort vehicle`, `cohort status`,
    /// `cohort view --allow-control`, the launcher's death notices) on any host of the run:
    /// it publishes on `control/requests` and reads `control/answers`, whose
    /// [`CONTROL_CLIENTS`] slots are for clients alone.
    Client,
}

/// How many runtime-control clients a run serves at once on each host (publishers of
/// `control/requests`, subscribers of `control/answers`).
pub const CONTROL_CLIENTS: usize = 8;

/// Observers a run has room for at once, on each `observe/*` service. The run's other
/// services keep exactly the slots of their roles, so an observer (or a stray process)
/// never takes a vehicle's place.
pub const OBSERVERS: usize = 4;

/// The iceoryx2 node name of an observer: a run may start with observers already
/// waiting for it (any other process attached to a run id that is about to start is
/// refused as a run of that id in use).
pub const OBSERVER_NODE: &str = "observer";

/// Every publish-subscribe service of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Service {
    /// Plant -> agent `j`: the vehicle's state at tick `k` (and what its range sensor sees).
    Sensor(usize),
    /// Agent `j` -> plant: its input for tick `k`.
    Command(usize),
    /// Agent `j` -> the agents that may hear it.
    Broadcast(usize),
    /// The virtual leader's reference.
    Leader,
    /// The topology in force at each tick.
    Topology,
    /// The inputs the plant applies, for the recorder.
    Applied,
    /// `events.csv` rows of the topology manager (switches, faults).
    TopologyEvents,
    /// `events.csv` rows of the plant (divergence, command timeouts).
    PlantEvents,
    /// Launcher -> every process: START, STOP.
    Control,
    /// Plant -> leader, topology manager, recorder, launcher: TICK, DONE, DIVERGED.
    Clock,
    /// Topology manager -> plant, agents, recorder: a vehicle whose process died.
    Lost,
    /// Secondary hosts' launchers -> the primary's: a death on another host.
    Exits,
    /// An outside agent `j` (`--external`) -> the launcher: the contract it was given.
    Hello(usize),
    /// The launcher -> an outside agent `j`: the run's own contract values.
    Welcome(usize),
    /// Recorder -> observers: each recorded tick as a [`crate::Frame`].
    Frame,
    /// Recorder -> observers: each row written to `events.csv`.
    ObservedEvents,
    /// Runtime-control clients -> topology manager: [`crate::ControlRequest`].
    Requests,
    /// Topology manager -> runtime-control clients: [`crate::ControlResponse`].
    Answers,
}

/// What a [`Service`] carries and whom it reaches, as `cohort schema` and the README show it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceDoc {
    /// Below `cohort/<run-id>/`; `<j>` stands for a vehicle.
    pub pattern: &'static str,
    /// The payload's documentation name (`SensorSample`); its iceoryx2 type name is
    /// `cohort::` followed by it.
    pub payload: &'static str,
    pub publisher: &'static str,
    pub subscribers: &'static str,
}

/// Subscriber buffer of a consumer that is never more than a tick or two behind.
pub const STEP_BUFFER: usize = 4;
/// Ticks the leader and the topology manager may run ahead of the plant in lockstep: they
/// are pure functions of time, so running ahead takes them off the critical path.
pub const LOOKAHEAD: u64 = 32;
/// The plant announces its tick on the clock every `CLOCK_BATCH` ticks (and wakes
/// whoever sleeps on it), so the leader and the topology manager wake once per batch.
pub const CLOCK_BATCH: u64 = 16;
/// Buffer of a consumer of a run-ahead producer: the lookahead plus slack.
pub const AHEAD_BUFFER: usize = LOOKAHEAD as usize + 8;
/// Buffer of the recorder's subscribers: how far it may lag before back-pressure holds
/// the producers.
pub const RECORDER_BUFFER: usize = 256;
/// Subscriber buffer of a realtime consumer that only wants the newest sample.
pub const NEWEST_BUFFER: usize = 4;
/// The largest buffer an observer may ask of `observe/frame` (a frame is 6 kB): enough
/// for a realtime recorder's burst of ticks between two of its wakes.
pub const FRAME_BUFFER: usize = 64;
// A consumer of a run-ahead producer must hold the whole lookahead, and the recorder at
// least as much as anyone.
const _: () = assert!(AHEAD_BUFFER as u64 >= LOOKAHEAD && RECORDER_BUFFER >= AHEAD_BUFFER);

impl Service {
    /// Every service of a run of `m` followers, in the README's order.
    pub fn all(m: usize) -> Vec<Service> {
        let mut out = Vec::new();
        out.extend((1..=m).map(Service::Sensor));
        out.extend((1..=m).map(Service::Command));
        out.extend((1..=m).map(Service::Broadcast));
        out.extend([
            Service::Leader,
            Service::Topology,
            Service::Applied,
            Service::TopologyEvents,
            Service::PlantEvents,
            Service::Clock,
            Service::Control,
            Service::Exits,
            Service::Lost,
        ]);
        out.extend((1..=m).map(Service::Hello));
        out.extend((1..=m).map(Service::Welcome));
        out.extend([
            Service::Frame,
            Service::ObservedEvents,
            Service::Requests,
            Service::Answers,
        ]);
        out
    }

    /// One service of each pattern (vehicle 1 for the per-vehicle ones), in the README's
    /// order.
    pub fn patterns() -> Vec<Service> {
        Service::all(1)
    }

    /// Its full name in run `run_id`.
    pub fn name(self, run_id: &str) -> String {
        use crate::names as n;
        match self {
            Service::Sensor(j) => n::sensor(run_id, j),
            Service::Command(j) => n::command(run_id, j),
            Service::Broadcast(j) => n::broadcast(run_id, j),
            Service::Leader => n::leader(run_id),
            Service::Topology => n::topology(run_id),
            Service::Applied => n::applied(run_id),
            Service::TopologyEvents => n::events(run_id, "topology"),
            Service::PlantEvents => n::events(run_id, "plant"),
            Service::Control => n::control(run_id),
            Service::Clock => n::clock(run_id),
            Service::Lost => n::vehicle_lost(run_id),
            Service::Exits => n::exits(run_id),
            Service::Hello(j) => n::hello(run_id, j),
            Service::Welcome(j) => n::welcome(run_id, j),
            Service::Frame => n::frame(run_id),
            Service::ObservedEvents => n::observed_events(run_id),
            Service::Requests => n::control_requests(run_id),
            Service::Answers => n::control_answers(run_id),
        }
    }

    /// The service a name below `cohort/<run-id>/` (`vehicle/3/sensor`, `clock`) is.
    pub fn from_tail(tail: &str) -> Option<Service> {
        let per_vehicle = |j: &str, f: fn(usize) -> Service| {
            j.parse::<usize>()
                .ok()
                .filter(|j| (1..=crate::MAX_VEHICLES).contains(j))
                .map(f)
        };
        match tail.split('/').collect::<Vec<_>>().as_slice() {
            ["vehicle", j, "sensor"] => per_vehicle(j, Service::Sensor),
            ["vehicle", j, "command"] => per_vehicle(j, Service::Command),
            ["vehicle", j, "broadcast"] => per_vehicle(j, Service::Broadcast),
            ["vehicle", j, "hello"] => per_vehicle(j, Service::Hello),
            ["vehicle", j, "welcome"] => per_vehicle(j, Service::Welcome),
            _ => Service::patterns()
                .into_iter()
                .filter(|s| s.vehicle().is_none())
                .find(|s| s.doc().pattern == tail),
        }
    }

    /// The vehicle of a per-vehicle service.
    pub fn vehicle(self) -> Option<usize> {
        match self {
            Service::Sensor(j)
            | Service::Command(j)
            | Service::Broadcast(j)
            | Service::Hello(j)
            | Service::Welcome(j) => Some(j),
            _ => None,
        }
    }

    /// What it carries and whom it reaches, in words.
    pub fn doc(self) -> ServiceDoc {
        let d = |pattern, payload, publisher, subscribers| ServiceDoc {
            pattern,
            payload,
            publisher,
            subscribers,
        };
        match self {
            Service::Sensor(_) => d(
                "vehicle/<j>/sensor",
                "SensorSample",
                "plant",
                "agent `j`, recorder",
            ),
            Service::Command(_) => d(
                "vehicle/<j>/command",
                "Command",
                "agent `j`",
                "plant, recorder",
            ),
            Service::Broadcast(_) => d(
                "vehicle/<j>/broadcast",
                "Broadcast",
                "agent `j`",
                "every agent that may hear `j`",
            ),
            Service::Leader => d("leader", "LeaderSample", "leader", "every agent, recorder"),
            Service::Topology => d(
                "topology",
                "Topology",
                "topology manager",
                "every agent, the plant, recorder",
            ),
            Service::Applied => d("plant/applied", "Applied", "plant", "recorder"),
            Service::TopologyEvents => d(
                "events/topology",
                "EventRecord",
                "topology manager",
                "recorder",
            ),
            Service::PlantEvents => d("events/plant", "EventRecord", "plant", "recorder"),
            Service::Clock => d(
                "clock",
                "RunControl",
                "plant",
                "leader, topology manager, recorder, launcher",
            ),
            Service::Control => d(
                "control",
                "RunControl",
                "launcher",
                "every process, and a secondary host's launcher",
            ),
            Service::Exits => d(
                "exits",
                "ProcessExit",
                "a secondary host's launcher",
                "the primary host's launcher",
            ),
            Service::Lost => d(
                "vehicle-lost",
                "RunControl",
                "topology manager",
                "plant, every agent, recorder",
            ),
            Service::Hello(_) => d(
                "vehicle/<j>/hello",
                "Hello",
                "an outside agent `j` (`--external`)",
                "launcher",
            ),
            Service::Welcome(_) => d(
                "vehicle/<j>/welcome",
                "Hello",
                "launcher",
                "an outside agent `j` (`--external`)",
            ),
            Service::Frame => d("observe/frame", "Frame", "recorder", "observers"),
            Service::ObservedEvents => d("observe/events", "EventRecord", "recorder", "observers"),
            Service::Requests => d(
                "control/requests",
                "ControlRequest",
                "runtime-control clients (`cohort link`, `cohort vehicle`, `cohort status`, the launcher), on any host",
                "topology manager",
            ),
            Service::Answers => d(
                "control/answers",
                "ControlResponse",
                "topology manager",
                "runtime-control clients, on any host",
            ),
        }
    }

    /// Who publishes on it (its one publisher, or for `control/requests` each of
    /// [`Service::publishers`] clients; a tunnel relays it into other domains).
    pub fn publisher(self) -> Party {
        match self {
            Service::Sensor(_) | Service::Applied | Service::PlantEvents | Service::Clock => {
                Party::Role(Role::Plant)
            }
            Service::Command(j) | Service::Broadcast(j) => Party::Role(Role::Agent(j)),
            Service::Leader => Party::Role(Role::Leader),
            Service::Topology | Service::TopologyEvents | Service::Lost => {
                Party::Role(Role::Topology)
            }
            Service::Control | Service::Exits | Service::Welcome(_) => Party::Launcher,
            Service::Hello(j) => Party::Role(Role::Agent(j)),
            Service::Frame | Service::ObservedEvents => Party::Role(Role::Recorder),
            Service::Requests => Party::Client,
            Service::Answers => Party::Role(Role::Topology),
        }
    }

    /// How many publishers it has room for on one host (the tunnel's relay publisher
    /// aside): one, but a client's request may come from any of [`CONTROL_CLIENTS`].
    pub fn publishers(self) -> usize {
        match self {
            Service::Requests => CONTROL_CLIENTS,
            _ => 1,
        }
    }

    /// Nodes it has room for beyond every process of the run: the runtime-control
    /// clients' on the control services.
    pub fn extra_nodes(self) -> usize {
        match self {
            Service::Requests | Service::Answers => CONTROL_CLIENTS,
            _ => 0,
        }
    }

    /// Every party that subscribes to it in a run of `m` followers. Every subscriber slot
    /// belongs to one of them: a subscriber that never read would hold its publisher in
    /// lockstep, so there is no spare slot for a stray. A broadcast's slots are for every
    /// agent (at most `m - 1` other agents may hear `j`; the count stays a function of
    /// `m` alone, which every process of a run knows before it reads the scenario's
    /// graphs).
    pub fn subscribers(self, m: usize) -> Vec<Party> {
        let agents = || (1..=m).map(|j| Party::Role(Role::Agent(j)));
        let role = Party::Role;
        match self {
            Service::Sensor(j) => vec![role(Role::Agent(j)), role(Role::Recorder)],
            Service::Command(_) => vec![role(Role::Plant), role(Role::Recorder)],
            Service::Broadcast(_) => agents().collect(),
            Service::Leader => agents().chain([role(Role::Recorder)]).collect(),
            Service::Topology | Service::Lost => agents()
                .chain([role(Role::Plant), role(Role::Recorder)])
                .collect(),
            Service::Applied | Service::TopologyEvents | Service::PlantEvents => {
                vec![role(Role::Recorder)]
            }
            Service::Control => Role::all(m).map(role).chain([Party::Launcher]).collect(),
            Service::Clock => vec![
                role(Role::Leader),
                role(Role::Topology),
                role(Role::Recorder),
                Party::Launcher,
            ],
            Service::Exits | Service::Hello(_) => vec![Party::Launcher],
            Service::Welcome(j) => vec![role(Role::Agent(j))],
            Service::Frame | Service::ObservedEvents => vec![Party::Observer; OBSERVERS],
            Service::Requests => vec![role(Role::Topology)],
            Service::Answers => vec![Party::Client; CONTROL_CLIENTS],
        }
    }

    /// Whether `party` is one of its subscribers in a run of `m` followers.
    pub fn is_subscriber(self, party: Party, m: usize) -> bool {
        self.subscribers(m).contains(&party)
    }

    /// Whom a publish on it wakes, if they sleep (`wake/<who>`): the consumers that wait
    /// for it in lockstep. The recorder is woken by the leader's and the topology
    /// manager's batches and by the clock, not by every sample of every tick.
    pub fn wakes(self, m: usize, heard_by: &dyn Fn(usize) -> Vec<usize>) -> Vec<Role> {
        let agents = || (1..=m).map(Role::Agent);
        match self {
            Service::Sensor(j) => vec![Role::Agent(j)],
            Service::Command(_) => vec![Role::Plant],
            Service::Broadcast(j) => heard_by(j).into_iter().map(Role::Agent).collect(),
            Service::Leader => agents().chain([Role::Recorder]).collect(),
            Service::Topology | Service::Lost => {
                agents().chain([Role::Plant, Role::Recorder]).collect()
            }
            Service::Clock => vec![Role::Leader, Role::Topology, Role::Recorder],
            Service::Applied
            | Service::TopologyEvents
            | Service::PlantEvents
            | Service::Control
            | Service::Exits
            | Service::Hello(_)
            | Service::Welcome(_)
            | Service::Frame
            | Service::ObservedEvents
            | Service::Requests
            | Service::Answers => Vec::new(),
        }
    }

    /// The largest subscriber buffer the service allows (`subscriber_max_buffer_size`).
    pub fn max_buffer(self) -> usize {
        match self {
            Service::Broadcast(_) | Service::Control | Service::Hello(_) | Service::Welcome(_) => {
                STEP_BUFFER
            }
            Service::Lost => crate::MAX_VEHICLES,
            Service::Exits => crate::process_index::MAX + 1,
            Service::Frame => FRAME_BUFFER,
            // Every client's request may wait for the manager's next tick; every client
            // reads every answer (its own and the others').
            Service::Requests | Service::Answers => 2 * CONTROL_CLIENTS,
            _ => RECORDER_BUFFER,
        }
    }

    /// Whether the Zenoh tunnel relays it between hosts (the events and applied inputs
    /// stay with the plant, the topology manager and the recorder, on the primary host).
    pub fn crosses_hosts(self) -> bool {
        !matches!(
            self,
            Service::Applied
                | Service::TopologyEvents
                | Service::PlantEvents
                | Service::Hello(_)
                | Service::Welcome(_)
                | Service::Frame
                | Service::ObservedEvents
        )
    }

    /// Whether it overwrites its oldest sample in lockstep runs too: the handshake of an
    /// outside agent, whose side that brought the wrong contract may run the other mode,
    /// and where a stale hello never matters and neither side may ever be held; what
    /// observers read, which must never hold the recorder (a slow observer misses frames);
    /// and runtime control, where a client that stopped reading (or one that does not know
    /// the run's mode) must never hold the topology manager, nor the manager a client.
    pub fn always_safe_overflow(self) -> bool {
        self.observed()
            || matches!(
                self,
                Service::Hello(_) | Service::Welcome(_) | Service::Requests | Service::Answers
            )
    }

    /// Whether it is one of the `observe/*` services, whose subscribers are observers.
    pub fn observed(self) -> bool {
        matches!(self, Service::Frame | Service::ObservedEvents)
    }

    /// The service a sample of this one answers, for the end-to-end time: a command of
    /// tick `k` is computed from the sensor sample of tick `k`.
    pub fn answers(self) -> Option<Service> {
        match self {
            Service::Command(j) => Some(Service::Sensor(j)),
            _ => None,
        }
    }

    /// Whether its publisher runs ahead of the plant (the leader, the topology manager):
    /// its consumers need room for the whole lookahead.
    pub fn runs_ahead(self) -> bool {
        matches!(
            self,
            Service::Leader | Service::Topology | Service::TopologyEvents | Service::Lost
        )
    }

    /// The buffer `subscriber` asks for: a lockstep consumer the tick or two it may lag
    /// (the lookahead for a run-ahead producer), the recorder a buffer's worth, a realtime
    /// consumer only the newest few, runtime control its whole buffer. Capped at
    /// [`Service::max_buffer`].
    pub fn buffer_for(self, subscriber: Party, realtime: bool) -> usize {
        let wanted = match (subscriber, realtime) {
            _ if matches!(self, Service::Requests | Service::Answers) => self.max_buffer(),
            (Party::Role(Role::Recorder) | Party::Launcher | Party::Observer, _) => RECORDER_BUFFER,
            (_, true) => NEWEST_BUFFER,
            (_, false) if self.runs_ahead() => AHEAD_BUFFER,
            (_, false) => STEP_BUFFER,
        };
        wanted.min(self.max_buffer())
    }
}

/// The number of nodes every service allows: every process of the run may open any service
/// (a tool, a monitor): nodes are cheap, ports are what costs memory. `spare` more for a
/// tool or the tunnel.
pub fn max_nodes(m: usize, spare: usize) -> usize {
    m + 6 + spare
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_round_trip_through_their_names_and_indices() {
        for role in Role::all(64) {
            assert_eq!(Role::from_index(role.index()), Some(role));
            assert_eq!(Role::from_node(&role.node()), Some(role));
            assert_eq!(Role::from_wake(&role.wake()), Some(role));
        }
        assert_eq!(Role::from_node("agent-65"), None);
        assert_eq!(Role::from_wake("vehicle/0"), None);
        assert_eq!(Role::from_wake("agent-3"), None);
        assert_eq!(Role::Agent(3).node(), "agent-3");
        assert_eq!(Role::Agent(3).wake(), "vehicle/3");
    }

    #[test]
    fn names_parse_back_to_their_service() {
        for s in Service::all(5) {
            let name = s.name("r1");
            assert_eq!(Service::from_tail(&name["cohort/r1/".len()..]), Some(s));
        }
        assert_eq!(Service::from_tail("vehicle/x/sensor"), None);
        assert_eq!(Service::from_tail("nothing"), None);
    }

    #[test]
    fn subscriber_counts_are_those_of_the_roles() {
        let m = 5;
        let count = |s: Service| s.subscribers(m).len();
        assert_eq!(count(Service::Sensor(2)), 2);
        assert_eq!(count(Service::Broadcast(2)), m);
        assert_eq!(count(Service::Topology), m + 2);
        assert_eq!(count(Service::Control), m + 5);
        assert_eq!(count(Service::Clock), 4);
        assert_eq!(count(Service::Frame), OBSERVERS);
        // Observers have slots of their own, and only there.
        for s in Service::all(m) {
            assert_eq!(s.is_subscriber(Party::Observer, m), s.observed(), "{s:?}");
            assert!(!s.observed() || s.always_safe_overflow(), "{s:?}");
        }
        assert!(Service::Sensor(2).is_subscriber(Party::Role(Role::Agent(2)), m));
        assert!(!Service::Sensor(2).is_subscriber(Party::Role(Role::Agent(3)), m));
    }
}
