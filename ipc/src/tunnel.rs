//! The Zenoh-free half of a run across hosts: where the roles run ([`Placement`]), which
//! services cross hosts and their pre-creation ([`precreate`]), the tunnels' beacon
//! protocol with its clock-offset estimate ([`Beacons`], [`ClockSync`]) and the status a
//! tunnel reports to its launcher ([`TunnelStatus`]).
//!
//! The Zenoh half, `cohort-tunnel`, lives in the separate `tunnel/` workspace so that the
//! default build never compiles Zenoh; everything here is unit-tested by the default test
//! command.
//!
//! Why pre-create: iceoryx2's tunnel (0.10.0) creates a service it learns of from a remote
//! host with the local defaults and without attributes, and every cohort opener refuses a
//! service without `cohort.schema_version`. So each host's tunnel creates every crossing
//! service with cohort's exact settings (and room for the tunnel's own relay publisher)
//! before the tunnel or any role starts; the tunnel then only exports services that exist
//! on every host, and never mirrors one.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use cohort_ipc_schema::{
    Applied, Broadcast, Command, ControlRequest, ControlResponse, EventRecord, LeaderSample,
    ProcessExit, Role, RunControl, SCHEMA_VERSION, SensorSample, Service, Topology, TunnelBeacon,
    beacon, names, process_index,
};
use serde::{Deserialize, Serialize};

use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::service_hash::ServiceHash;

use crate::contract::Limits;
use crate::error::IpcError;
use crate::transport::{Pub, Relay, Run, Sub};

/// Why a `--only` placement (or an `--external` list) is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlacementError {
    #[error(
        "{flag} {spec:?}: unknown role {role:?} (roles: plant, leader, topology, recorder, agents, agent:J, agent:J-K)"
    )]
    UnknownRole {
        flag: &'static str,
        spec: String,
        role: String,
    },
    #[error("{flag} {spec:?}: vehicle {vehicle} does not exist (the scenario has {vehicles})")]
    NoSuchVehicle {
        flag: &'static str,
        spec: String,
        vehicle: usize,
        vehicles: usize,
    },
    #[error(
        "--only {spec:?}: the recorder runs with the plant (its run folder is written where \
         the states are integrated); place both on the same host"
    )]
    RecorderWithoutPlant { spec: String },
    #[error(
        "--external {spec:?}: only agents and the leader can be left to a process cohort does \
         not start (the plant is the run's clock, the topology manager serves runtime control \
         and the recorder writes the run folder)"
    )]
    NotExternal { spec: String },
    #[error("{flag} {spec:?} names no role")]
    Empty { flag: &'static str, spec: String },
}

/// The roles one host runs, as process indices (see [`process_index`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    roles: BTreeSet<usize>,
    vehicles: usize,
}

impl Placement {
    /// Every role of a run of `vehicles` followers (a run on one machine).
    pub fn all(vehicles: usize) -> Placement {
        let mut roles: BTreeSet<usize> = (1..=vehicles).collect();
        roles.extend([
            process_index::LEADER,
            process_index::PLANT,
            process_index::TOPOLOGY,
            process_index::RECORDER,
        ]);
        Placement { roles, vehicles }
    }

    /// Parses `--only`: a comma-separated list of `plant`, `leader`, `topology`,
    /// `recorder`, `agents` (every follower), `agent:J` or `agent:J-K`.
    pub fn parse(spec: &str, vehicles: usize) -> Result<Placement, PlacementError> {
        let roles = parse_roles("--only", spec, vehicles)?;
        if roles.contains(&process_index::PLANT) != roles.contains(&process_index::RECORDER) {
            return Err(PlacementError::RecorderWithoutPlant {
                spec: spec.to_string(),
            });
        }
        Ok(Placement { roles, vehicles })
    }

    /// Parses `--external` (the same role list as `--only`): the roles of a run on this
    /// host that a process cohort does not start takes (agents and the leader only).
    pub fn parse_external(spec: &str, vehicles: usize) -> Result<Placement, PlacementError> {
        let roles = parse_roles("--external", spec, vehicles)?;
        if roles.iter().any(|&i| i > vehicles) {
            return Err(PlacementError::NotExternal {
                spec: spec.to_string(),
            });
        }
        Ok(Placement { roles, vehicles })
    }

    /// This placement without the roles of `other`.
    pub fn without(&self, other: &Placement) -> Placement {
        Placement {
            roles: self.roles.difference(&other.roles).copied().collect(),
            vehicles: self.vehicles,
        }
    }

    /// Whether this host runs the plant: it is then the primary host, whose launcher
    /// starts and stops the run and writes the run folder.
    pub fn is_primary(&self) -> bool {
        self.roles.contains(&process_index::PLANT)
    }

    pub fn contains(&self, index: usize) -> bool {
        self.roles.contains(&index)
    }

    /// The process indices of this host's roles.
    pub fn indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.roles.iter().copied()
    }

    /// Whether this is every role of the run.
    pub fn is_all(&self) -> bool {
        *self == Placement::all(self.vehicles)
    }

    /// The roles as a [`TunnelBeacon::roles`] bit set.
    pub fn mask(&self) -> [u64; 2] {
        let mut mask = [0u64; 2];
        for &i in &self.roles {
            mask[i / 64] |= 1 << (i % 64);
        }
        mask
    }

    /// The `--only` text of this placement, for the tunnel's command line.
    pub fn spec(&self) -> String {
        self.roles
            .iter()
            .map(|&i| Role::node_of(i).replace("agent-", "agent:"))
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// The process indices a role list names (`--only`, `--external`).
fn parse_roles(
    flag: &'static str,
    spec: &str,
    vehicles: usize,
) -> Result<BTreeSet<usize>, PlacementError> {
    let mut roles = BTreeSet::new();
    let unknown = |role: &str| PlacementError::UnknownRole {
        flag,
        spec: spec.to_string(),
        role: role.to_string(),
    };
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part {
            "plant" => {
                roles.insert(process_index::PLANT);
            }
            "leader" => {
                roles.insert(process_index::LEADER);
            }
            "topology" => {
                roles.insert(process_index::TOPOLOGY);
            }
            "recorder" => {
                roles.insert(process_index::RECORDER);
            }
            "agents" => roles.extend(1..=vehicles),
            _ => {
                let range = part
                    .strip_prefix("agent:")
                    .or_else(|| part.strip_prefix("agent-"))
                    .ok_or_else(|| unknown(part))?;
                let (a, b) = range.split_once('-').unwrap_or((range, range));
                let (a, b): (usize, usize) = match (a.parse(), b.parse()) {
                    (Ok(a), Ok(b)) if a <= b => (a, b),
                    _ => return Err(unknown(part)),
                };
                for j in a..=b {
                    if j == 0 || j > vehicles {
                        return Err(PlacementError::NoSuchVehicle {
                            flag,
                            spec: spec.to_string(),
                            vehicle: j,
                            vehicles,
                        });
                    }
                    roles.insert(j);
                }
            }
        }
    }
    if roles.is_empty() {
        return Err(PlacementError::Empty {
            flag,
            spec: spec.to_string(),
        });
    }
    Ok(roles)
}

/// The indices in a [`TunnelBeacon::roles`] bit set.
pub fn mask_indices(mask: [u64; 2]) -> Vec<usize> {
    (0..128)
        .filter(|i| mask[i / 64] >> (i % 64) & 1 == 1)
        .collect()
}

/// The publish-subscribe services that cross hosts: every one a role on one host may
/// produce and a role on another consume (the run graph's `crosses_hosts`). `events/*`
/// and `plant/applied` stay on the primary host with their only reader, the recorder; the
/// wake events are host-local (each host's tunnel wakes the sleepers of its host after
/// relaying what came from another).
pub fn tunneled_services(vehicles: usize) -> Vec<Service> {
    Service::all(vehicles)
        .into_iter()
        .filter(|s| s.crosses_hosts())
        .collect()
}

/// Every crossing service of a run, created in this host's domain and kept alive.
pub struct Precreated {
    _keep: Vec<Box<dyn std::any::Any>>,
    /// The names, publish-subscribe ones first, then the `ready` event.
    pub names: Vec<String>,
    /// iceoryx2's hashes of the services, in the order of `names` (how the tunnel tells
    /// which of them it bridges).
    pub hashes: Vec<ServiceHash>,
}

impl std::fmt::Debug for Precreated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Precreated")
            .field("names", &self.names)
            .finish()
    }
}

/// Creates every service of [`tunneled_services`] and the `ready` event in `run`'s domain
/// with cohort's settings and room for the tunnel's relay publisher. Call it before the
/// tunnel starts and before any role of this host.
pub fn precreate(run: &Run) -> Result<Precreated, IpcError> {
    let mut keep: Vec<Box<dyn std::any::Any>> = Vec::new();
    let mut names_out = Vec::new();
    let mut hashes = Vec::new();
    let p = Relay::Tunnel;
    // The factory, kept alive, and its service's hash.
    fn kept<F: iceoryx2::service::port_factory::PortFactory + 'static>(
        factory: F,
    ) -> (Box<dyn std::any::Any>, ServiceHash) {
        let hash = *factory.service_hash();
        (Box::new(factory), hash)
    }
    for service in tunneled_services(run.vehicles()) {
        let (factory, hash) = match service {
            Service::Sensor(_) => kept(run.pubsub::<SensorSample>(service, p)?),
            Service::Command(_) => kept(run.pubsub::<Command>(service, p)?),
            Service::Broadcast(_) => kept(run.pubsub::<Broadcast>(service, p)?),
            Service::Leader => kept(run.pubsub::<LeaderSample>(service, p)?),
            Service::Topology => kept(run.pubsub::<Topology>(service, p)?),
            Service::Exits => kept(run.pubsub::<ProcessExit>(service, p)?),
            Service::Applied => kept(run.pubsub::<Applied>(service, p)?),
            Service::TopologyEvents | Service::PlantEvents => {
                kept(run.pubsub::<EventRecord>(service, p)?)
            }
            Service::Control | Service::Clock | Service::Lost => {
                kept(run.pubsub::<RunControl>(service, p)?)
            }
            Service::Requests => kept(run.pubsub::<ControlRequest>(service, p)?),
            Service::Answers => kept(run.pubsub::<ControlResponse>(service, p)?),
            // Host-local (`crosses_hosts` is false): never among the tunneled services.
            Service::Hello(_) | Service::Welcome(_) | Service::Frame | Service::ObservedEvents => {
                continue;
            }
        };
        keep.push(factory);
        hashes.push(hash);
        names_out.push(service.name(run.run_id()));
    }
    let ready = names::ready(run.run_id());
    let (factory, hash) = kept(run.event(&ready)?);
    keep.push(factory);
    hashes.push(hash);
    names_out.push(ready);
    Ok(Precreated {
        _keep: keep,
        names: names_out,
        hashes,
    })
}

/// The tunnel's beacon ports and the beacon service's hash.
pub struct BeaconPorts {
    pub publisher: Pub<TunnelBeacon>,
    pub subscriber: Sub<TunnelBeacon>,
    pub hash: ServiceHash,
}

/// The beacon service's ports: created after the tunnel relays every other service, so
/// that its relay is the last one declared (see [`Beacons`]).
pub fn beacon_ports(run: &Run) -> Result<BeaconPorts, IpcError> {
    let name = names::tunnel_beacon(run.run_id());
    // Every host's tunnel, one subscriber each; at most a few beacons queued.
    let limits = Limits {
        publishers: 1,
        subscribers: 1,
        nodes: run.limits(Service::Clock).nodes,
        buffer: 16,
    };
    // The factory's settings are those the subscriber and publisher below open with.
    let factory = run.pubsub_named::<TunnelBeacon>(&name, limits, Relay::Tunnel)?;
    let publisher = run.publisher_named::<TunnelBeacon>(&name, limits)?;
    let subscriber = run.subscriber_named::<TunnelBeacon>(&name, limits, 16)?;
    Ok(BeaconPorts {
        publisher,
        subscriber,
        hash: *factory.service_hash(),
    })
}

/// A host tag as the beacon's NUL-padded bytes.
pub fn host_bytes(host: Option<&str>) -> [u8; 16] {
    let mut out = [0u8; 16];
    if let Some(h) = host {
        for (o, b) in out.iter_mut().zip(h.bytes()) {
            *o = b;
        }
    }
    out
}

/// The host tag in a beacon (`-` for an untagged host).
pub fn host_text(bytes: &[u8; 16]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(16);
    match std::str::from_utf8(&bytes[..end]) {
        Ok("") => "-".into(),
        Ok(s) => s.to_string(),
        Err(_) => "?".into(),
    }
}

/// NTP's clock filter over the four time stamps of beacon echoes: the offset of the peer's
/// clock from ours, taken from the exchange with the shortest round trip of the last
/// [`ClockSync::WINDOW`] (the one least skewed by queueing on either way).
#[derive(Debug, Clone, Default)]
pub struct ClockSync {
    samples: VecDeque<(u64, i64)>,
}

impl ClockSync {
    pub const WINDOW: usize = 64;

    /// One exchange: we sent at `t1` (our clock), the peer received at `t2` and sent its
    /// echo at `t3` (its clock), we received the echo at `t4`.
    pub fn add(&mut self, t1: u64, t2: u64, t3: u64, t4: u64) {
        let (t1, t2, t3, t4) = (t1 as i128, t2 as i128, t3 as i128, t4 as i128);
        let rtt = (t4 - t1) - (t3 - t2);
        if rtt < 0 {
            return;
        }
        let offset = ((t2 - t1) + (t3 - t4)) / 2;
        self.samples.push_back((rtt as u64, offset as i64));
        if self.samples.len() > Self::WINDOW {
            self.samples.pop_front();
        }
    }

    /// (peer clock minus ours, round trip), both ns.
    pub fn estimate(&self) -> Option<(i64, u64)> {
        self.samples
            .iter()
            .min_by_key(|(rtt, _)| *rtt)
            .map(|&(rtt, offset)| (offset, rtt))
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// What one tunnel knows of another host's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerStatus {
    pub host: String,
    pub instance: u64,
    pub primary: bool,
    /// The peer said its roles have ended.
    pub done: bool,
    /// The process indices the peer's host runs.
    pub roles: Vec<usize>,
    /// The peer has echoed one of our beacons: samples cross both ways.
    pub echoed: bool,
    /// Milliseconds since its last beacon.
    pub silent_ms: u64,
    pub beacons: u64,
}

/// What `cohort-tunnel` tells its launcher, as JSON in its `--status` file (rewritten
/// every beacon period).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TunnelStatus {
    /// The services are relayed and every expected peer has echoed a beacon.
    pub up: bool,
    /// Services this tunnel relays.
    pub services: usize,
    pub peers: Vec<PeerStatus>,
    /// Run clock (the primary's) minus this host's clock, ns; 0 on the primary.
    pub offset_ns: Option<i64>,
    /// Round trip of the exchange the offset comes from, ns.
    pub rtt_ns: Option<u64>,
    /// Round trips measured so far with the primary (the clock filter's window).
    pub clock_samples: usize,
    /// Every round trip of this tunnel's beacons through a peer and back (two hops of a
    /// 96-byte sample: iceoryx2, tunnel, Zenoh, tunnel, iceoryx2), less the time the peer
    /// held it.
    pub round_trips: Option<RoundTrips>,
    /// Why the tunnel gave up, if it did.
    pub error: Option<String>,
    /// Tunnels heard whose beacons carry another [`SCHEMA_VERSION`]: another cohort build,
    /// whose roles this host's cannot talk to (their beacons are otherwise ignored).
    #[serde(default)]
    pub foreign: Vec<ForeignPeer>,
}

/// A tunnel of another cohort build, as its beacons tell.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ForeignPeer {
    pub host: String,
    pub instance: u64,
    pub schema_version: u32,
}

impl TunnelStatus {
    /// Reads a status file; `None` while it does not exist (or is being replaced).
    pub fn read(path: &std::path::Path) -> Option<TunnelStatus> {
        let text = std::fs::read_to_string(path).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Writes the status file atomically (a reader never sees half of it).
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        let tmp = path.with_extension("json.tmp");
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, path)
    }

    /// The process indices the peers run.
    pub fn remote_roles(&self) -> BTreeSet<usize> {
        self.peers
            .iter()
            .flat_map(|p| p.roles.iter().copied())
            .collect()
    }
}

/// Percentiles of the beacons' round trips, in microseconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundTrips {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

#[derive(Debug, Clone)]
struct Peer {
    host: String,
    primary: bool,
    done: bool,
    roles: [u64; 2],
    echoed: bool,
    last_heard_ns: u64,
    beacons: u64,
    /// The newest of our beacons it echoed (an echo repeats until it hears a newer one).
    last_echo: u64,
    /// (seq, its t_send, our t_recv) of its last beacon heard: what our next echo of it
    /// carries.
    heard: Option<(u64, u64, u64)>,
}

/// One tunnel's side of the beacon protocol.
///
/// Every period a tunnel publishes a beacon that echoes the last beacon it heard of one
/// peer (with the time it heard it), the peers in turn: with one slot per beacon, echoing
/// only the latest arrival would answer the same peer of two every time when their
/// beacons come in the same order. A peer's echo of *our* beacon proves that our samples reach it
/// and its reach us; since each tunnel creates its beacon relay last and Zenoh declares a
/// session's subscribers in order, it also proves that every other relay is declared on
/// the far side, so nothing published from then on is dropped for want of a subscriber.
/// A secondary host estimates its clock's offset from the primary's from the echoes the
/// primary sends it.
#[derive(Debug, Clone)]
pub struct Beacons {
    instance: u64,
    host: [u8; 16],
    flags: u32,
    roles: [u64; 2],
    seq: u64,
    /// The peer the last beacon echoed.
    echoed_last: Option<u64>,
    peers: BTreeMap<u64, Peer>,
    foreign: BTreeMap<u64, ForeignPeer>,
    sync: ClockSync,
    round_trips: hdrhistogram::Histogram<u64>,
}

impl Beacons {
    pub fn new(instance: u64, host: Option<&str>, placement: &Placement) -> Beacons {
        Beacons {
            instance,
            host: host_bytes(host),
            flags: if placement.is_primary() {
                beacon::PRIMARY
            } else {
                0
            },
            roles: placement.mask(),
            seq: 0,
            echoed_last: None,
            peers: BTreeMap::new(),
            foreign: BTreeMap::new(),
            sync: ClockSync::default(),
            // 1 ns to 100 s, 3 significant digits: cannot fail.
            round_trips: hdrhistogram::Histogram::new_with_bounds(1, 100_000_000_000, 3)
                .unwrap_or_else(|_| hdrhistogram::Histogram::new(3).expect("3 digits")),
        }
    }

    /// Marks this host's roles as ended (sent with the next beacons).
    pub fn set_done(&mut self) {
        self.flags |= beacon::DONE;
    }

    /// The next beacon to publish, sent at `now_ns` (this host's clock).
    pub fn next(&mut self, now_ns: u64) -> TunnelBeacon {
        self.seq += 1;
        // The next peer after the one echoed last that has sent a beacon, round the ring.
        let after = self.echoed_last.unwrap_or(0);
        let pick = self
            .peers
            .range(after.saturating_add(1)..)
            .chain(self.peers.range(..=after))
            .find_map(|(&instance, p)| p.heard.map(|h| (instance, h)));
        let (ei, es, et1, et2) = match pick {
            Some((instance, (seq, t_send, t_recv))) => {
                self.echoed_last = Some(instance);
                (instance, seq, t_send, t_recv)
            }
            None => (0, 0, 0, 0),
        };
        TunnelBeacon {
            schema_version: SCHEMA_VERSION,
            flags: self.flags,
            host: self.host,
            instance: self.instance,
            seq: self.seq,
            t_send_ns: now_ns,
            echo_instance: ei,
            echo_seq: es,
            echo_t_send_ns: et1,
            echo_t_recv_ns: et2,
            roles: self.roles,
        }
    }

    /// Takes in a beacon received at `now_ns` (ours included: the subscriber also sees
    /// this tunnel's own beacons, which are ignored).
    pub fn receive(&mut self, b: &TunnelBeacon, now_ns: u64) {
        if b.instance == self.instance {
            return;
        }
        if b.schema_version != SCHEMA_VERSION {
            self.foreign.insert(
                b.instance,
                ForeignPeer {
                    host: host_text(&b.host),
                    instance: b.instance,
                    schema_version: b.schema_version,
                },
            );
            return;
        }
        let peer = self.peers.entry(b.instance).or_insert(Peer {
            host: host_text(&b.host),
            primary: false,
            done: false,
            roles: [0; 2],
            echoed: false,
            last_heard_ns: now_ns,
            beacons: 0,
            last_echo: 0,
            heard: None,
        });
        peer.heard = Some((b.seq, b.t_send_ns, now_ns));
        peer.primary = b.flags & beacon::PRIMARY != 0;
        peer.done = b.flags & beacon::DONE != 0;
        peer.roles = b.roles;
        peer.last_heard_ns = now_ns;
        peer.beacons += 1;
        if b.echo_instance == self.instance && b.echo_seq > peer.last_echo {
            peer.echoed = true;
            peer.last_echo = b.echo_seq;
            let rtt = (now_ns as i128 - b.echo_t_send_ns as i128)
                - (b.t_send_ns as i128 - b.echo_t_recv_ns as i128);
            if rtt > 0 {
                let _ = self.round_trips.record(rtt as u64);
            }
            if peer.primary && self.flags & beacon::PRIMARY == 0 {
                self.sync
                    .add(b.echo_t_send_ns, b.echo_t_recv_ns, b.t_send_ns, now_ns);
            }
        }
    }

    /// The status at `now_ns`; `up` once `peers` peers have echoed (a secondary also
    /// needs the primary among them and a clock estimate), and `services` are relayed.
    pub fn status(&self, now_ns: u64, services: usize, peers: usize) -> TunnelStatus {
        let primary = self.flags & beacon::PRIMARY != 0;
        let echoed = self.peers.values().filter(|p| p.echoed).count();
        let estimate = if primary {
            Some((0, 0))
        } else {
            self.sync.estimate()
        };
        let primary_echoed = primary || self.peers.values().any(|p| p.primary && p.echoed);
        TunnelStatus {
            up: echoed >= peers && primary_echoed && estimate.is_some(),
            services,
            peers: self
                .peers
                .iter()
                .map(|(&instance, p)| PeerStatus {
                    host: p.host.clone(),
                    instance,
                    primary: p.primary,
                    done: p.done,
                    roles: mask_indices(p.roles),
                    echoed: p.echoed,
                    silent_ms: now_ns.saturating_sub(p.last_heard_ns) / 1_000_000,
                    beacons: p.beacons,
                })
                .collect(),
            offset_ns: estimate.map(|e| e.0),
            rtt_ns: if primary { None } else { estimate.map(|e| e.1) },
            clock_samples: self.sync.len(),
            round_trips: (!self.round_trips.is_empty()).then(|| {
                let us = |v: u64| v as f64 / 1000.0;
                RoundTrips {
                    count: self.round_trips.len(),
                    p50_us: us(self.round_trips.value_at_quantile(0.5)),
                    p99_us: us(self.round_trips.value_at_quantile(0.99)),
                    max_us: us(self.round_trips.max()),
                }
            }),
            error: None,
            foreign: self.foreign.values().cloned().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placements_parse_and_explain_themselves() {
        let p = Placement::parse("plant,leader,topology,recorder", 5).expect("valid");
        assert!(p.is_primary() && !p.contains(1) && p.contains(process_index::LEADER));
        let a = Placement::parse("agents", 5).expect("valid");
        assert_eq!(a.indices().collect::<Vec<_>>(), vec![1, 2, 3, 4, 5]);
        assert!(!a.is_primary());
        let some = Placement::parse("agent:2, agent:4-5", 5).expect("valid");
        assert_eq!(some.indices().collect::<Vec<_>>(), vec![2, 4, 5]);
        assert_eq!(some.spec(), "agent:2,agent:4,agent:5");
        assert_eq!(Placement::parse(&some.spec(), 5), Ok(some));
        assert!(
            Placement::parse("plant,recorder,leader,topology,agents", 5)
                .expect("valid")
                .is_all()
        );
        let e = Placement::parse("plant,leader", 5).expect_err("no recorder");
        assert!(
            e.to_string().contains("recorder runs with the plant"),
            "{e}"
        );
        let e = Placement::parse("agent:6", 5).expect_err("no vehicle 6");
        assert!(e.to_string().contains("vehicle 6 does not exist"), "{e}");
        let e = Placement::parse("agnets", 5).expect_err("typo");
        assert!(e.to_string().contains("unknown role \"agnets\""), "{e}");
        assert!(Placement::parse(" , ", 5).is_err());
    }

    #[test]
    fn role_masks_round_trip() {
        let p = Placement::parse("plant,recorder,agent:3", 64).expect("valid");
        assert_eq!(
            mask_indices(p.mask()),
            vec![3, process_index::PLANT, process_index::RECORDER]
        );
        assert_eq!(Role::node_of(3), "agent-3");
    }

    #[test]
    fn the_crossing_services_are_few() {
        let s = tunneled_services(64);
        assert_eq!(s.len(), 3 * 64 + 8);
        let names: Vec<String> = s.iter().map(|s| s.name("r1")).collect();
        assert!(names.iter().all(|n| n.starts_with("cohort/r1/")));
        assert!(
            !names
                .iter()
                .any(|n| n.contains("/wake/") || n.contains("/events/") || n.ends_with("applied"))
        );
    }

    #[test]
    fn host_tags_round_trip_through_beacons() {
        assert_eq!(host_text(&host_bytes(Some("host-b"))), "host-b");
        assert_eq!(host_text(&host_bytes(None)), "-");
    }

    #[test]
    fn the_clock_filter_keeps_the_shortest_round_trip() {
        // Peer clock = ours + 5 s. One-way delays 100 us out, 300 us back, then a queued
        // exchange (10 ms back) that must not win.
        let skew = 5_000_000_000i64;
        let mut s = ClockSync::default();
        let exchange = |s: &mut ClockSync, t1: u64, out: u64, hold: u64, back: u64| {
            let t2 = (t1 as i64 + out as i64 + skew) as u64;
            let t3 = t2 + hold;
            let t4 = (t3 as i64 - skew) as u64 + back;
            s.add(t1, t2, t3, t4);
        };
        exchange(&mut s, 1_000_000, 100_000, 50_000, 300_000);
        exchange(&mut s, 2_000_000, 100_000, 50_000, 10_000_000);
        let (offset, rtt) = s.estimate().expect("two samples");
        assert_eq!(rtt, 400_000);
        // The asymmetry (200 us) halves into the error, as with NTP.
        assert_eq!(offset, skew - 100_000);
    }

    #[test]
    fn two_tunnels_come_up_and_the_secondary_learns_the_offset() {
        let skew = -3_000_000_000i64; // the secondary's clock is 3 s behind
        let primary_place = Placement::parse("plant,leader,topology,recorder", 2).unwrap();
        let agents = Placement::parse("agents", 2).unwrap();
        let mut a = Beacons::new(11, Some("a"), &primary_place);
        let mut b = Beacons::new(22, Some("b"), &agents);
        assert!(!a.status(0, 10, 1).up && !b.status(0, 10, 1).up);
        let delay = 200_000u64;
        let mut now = 10_000_000_000u64; // the primary's clock
        let b_clock = |t: u64| (t as i64 + skew) as u64;
        for _ in 0..3 {
            let from_a = a.next(now);
            b.receive(&from_a, b_clock(now + delay));
            now += 1_000_000;
            let from_b = b.next(b_clock(now));
            a.receive(&from_b, now + delay);
            now += 1_000_000;
        }
        let sa = a.status(now, 10, 1);
        let sb = b.status(b_clock(now), 10, 1);
        assert!(sa.up && sb.up, "{sa:?} {sb:?}");
        assert_eq!(sa.offset_ns, Some(0));
        assert_eq!(
            sb.offset_ns,
            Some(-skew),
            "symmetric delays: an exact estimate"
        );
        assert_eq!(sb.rtt_ns, Some(2 * delay));
        let trips = sb.round_trips.expect("round trips");
        assert_eq!(
            trips.count, 2,
            "the first beacon of a had nothing of b to echo"
        );
        assert!((trips.p50_us - 400.0).abs() < 1.0, "{trips:?}");
        assert_eq!(sa.remote_roles(), [1, 2].into_iter().collect());
        assert!(sb.peers[0].primary && !sa.peers[0].primary);
        // The own beacon coming back through the subscriber changes nothing.
        let own = a.next(now);
        a.receive(&own, now);
        assert_eq!(a.status(now, 10, 1).peers.len(), 1);
    }

    #[test]
    fn three_tunnels_all_come_up_though_their_beacons_always_arrive_in_one_order() {
        let primary_place = Placement::parse("plant,leader,topology,recorder", 5).unwrap();
        let mut hosts = [
            Beacons::new(11, Some("a"), &primary_place),
            Beacons::new(22, Some("b"), &Placement::parse("agent:1-2", 5).unwrap()),
            Beacons::new(33, Some("c"), &Placement::parse("agent:3-5", 5).unwrap()),
        ];
        let mut now = 1_000_000_000u64;
        for _ in 0..4 {
            // Each round every tunnel sends, and every other hears them in the order
            // a, b, c: for a, c's beacon is always the last heard.
            let sent: Vec<TunnelBeacon> = hosts.iter_mut().map(|h| h.next(now)).collect();
            for h in hosts.iter_mut() {
                for b in &sent {
                    h.receive(b, now + 100_000);
                }
            }
            now += 100_000_000;
        }
        for h in &hosts {
            let s = h.status(now, 10, 2);
            assert!(s.up, "{s:?}");
            assert!(s.peers.iter().all(|p| p.echoed), "{s:?}");
        }
    }

    #[test]
    fn a_tunnel_of_another_schema_version_is_named_and_never_a_peer() {
        let primary_place = Placement::parse("plant,leader,topology,recorder", 2).unwrap();
        let agents = Placement::parse("agents", 2).unwrap();
        let mut a = Beacons::new(11, Some("a"), &primary_place);
        let mut b = Beacons::new(22, Some("b"), &agents);
        let mut other = b.next(1_000);
        other.schema_version = SCHEMA_VERSION - 1;
        a.receive(&other, 2_000);
        let s = a.status(3_000, 10, 1);
        assert!(!s.up && s.peers.is_empty(), "{s:?}");
        assert_eq!(
            s.foreign,
            vec![ForeignPeer {
                host: "b".into(),
                instance: 22,
                schema_version: SCHEMA_VERSION - 1
            }]
        );
        // The control: the same beacon at this build's version makes a peer, not a
        // foreign tunnel.
        a.receive(&b.next(4_000), 5_000);
        let s = a.status(6_000, 10, 1);
        assert_eq!(s.peers.len(), 1);
        assert_eq!(s.foreign.len(), 1, "what was heard before stays named");
        let mut fresh = Beacons::new(33, Some("c"), &primary_place);
        fresh.receive(&b.next(7_000), 8_000);
        assert!(fresh.status(9_000, 10, 1).foreign.is_empty());
    }

    #[test]
    fn a_status_file_round_trips() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("tunnel.json");
        assert!(TunnelStatus::read(&path).is_none());
        let s = TunnelStatus {
            up: true,
            services: 20,
            offset_ns: Some(-5),
            ..TunnelStatus::default()
        };
        s.write(&path).expect("write");
        assert_eq!(TunnelStatus::read(&path), Some(s));
    }
}
