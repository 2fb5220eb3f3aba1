//! A task driven alone, from scripted inputs, with its outputs captured: no shared memory,
//! no process, no other task (dora's `init_testing`). The task's ports are opened on an
//! in-memory [`Bus`] as the run graph wires them; a test publishes the samples the task's
//! producers would ([`Harness::feed`]), takes what the task publishes
//! ([`Harness::capture`]) and calls its phases itself ([`step`]).

use cohort_engine::Model;
use cohort_ipc_schema::{Message, Role, Service};

use crate::mem::Bus;
use crate::port::{Publish, Receive};
use crate::ports::{Policies, Ports, Transport, Wiring};
use crate::task::{Ctx, Flow, Phase, Ready, Task};

/// One model's in-memory run, for one task under test.
pub struct Harness {
    bus: Bus,
    wiring: Wiring,
}

/// A scripted producer of one service.
pub struct Feed<T: Message> {
    tx: Box<dyn Publish<T>>,
}

impl<T: Message> Feed<T> {
    /// Publishes `value` to every subscriber that exists.
    pub fn send(&mut self, value: T) {
        if let Err(e) = self.tx.publish(value) {
            panic!("feeding a {}: {e}", T::NAME);
        }
    }
}

/// Everything published on one service since the capture was made.
pub struct Capture<T: Message> {
    rx: Box<dyn Receive<T>>,
}

impl<T: Message> Capture<T> {
    /// What came since the last call, in order.
    pub fn take(&mut self) -> Vec<T> {
        let mut out = Vec::new();
        while let Ok(Some(v)) = self.rx.receive() {
            out.push(v.into_inner());
        }
        out
    }
}

impl Harness {
    pub fn new(model: &Model) -> Harness {
        Harness {
            bus: Bus::new(),
            wiring: Wiring::of(model),
        }
    }

    /// The ports of `role` with `policies` (lockstep: [`Policies::Lockstep`]).
    pub fn ports(&self, role: Role, policies: Policies) -> Ports<'_, Bus> {
        Ports {
            transport: &self.bus,
            role,
            run_id: "test",
            wiring: &self.wiring,
            policies,
            meter: None,
        }
    }

    /// A producer of `service`, standing in for its publisher.
    pub fn feed<T: Message>(&self, service: Service) -> Feed<T> {
        match self.bus.publisher::<T>(service, &[]) {
            Ok(tx) => Feed { tx },
            Err(e) => panic!("a feed of {service:?}: {e}"),
        }
    }

    /// A subscriber of `service`, standing in for its consumers; make it before the task
    /// publishes.
    pub fn capture<T: Message>(&self, service: Service) -> Capture<T> {
        match self.bus.receiver::<T>(service, usize::MAX) {
            Ok(rx) => Capture { rx },
            Err(e) => panic!("a capture of {service:?}: {e}"),
        }
    }
}

/// Whether `phase` of tick `k` is ready.
pub fn ready<T: Task>(task: &mut T, phase: Phase, k: u64, ctx: &Ctx) -> Ready {
    task.ready(phase, k, ctx)
        .unwrap_or_else(|e| panic!("{} {phase:?} at tick {k}: {e}", task.role()))
}

/// Runs `phase` of tick `k`, which must be ready.
pub fn step<T: Task>(task: &mut T, phase: Phase, k: u64, ctx: &mut Ctx) -> Flow {
    let r = ready(task, phase, k, ctx);
    assert_eq!(
        r,
        Ready::Yes,
        "{} {phase:?} at tick {k} is not ready: it waits for {}",
        task.role(),
        task.awaits(phase, k)
    );
    task.process(phase, k, ctx)
        .unwrap_or_else(|e| panic!("{} {phase:?} at tick {k}: {e:#}", task.role()))
}
