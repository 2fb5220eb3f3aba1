//! Opening a task's ports: the [`Transport`] a driver runs over (iceoryx2 in the process
//! engine, [`crate::mem`] in process), the run's [`Wiring`] (who may hear whom, from the
//! scenario's graphs), the reading [`Policies`] of the driver, and [`Ports`], which opens
//! an inbox or outbox for one role as the run graph (`cohort_ipc_schema::graph`) wires it
//! and refuses one it does not.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use cohort_engine::{AgentStep, Freshness, Model};
use cohort_ipc_schema::{ControlRequest, ControlResponse, Message, Party, Role, Service};

use crate::port::{Inbox, Outbox, Policy, PortError, Publish, Receive, Sample};
use crate::timing::{Meter, Probe};

/// What carries a run's samples. Its ports need only what the run graph says of a
/// service: a subscriber asks for a buffer, a publisher names whom it wakes.
pub trait Transport {
    /// A subscription to `service` holding up to `buffer` samples.
    fn receiver<T: Message>(
        &self,
        service: Service,
        buffer: usize,
    ) -> Result<Box<dyn Receive<T>>, PortError>;

    /// The publisher of `service`, waking `wakes` (if they sleep) after each sample.
    fn publisher<T: Message>(
        &self,
        service: Service,
        wakes: &[Role],
    ) -> Result<Box<dyn Publish<T>>, PortError>;
}

/// The topology manager's end of runtime control (`cohort link`, `cohort vehicle`, `cohort
/// status`, the launcher's death notices), from any host: requests come on
/// `control/requests`, answers go to `control/answers`, each stamped with its request's
/// client and sequence number so that every client takes its own. Each request is
/// answered before the next is taken.
///
/// A client sends its request again until it has the answer (a request can be lost: one
/// that arrives before the manager subscribes, or one a starved tunnel drops), so the
/// server takes each (client, sequence) once: a repeat of one it answered gets the same
/// answer again and is not applied twice.
pub struct ControlServer {
    requests: Box<dyn Receive<ControlRequest>>,
    answers: Box<dyn Publish<ControlResponse>>,
    /// The client and sequence number of the request [`ControlServer::take`] returned.
    pending: Option<(u64, u64)>,
    /// The latest answers, newest last.
    answered: VecDeque<ControlResponse>,
}

/// How many answers the server keeps for repeated requests: two per client it serves.
const ANSWERS_KEPT: usize = 2 * cohort_ipc_schema::graph::CONTROL_CLIENTS;

impl ControlServer {
    /// The next pending request that is not a repeat of one answered already.
    pub fn take(&mut self) -> Result<Option<ControlRequest>, PortError> {
        while let Some(request) = self.requests.receive()?.map(Sample::into_inner) {
            let mine = |a: &&ControlResponse| a.client == request.client;
            if let Some(a) = self
                .answered
                .iter()
                .find(|a| mine(a) && a.sequence == request.sequence)
            {
                // Its answer was lost, or is on its way: send it again.
                let again = *a;
                self.answers.publish(again)?;
            } else if !self
                .answered
                .iter()
                .any(|a| mine(&a) && a.sequence > request.sequence)
            {
                self.pending = Some((request.client, request.sequence));
                return Ok(Some(request));
            }
            // Else older than what the client has been answered since: stale, dropped.
        }
        Ok(None)
    }

    /// Answers the request [`ControlServer::take`] returned last.
    pub fn answer(&mut self, mut response: ControlResponse) -> Result<(), PortError> {
        if let Some((client, sequence)) = self.pending.take() {
            response.client = client;
            response.sequence = sequence;
            if self.answered.len() == ANSWERS_KEPT {
                self.answered.pop_front();
            }
            self.answered.push_back(response);
            self.answers.publish(response)?;
        }
        Ok(())
    }
}

/// Who may hear whom in a run: every sender each agent may hear in any of the scenario's
/// graphs. The one description of an agent's ports that its task opens and `cohort
/// schema` hands a foreign agent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Wiring {
    /// Entry `j-1`: the senders agent `j` may hear, ascending.
    hears: Vec<Vec<usize>>,
    /// Entry `j-1`: whether the leader link may ever be in force for `j`.
    hears_leader: Vec<bool>,
}

impl Wiring {
    /// The wiring of `model`'s graphs.
    pub fn of(model: &Model) -> Wiring {
        let agents: Vec<AgentStep> = (1..=model.vehicles())
            .map(|j| AgentStep::new(model, j))
            .collect();
        Wiring {
            hears: agents.iter().map(AgentStep::listens_to).collect(),
            hears_leader: agents.iter().map(AgentStep::listens_to_leader).collect(),
        }
    }

    pub fn vehicles(&self) -> usize {
        self.hears.len()
    }

    /// The senders agent `j` may hear, ascending.
    pub fn hears(&self, j: usize) -> &[usize] {
        &self.hears[j - 1]
    }

    /// Whether the leader link may ever be in force for `j`.
    pub fn hears_leader(&self, j: usize) -> bool {
        self.hears_leader[j - 1]
    }

    /// Every agent that may hear `j`, ascending.
    pub fn heard_by(&self, j: usize) -> Vec<usize> {
        (1..=self.vehicles())
            .filter(|&i| i != j && self.hears(i).contains(&j))
            .collect()
    }

    /// Whom a sample on `service` wakes.
    pub fn wakes(&self, service: Service) -> Vec<Role> {
        service.wakes(self.vehicles(), &|j| self.heard_by(j))
    }
}

/// How a driver reads each inbox ([`Policy`]) and how much it buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policies {
    /// Every tick in order, waiting for it (the lockstep processes and the in-process
    /// engine).
    Lockstep,
    /// The in-process engine's slow controller (`--control-every`): as lockstep, but the
    /// plant and the recorder hold each vehicle's newest command.
    HeldCommands,
    /// The newest sample (realtime), the recorder reassembling ticks.
    Realtime,
    /// As [`Policies::Realtime`], for agents woken by their samples (`[realtime] trigger =
    /// "sensor"`): an agent's sensor sample and its neighbours' broadcasts are in once
    /// they are of the tick asked for ([`Policy::NewestFrom`]).
    Triggered,
}

impl Policies {
    /// The policy of `role`'s inbox on `service`.
    pub fn policy(self, role: Role, service: Service) -> Policy {
        // The events, the clock and the loss notices are read as queues in every mode:
        // each of their messages counts.
        if matches!(
            service,
            Service::TopologyEvents | Service::PlantEvents | Service::Clock | Service::Lost
        ) {
            return Policy::Queue;
        }
        match (self, role, service) {
            (Policies::Lockstep, _, _) => Policy::Exact,
            (Policies::HeldCommands, Role::Plant | Role::Recorder, Service::Command(_)) => {
                Policy::Newest
            }
            (Policies::HeldCommands, _, _) => Policy::Exact,
            (Policies::Triggered, Role::Agent(_), Service::Sensor(_) | Service::Broadcast(_)) => {
                Policy::NewestFrom
            }
            (Policies::Realtime | Policies::Triggered, Role::Recorder, Service::Command(_)) => {
                Policy::NewestUpTo
            }
            (Policies::Realtime | Policies::Triggered, Role::Recorder, _) => Policy::Queue,
            (Policies::Realtime | Policies::Triggered, _, _) => Policy::Newest,
        }
    }

    /// The realtime policies of a run whose agents start their steps by `trigger`.
    pub fn realtime(trigger: cohort_scenario::Trigger) -> Policies {
        match trigger {
            cohort_scenario::Trigger::Timer => Policies::Realtime,
            cohort_scenario::Trigger::Sensor => Policies::Triggered,
        }
    }

    pub fn is_realtime(self) -> bool {
        matches!(self, Policies::Realtime | Policies::Triggered)
    }
}

/// Opens one role's ports over a transport, as the run graph wires them, with the
/// driver's policies and, when it measures, its meter's probes.
pub struct Ports<'a, X: Transport> {
    pub transport: &'a X,
    pub role: Role,
    pub run_id: &'a str,
    pub wiring: &'a Wiring,
    pub policies: Policies,
    /// The driver's meter (realtime), and the link timeout it counts samples lost by.
    pub meter: Option<(Rc<RefCell<Meter>>, Freshness)>,
}

impl<X: Transport> Ports<'_, X> {
    fn not_wired(&self, service: Service) -> PortError {
        PortError::NotWired {
            role: self.role.node(),
            service: service.name(self.run_id),
        }
    }

    /// This role's inbox on `service`.
    pub fn inbox<T: Message>(&self, service: Service) -> Result<Inbox<T>, PortError> {
        let me = Party::Role(self.role);
        if !service.is_subscriber(me, self.wiring.vehicles()) || service.doc().payload != T::NAME {
            return Err(self.not_wired(service));
        }
        let realtime = self.policies.is_realtime();
        let buffer = service.buffer_for(me, realtime);
        let rx = self.transport.receiver::<T>(service, buffer)?;
        let name = service.name(self.run_id);
        let mut inbox = Inbox::new(rx, service, name, self.policies.policy(self.role, service));
        if realtime {
            // Realtime services overwrite their oldest sample: so does what drains them.
            inbox = inbox.with_bound(buffer);
        }
        Ok(match &self.meter {
            Some((meter, timeout)) if measured(self.role, service) => {
                let from = match service.publisher() {
                    Party::Role(r) => r.wake(),
                    Party::Launcher | Party::Tunnel | Party::Observer | Party::Client => {
                        "launcher".into()
                    }
                };
                let answers = service.answers().and_then(Service::vehicle);
                // A command is used only when fresh (the plant applies its own timeout).
                let timeout = (answers.is_none()).then_some(*timeout);
                let probe = Probe::link(
                    meter,
                    format!("{from} -> {}", self.role.wake()),
                    timeout,
                    answers,
                );
                inbox.with_probe(probe)
            }
            _ => inbox,
        })
    }

    /// This role's outbox on `service`.
    pub fn outbox<T: Message>(&self, service: Service) -> Result<Outbox<T>, PortError> {
        if service.publisher() != Party::Role(self.role) || service.doc().payload != T::NAME {
            return Err(self.not_wired(service));
        }
        let tx = self
            .transport
            .publisher::<T>(service, &self.wiring.wakes(service))?;
        let outbox = Outbox::new(tx, service);
        // A sample others answer (a sensor sample): remember when each tick's went out.
        let asked = Service::all(self.wiring.vehicles())
            .into_iter()
            .any(|s| s.answers() == Some(service));
        Ok(match (&self.meter, service.vehicle()) {
            (Some((meter, _)), Some(j)) if asked => outbox.with_probe(Probe::question(meter, j)),
            _ => outbox,
        })
    }

    /// The topology manager's end of runtime control.
    pub fn control_server(&self) -> Result<ControlServer, PortError> {
        let me = Party::Role(self.role);
        let (requests, answers) = (Service::Requests, Service::Answers);
        if !requests.is_subscriber(me, self.wiring.vehicles()) || answers.publisher() != me {
            return Err(self.not_wired(requests));
        }
        Ok(ControlServer {
            requests: self.transport.receiver(
                requests,
                requests.buffer_for(me, self.policies.is_realtime()),
            )?,
            answers: self.transport.publisher(answers, &[])?,
            pending: None,
            answered: VecDeque::new(),
        })
    }
}

/// Whether the meter measures the samples `role` takes from `service`: those a control
/// loop acts on (an agent's sensor sample, leader sample and neighbours' broadcasts, the
/// plant's commands); the recorder's are not a loop's.
fn measured(role: Role, service: Service) -> bool {
    matches!(
        (role, service),
        (
            Role::Agent(_),
            Service::Sensor(_) | Service::Leader | Service::Broadcast(_)
        ) | (Role::Plant, Service::Command(_))
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_triggered_agent_waits_for_its_sample_and_its_neighbours() {
        let p = Policies::realtime(cohort_scenario::Trigger::Sensor);
        assert!(p.is_realtime());
        let agent = Role::Agent(2);
        assert_eq!(p.policy(agent, Service::Sensor(2)), Policy::NewestFrom);
        assert_eq!(p.policy(agent, Service::Broadcast(1)), Policy::NewestFrom);
        // The leader's sample and the topology are read as the timer reads them.
        assert_eq!(p.policy(agent, Service::Leader), Policy::Newest);
        assert_eq!(p.policy(Role::Plant, Service::Command(2)), Policy::Newest);
        assert_eq!(
            p.policy(Role::Recorder, Service::Command(2)),
            Policy::NewestUpTo
        );
        // Control: the timer's agent never waits.
        let t = Policies::realtime(cohort_scenario::Trigger::Timer);
        assert_eq!(t, Policies::Realtime);
        assert_eq!(t.policy(agent, Service::Sensor(2)), Policy::Newest);
    }
}
