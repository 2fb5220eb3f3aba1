//! A role as a task of tick phases, written once for every engine (as copper-rs's
//! `CuTask`: the runtime owns the loop and hands the inputs in; the task owns the logic).
//!
//! One lockstep tick `k` has five steps, each a [`Phase`] of one task: the plant senses
//! (publishes every vehicle's state of tick `k`), each agent broadcasts from its own state,
//! each agent commands (from the leader's sample, the topology in force and its
//! neighbours' broadcasts), the plant actuates (applies the commands and integrates to
//! `k+1`), the recorder records. The leader and the topology manager publish each tick's
//! sample ahead of the plant ([`Phase::Publish`]): they are pure functions of the tick.
//!
//! A driver ([`crate::drive`]) calls a phase in three steps: [`Task::ready`] polls the
//! inboxes the phase reads (by the driver's policy: exact tick, newest, reassembled) and
//! says whether they hold what it needs; the driver waits (lockstep), goes on with what
//! there is (realtime) or checks (in process); then [`Task::process`] computes and
//! publishes. A task never waits, never sees the mode and never measures time.

use std::cell::RefCell;
use std::rc::Rc;

use crate::port::PortError;
use crate::timing::Meter;

/// A step of one tick (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// The plant publishes every vehicle's state of tick `k`.
    Sense,
    /// An agent publishes its broadcast of tick `k`, from its own state.
    Broadcast,
    /// An agent computes and publishes its command of tick `k`.
    Command,
    /// The plant applies the commands of tick `k` and integrates to `k+1`.
    Actuate,
    /// The recorder writes tick `k`.
    Record,
    /// The leader or the topology manager publishes tick `k` (ahead of the plant).
    Publish,
}

/// Whether a phase's inputs are there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ready {
    Yes,
    /// Not yet: a lockstep driver waits.
    NotYet,
    /// Never: an input of this tick was lost (a realtime overflow); the tick is skipped.
    Never,
}

impl Ready {
    /// `Yes` if `all`, else `NotYet`.
    pub fn when(all: bool) -> Ready {
        if all { Ready::Yes } else { Ready::NotYet }
    }
}

/// Which ticks a driver hands a task, and at what rate in realtime.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// Every tick in turn. Realtime: one per period of `rate_hz`, back to back after a
    /// stall (the plant, which must integrate each one). `phase`: the offset of the
    /// realtime deadlines from the run's time origin, in plant periods.
    EveryTick { rate_hz: f64, phase: f64 },
    /// Realtime: at each period of `rate_hz`, the tick the wall clock is at (a controller,
    /// which wants the newest state). Lockstep: every tick.
    NewestTick { rate_hz: f64, phase: f64 },
    /// Realtime: woken by its first phase's input at every `stride`-th plant tick (a
    /// controller woken by its sensor sample): each phase runs as soon as its inputs of
    /// that tick are in, or goes with what there is half a period later. `rate_hz` is the
    /// plant's rate divided by `stride`. Lockstep: every tick.
    Triggered { rate_hz: f64, stride: u64 },
    /// Realtime: at each period of `rate_hz`, every tick that has come in completely (the
    /// recorder). Lockstep: every tick.
    Drain { rate_hz: f64, phase: f64 },
    /// A pure function of the tick (the leader, the topology manager). Lockstep: runs up
    /// to `LOOKAHEAD` ticks ahead of the plant's clock. Realtime: each period of
    /// `rate_hz`, every tick up to the wall clock's.
    Ahead { rate_hz: f64 },
}

impl Schedule {
    /// The realtime rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        match *self {
            Schedule::EveryTick { rate_hz, .. }
            | Schedule::NewestTick { rate_hz, .. }
            | Schedule::Triggered { rate_hz, .. }
            | Schedule::Drain { rate_hz, .. }
            | Schedule::Ahead { rate_hz } => rate_hz,
        }
    }
}

/// Whether a driver goes on after a call of [`Task::process`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Next,
    End(End),
}

/// How a run ended for a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The last tick is done.
    Done,
    /// The plant's integration (or the recorder's divergence check) stopped the run at
    /// this tick.
    Diverged(u64),
    /// A signal or the launcher's STOP.
    Stopped,
}

/// What a driver hands a task besides its inboxes.
pub struct Ctx {
    /// Bit `j-1`: vehicle `j`'s process is gone: its messages will not come, do not wait
    /// for them (the process engine's `vehicle-lost` notices; a replay's silent vehicles).
    pub lost: u64,
    /// The last tick the plant's clock announced (what a run-ahead task has seen).
    pub plant_tick: u64,
    meter: Rc<RefCell<Meter>>,
}

impl Ctx {
    /// A context whose meter is `meter` (shared with the probes of the task's ports).
    pub fn new(meter: Rc<RefCell<Meter>>) -> Ctx {
        Ctx {
            lost: 0,
            plant_tick: 0,
            meter,
        }
    }

    /// A context that measures nothing.
    pub fn unmetered() -> Ctx {
        Ctx::new(Meter::shared(false))
    }

    /// Whether vehicle `j` is lost.
    pub fn is_lost(&self, j: usize) -> bool {
        self.lost >> (j - 1) & 1 == 1
    }

    /// Adds `n` to the counter `name` of the task's timing report (realtime).
    pub fn count(&self, name: &str, n: u64) {
        self.meter.borrow_mut().count(name, n);
    }

    /// The meter.
    pub fn meter(&self) -> &Rc<RefCell<Meter>> {
        &self.meter
    }
}

/// One role's logic.
pub trait Task {
    /// Its role in the run graph.
    fn role(&self) -> cohort_ipc_schema::Role;

    /// Which ticks it processes.
    fn schedule(&self) -> Schedule;

    /// Its phases, in the order of a tick.
    fn phases(&self) -> &'static [Phase];

    /// Polls the inboxes `phase` of tick `k` reads; whether they hold what it needs.
    /// Called again and again while a lockstep driver waits: it only receives and looks.
    fn ready(&mut self, phase: Phase, k: u64, ctx: &Ctx) -> Result<Ready, PortError>;

    /// What `phase` of tick `k` waits for, in words (the watchdog's report).
    fn awaits(&self, phase: Phase, k: u64) -> String;

    /// Computes `phase` of tick `k` from what its inboxes hold, and publishes.
    fn process(&mut self, phase: Phase, k: u64, ctx: &mut Ctx) -> anyhow::Result<Flow>;

    /// Between ticks, while the driver waits or sleeps (the topology manager answers
    /// runtime-control requests).
    fn serve(&mut self, _ctx: &Ctx) -> anyhow::Result<()> {
        Ok(())
    }

    /// Realtime: whether the run is over for it without a tick to wait for (the recorder,
    /// once the plant is done and everything it sent is recorded).
    fn over(&self) -> bool {
        false
    }

    /// After its last tick: whether what it needs to finish is there (the recorder waits
    /// for the plant's end of run, which carries the saturation count).
    fn ready_to_finish(&mut self, _ctx: &Ctx) -> Result<Ready, PortError> {
        Ok(Ready::Yes)
    }

    /// Whether, in realtime, its ports must stay up after its end until the launcher's
    /// STOP: consumers take samples at their own pace. The recorder, which publishes
    /// nothing and whose end ends the run, does not.
    fn lingers(&self) -> bool {
        true
    }

    /// The run ended: anything left to write or say.
    fn finish(&mut self, _ctx: &mut Ctx, _end: End) -> anyhow::Result<()> {
        Ok(())
    }
}
