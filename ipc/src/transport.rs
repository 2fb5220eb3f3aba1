//! One run's iceoryx2 node and the typed publishers, subscribers, notifiers and listeners
//! every cohort process builds on.
//!
//! Every run lives in its own iceoryx2 domain (file prefix `cohort_<run-id>_`, see
//! `cohort_ipc_schema::domain_prefix`), so runs never see each other and a run's
//! shared-memory files can be told apart by name. Every service is created with the limits
//! of the run graph (one publisher, but one per runtime-control client on
//! `control/requests`; subscribers and nodes sized from the vehicle count: iceoryx2's
//! defaults of 8 subscribers and 20 nodes are far too small for 64 vehicles), no safe
//! overflow in lockstep (a sample is never overwritten: a full subscriber makes the
//! publisher wait), and the schema version as a service attribute, so a process built from
//! another schema is refused with a clear message.

use cohort_ipc_schema::{
    Message, Role, SCHEMA_ATTRIBUTE, SCHEMA_VERSION, Service, check_host_tag, check_run_id,
    domain_key, names,
};

use crate::contract::{Limits, limits};
use crate::domain::{domain_of, host, run_config};
use crate::error::{IpcError, iox};
use crate::housekeeping::nodes;
use crate::wake_flags::{PeerFlag, WakeFlags};
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::{
    AttributeVerifier, BackpressureStrategy, CallbackProgression, EventId, MessagingPattern,
    NodeName, ServiceName, SignalHandlingMode, ZeroCopySend,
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

pub use crate::domain::Svc;
/// A cohort publish-subscribe service of `T` (keeps the service alive while held).
pub type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>;
/// A cohort publisher of `T`.
pub type Pub<T> = Publisher<Svc, T, ()>;
/// A cohort subscriber of `T`.
pub type Sub<T> = Subscriber<Svc, T, ()>;

/// Whether a service is created with room for the tunnel's relay (one more publisher and
/// one more subscriber, the tunnel's): the tunnel pre-creates every service that crosses
/// hosts so, before any role starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Relay {
    /// A role's (or a client's) opener: the service's own limits, which iceoryx2 takes as
    /// lower bounds when the service exists.
    No,
    /// The tunnel's pre-creation.
    Tunnel,
}

/// The words before a subscriber's port id in a back-pressure report (see
/// [`Run::subscriber_of_port`]).
pub const BLOCKED_BY: &str = "subscriber port";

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
        let name = NodeName::new(role).map_err(|e| iox("node name", role, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // cohort installs its own SIGINT/SIGTERM handler (cohort_os::signals) so that every
            // wait loop can see a stop request.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| {
                // Another user's run of this id that started in the same instant: name it
                // rather than iceoryx2's InternalError.
                match crate::domain::check_shm_owner(&domain) {
                    Err(theirs) => theirs,
                    Ok(()) => iox("creating node", role, e),
                }
            })?;
        // iceoryx2 also cleans up on node creation, but only when it is configured to; do it
        // explicitly so it does not depend on a user's iceoryx2.toml (a method of the node
        // since iceoryx2 0.10).
        let _ = node.try_cleanup_dead_nodes();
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

    /// The limits of `service` in this run.
    pub fn limits(&self, service: Service) -> Limits {
        limits(service, self.vehicles)
    }

    /// Creates (or opens) `service` with its limits, and room for the tunnel's relay if
    /// `relay` says so ([`Relay`]). Keep the factory alive for as long as the service must
    /// exist.
    pub fn pubsub<T: Message>(
        &self,
        service: Service,
        relay: Relay,
    ) -> Result<PubSubFactory<T>, IpcError> {
        self.pubsub_named(&service.name(&self.run_id), self.limits(service), relay)
    }

    /// [`Run::pubsub`] of a service by its name and limits (the tunnel's beacon, which is
    /// not a role's).
    pub(crate) fn pubsub_named<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        limits: Limits,
        relay: Relay,
    ) -> Result<PubSubFactory<T>, IpcError> {
        let name = Self::service_name(service)?;
        let relay = usize::from(relay == Relay::Tunnel);
        let publishers = limits.publishers + relay;
        let safe_overflow = self.safe_overflow
            || service
                .strip_prefix(&format!("{}/", names::root(&self.run_id)))
                .and_then(Service::from_tail)
                .is_some_and(Service::always_safe_overflow);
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
            .enable_safe_overflow(safe_overflow)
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
                    safe_overflow,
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
    pub fn publisher<T: Message>(&self, service: Service) -> Result<Pub<T>, IpcError> {
        self.publisher_named(&service.name(&self.run_id), self.limits(service))
    }

    /// Opens an existing `observe/*` service of the run as an observer does: never
    /// creating it (`None`: the run has not made it, or is gone), asking for no more than
    /// one publisher, one subscriber slot, one node and a one-sample buffer (lower bounds
    /// when opening), and the service's own overflow setting.
    pub fn open_observed<T: Message>(
        &self,
        service: Service,
    ) -> Result<Option<PubSubFactory<T>>, IpcError> {
        let name = service.name(&self.run_id);
        let result = self
            .node
            .service_builder(&Self::service_name(&name)?)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(1)
            .max_nodes(1)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(crate::contract::BORROWED_SAMPLES)
            .history_size(crate::contract::HISTORY)
            .enable_safe_overflow(service.always_safe_overflow())
            .open_with_attributes(&self.verifier(&name)?);
        match result {
            Ok(factory) => Ok(Some(factory)),
            Err(PublishSubscribeOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(iox("opening service", &name, e)),
        }
    }

    /// [`Run::publisher`] of a service by its name and limits (the tunnel's beacon, a
    /// benchmark's services: not a role's).
    pub fn publisher_named<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        limits: Limits,
    ) -> Result<Pub<T>, IpcError> {
        let reported = std::sync::atomic::AtomicBool::new(false);
        let service_name = service.to_string();
        self.pubsub_named::<T>(service, limits, Relay::No)?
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
                if cohort_os::signals::stop_requested() {
                    return BackpressureAction::DiscardDataAndFail;
                }
                match crate::watchdog::watchdog() {
                    Some(after) if info.elapsed_time >= after => {
                        if !reported.swap(true, std::sync::atomic::Ordering::Relaxed) {
                            crate::watchdog::report_wait(&format!(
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
    pub fn subscriber<T: Message>(
        &self,
        service: Service,
        buffer: usize,
    ) -> Result<Sub<T>, IpcError> {
        self.subscriber_named(&service.name(&self.run_id), self.limits(service), buffer)
    }

    /// [`Run::subscriber`] of a service by its name and limits (not a role's).
    pub fn subscriber_named<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        service: &str,
        limits: Limits,
        buffer: usize,
    ) -> Result<Sub<T>, IpcError> {
        let buffer = buffer.min(limits.buffer);
        self.pubsub_named::<T>(service, limits, Relay::No)?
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
                Err(self.event_mismatch(service, &name))
            }
            Err(e) => Err(iox("opening event", service, e)),
        }
    }

    /// An event `service` (iceoryx2 name `name`) that exists with another schema version.
    fn event_mismatch(&self, service: &str, name: &ServiceName) -> IpcError {
        IpcError::SchemaMismatch {
            service: service.to_string(),
            theirs: self.their_version(name, MessagingPattern::Event),
            ours: self.schema,
        }
    }

    /// A notifier on the event `factory` of `service`, notifying only while `peer` sleeps
    /// if given.
    fn wake_on(
        factory: &iceoryx2::service::port_factory::event::PortFactory<Svc>,
        service: &str,
        peer: Option<PeerFlag>,
    ) -> Result<Wake, IpcError> {
        let notifier = factory
            .notifier_builder()
            .create()
            .map_err(|e| iox("creating notifier", service, e))?;
        Ok(Wake {
            notifier,
            service: service.to_string(),
            warned: std::cell::Cell::new(false),
            peer,
        })
    }

    /// A notifier of the event `service`.
    pub fn notifier(&self, service: &str) -> Result<Wake, IpcError> {
        Self::wake_on(&self.event(service)?, service, None)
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
        let index = Role::from_wake(who)
            .map(Role::index)
            .ok_or_else(|| iox("wake event", who, "unknown process"))?;
        let mut wake = self.notifier(&names::wake(&self.run_id, who))?;
        wake.peer = Some(PeerFlag::new(self.flags.clone(), index));
        Ok(wake)
    }

    /// Notifier of this host's tunnel (`wake/tunnel`), if a tunnel runs here: the tunnel
    /// makes its wake event before any role starts, so a host without one (a run on one
    /// host) has none, and its publishers notify nobody. It notifies only while the tunnel
    /// sleeps.
    pub fn tunnel_wake(&self) -> Result<Option<Wake>, IpcError> {
        let service = names::tunnel_wake(&self.run_id);
        let name = Self::service_name(&service)?;
        let factory = match self
            .node
            .service_builder(&name)
            .event()
            .open_with_attributes(&self.verifier(&service)?)
        {
            Ok(factory) => factory,
            Err(EventOpenError::DoesNotExist) => return Ok(None),
            Err(EventOpenError::IncompatibleAttributes) => {
                return Err(self.event_mismatch(&service, &name));
            }
            Err(e) => return Err(iox("opening event", &service, e)),
        };
        let peer = PeerFlag::new(self.flags.clone(), cohort_ipc_schema::process_index::TUNNEL);
        Self::wake_on(&factory, &service, Some(peer)).map(Some)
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
            ($t:ty, $service:expr) => {{
                let factory = self.pubsub::<$t>($service, Relay::No).ok()?;
                factory.dynamic_config().list_subscribers(|d| {
                    if d.subscriber_id.value() == port {
                        owner = Some(d.node_id);
                        return CallbackProgression::Stop;
                    }
                    CallbackProgression::Continue
                });
            }};
        }
        let tail = service.strip_prefix(&format!("{}/", names::root(&self.run_id)))?;
        match Service::from_tail(tail)? {
            x @ Service::Sensor(_) => find!(s::SensorSample, x),
            x @ Service::Command(_) => find!(s::Command, x),
            x @ Service::Broadcast(_) => find!(s::Broadcast, x),
            x @ Service::Leader => find!(s::LeaderSample, x),
            x @ Service::Topology => find!(s::Topology, x),
            x @ Service::Applied => find!(s::Applied, x),
            x @ (Service::Control | Service::Clock | Service::Lost) => find!(s::RunControl, x),
            x @ Service::Exits => find!(s::ProcessExit, x),
            x @ (Service::Hello(_) | Service::Welcome(_)) => find!(s::Hello, x),
            x @ (Service::TopologyEvents | Service::PlantEvents | Service::ObservedEvents) => {
                find!(s::EventRecord, x)
            }
            x @ Service::Frame => find!(s::Frame, x),
            x @ Service::Requests => find!(s::ControlRequest, x),
            x @ Service::Answers => find!(s::ControlResponse, x),
        }
        let owner = owner?;
        let pid = crate::housekeeping::node_pid(&owner);
        let name = nodes(&self.domain)
            .ok()?
            .into_iter()
            .find(|n| n.id == owner.value())
            .map_or_else(|| "?".to_string(), |n| n.name);
        Some((name, pid))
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
        self.notify_sleeper();
    }

    /// [`Wake::notify`], saying whether it notified (the consumer slept).
    pub fn notify_sleeper(&self) -> bool {
        match &self.peer {
            Some(peer) if !peer.asleep() => false,
            _ => {
                self.notify_id(0);
                true
            }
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

/// Whether run `run_id` has runtime control on this host (its `control/requests`: the
/// topology manager's, or on another host of the run the one its tunnel relays), checked
/// without joining the run (a node would leave a file behind in the domain of a run that
/// does not exist).
pub fn control_exists(run_id: &str) -> Result<bool, IpcError> {
    let config = run_config(&domain_of(run_id))?;
    let service = Service::Requests.name(run_id);
    let name = Run::service_name(&service)?;
    Svc::does_exist(&name, &config, MessagingPattern::PublishSubscribe)
        .map_err(|e| iox("looking up service", &service, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::limits;
    use crate::housekeeping::{fresh_run_id, remove_domain_counter};

    #[test]
    fn limits_grow_with_the_vehicle_count() {
        let small = limits(Service::Leader, 5);
        let big = limits(Service::Leader, 64);
        assert!(small.subscribers > 5 && big.subscribers > 64);
        assert!(
            big.nodes > 64 + 4,
            "every process of a run may open a service"
        );
        assert!(limits(Service::Broadcast(1), 64).subscribers >= 63);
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
        let foreign = Run::join(&id, "foreign", 5).expect("joining");
        let command = Service::Command(1);
        let _old = foreign
            .subscriber_named::<OldCommand>(&command.name(&id), foreign.limits(command), 2)
            .expect("the foreign build creates it first");
        let ours = Run::join(&id, "ours", 5).expect("joining");
        let err = ours
            .subscriber::<cohort_ipc_schema::Command>(command, 2)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("payload type") && err.contains("88 bytes") && err.contains("104 bytes"),
            "{err}"
        );
        // The right layout, but a realtime opener of a lockstep service.
        let sensor = Service::Sensor(1);
        let _lockstep = foreign
            .subscriber::<cohort_ipc_schema::SensorSample>(sensor, 2)
            .expect("creating");
        let realtime = Run::join_mode(&id, "realtime", 5, true).expect("joining");
        let err = realtime
            .subscriber::<cohort_ipc_schema::SensorSample>(sensor, 2)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("enable_safe_overflow") && err.contains("realtime"),
            "{err}"
        );
        // And a run of more vehicles needs more subscriber slots than five vehicles give.
        let _small = foreign
            .subscriber::<cohort_ipc_schema::LeaderSample>(Service::Leader, 2)
            .expect("creating");
        let big = Run::join(&id, "big", 64).expect("joining");
        let err = big
            .subscriber::<cohort_ipc_schema::LeaderSample>(Service::Leader, 2)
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
