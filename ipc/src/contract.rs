//! Every service of a run with the settings its opener must request, derived from the run
//! graph (`cohort_ipc_schema::graph`): the transport builds its services from it, `cohort
//! schema` prints it, and a test checks `ipc-schema/README.md` against it. A foreign
//! process that requests exactly these settings opens the services cohort creates (and
//! creates them so that cohort can open them).

use serde::Serialize;

use cohort_ipc_schema::{Service, graph::max_nodes, process_index};

/// Nodes kept free on every service for a tool (`cohort status`) or the Zenoh tunnel.
/// Ports are not: every subscriber slot belongs to a role.
pub const SPARE: usize = 2;

pub use cohort_ipc_schema::graph::CONTROL_CLIENTS;

/// Limits of one service, identical for every process of a run because all of them derive
/// them from the same vehicle count (iceoryx2 refuses to open a service with larger limits
/// than it was created with).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Publishers on one host, the tunnel's relay aside.
    pub publishers: usize,
    pub subscribers: usize,
    pub nodes: usize,
    pub buffer: usize,
}

/// The limits of `service` in a run of `m` followers: a subscriber slot for every party
/// the run graph subscribes (no spare one: in lockstep a subscriber that never read would
/// hold its publisher by back-pressure, so a stray one, a tool, a bug, a rogue process of
/// the same user, is refused when it tries to attach); nodes for every process of the run
/// and a tool (and the runtime-control clients on the control services).
pub fn limits(service: Service, m: usize) -> Limits {
    Limits {
        publishers: service.publishers(),
        subscribers: service.subscribers(m).len(),
        nodes: max_nodes(m, SPARE) + service.extra_nodes(),
        buffer: service.max_buffer(),
    }
}

/// A count that grows with the number of followers `m`: `per_vehicle * m + plus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Count {
    pub per_vehicle: usize,
    pub plus: usize,
}

impl Count {
    /// The count in a run of `m` followers.
    pub fn at(self, m: usize) -> usize {
        self.per_vehicle * m + self.plus
    }

    /// `m`, `m + 2`, `4`, as the README writes it.
    pub fn text(self) -> String {
        match (self.per_vehicle, self.plus) {
            (0, p) => p.to_string(),
            (1, 0) => "m".to_string(),
            (1, p) => format!("m + {p}"),
            (k, 0) => format!("{k} m"),
            (k, p) => format!("{k} m + {p}"),
        }
    }

    /// Reads a count off a function of `m` that is affine in `m` (checked at 64).
    fn of(f: impl Fn(usize) -> usize) -> Count {
        let plus = f(0);
        let count = Count {
            per_vehicle: f(1) - plus,
            plus,
        };
        debug_assert_eq!(count.at(64), f(64), "not affine in m");
        count
    }
}

/// One publish-subscribe service.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PubSubService {
    /// Below `cohort/<run-id>/`; `<j>` stands for a vehicle.
    pub name: &'static str,
    /// The payload's documentation name (`SensorSample`); its iceoryx2 type name is
    /// `cohort::` followed by it.
    pub payload: &'static str,
    pub publisher: &'static str,
    pub subscribers: &'static str,
    /// The service, vehicle 1 for a per-vehicle one.
    #[serde(skip)]
    pub service: Service,
    pub max_publishers: usize,
    pub max_subscribers: Count,
    pub max_nodes: Count,
    pub subscriber_max_buffer_size: usize,
    pub subscriber_max_borrowed_samples: usize,
    pub history_size: usize,
    /// `enable_safe_overflow` in a lockstep run.
    pub safe_overflow_lockstep: bool,
    /// `enable_safe_overflow` in a realtime run.
    pub safe_overflow_realtime: bool,
    /// The Zenoh tunnel relays it between hosts (pre-created with one more publisher and
    /// one more subscriber, the tunnel's).
    pub crosses_hosts: bool,
}

/// Settings every publish-subscribe service shares.
pub const BORROWED_SAMPLES: usize = 1;
/// No late joiner is ever sent old samples.
pub const HISTORY: usize = 0;

/// Every publish-subscribe service of a run, in the README's order.
pub fn pubsub_services() -> Vec<PubSubService> {
    Service::patterns()
        .into_iter()
        .map(|service| {
            let doc = service.doc();
            let at = |m| limits(service, m);
            PubSubService {
                name: doc.pattern,
                payload: doc.payload,
                publisher: doc.publisher,
                subscribers: doc.subscribers,
                service,
                max_publishers: service.publishers(),
                max_subscribers: Count::of(|m| at(m).subscribers),
                max_nodes: Count::of(|m| at(m).nodes),
                subscriber_max_buffer_size: at(1).buffer,
                subscriber_max_borrowed_samples: BORROWED_SAMPLES,
                history_size: HISTORY,
                safe_overflow_lockstep: service.always_safe_overflow(),
                safe_overflow_realtime: true,
                crosses_hosts: service.crosses_hosts(),
            }
        })
        .collect()
}

/// One event service.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventService {
    pub name: &'static str,
    pub listener: &'static str,
    pub notified_by: &'static str,
    pub event_id: &'static str,
}

/// The settings of every event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct EventSettings {
    pub max_notifiers: Count,
    pub max_listeners: usize,
    pub max_nodes: Count,
    pub event_id_max_value: usize,
}

/// Every event service of a run.
pub fn event_services() -> Vec<EventService> {
    vec![
        EventService {
            name: "ready",
            listener: "launcher",
            notified_by: "every process, once its ports are up",
            event_id: "its process index",
        },
        EventService {
            name: "wake/<who>",
            listener: "that process, only when it sleeps",
            notified_by: "whoever publishes something it waits for",
            event_id: "0",
        },
    ]
}

/// Who may be woken: `wake/plant`, `wake/leader`, `wake/topology`, `wake/recorder`,
/// `wake/vehicle/<j>`.
pub const WAKE_NAMES: [&str; 5] = ["plant", "leader", "topology", "recorder", "vehicle/<j>"];

/// The settings every event service is created with: anyone may notify a wake or ready
/// event (each agent, its neighbours, the plant, leader, topology manager and launcher).
pub fn event_settings() -> EventSettings {
    EventSettings {
        max_notifiers: Count {
            per_vehicle: 1,
            plus: 6 + SPARE,
        },
        max_listeners: 1 + SPARE,
        max_nodes: Count {
            per_vehicle: 1,
            plus: 6 + SPARE,
        },
        event_id_max_value: process_index::MAX,
    }
}

/// The iceoryx2 type name of a payload type (`cohort::SensorSample`).
pub fn type_name_of<T: iceoryx2::prelude::ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` only returns the name given by `#[type_name]`; it reads nothing.
    unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() }
}

/// The publish-subscribe service a concrete name (below `cohort/<run-id>/`) belongs to.
pub fn service_of(name: &str) -> Option<PubSubService> {
    let pattern = match name.split('/').collect::<Vec<_>>().as_slice() {
        ["vehicle", j, last] if j.parse::<usize>().is_ok() => format!("vehicle/<j>/{last}"),
        _ => name.to_string(),
    };
    pubsub_services().into_iter().find(|s| s.name == pattern)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_affine_and_read_as_the_readme_writes_them() {
        for s in pubsub_services() {
            for m in [1, 5, 64] {
                assert_eq!(s.max_subscribers.at(m), limits(s.service, m).subscribers);
                assert_eq!(s.max_nodes.at(m), limits(s.service, m).nodes);
            }
        }
        let broadcast = service_of("vehicle/3/broadcast").expect("known");
        assert_eq!(broadcast.max_subscribers.text(), "m");
        assert_eq!(
            service_of("topology")
                .expect("known")
                .max_subscribers
                .text(),
            "m + 2"
        );
        assert_eq!(
            service_of("clock").expect("known").max_subscribers.text(),
            "4"
        );
        assert!(service_of("vehicle/x/sensor").is_none());
    }

    #[test]
    fn the_crossing_services_are_the_tunnels() {
        let crossing: Vec<String> = crate::tunnel::tunneled_services(1)
            .into_iter()
            .map(|s| s.name("r")["cohort/r/".len()..].to_string())
            .collect();
        for s in pubsub_services() {
            let concrete = s.name.replace("<j>", "1");
            assert_eq!(s.crosses_hosts, crossing.contains(&concrete), "{}", s.name);
        }
    }
}
