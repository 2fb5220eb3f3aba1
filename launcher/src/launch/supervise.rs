//! Supervision of a live run: which process died, whether the run goes on without it,
//! and whether the run still makes progress.
//!
//! * A death is seen two ways: a child of this launcher exiting badly, and a dead
//!   iceoryx2 node in the run's domain (a process of the run that is not this launcher's
//!   child: one started by hand, or a secondary host's, reported through `exits`).
//!   Either is named the same way (`agent-3 (pid 1234) was killed by signal 9 at tick
//!   5120`). What it left in shared memory is removed at once, so that its full queues
//!   hold nobody back.
//! * An agent's death is survived when the scenario says `on_vehicle_loss = "continue"`:
//!   the topology manager is told, and marks the vehicle lost from its next tick. A
//!   secondary host reports its deaths to the primary, which decides.
//! * The watchdog: when the plant's clock has not advanced for `--watchdog` seconds, the
//!   launcher says what each process waits for (their `cohort-wait:` reports, with the
//!   process behind a subscriber that holds a publisher), and with `--stall-timeout` it
//!   ends the run.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use cohort_ipc::transport::{self, BLOCKED_BY, receive};
use cohort_ipc::tunnel::{host_bytes, host_text};
use cohort_ipc::{Pub, Run, Sub};
use cohort_ipc_schema::Role;
use cohort_ipc_schema::{ProcessExit, RunControl, control, process_index};
use cohort_os::signals;
use cohort_runfolder::ProcessFailure;

use super::procs::{Proc, describe_status, signal_name};

/// Why supervision ended a run early.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// A process of the run died and the run cannot go on without it.
    Died(ProcessFailure),
    /// A signal (Ctrl-C, SIGTERM) asked the launcher to stop.
    Interrupted(i32),
    /// No progress for `--stall-timeout`; the text says who waited for what.
    Stalled(String),
    /// Anything else (the tunnel failed, a process never came up): the message.
    Other(String),
    /// An outside process brought a contract that does not fit the run: the message.
    Refused(String),
}

/// How often the launcher lists the run's nodes for dead ones.
const NODE_CHECK: Duration = Duration::from_millis(200);

/// The state of supervision between polls.
pub struct Supervisor<'a> {
    pub run: &'a Run,
    /// Followers in the run.
    pub vehicles: usize,
    /// This host runs the plant: it decides what a death means.
    pub primary: bool,
    /// `on_vehicle_loss = "continue"`.
    pub survive_agents: bool,
    pub clock: &'a Sub<RunControl>,
    pub clock_name: String,
    /// The primary's view of the other hosts' deaths.
    pub exits_in: Option<(Sub<ProcessExit>, String)>,
    /// A secondary's reports to the primary.
    pub exits_out: Option<(Pub<ProcessExit>, String)>,
    pub watchdog: Duration,
    pub stall_timeout: Option<Duration>,
    /// The last tick of the plant's clock.
    pub tick: u64,
    last_progress: Instant,
    reported_stall: bool,
    last_node_check: Instant,
    /// Dead nodes already handled (iceoryx2 ids).
    dead_nodes: BTreeSet<u128>,
    /// Process indices whose death was handled.
    dead: BTreeSet<usize>,
    /// Deaths the run survived, in order.
    pub survived: Vec<ProcessFailure>,
    /// Roles of the run no launcher started (`--external`): seen die as dead nodes, or
    /// leave (their node gone) before the run is over.
    pub external: BTreeSet<usize>,
    /// External roles seen attached, with when each was first seen gone.
    external_seen: std::collections::BTreeMap<usize, (u32, Option<Instant>)>,
    /// The plant has said the run is over (DONE or DIVERGED).
    pub over: bool,
}

/// How long an external role's node may be gone before the plant says the run is over
/// (it may leave right after its last command, before the plant's `DONE`).
const LEAVE_GRACE: Duration = Duration::from_secs(1);

impl<'a> Supervisor<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        run: &'a Run,
        vehicles: usize,
        primary: bool,
        survive_agents: bool,
        clock: &'a Sub<RunControl>,
        watchdog: Duration,
        stall_timeout: Option<Duration>,
    ) -> Supervisor<'a> {
        Supervisor {
            clock_name: cohort_ipc_schema::names::clock(run.run_id()),
            run,
            vehicles,
            primary,
            survive_agents,
            clock,
            exits_in: None,
            exits_out: None,
            watchdog,
            stall_timeout,
            tick: 0,
            last_progress: Instant::now(),
            reported_stall: false,
            last_node_check: Instant::now(),
            dead_nodes: BTreeSet::new(),
            dead: BTreeSet::new(),
            survived: Vec::new(),
            external: BTreeSet::new(),
            external_seen: std::collections::BTreeMap::new(),
            over: false,
        }
    }

    /// Reads the plant's clock: whether the run made progress, and whether it said the
    /// run is over (DONE or DIVERGED).
    pub fn read_clock(&mut self, bar: &indicatif::ProgressBar) -> bool {
        let mut over = false;
        while let Ok(Some(msg)) = receive(self.clock, &self.clock_name) {
            if msg.header.tick > self.tick || msg.command != control::TICK {
                self.last_progress = Instant::now();
                self.reported_stall = false;
            }
            self.tick = self.tick.max(msg.header.tick);
            over |= msg.command == control::DONE || msg.command == control::DIVERGED;
            bar.set_position(self.tick);
        }
        self.over |= over;
        over
    }

    /// One round of supervision; `Some` when the run must end early.
    pub fn poll(&mut self, procs: &mut [Proc]) -> Option<Failure> {
        // This host's children.
        for p in procs.iter_mut() {
            if let Some(status) = p.failed() {
                let death = ProcessFailure {
                    role: p.role.clone(),
                    pid: p.pid(),
                    host: cohort_ipc::domain::host().map(str::to_string),
                    status: describe_status(status),
                    tick: self.tick,
                    survived: false,
                };
                p.lost = true;
                if let Some(f) = self.died(p.index, death) {
                    return Some(f);
                }
            }
        }
        // The other hosts' deaths.
        if let Some((sub, name)) = &self.exits_in {
            let mut notices = Vec::new();
            while let Ok(Some(n)) = receive(sub, name) {
                notices.push(n);
            }
            for n in notices {
                let death = ProcessFailure {
                    role: Role::node_of(n.index as usize),
                    pid: n.pid,
                    host: Some(host_text(&n.host)),
                    status: exit_text(&n),
                    tick: n.header.tick,
                    survived: false,
                };
                if let Some(f) = self.died(n.index as usize, death) {
                    return Some(f);
                }
            }
        }
        // Processes of the run that are not this launcher's children.
        if self.last_node_check.elapsed() >= NODE_CHECK {
            self.last_node_check = Instant::now();
            if let Some(f) = self.check_nodes(procs) {
                return Some(f);
            }
        }
        if signals::stop_requested() {
            return Some(Failure::Interrupted(signals::stop_signal()));
        }
        self.watch(procs)
    }

    /// Dead nodes of the run's domain: their leftovers are removed; a process that is
    /// not a child of this launcher (a child's death is its exit status's to tell) is
    /// handled as dead.
    fn check_nodes(&mut self, procs: &[Proc]) -> Option<Failure> {
        let domain = self.run.domain().to_string();
        let nodes = cohort_ipc::housekeeping::nodes(&domain).ok()?;
        if let Some(f) = self.check_external(&nodes) {
            return Some(f);
        }
        for n in nodes.into_iter().filter(|n| n.dead) {
            if !self.dead_nodes.insert(n.id) {
                continue;
            }
            let _ = cohort_ipc::housekeeping::remove_dead_node(&domain, n.id);
            let Some(index) = index_of(&n.name) else {
                continue;
            };
            if procs.iter().any(|p| p.index == index) {
                continue;
            }
            let death = ProcessFailure {
                role: n.name.clone(),
                pid: n.pid,
                host: cohort_ipc::domain::host().map(str::to_string),
                status: "died (its iceoryx2 node is dead)".into(),
                tick: self.tick,
                survived: false,
            };
            if let Some(f) = self.died(index, death) {
                return Some(f);
            }
        }
        None
    }

    /// Watches the external roles `indices` (all ready: attached): from now on, a node of
    /// theirs that is gone before the run is over is a death.
    pub fn watch_external(&mut self, indices: &[usize]) {
        let nodes = cohort_ipc::housekeeping::nodes(self.run.domain()).unwrap_or_default();
        for &index in indices {
            let name = Role::node_of(index);
            let pid = nodes.iter().find(|n| n.name == name).map_or(0, |n| n.pid);
            self.external.insert(index);
            self.external_seen.insert(index, (pid, None));
        }
    }

    /// External roles that left cleanly (their node is gone, not dead) before the run was
    /// over: a death like any other. A dead node is the caller's to handle.
    fn check_external(&mut self, nodes: &[cohort_ipc::housekeeping::NodeEntry]) -> Option<Failure> {
        let now = Instant::now();
        for &index in &self.external {
            let name = Role::node_of(index);
            match nodes.iter().find(|n| n.name == name) {
                Some(n) => {
                    if let Some(seen) = self.external_seen.get_mut(&index) {
                        *seen = (n.pid, None);
                    }
                }
                None => {
                    if let Some((_, gone)) = self.external_seen.get_mut(&index) {
                        gone.get_or_insert(now);
                    }
                }
            }
        }
        if self.over {
            return None;
        }
        let left: Vec<(usize, u32)> = self
            .external_seen
            .iter()
            .filter(|(i, (_, gone))| {
                !self.dead.contains(i) && gone.is_some_and(|t| now.duration_since(t) >= LEAVE_GRACE)
            })
            .map(|(&i, &(pid, _))| (i, pid))
            .collect();
        for (index, pid) in left {
            let death = ProcessFailure {
                role: Role::node_of(index),
                pid,
                host: cohort_ipc::domain::host().map(str::to_string),
                status: "left the run before its end (its iceoryx2 node is gone)".into(),
                tick: self.tick,
                survived: false,
            };
            if let Some(f) = self.died(index, death) {
                return Some(f);
            }
        }
        None
    }

    /// Process `index` is gone: free what it held, then go on without it if the run
    /// allows (`None`), else end the run.
    fn died(&mut self, index: usize, mut death: ProcessFailure) -> Option<Failure> {
        if !self.dead.insert(index) {
            return None;
        }
        let _ = cohort_ipc::housekeeping::cleanup_dead_nodes(self.run.domain());
        if !self.primary {
            // The primary decides; it stops the run (STOP) if it cannot go on.
            self.report(index, &death);
            death.survived = true;
            self.say(&format!("{}: reported to the primary host", text(&death)));
            self.survived.push(death);
            return None;
        }
        let agent = (1..=self.vehicles).contains(&index);
        if agent && self.survive_agents {
            match crate::control::vehicle_died(self.run, index, Duration::from_secs(5)) {
                Ok(tick) => {
                    death.survived = true;
                    self.say(&format!(
                        "{}: vehicle {index} lost from tick {tick}, the run goes on \
                         (on_vehicle_loss = \"continue\")",
                        text(&death)
                    ));
                    self.survived.push(death);
                    return None;
                }
                Err(e) => tracing::warn!("could not report the loss of {}: {e}", death.role),
            }
        }
        Some(Failure::Died(death))
    }

    /// A secondary host's notice to the primary.
    fn report(&self, index: usize, death: &ProcessFailure) {
        let Some((publisher, name)) = &self.exits_out else {
            return;
        };
        let (code, signal) = parse_status(&death.status);
        let notice = ProcessExit {
            header: cohort_ipc_schema::Header::new(
                cohort_ipc_schema::source::LAUNCHER,
                self.tick,
                0.0,
                cohort_os::clock::monotonic_ns(),
            ),
            index: index as u32,
            pid: death.pid,
            code,
            signal,
            host: host_bytes(death.host.as_deref()),
        };
        if let Err(e) = transport::send(publisher, notice, name) {
            tracing::warn!("could not report the death of {}: {e}", death.role);
        }
    }

    /// The watchdog: no progress of the plant's clock for `watchdog` seconds.
    fn watch(&mut self, procs: &[Proc]) -> Option<Failure> {
        let idle = self.last_progress.elapsed();
        if idle >= self.watchdog && !self.reported_stall {
            let waits: Vec<String> = procs.iter().filter_map(Proc::waiting).collect();
            // Give the processes' own reports (made after the same time) a moment.
            if !waits.is_empty() || idle >= self.watchdog + Duration::from_secs(2) {
                self.reported_stall = true;
                let text = self.stall_text(idle, &waits);
                self.say(&text);
                tracing::warn!("{text}");
            }
        }
        match self.stall_timeout {
            Some(limit) if idle >= limit => {
                let waits: Vec<String> = procs.iter().filter_map(Proc::waiting).collect();
                Some(Failure::Stalled(self.stall_text(idle, &waits)))
            }
            _ => None,
        }
    }

    fn stall_text(&self, idle: Duration, waits: &[String]) -> String {
        let mut text = format!(
            "no progress for {:.1} s at tick {} (the plant's clock)",
            idle.as_secs_f64(),
            self.tick
        );
        if waits.is_empty() {
            text.push_str("; no process reports waiting");
        }
        for w in waits {
            text.push_str(&format!("\n  {}", self.resolve_port(w)));
        }
        text
    }

    /// A back-pressure report names a subscriber by its port: say whose it is.
    fn resolve_port(&self, report: &str) -> String {
        let parsed = report.split_once(" delivering on ").and_then(|(_, rest)| {
            let (service, rest) = rest.split_once(&format!(": {BLOCKED_BY} "))?;
            let port = rest.split_whitespace().next()?;
            Some((service.to_string(), u128::from_str_radix(port, 16).ok()?))
        });
        match parsed.and_then(|(service, port)| self.run.subscriber_of_port(&service, port)) {
            Some((node, pid)) => format!("{report} (it is node '{node}', pid {pid})"),
            None => report.to_string(),
        }
    }

    /// A warning for the user: printed even with `--quiet` (which silences progress,
    /// not news of a death or a stall).
    fn say(&self, text: &str) {
        tracing::warn!("{text}");
        cohort_ipc::process::say(&format!("run {}: {text}", self.run.run_id()));
    }
}

/// `agent-3 (pid 1234, host b) was killed by signal 9 (SIGKILL) at tick 5120`.
pub fn text(d: &ProcessFailure) -> String {
    let host = d
        .host
        .as_ref()
        .map_or_else(String::new, |h| format!(", host {h}"));
    format!(
        "{} (pid {}{host}) {} at tick {}",
        d.role, d.pid, d.status, d.tick
    )
}

/// The process index of a role's node name.
fn index_of(name: &str) -> Option<usize> {
    match name {
        "plant" => Some(process_index::PLANT),
        "leader" => Some(process_index::LEADER),
        "topology" => Some(process_index::TOPOLOGY),
        "recorder" => Some(process_index::RECORDER),
        _ => name
            .strip_prefix("agent-")
            .and_then(|j| j.parse().ok())
            .filter(|j| (1..=cohort_ipc_schema::MAX_VEHICLES).contains(j)),
    }
}

fn parse_status(status: &str) -> (i32, i32) {
    let number = |after: &str| {
        status
            .split_once(after)
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
    };
    (
        number("exited with status ").unwrap_or(-1),
        number("killed by signal ").unwrap_or(0),
    )
}

fn exit_text(n: &ProcessExit) -> String {
    match (n.code, n.signal) {
        (_, s) if s > 0 => format!("was killed by signal {s} ({})", signal_name(s)),
        (c, _) if c >= 0 => format!("exited with status {c}"),
        _ => "died".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_names_map_to_process_indices() {
        assert_eq!(index_of("agent-3"), Some(3));
        assert_eq!(index_of("plant"), Some(process_index::PLANT));
        assert_eq!(index_of("launcher"), None);
        assert_eq!(index_of("agent-65"), None);
    }

    #[test]
    fn exit_statuses_cross_hosts_and_read_back() {
        for status in ["was killed by signal 9 (SIGKILL)", "exited with status 1"] {
            let (code, signal) = parse_status(status);
            let n = ProcessExit {
                header: cohort_ipc_schema::Header::new(0, 0, 0.0, 0),
                index: 3,
                pid: 1,
                code,
                signal,
                host: [0; 16],
            };
            assert_eq!(exit_text(&n), status);
        }
    }
}
