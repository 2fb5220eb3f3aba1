//! The leader task: the virtual leader's reference, a pure function of time
//! (`LeaderRole::sample`). In lockstep it runs up to `LOOKAHEAD` ticks ahead of the
//! plant's clock and is never on the critical path; in realtime it publishes, at
//! `leader_rate`, every tick the wall clock has passed.

use cohort_engine::{LeaderRole, Model};
use cohort_ipc::Kind;
use cohort_ipc_schema::{LeaderSample, names};

use crate::ports::{Outbox, Ports};
use crate::task::{Flow, Io, Schedule, Task};
use crate::wire;

pub struct LeaderTask {
    role: LeaderRole,
    rate_hz: f64,
    out: Outbox<LeaderSample>,
}

impl LeaderTask {
    pub fn open(model: &Model, ports: &Ports) -> anyhow::Result<LeaderTask> {
        let mut consumers: Vec<String> = (1..=model.vehicles())
            .map(|j| format!("vehicle/{j}"))
            .collect();
        consumers.push("recorder".into());
        let out = ports
            .outbox(names::leader(ports.run.run_id()), Kind::Leader)?
            .waking(ports.wakes(consumers.iter().map(String::as_str))?);
        Ok(LeaderTask {
            role: LeaderRole::new(model),
            rate_hz: model.r.realtime.leader_rate,
            out,
        })
    }
}

impl Task for LeaderTask {
    fn name(&self) -> String {
        "leader".into()
    }

    fn schedule(&self) -> Schedule {
        Schedule::Ahead {
            rate_hz: self.rate_hz,
        }
    }

    fn process(&mut self, k: u64, _io: &mut Io) -> anyhow::Result<Flow> {
        self.out.send(wire::leader_msg(k, &self.role.sample(k)))?;
        Ok(Flow::Next)
    }

    fn flush(&mut self) {
        self.out.wake();
    }
}
