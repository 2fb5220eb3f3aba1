//! The plant's output ports, shared by its lockstep loop (`cohort-plant`) and its
//! realtime loop (`realtime::roles::plant`): the run clock, the inputs it really applies
//! (for the recorder), and its events. Both loops publish the applied inputs and report a
//! divergence the same way, so that code lives here once.

use cohort_engine::{Divergence, Input, PlantRole};
use cohort_ipc_schema::{Applied, EventRecord, MAX_VEHICLES, RunControl, control, names, source};

use super::Run;
use super::process::{header, send_control};
use super::transport::{Kind, Pub, send};

pub struct PlantPorts {
    clock: Pub<RunControl>,
    clock_name: String,
    applied: Pub<Applied>,
    applied_name: String,
    events: Pub<EventRecord>,
    events_name: String,
}

impl PlantPorts {
    pub fn open(run: &Run) -> anyhow::Result<PlantPorts> {
        let run_id = run.run_id();
        let clock_name = names::clock(run_id);
        let applied_name = names::applied(run_id);
        let events_name = names::events(run_id, "plant");
        Ok(PlantPorts {
            clock: run.publisher::<RunControl>(&clock_name, Kind::Clock)?,
            applied: run.publisher::<Applied>(&applied_name, Kind::Applied)?,
            events: run.publisher::<EventRecord>(&events_name, Kind::Events)?,
            clock_name,
            applied_name,
            events_name,
        })
    }

    /// Sends a run-control message on the clock service.
    pub fn control(&self, tick: u64, t: f64, command: u32, arg: u64) -> anyhow::Result<()> {
        send_control(
            &self.clock,
            &self.clock_name,
            source::PLANT,
            tick,
            t,
            command,
            arg,
        )
    }

    /// Publishes the inputs the plant applies at tick `k` (a disabled or lost vehicle's
    /// are its `on_disable` input), with the torque-saturation count so far.
    pub fn applied(
        &self,
        plant: &PlantRole,
        k: u64,
        t: f64,
        inputs: &[Input],
        alive: u64,
    ) -> anyhow::Result<()> {
        let mut msg = Applied {
            header: header(source::PLANT, k, t),
            vehicles: inputs.len() as u32,
            reserved: 0,
            saturations: plant.saturations(),
            inputs: [[0.0; 2]; MAX_VEHICLES],
        };
        for (slot, u) in msg.inputs.iter_mut().zip(plant.inputs(inputs, alive)) {
            *slot = u;
        }
        send(&self.applied, msg, &self.applied_name)?;
        Ok(())
    }

    /// Reports a refused step: a `diverged` event for events.csv and DIVERGED on the
    /// clock, which ends the run.
    pub fn diverged(
        &self,
        plant: &PlantRole,
        k: u64,
        t: f64,
        d: &Divergence,
    ) -> anyhow::Result<()> {
        let text = d.to_string();
        tracing::warn!("{text}");
        let record = EventRecord::new(header(source::PLANT, k, t), "diverged", &text)?;
        send(&self.events, record, &self.events_name)?;
        self.control(k, t, control::DIVERGED, plant.saturations())
    }
}
