//! `cohort run --external ROLES`: roles of the run that a process cohort does not start
//! takes (a controller of the user's, in any language). The launcher tells the user what
//! that process must open (and writes its contract, `cohort schema`, into the run folder),
//! accepts it if it attached first, waits for its `ready` like for its own children's, and
//! after `STOP` gives it a moment to leave before the run's shared memory is removed.
//!
//! An outside agent counts as ready only once its hello ([`Greeting`],
//! [`crate::handshake`]) says it was given this run's contract: one for another scenario,
//! run id, duration or mode is refused at once, with what differs.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use anyhow::Context;
use cohort_engine::Model;
use cohort_ipc_schema::Role;
use cohort_ipc_schema::{names, process_index};

use cohort_ipc::transport::{self, receive};
use cohort_ipc::{Pub, Run, Sub};
use cohort_ipc_schema::{Hello, Party, Service};

use super::plan::Plan;
use crate::handshake::{self, decode, differences};
use crate::schema;

/// How long an outside agent may have notified ready without a hello before it is
/// refused: it repeats both until it is acknowledged (the Python package every 0.5 s,
/// cohort's binaries at pauses doubling up to 4 s), so a hello lost to a subscriber that
/// did not exist yet comes again within this.
pub const HELLO_GRACE: Duration = Duration::from_secs(10);

/// The launcher's end of one outside agent's handshake.
pub struct Greeting {
    pub vehicle: usize,
    hello: Sub<Hello>,
    welcome: Pub<Hello>,
    /// Its hello fitted the run.
    pub accepted: bool,
    /// When its first ready came without an accepted hello.
    pub ready_at: Option<Instant>,
}

impl Greeting {
    /// The hello subscriber and welcome publisher of every external agent of `plan`.
    pub fn open(run: &Run, plan: &Plan, vehicles: usize) -> anyhow::Result<Vec<Greeting>> {
        let realtime = plan.mode.is_realtime();
        plan.external
            .iter()
            .filter(|&&i| (1..=vehicles).contains(&i))
            .map(|&j| {
                let service = Service::Hello(j);
                Ok(Greeting {
                    vehicle: j,
                    hello: run
                        .subscriber(service, service.buffer_for(Party::Launcher, realtime))?,
                    welcome: run.publisher(Service::Welcome(j))?,
                    accepted: false,
                    ready_at: None,
                })
            })
            .collect()
    }

    /// Reads the hellos waiting, answers each with the run's values; the refusal of a
    /// contract that does not fit, in words.
    pub fn read(&mut self, m: &Model, plan: &Plan) -> anyhow::Result<Option<String>> {
        let id = &plan.run_id;
        let hello_name = Service::Hello(self.vehicle).name(id);
        while let Some(theirs) = receive(&self.hello, &hello_name)? {
            let said = decode(&theirs);
            // The vehicle it says is the one it joined as (its node name): compare with
            // this role's own values.
            let mut asked = theirs;
            asked.vehicle = self.vehicle as u32;
            let ours = handshake::welcome(m, &asked, plan.mode, id);
            transport::send(
                &self.welcome,
                ours,
                &Service::Welcome(self.vehicle).name(id),
            )?;
            if let Some(what) = differences(&said, &decode(&ours)) {
                let role = Role::Agent(self.vehicle).node();
                return Ok(Some(format!(
                    "{role} (external) was given a contract that does not fit this run: {what}; \
                     this run's contract is {}",
                    plan.out
                        .join(CONTRACTS)
                        .join(format!("{role}.json"))
                        .display(),
                )));
            }
            self.accepted = true;
        }
        Ok(None)
    }
}

/// The folder of the run folder holding the outside processes' contracts.
pub const CONTRACTS: &str = "external";

/// How long the launcher waits, after `STOP`, for an outside process to leave the run.
pub const DEPARTURE: Duration = Duration::from_secs(3);

/// Writes each external agent's contract to `<out>/external/agent-<j>.json` and tells the
/// user what to start.
pub fn announce(m: &Model, plan: &Plan) -> anyhow::Result<()> {
    if plan.external.is_empty() {
        return Ok(());
    }
    let dir = plan.out.join(CONTRACTS);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let root = cohort_ipc::domain::iceoryx2_root()?;
    let id = &plan.run_id;
    for &i in &plan.external {
        let role = Role::node_of(i);
        let mut text = format!(
            "run {id}: {role} is external: start it as iceoryx2 node \"{role}\" with \
             config.global.prefix \"{}\" and root_path \"{root}\"; it opens\n",
            cohort_ipc_schema::domain_prefix(&plan.domain)
        );
        if i == process_index::LEADER {
            for (port, service) in [
                ("subscriber", names::control(id)),
                ("subscriber", names::clock(id)),
                ("publisher ", names::leader(id)),
                ("notifier  ", names::ready(id)),
            ] {
                text.push_str(&format!("  {port} {service}\n"));
            }
            text.push_str("  (`cohort schema` gives every layout and setting)\n");
        } else {
            let mut contract = schema::contract(Some((m, i)), Some(id), plan.mode)?;
            if plan.mode.is_realtime()
                && let Some(v) = &mut contract.vehicle
            {
                let report = plan.latency_dir().join(format!("{role}.json"));
                v.timing_report = Some(report.display().to_string());
            }
            let path = dir.join(format!("{role}.json"));
            cohort_runfolder::write_atomic(
                &path,
                serde_json::to_string_pretty(&contract)?.as_bytes(),
            )
            .with_context(|| format!("writing {}", path.display()))?;
            if let Some(v) = &contract.vehicle {
                for p in &v.ports {
                    text.push_str(&format!("  {:<10} {}\n", p.port, p.service));
                }
            }
            text.push_str(&format!(
                "  its contract (law, link weights, settings): {}\n",
                path.display()
            ));
        }
        text.push_str(&format!(
            "  waiting up to {:.0} s for it to notify ready (--start-timeout)",
            plan.start_timeout
        ));
        // Said even with --quiet: someone has to start that process.
        cohort_ipc::process::say(&text);
    }
    Ok(())
}

/// Why external role `index` is not ready, for the launcher's timeout message.
pub fn whereabouts(plan: &Plan, index: usize) -> String {
    let role = Role::node_of(index);
    let node = cohort_ipc::housekeeping::nodes(&plan.domain)
        .ok()
        .and_then(|nodes| nodes.into_iter().find(|n| n.name == role));
    match node {
        Some(n) if !n.dead => format!(
            "{role} (external: attached as pid {}, but it never notified ready on {})",
            n.pid,
            names::ready(&plan.run_id)
        ),
        Some(n) => format!("{role} (external: attached as pid {}, and died)", n.pid),
        None => format!(
            "{role} (external: no process attached as node \"{role}\" in run {})",
            plan.run_id
        ),
    }
}

/// Before the start: the first external role whose node was seen alive and is now gone
/// or dead without having notified ready (`up`), in words. A foreign process leaves like
/// this when it could not open one of its services: its own output names the service and
/// what differs. `seen` keeps, across calls, the pid each external node had.
pub fn left_before_ready(
    plan: &Plan,
    up: &BTreeSet<usize>,
    seen: &mut BTreeMap<usize, u32>,
) -> Option<String> {
    let nodes = cohort_ipc::housekeeping::nodes(&plan.domain).ok()?;
    for &i in plan.external.iter().filter(|i| !up.contains(i)) {
        let role = Role::node_of(i);
        match nodes.iter().find(|n| n.name == role) {
            Some(n) if !n.dead => {
                seen.insert(i, n.pid);
            }
            found => {
                if let Some(pid) = seen.get(&i) {
                    let how = if found.is_some() { "died" } else { "left" };
                    let contract = plan.out.join(CONTRACTS).join(format!("{role}.json"));
                    return Some(format!(
                        "{role} (external: attached as pid {pid}, and {how} before it notified \
                         ready on {}; a process that cannot open one of its services leaves \
                         like this, and its own output names the service and what differs \
                         from its contract {})",
                        names::ready(&plan.run_id),
                        contract.display()
                    ));
                }
            }
        }
    }
    None
}

/// After `STOP`: waits up to [`DEPARTURE`] for the outside processes to leave the run (the
/// launcher removes the run's shared memory next).
pub fn await_departure(plan: &Plan) {
    if plan.external.is_empty() {
        return;
    }
    let names: Vec<String> = plan.external.iter().map(|&i| Role::node_of(i)).collect();
    let deadline = Instant::now() + DEPARTURE;
    loop {
        let staying: Vec<String> = cohort_ipc::housekeeping::nodes(&plan.domain)
            .map(|nodes| {
                nodes
                    .into_iter()
                    .filter(|n| !n.dead && names.contains(&n.name))
                    .map(|n| format!("{} (pid {})", n.name, n.pid))
                    .collect()
            })
            .unwrap_or_default();
        if staying.is_empty() {
            return;
        }
        if Instant::now() > deadline {
            let text = format!(
                "run {}: {} still attached {:.0} s after STOP; what it holds in shared memory \
                 stays until it exits",
                plan.run_id,
                staying.join(", "),
                DEPARTURE.as_secs_f64()
            );
            tracing::warn!("{text}");
            cohort_ipc::process::say(&format!("warning: {text}"));
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
