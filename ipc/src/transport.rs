//! One run's iceoryx2 node and the typed publishers, subscribers, notifiers and listeners
//! every cohort process builds on.
//!
//! Every run lives in its own iceoryx2 domain (file prefix `cohort_<run-id>_`, see
//! `cohort_ipc_schema::domain_prefix`), so runs never see each other and a run's
//! shared-memory files can be told apart by name. Every service is created with
//! `max_publishers = 1`, limits sized from the vehicle count (iceoryx2's defaults of 8
//! subscribers and 20 nodes are far too small for 64 vehicles), no safe overflow (a sample is
//! never overwritten: a full subscriber makes the publisher wait), and the schema version as a
//! service attribute, so a process built from another schema is refused with a clear message.

use std::time::Duration;

use cohort_ipc_schema::{
    SCHEMA_ATTRIBUTE, SCHEMA_VERSION, check_domain_key, check_host_tag, check_run_id, domain_key,
    domain_prefix, names,
};

use crate::wake_flags::{PeerFlag, WakeFlags};
use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::{
    AttributeVerifier, BackpressureStrategy, CallbackProgression, EventId, FileName,
    MessagingPattern, NodeName, Path as IoxPath, SemanticString, ServiceName, SignalHandlingMode,
    ZeroCopySend,
};
use iceoryx2::service::Service as _;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

/// What an opener asks of a publish-subscribe service, to name what an existing one lacks.
struct Requested {
    type_name: &'static str,
    size: usize,
    align: usize,
    publishers: usize,
    subscribers: usize,
    nodes: usize,
    buffer: usize,
    safe_overflow: bool,
}

/// The iceoryx2 service variant of every cohort port: inter-process, single-threaded ports.
pub type Svc = iceoryx2::service::ipc::Service;
/// A cohort publish-subscribe service of `T` (keeps the service alive while held).
pub type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>;
/// A cohort publisher of `T`.
pub type Pub<T> = Publisher<Svc, T, ()>;
/// A cohort subscriber of `T`.
pub type Sub<T> = Subscriber<Svc, T, ()>;

/// Ticks the leader and the topology manager may run ahead of the plant. They are pure
/// functions of time in lockstep, so running ahead takes them off the critical path.
pub const LOOKAHEAD: u64 = 32;
/// The plant announces its tick on the clock service every `CLOCK_BATCH` ticks (and
/// notifies whoever sleeps on it), so the leader and topology manager wake once per batch.
pub const CLOCK_BATCH: u64 = 16;
/// Buffer of the recorder's subscribers: how far the recorder may lag before back-pressure
/// holds the producers.
pub const RECORDER_BUFFER: usize = 256;
/// Buffer of a lockstep consumer that is never more than a tick or two behind.
pub const LOCKSTEP_BUFFER: usize = 4;
/// Buffer of an agent's leader and topology subscribers: the lookahead plus slack.
pub const AHEAD_BUFFER: usize = LOOKAHEAD as usize + 8;
// A consumer of a run-ahead producer must hold the whole lookahead, and the recorder at
// least as much as anyone.
const _: () = assert!(AHEAD_BUFFER as u64 >= LOOKAHEAD && RECORDER_BUFFER >= AHEAD_BUFFER);
/// Nodes kept free on every service for a tool (`cohort status`) or the Zenoh tunnel.
/// Ports are not: every subscriber slot belongs to a role (see [`Kind::limits`]).
pub(crate) const SPARE: usize = 2;
/// Publishers of a service that crosses hosts: its one cohort producer (on whichever host)
/// and, in every domain, the tunnel relaying the other hosts' samples into it.
pub const TUNNELED_PUBLISHERS: usize = 2;

/// The words before a subscriber's port id in a back-pressure report (see
/// [`Run::subscriber_of_port`]).
pub const BLOCKED_BY: &str = "subscriber port";

/// Errors of the transport layer.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error(transparent)]
    RunId(#[from] cohort_ipc_schema::BadRunId),
    #[error(
        "service {service} speaks cohort schema version {theirs}, this process speaks \
         version {ours}: every process of a run must be built from the same cohort schema"
    )]
    SchemaMismatch {
        service: String,
        theirs: String,
        ours: u32,
    },
    #[error(
        "service {service} exists with other settings than this process asks for: {}; \
         every process of a run must open it as `cohort schema` says",
        differences.join("; ")
    )]
    SettingsMismatch {
        service: String,
        differences: Vec<String>,
    },
    #[error(
        "service {service} already has its publisher: only one process may publish on it \
         (is another process of this run, or an impostor, already running?)"
    )]
    PublisherTaken { service: String },
    #[error("{what} {service}: {detail}")]
    Iceoryx {
        what: &'static str,
        service: String,
        detail: String,
    },
    #[error(
        "protocol violation on {service}: expected tick {expected}, received tick {got} \
         (a process of this run is out of step)"
    )]
    OutOfStep {
        service: String,
        expected: u64,
        got: u64,
    },
}

fn iox(what: &'static str, service: &str, detail: impl std::fmt::Debug) -> IpcError {
    IpcError::Iceoryx {
        what,
        service: service.to_string(),
        detail: format!("{detail:?}"),
    }
}

/// The kinds of publish-subscribe service; each has its own limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `vehicle/<j>/sensor`: agent `j` and the recorder.
    Sensor,
    /// `vehicle/<j>/command`: the plant and the recorder.
    Command,
    /// `vehicle/<j>/broadcast`: the agents that may hear `j`.
    Broadcast,
    /// `leader`: every agent and the recorder.
    Leader,
    /// `topology`: every agent, the plant and the recorder.
    Topology,
    /// `events/<who>`: the recorder.
    Events,
    /// `plant/applied`: the recorder.
    Applied,
    /// `control`: every process.
    Control,
    /// `clock`: leader, topology manager, recorder.
    Clock,
    /// `vehicle-lost`: plant, agents, recorder.
    Lost,
    /// `tunnel/beacon`: every host's `cohort-tunnel`.
    Beacon,
    /// `exits`: every host's launcher to the primary's, one notice per process that died.
    Exits,
}

/// Limits of one service, identical for every process of a run because all of them derive
/// them from the same vehicle count (iceoryx2 refuses to open a service with larger limits
/// than it was created with).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    pub subscribers: usize,
    pub nodes: usize,
    pub buffer: usize,
}

impl Kind {
    /// The limits of this kind of service in a run of `vehicles` followers.
    pub fn limits(self, vehicles: usize) -> Limits {
        let m = vehicles;
        // Every subscriber a role opens, counted.
        let (subscribers, buffer) = match self {
            // Agent j and the recorder.
            Kind::Sensor => (2, RECORDER_BUFFER),
            // The plant and the recorder.
            Kind::Command => (2, RECORDER_BUFFER),
            // The recorder.
            Kind::Events | Kind::Applied => (1, RECORDER_BUFFER),
            // The agents that may hear j: at most m - 1.
            Kind::Broadcast => (m, LOCKSTEP_BUFFER),
            // Every agent and the recorder.
            Kind::Leader => (m + 1, RECORDER_BUFFER),
            // Every agent, the plant and the recorder.
            Kind::Topology => (m + 2, RECORDER_BUFFER),
            // Every role, and a secondary host's launcher.
            Kind::Control => (m + 5, LOCKSTEP_BUFFER),
            // The leader, the topology manager, the recorder and the launcher.
            Kind::Clock => (4, RECORDER_BUFFER),
            // The plant, the agents and the recorder. At most one notice per vehicle in
            // a run: a buffer of MAX_VEHICLES never fills.
            Kind::Lost => (m + 2, cohort_ipc_schema::MAX_VEHICLES),
            // The primary host's launcher; a notice per process of the run at most.
            Kind::Exits => (1, cohort_ipc_schema::process_index::MAX + 1),
            // The tunnel.
            Kind::Beacon => (1, 16),
        };
        // No spare subscriber slot: in lockstep a subscriber that never reads holds its
        // publisher by back-pressure, so a stray one (a tool, a bug, a rogue process of
        // the same user) could freeze the run. With every slot taken by the roles that
        // need it, such a subscriber is refused when it tries to attach. An observer
        // reads the recorder's run folder instead.
        Limits {
            subscribers,
            // Every process of the run may open any service (a tool, a monitor): nodes are
            // cheap, ports are what costs memory.
            nodes: m + 6 + SPARE,
            buffer,
        }
    }
}

/// This process's host tag (`--host`), set once at start-up; `None`: untagged.
static HOST: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// Sets this process's host tag: the iceoryx2 domain of every run it joins becomes
/// `<run-id>.<host>` (see [`cohort_ipc_schema::domain_key`]). Call once, before joining a
/// run; a second call with another tag is refused.
pub fn set_host(host: Option<&str>) -> Result<(), IpcError> {
    if let Some(h) = host {
        check_host_tag(h).map_err(|e| iox("host tag", h, e.to_string()))?;
    }
    let wanted = host.map(str::to_string);
    let set = HOST.get_or_init(|| wanted.clone());
    if *set != wanted {
        return Err(iox(
            "host tag",
            host.unwrap_or(""),
            "already set to another tag",
        ));
    }
    Ok(())
}

/// This process's host tag, if any.
pub fn host() -> Option<&'static str> {
    HOST.get().and_then(|h| h.as_deref())
}

/// The domain key of run `run_id` on this process's host.
pub fn domain_of(run_id: &str) -> String {
    domain_key(run_id, host())
}

/// One process's attachment to one run: its iceoryx2 node in the run's domain.
pub struct Run {
    run_id: String,
    /// The iceoryx2 domain: the run id, or `<run-id>.<host>`.
    domain: String,
    vehicles: usize,
    node: Node<Svc>,
    flags: std::sync::Arc<WakeFlags>,
    schema: u32,
    /// Realtime runs: every service overwrites its oldest sample when a subscriber is
    /// full (each consumer wants the newest sample, and a slow one must never hold a
    /// producer's timer); lockstep runs never drop one.
    safe_overflow: bool,
}

impl std::fmt::Debug for Run {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("run_id", &self.run_id)
            .field("vehicles", &self.vehicles)
            .finish()
    }
}

/// The iceoryx2 configuration of a domain (a run id, or `<run-id>.<host>`, see
/// [`domain_of`]): the global one with the domain's file prefix.
pub fn run_config(domain: &str) -> Result<Config, IpcError> {
    check_domain_key(domain)?;
    // iceoryx2's defaults, not a user's iceoryx2.toml: every process of a run must agree
    // on the settings, and cohort sets every limit it needs per service anyway.
    let mut config = Config::default();
    let prefix = domain_prefix(domain);
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| iox("file prefix", &prefix, e))?;
    let root = iceoryx2_root()?;
    let path = IoxPath::new(root.as_bytes()).map_err(|e| iox("iceoryx2 root", &root, e))?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// Environment variable naming the folder iceoryx2 keeps cohort's node and service
/// records in, instead of [`iceoryx2_root`]'s per-user default.
pub const ROOT_ENV: &str = "COHORT_IOX2_ROOT";

/// The folder iceoryx2 keeps the node and service records of cohort's runs in:
/// `$COHORT_IOX2_ROOT`, else `/tmp/cohort-<uid>/iceoryx2/`. One per Unix user, so that
/// users of a shared machine never meet in each other's records (iceoryx2's own default,
/// `/tmp/iceoryx2/`, is created by the first user with group read access only, which
/// locks every other user out). Every process of a run, a controller written elsewhere
/// included, must use the same folder. Shared memory stays in `/dev/shm`, named by the
/// run's domain prefix.
pub fn iceoryx2_root() -> Result<String, IpcError> {
    static ROOT: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        if let Some(dir) = std::env::var_os(ROOT_ENV) {
            let mut dir = dir.to_string_lossy().into_owned();
            if !dir.ends_with('/') {
                dir.push('/');
            }
            return Ok(dir);
        }
        // SAFETY: getuid has no preconditions.
        let uid = unsafe { libc::getuid() };
        let base = std::path::PathBuf::from(format!("/tmp/cohort-{uid}"));
        private_dir(&base, uid)?;
        Ok(format!("{}/iceoryx2/", base.display()))
    })
    .clone()
    .map_err(|detail| IpcError::Iceoryx {
        what: "iceoryx2 root folder",
        service: "/tmp".into(),
        detail,
    })
}

/// Creates `dir` readable by its owner only, or checks that an existing one is ours and
/// private (a folder of that name made by another user must not receive our records).
fn private_dir(dir: &std::path::Path, uid: u32) -> Result<(), String> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            let meta =
                std::fs::symlink_metadata(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            if !meta.is_dir() || meta.uid() != uid {
                Err(format!(
                    "{} exists but is not a folder of user {uid}: remove it, or set {ROOT_ENV} \
                     to a folder of your own",
                    dir.display()
                ))
            } else if meta.mode() & 0o077 != 0 {
                Err(format!(
                    "{} is open to other users (mode {:o}): chmod 700 it",
                    dir.display(),
                    meta.mode() & 0o777
                ))
            } else {
                Ok(())
            }
        }
        Err(e) => Err(format!("creating {}: {e}", dir.display())),
    }
}

/// Removes what dead processes of the domain (a run id, see [`domain_of`]) left behind
/// (shared memory, node and port records), e.g. after a `kill -9`. Returns (cleaned,
/// failed).
pub fn cleanup_dead_nodes(domain: &str) -> Result<(u64, u64), IpcError> {
    let config = run_config(domain)?;
    let state = Node::<Svc>::try_cleanup_dead_nodes(&config);
    Ok((state.cleanups, state.failed_cleanups))
}

/// One node of a domain as [`nodes`] lists it: its name (the role, e.g. `agent-3`), the
/// process that made it, and whether that process is gone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEntry {
    pub name: String,
    pub pid: u32,
    pub dead: bool,
    /// iceoryx2's id of the node.
    pub id: u128,
}

/// Every node of the domain (a run id, see [`domain_of`]) this user may see, alive or
/// dead: how a process of a run that is not one's child (a split run's, a controller
/// started by hand) is seen to die.
pub fn nodes(domain: &str) -> Result<Vec<NodeEntry>, IpcError> {
    use iceoryx2::node::NodeView;
    let config = run_config(domain)?;
    let mut out = Vec::new();
    Node::<Svc>::list(&config, |state| {
        let (view_name, id, dead) = match &state {
            NodeState::Alive(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                *v.id(),
                false,
            ),
            NodeState::Dead(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                *v.id(),
                true,
            ),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {
                return CallbackProgression::Continue;
            }
        };
        out.push(NodeEntry {
            name: view_name.unwrap_or_default(),
            pid: u32::try_from(id.pid().value()).unwrap_or(0),
            dead,
            id: id.value(),
        });
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    Ok(out)
}

/// Removes what the dead node `id` of the domain left behind (its ports' shared memory and
/// records), so that the processes that fed it are no longer held by its full queues.
/// Whether it was there to remove.
pub fn remove_dead_node(domain: &str, id: u128) -> Result<bool, IpcError> {
    use iceoryx2::node::NodeView;
    let config = run_config(domain)?;
    let mut found = None;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Dead(view) = state
            && view.id().value() == id
        {
            found = Some(view);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    match found {
        Some(view) => view
            .try_remove_stale_resources()
            .map(|()| true)
            .map_err(|e| iox("removing a dead node of domain", domain, e)),
        None => Ok(false),
    }
}

/// Number of live nodes of the domain (any process still attached to it).
pub fn live_nodes(domain: &str) -> Result<usize, IpcError> {
    let config = run_config(domain)?;
    let mut alive = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    Ok(alive)
}

impl Run {
    /// Joins run `run_id` of `vehicles` followers as `role` (the node name, e.g.
    /// `agent-3`). Dead nodes of the run are cleaned up first, so a run id reused after a
    /// crash starts cleanly.
    pub fn join(run_id: &str, role: &str, vehicles: usize) -> Result<Run, IpcError> {
        Self::join_mode(run_id, role, vehicles, false)
    }

    /// [`Run::join`] for a lockstep (`realtime = false`) or a realtime run. Every process
    /// of a run must join it in the same mode (the services' overflow setting differs).
    pub fn join_mode(
        run_id: &str,
        role: &str,
        vehicles: usize,
        realtime: bool,
    ) -> Result<Run, IpcError> {
        Self::join_on(run_id, host(), role, vehicles, realtime)
    }

    /// [`Run::join_mode`] in the domain of run `run_id` on host `host` rather than this
    /// process's own (a test bed playing several hosts on one machine).
    pub fn join_on(
        run_id: &str,
        host: Option<&str>,
        role: &str,
        vehicles: usize,
        realtime: bool,
    ) -> Result<Run, IpcError> {
        check_run_id(run_id)?;
        if let Some(h) = host {
            check_host_tag(h).map_err(|e| iox("host tag", h, e.to_string()))?;
        }
        let domain = domain_key(run_id, host);
        let config = run_config(&domain)?;
        // iceoryx2 also cleans up on node creation, but only when it is configured to; do it
        // explicitly so it does not depend on a user's iceoryx2.toml.
        let _ = Node::<Svc>::try_cleanup_dead_nodes(&config);
        let name = NodeName::new(role).map_err(|e| iox("node name", role, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // cohort installs its own SIGINT/SIGTERM handler (ipc::signals) so that every
            // wait loop can see a stop request.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| iox("creating node", role, e))?;
        Ok(Run {
            run_id: run_id.to_string(),
            flags: WakeFlags::open(&domain)?,
            domain,
            vehicles,
            node,
            schema: SCHEMA_VERSION,
            safe_overflow: realtime,
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    pub fn vehicles(&self) -> usize {
        self.vehicles
    }

    /// The iceoryx2 domain this process joined the run in.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// Whether the run's services overwrite their oldest sample (realtime runs).
    pub fn safe_overflow(&self) -> bool {
        self.safe_overflow
    }

    /// The process's iceoryx2 node.
    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// The run's wake flags (see [`crate::wake_flags`]).
    pub fn flags(&self) -> &std::sync::Arc<WakeFlags> {
        &self.flags
    }

    /// Speaks another schema version: services this `Run` creates carry it, and services
    /// of any other version are refused. For tests and compatibility checks only.
    pub fn speaking_schema(mut self, version: u32) -> Self {
        self.schema = version;
        self
    }

    fn verifier(&self, service: &str) -> Result<AttributeVerifier, IpcError> {
        let version = self.schema.to_string();
        let key = SCHEMA_ATTRIBUTE
            .try_into()
            .map_err(|e| iox("attribute key", service, e))?;
        let value = version
            .as_str()
            .try_into()
            .map_err(|e| iox("attribute value", service, e))?;
        AttributeVerifier::new()
            .require(&key, &value)
            .map_err(|e| iox("attribute", service, e))
    }

    /// The schema version an existing service was created with, for error messages.
    fn their_version(&self, service: &ServiceName, pattern: MessagingPattern) -> String {
        let details = match Svc::details(service, self.node.config(), pattern) {
            Ok(Some(details)) => details,
            _ => return "unknown".to_string(),
        };
        let Ok(key) = SCHEMA_ATTRIBUTE.try_into() else {
            return "unknown".to_string();
        };
        match details.static_details.attributes().key_value(&key, 0) {
            Some(value) => value.to_string(),
            None => "none (not a cohort service)".to_string(),
        }
    }

    fn service_name(service: &str) -> Result<ServiceName, IpcError> {
        ServiceName::new(service).map_err(|e| iox("service name", service, e))
    }

    fn pubsub<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        kind: Kind,
    ) -> Result<PubSubFactory<T>, IpcError> {
        self.pubsub_with::<T>(service, kind, 1)
    }

    /// Creates (or opens) `service` with room for `publishers` publishers: the Zenoh tunnel
    /// pre-creates every service that crosses hosts with [`TUNNELED_PUBLISHERS`], before any
    /// role starts (a role's opener asks for one publisher, which iceoryx2 takes as a lower
    /// bound). Keep the factory alive for as long as the service must exist.
    pub fn pubsub_with<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        kind: Kind,
        publishers: usize,
    ) -> Result<PubSubFactory<T>, IpcError> {
        let name = Self::service_name(service)?;
        let limits = kind.limits(self.vehicles);
        // A relayed service (the tunnel pre-creates it) has the tunnel's subscriber too.
        let relay = usize::from(publishers > 1);
        let result = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(publishers)
            .max_subscribers(limits.subscribers + relay)
            .max_nodes(limits.nodes)
            .subscriber_max_buffer_size(limits.buffer)
            .subscriber_max_borrowed_samples(crate::contract::BORROWED_SAMPLES)
            .history_size(crate::contract::HISTORY)
            .enable_safe_overflow(self.safe_overflow)
            .open_or_create_with_attributes(&self.verifier(service)?);
        use PublishSubscribeOpenError as O;
        match result {
            Ok(factory) => Ok(factory),
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                e @ (O::IncompatibleAttributes
                | O::IncompatibleTypes
                | O::DoesNotSupportRequestedMinBufferSize
                | O::DoesNotSupportRequestedMinHistorySize
                | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
                | O::DoesNotSupportRequestedAmountOfPublishers
                | O::DoesNotSupportRequestedAmountOfSubscribers
                | O::DoesNotSupportRequestedAmountOfNodes
                | O::IncompatibleOverflowBehavior),
            )) => {
                let theirs = self.their_version(&name, MessagingPattern::PublishSubscribe);
                if theirs != self.schema.to_string() {
                    return Err(IpcError::SchemaMismatch {
                        service: service.to_string(),
                        theirs,
                        ours: self.schema,
                    });
                }
                let ours = Requested {
                    type_name: crate::contract::type_name_of::<T>(),
                    size: size_of::<T>(),
                    align: align_of::<T>(),
                    publishers,
                    subscribers: limits.subscribers + relay,
                    nodes: limits.nodes,
                    buffer: limits.buffer,
                    safe_overflow: self.safe_overflow,
                };
                let mut differences = self.pubsub_differences(&name, &ours);
                if differences.is_empty() {
                    differences.push(format!("{e:?}"));
                }
                Err(IpcError::SettingsMismatch {
                    service: service.to_string(),
                    differences,
                })
            }
            Err(e) => Err(iox("opening service", service, e)),
        }
    }

    /// What an existing publish-subscribe service has that an opener asking for `ours`
    /// cannot accept, one sentence per setting (empty if it cannot be read).
    fn pubsub_differences(&self, name: &ServiceName, ours: &Requested) -> Vec<String> {
        let details =
            match Svc::details(name, self.node.config(), MessagingPattern::PublishSubscribe) {
                Ok(Some(details)) => details,
                _ => return Vec::new(),
            };
        let config = details.static_details.publish_subscribe();
        let payload = &config.message_type_details().payload;
        let mut out = Vec::new();
        let theirs_type = payload.type_name().to_string();
        if theirs_type != ours.type_name
            || payload.size() != ours.size
            || payload.alignment() != ours.align
        {
            out.push(format!(
                "payload type: the service has {theirs_type} ({} bytes, alignment {}), this \
                 process {} ({} bytes, alignment {})",
                payload.size(),
                payload.alignment(),
                ours.type_name,
                ours.size,
                ours.align
            ));
        }
        let mut at_least = |what: &str, theirs: usize, wanted: usize| {
            if theirs < wanted {
                out.push(format!(
                    "{what}: the service has {theirs}, this process needs {wanted}"
                ));
            }
        };
        at_least("max_publishers", config.max_publishers(), ours.publishers);
        at_least(
            "max_subscribers",
            config.max_subscribers(),
            ours.subscribers,
        );
        at_least("max_nodes", config.max_nodes(), ours.nodes);
        at_least(
            "subscriber_max_buffer_size",
            config.subscriber_max_buffer_size(),
            ours.buffer,
        );
        at_least(
            "subscriber_max_borrowed_samples",
            config.subscriber_max_borrowed_samples(),
            crate::contract::BORROWED_SAMPLES,
        );
        if config.has_safe_overflow() != ours.safe_overflow {
            out.push(format!(
                "enable_safe_overflow: the service has {}, this process needs {} (a {} run)",
                config.has_safe_overflow(),
                ours.safe_overflow,
                if ours.safe_overflow {
                    "realtime"
                } else {
                    "lockstep"
                }
            ));
        }
        out
    }

    /// The one publisher of `service`. A second one is refused ([`IpcError::PublisherTaken`]).
    pub fn publisher<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        kind: Kind,
    ) -> Result<Pub<T>, IpcError> {
        let reported = std::sync::atomic::AtomicBool::new(false);
        let service_name = service.to_string();
        self.pubsub::<T>(service, kind)?
            .publisher_builder()
            .max_loaned_samples(1)
            // Back-pressure: wait for a full subscriber instead of dropping (the recorder must
            // never lose a sample, the lockstep must never skip one).
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            // ...but not past a stop request: a consumer that died (or was stopped) would
            // otherwise hold this process in iceoryx2's retry loop, deaf to SIGTERM. And a
            // consumer that does not read for the watchdog time is named (by its port: the
            // launcher finds its process), as a waiting process is.
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if crate::signals::stop_requested() {
                    return BackpressureAction::DiscardDataAndFail;
                }
                match crate::wait::watchdog() {
                    Some(after) if info.elapsed_time >= after => {
                        if !reported.swap(true, std::sync::atomic::Ordering::Relaxed) {
                            crate::wait::report_wait(&format!(
                                "blocked {:.1} s delivering on {service_name}: {BLOCKED_BY} {:032x} does not read",
                                info.elapsed_time.as_secs_f64(),
                                info.receiver_port_id
                            ));
                        }
                    }
                    _ => reported.store(false, std::sync::atomic::Ordering::Relaxed),
                }
                BackpressureAction::Retry
            })
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => IpcError::PublisherTaken {
                    service: service.to_string(),
                },
                e => iox("creating publisher", service, e),
            })
    }

    /// A subscriber of `service` holding up to `buffer` samples.
    pub fn subscriber<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        kind: Kind,
        buffer: usize,
    ) -> Result<Sub<T>, IpcError> {
        let buffer = buffer.min(kind.limits(self.vehicles).buffer);
        self.pubsub::<T>(service, kind)?
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| iox("creating subscriber", service, e))
    }

    /// Creates (or opens) the event `service` with cohort's settings (the tunnel
    /// pre-creates `ready`). Keep the factory alive for as long as it must exist.
    pub fn event(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let name = Self::service_name(service)?;
        let m = self.vehicles;
        let settings = crate::contract::event_settings();
        let result = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(settings.max_notifiers.at(m))
            .max_listeners(settings.max_listeners)
            .max_nodes(settings.max_nodes.at(m))
            .event_id_max_value(settings.event_id_max_value)
            .open_or_create_with_attributes(&self.verifier(service)?);
        match result {
            Ok(factory) => Ok(factory),
            Err(EventOpenOrCreateError::EventOpenError(EventOpenError::IncompatibleAttributes)) => {
                Err(IpcError::SchemaMismatch {
                    service: service.to_string(),
                    theirs: self.their_version(&name, MessagingPattern::Event),
                    ours: self.schema,
                })
            }
            Err(e) => Err(iox("opening event", service, e)),
        }
    }

    /// A notifier of the event `service`.
    pub fn notifier(&self, service: &str) -> Result<Wake, IpcError> {
        let notifier = self
            .event(service)?
            .notifier_builder()
            .create()
            .map_err(|e| iox("creating notifier", service, e))?;
        Ok(Wake {
            notifier,
            service: service.to_string(),
            warned: std::cell::Cell::new(false),
            peer: None,
        })
    }

    /// A listener of the event `service`. Only create one for a process that really sleeps
    /// on it: notifications that nobody consumes fill the socket buffer and every later
    /// `notify` fails and logs (see BENCHMARKS.md, "Why lockstep processes poll").
    pub fn listener(&self, service: &str) -> Result<Listener<Svc>, IpcError> {
        self.event(service)?
            .listener_builder()
            .create()
            .map_err(|e| iox("creating listener", service, e))
    }

    /// Notifier of the wake event of `who` (`plant`, `vehicle/<j>`, ...); it notifies only
    /// while `who` has announced that it sleeps.
    pub fn wake_of(&self, who: &str) -> Result<Wake, IpcError> {
        let index = wake_index(who).ok_or_else(|| iox("wake event", who, "unknown process"))?;
        let mut wake = self.notifier(&names::wake(&self.run_id, who))?;
        wake.peer = Some(PeerFlag::new(self.flags.clone(), index));
        Ok(wake)
    }
}

impl Run {
    /// The node (name and process id) that owns the subscriber port `port` of `service`
    /// (from a back-pressure report, [`BLOCKED_BY`]), if it is still there.
    pub fn subscriber_of_port(&self, service: &str, port: u128) -> Option<(String, u32)> {
        use cohort_ipc_schema as s;
        use iceoryx2::prelude::PortFactory as _;
        let mut owner = None;
        macro_rules! find {
            ($t:ty, $kind:expr) => {{
                let factory = self.pubsub::<$t>(service, $kind).ok()?;
                factory.dynamic_config().list_subscribers(|d| {
                    if d.subscriber_id.value() == port {
                        owner = Some(d.node_id);
                        return CallbackProgression::Stop;
                    }
                    CallbackProgression::Continue
                });
            }};
        }
        let last = service.rsplit('/').next().unwrap_or("");
        match last {
            "sensor" => find!(s::SensorSample, Kind::Sensor),
            "command" => find!(s::Command, Kind::Command),
            "broadcast" => find!(s::Broadcast, Kind::Broadcast),
            "leader" => find!(s::LeaderSample, Kind::Leader),
            "topology" if !service.contains("/events/") => find!(s::Topology, Kind::Topology),
            "applied" => find!(s::Applied, Kind::Applied),
            "control" => find!(s::RunControl, Kind::Control),
            "clock" => find!(s::RunControl, Kind::Clock),
            "vehicle-lost" => find!(s::RunControl, Kind::Lost),
            "exits" => find!(s::ProcessExit, Kind::Exits),
            _ if service.contains("/events/") => find!(s::EventRecord, Kind::Events),
            _ => return None,
        }
        let owner = owner?;
        let pid = u32::try_from(owner.pid().value()).unwrap_or(0);
        let name = nodes(&self.domain)
            .ok()?
            .into_iter()
            .find(|n| n.id == owner.value())
            .map_or_else(|| "?".to_string(), |n| n.name);
        Some((name, pid))
    }
}

/// The process index behind a wake name: `leader`, `plant`, `topology`, `recorder`,
/// `vehicle/<j>`.
pub fn wake_index(who: &str) -> Option<usize> {
    use cohort_ipc_schema::process_index as p;
    match who {
        "leader" => Some(p::LEADER),
        "plant" => Some(p::PLANT),
        "topology" => Some(p::TOPOLOGY),
        "recorder" => Some(p::RECORDER),
        _ => who
            .strip_prefix("vehicle/")
            .and_then(|j| j.parse::<usize>().ok())
            .filter(|j| (1..=cohort_ipc_schema::MAX_VEHICLES).contains(j)),
    }
}

/// A notifier on someone's wake (or the ready) event.
pub struct Wake {
    notifier: Notifier<Svc>,
    service: String,
    warned: std::cell::Cell<bool>,
    /// The consumer's sleep flag (wake events); `None`: always notify (the ready event).
    peer: Option<PeerFlag>,
}

impl Wake {
    /// Call after publishing: wakes the consumer if it sleeps (or is about to), and does
    /// nothing (no system call) while it polls.
    pub fn notify(&self) {
        match &self.peer {
            Some(peer) if !peer.asleep() => {}
            _ => self.notify_id(0),
        }
    }

    /// Notifies with an event id (the ready event carries the process index).
    pub fn notify_id(&self, id: usize) {
        if let Err(e) = self.notifier.notify_with_custom_event_id(EventId::new(id)) {
            // A lost wake-up only delays a blocking peer until its next timeout; log once
            // rather than flood the log on every tick.
            if !self.warned.replace(true) {
                tracing::warn!("notify on {} failed: {e:?}", self.service);
            }
        }
    }
}

/// Publishes a copy of `value` (the messages are a few dozen bytes; copying into the loaned
/// sample is the zero-copy write).
pub fn send<T: std::fmt::Debug + ZeroCopySend + Copy>(
    publisher: &Pub<T>,
    value: T,
    service: &str,
) -> Result<(), IpcError> {
    publisher
        .send_copy(value)
        .map(|_| ())
        .map_err(|e| iox("sending on", service, e))
}

/// Receives the next sample, copied out (and the shared-memory slot released at once).
pub fn receive<T: std::fmt::Debug + ZeroCopySend + Copy>(
    subscriber: &Sub<T>,
    service: &str,
) -> Result<Option<T>, IpcError> {
    match subscriber.receive() {
        Ok(Some(sample)) => Ok(Some(*sample)),
        Ok(None) => Ok(None),
        Err(e) => Err(iox("receiving on", service, e)),
    }
}

/// The topology manager's control service (request-response), as built by the manager and
/// by every client: settings a client may not override, so both sides spell them once.
pub type ControlFactory = iceoryx2::service::port_factory::request_response::PortFactory<
    Svc,
    cohort_ipc_schema::ControlRequest,
    (),
    cohort_ipc_schema::ControlResponse,
    (),
>;

/// How many clients may talk to a run's topology manager at once (the launcher and a few
/// `cohort link` / `cohort status`).
pub const CONTROL_CLIENTS: usize = 8;

impl Run {
    fn control_builder(
        &self,
        name: &ServiceName,
    ) -> iceoryx2::service::builder::request_response::Builder<
        cohort_ipc_schema::ControlRequest,
        (),
        cohort_ipc_schema::ControlResponse,
        (),
        Svc,
    > {
        let c = crate::contract::control_settings();
        self.node
            .service_builder(name)
            .request_response::<cohort_ipc_schema::ControlRequest, cohort_ipc_schema::ControlResponse>()
            .max_servers(c.max_servers)
            .max_clients(c.max_clients)
            .max_nodes(c.max_nodes)
            .max_active_requests_per_client(c.max_active_requests_per_client)
            .max_response_buffer_size(c.max_response_buffer_size)
            .enable_safe_overflow_for_requests(c.safe_overflow_requests)
            .enable_safe_overflow_for_responses(c.safe_overflow_responses)
    }

    /// The topology manager's side of `control/topology` (its one server is what makes
    /// it the only authority: `max_servers = 1`).
    pub fn create_topology_control(&self) -> Result<ControlFactory, IpcError> {
        let service = names::topology_control(&self.run_id);
        let name = Self::service_name(&service)?;
        self.control_builder(&name)
            .open_or_create_with_attributes(&self.verifier(&service)?)
            .map_err(|e| iox("creating service", &service, e))
    }

    /// A client's side of `control/topology`: opens it, `Ok(None)` if the run has no
    /// topology manager (no such run, or it has ended).
    pub fn open_topology_control(&self) -> Result<Option<ControlFactory>, IpcError> {
        use iceoryx2::service::builder::request_response::RequestResponseOpenError as O;
        let service = names::topology_control(&self.run_id);
        let name = Self::service_name(&service)?;
        match self
            .control_builder(&name)
            .open_with_attributes(&self.verifier(&service)?)
        {
            Ok(factory) => Ok(Some(factory)),
            Err(O::DoesNotExist) => Ok(None),
            Err(O::IncompatibleAttributes) => Err(IpcError::SchemaMismatch {
                service: service.clone(),
                theirs: self.their_version(&name, MessagingPattern::RequestResponse),
                ours: self.schema,
            }),
            Err(e) => Err(iox("opening service", &service, e)),
        }
    }
}

/// Whether run `run_id` has a topology manager to talk to, checked without joining the
/// run (a node would leave a file behind in the domain of a run that does not exist).
pub fn topology_control_exists(run_id: &str) -> Result<bool, IpcError> {
    let config = run_config(&domain_of(run_id))?;
    let service = names::topology_control(run_id);
    let name = Run::service_name(&service)?;
    Svc::does_exist(&name, &config, MessagingPattern::RequestResponse)
        .map_err(|e| iox("looking up service", &service, e))
}

/// A short, unique-enough run id: time and pid in base 36.
pub fn fresh_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or(Duration::ZERO)
        .as_nanos() as u64;
    format!(
        "r{}-{}",
        base36(nanos / 1000 % 36u64.pow(8)),
        base36(u64::from(std::process::id()))
    )
}

fn base36(mut v: u64) -> String {
    const DIGITS: &[u8] = b"0123456789abcdefghijklmnopqrstuvwxyz";
    let mut out = Vec::new();
    loop {
        out.push(DIGITS[(v % 36) as usize]);
        v /= 36;
        if v == 0 {
            break;
        }
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// Names of the files the domain (a run id, see [`domain_of`]) has in `/dev/shm`, for
/// leak checks.
pub fn shm_files(domain: &str) -> Vec<String> {
    let prefix = domain_prefix(domain);
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// Removes the run domain's node counter (`<prefix>..._node.<version>.global_mgmt` in
/// `/dev/shm`), which iceoryx2 keeps for ever by design (it numbers the nodes of a domain).
/// Done only once no node of the run is alive, dead or alive: with one domain per run,
/// nothing else will ever use it. Returns the files still left.
pub fn remove_domain_counter(domain: &str) -> Result<Vec<String>, IpcError> {
    let config = run_config(domain)?;
    let mut nodes = 0;
    Node::<Svc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    if nodes == 0 {
        WakeFlags::unlink(domain);
        for name in shm_files(domain) {
            if name.ends_with(".global_mgmt") {
                let _ = std::fs::remove_file(std::path::Path::new("/dev/shm").join(&name));
            }
        }
    }
    Ok(shm_files(domain))
}

/// Cleans up earlier runs whose processes are all gone but left files behind (their
/// launcher was killed, say): every `cohort_<id>_*` file in `/dev/shm` whose run has no
/// live node and that is older than `min_age` (so a run that is just starting is never
/// touched). Returns the run ids swept.
pub fn sweep_dead_runs(min_age: Duration) -> Vec<String> {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    let mut ids = std::collections::BTreeSet::new();
    for entry in dir.flatten() {
        let name = entry.file_name();
        let Some(id) = name.to_str().and_then(cohort_ipc_schema::domain_of_file) else {
            continue;
        };
        let old = entry
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= min_age);
        if old {
            ids.insert(id.to_string());
        }
    }
    let mut swept = Vec::new();
    for id in ids {
        if live_nodes(&id).unwrap_or(1) == 0 {
            let _ = cleanup_dead_nodes(&id);
            let _ = remove_domain_counter(&id);
            swept.push(id);
        }
    }
    swept
}

/// A message that belongs to one lockstep tick.
pub trait Ticked: std::fmt::Debug + Copy + ZeroCopySend + 'static {
    fn tick(&self) -> u64;
}

macro_rules! ticked {
    ($($t:ty),*) => {$(
        impl Ticked for $t {
            fn tick(&self) -> u64 {
                self.header.tick
            }
        }
    )*};
}

ticked!(
    cohort_ipc_schema::SensorSample,
    cohort_ipc_schema::Command,
    cohort_ipc_schema::Applied,
    cohort_ipc_schema::LeaderSample,
    cohort_ipc_schema::Broadcast,
    cohort_ipc_schema::Topology,
    cohort_ipc_schema::RunControl,
    cohort_ipc_schema::EventRecord
);

/// The next sample of `subscriber` if there is one; it must belong to tick `k`, since every
/// lockstep service carries every tick once, in order.
pub fn next_at<T: Ticked>(
    subscriber: &Sub<T>,
    service: &str,
    k: u64,
) -> Result<Option<T>, IpcError> {
    match receive(subscriber, service)? {
        None => Ok(None),
        Some(v) if v.tick() == k => Ok(Some(v)),
        Some(v) => Err(IpcError::OutOfStep {
            service: service.to_string(),
            expected: k,
            got: v.tick(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wake_names_map_to_process_indices() {
        use cohort_ipc_schema::process_index as p;
        assert_eq!(wake_index("plant"), Some(p::PLANT));
        assert_eq!(wake_index("leader"), Some(p::LEADER));
        assert_eq!(wake_index("vehicle/64"), Some(64));
        assert_eq!(wake_index("vehicle/0"), None);
        assert_eq!(wake_index("vehicle/65"), None);
        assert_eq!(wake_index("nobody"), None);
    }

    #[test]
    fn limits_grow_with_the_vehicle_count() {
        let small = Kind::Leader.limits(5);
        let big = Kind::Leader.limits(64);
        assert!(small.subscribers > 5 && big.subscribers > 64);
        assert!(
            big.nodes > 64 + 4,
            "every process of a run may open a service"
        );
        assert!(Kind::Broadcast.limits(64).subscribers >= 63);
    }

    /// A foreign build's `Command` of the old documented size (88 bytes, no `dropped`).
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("cohort::Command")]
    #[repr(C)]
    struct OldCommand {
        header: cohort_ipc_schema::Header,
        rest: [u64; 7],
    }

    #[test]
    fn a_service_of_another_layout_or_mode_is_refused_naming_what_differs() {
        let id = format!("mismatch-{}", std::process::id());
        let name = names::command(&id, 1);
        let foreign = Run::join(&id, "foreign", 5).expect("joining");
        let _old = foreign
            .subscriber::<OldCommand>(&name, Kind::Command, 2)
            .expect("the foreign build creates it first");
        let ours = Run::join(&id, "ours", 5).expect("joining");
        let err = ours
            .subscriber::<cohort_ipc_schema::Command>(&name, Kind::Command, 2)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("payload type") && err.contains("88 bytes") && err.contains("104 bytes"),
            "{err}"
        );
        // The right layout, but a realtime opener of a lockstep service.
        let sensor = names::sensor(&id, 1);
        let _lockstep = foreign
            .subscriber::<cohort_ipc_schema::SensorSample>(&sensor, Kind::Sensor, 2)
            .expect("creating");
        let realtime = Run::join_mode(&id, "realtime", 5, true).expect("joining");
        let err = realtime
            .subscriber::<cohort_ipc_schema::SensorSample>(&sensor, Kind::Sensor, 2)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("enable_safe_overflow") && err.contains("realtime"),
            "{err}"
        );
        // And a run of more vehicles needs more subscriber slots than five vehicles give.
        let leader = names::leader(&id);
        let _small = foreign
            .subscriber::<cohort_ipc_schema::LeaderSample>(&leader, Kind::Leader, 2)
            .expect("creating");
        let big = Run::join(&id, "big", 64).expect("joining");
        let err = big
            .subscriber::<cohort_ipc_schema::LeaderSample>(&leader, Kind::Leader, 2)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("max_subscribers: the service has 6, this process needs 65"),
            "{err}"
        );
        drop((_old, _lockstep, _small));
        drop((foreign, ours, realtime, big));
        assert_eq!(
            remove_domain_counter(&id).expect("cleaning up"),
            Vec::<String>::new()
        );
    }

    #[test]
    fn fresh_run_ids_are_valid() {
        let id = fresh_run_id();
        assert!(cohort_ipc_schema::check_run_id(&id).is_ok(), "{id}");
    }
}
