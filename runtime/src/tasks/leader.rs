//! The leader task: the virtual leader's reference, a pure function of time
//! (`LeaderStep::sample`), published for each tick in [`Phase::Publish`]. It needs no
//! input, so a driver may run it ahead of the plant (lockstep: up to `LOOKAHEAD` ticks)
//! or publish, at `leader_rate`, every tick the wall clock has passed (realtime).

use cohort_engine::{LeaderStep, Model};
use cohort_ipc_schema::{LeaderSample, Role, Service};

use crate::port::{Outbox, PortError};
use crate::ports::{Ports, Transport};
use crate::task::{Ctx, Flow, Phase, Ready, Schedule, Task};
use crate::wire;

pub struct LeaderTask {
    step: LeaderStep,
    rate_hz: f64,
    out: Outbox<LeaderSample>,
}

impl LeaderTask {
    pub fn open<X: Transport>(model: &Model, ports: &Ports<X>) -> Result<LeaderTask, PortError> {
        Ok(LeaderTask {
            step: LeaderStep::new(model),
            rate_hz: model.r.realtime.leader_rate,
            out: ports.outbox(Service::Leader)?,
        })
    }
}

impl Task for LeaderTask {
    fn role(&self) -> Role {
        Role::Leader
    }

    fn schedule(&self) -> Schedule {
        Schedule::Ahead {
            rate_hz: self.rate_hz,
        }
    }

    fn phases(&self) -> &'static [Phase] {
        &[Phase::Publish]
    }

    fn ready(&mut self, _phase: Phase, _k: u64, _ctx: &Ctx) -> Result<Ready, PortError> {
        Ok(Ready::Yes)
    }

    fn awaits(&self, _phase: Phase, k: u64) -> String {
        format!("nothing at tick {k}")
    }

    fn process(&mut self, _phase: Phase, k: u64, _ctx: &mut Ctx) -> anyhow::Result<Flow> {
        self.out.send(wire::leader_msg(k, &self.step.sample(k)))?;
        Ok(Flow::Next)
    }
}
