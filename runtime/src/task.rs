//! A role as a task with a lifecycle, written once for both modes (as copper-rs's
//! `CuTask`: the runtime owns the loop, the task owns the logic).
//!
//! A task is constructed from the model and its ports, then a driver calls
//! [`Task::process`] for the ticks its [`Schedule`] says, [`Task::idle`] between them and
//! [`Task::finish`] at the end. The lockstep driver ([`crate::drive::lockstep`]) calls
//! `process(k)` for every tick in order and each task waits inside it for its tick-`k`
//! inputs; the realtime driver ([`crate::drive::realtime`]) calls it on the role's
//! absolute-deadline timer, and the task takes the newest sample it has. What differs
//! between the two is in [`Io`] (waiting or not, measuring or not) and the inboxes'
//! [`crate::ports::Policy`], never in a task.

use std::time::Duration;

use cohort_ipc::clock::monotonic_ns;
use cohort_ipc::{IpcError, WaitError, Waiter};

use crate::args::Mode;
use crate::timing::{Meter, sleep_until};

/// Which ticks a driver hands a task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// Lockstep: ticks `0..=N` in order. Realtime: one tick per period of `rate_hz`, the
    /// wall clock's (with `catch_up`, every tick in turn, back to back after a stall: the
    /// plant, which must integrate each one). `phase` is the offset of the realtime
    /// deadlines from the run's time origin, in plant periods.
    Stepped {
        rate_hz: f64,
        catch_up: bool,
        phase: f64,
    },
    /// A pure function of the tick (the leader, the topology manager). Lockstep: runs up
    /// to `LOOKAHEAD` ticks ahead of the plant's clock. Realtime: each period of
    /// `rate_hz`, every tick up to the wall clock's.
    Ahead { rate_hz: f64 },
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
    /// The plant's integration diverged at this tick.
    Diverged(u64),
    /// A signal or the launcher's STOP.
    Stopped,
}

/// One role's logic.
pub trait Task {
    /// The name of the process (`plant`, `agent-3`, ...) for its reports.
    fn name(&self) -> String;

    /// Which ticks it processes.
    fn schedule(&self) -> Schedule;

    /// Processes tick `k`.
    fn process(&mut self, k: u64, io: &mut Io) -> anyhow::Result<Flow>;

    /// After a batch of ticks of an [`Schedule::Ahead`] task: wakes its consumers.
    fn flush(&mut self) {}

    /// Between ticks, while the driver waits (serves requests). `plant_tick` is the last
    /// tick the plant's clock announced.
    fn idle(&mut self, _plant_tick: u64) -> anyhow::Result<()> {
        Ok(())
    }

    /// Whether, in realtime, its ports must stay up after its end until the launcher's
    /// STOP: consumers take samples at their own pace. The recorder, which publishes
    /// nothing and whose end ends the run, does not.
    fn lingers(&self) -> bool {
        true
    }

    /// The run ended: anything left to write or say.
    fn finish(&mut self, _io: &mut Io, _end: End) -> anyhow::Result<()> {
        Ok(())
    }
}

/// What a driver gives a task: how to wait for inputs, the realtime clock, and the
/// meter. Built by [`crate::drive::run_role`].
pub struct Io {
    pub mode: Mode,
    waiter: Waiter,
    pub meter: Meter,
    /// Realtime: the run's time origin `t = 0`, ns of the run clock.
    origin_ns: u64,
    /// Realtime: the plant's period, ns.
    tick_ns: f64,
    /// Realtime: the deadline of the period being processed, ns of the run clock.
    deadline_ns: u64,
    /// Realtime: how long after its deadline a task gathers what others published.
    gather_ns: u64,
}

impl Io {
    pub(crate) fn new(mode: Mode, waiter: Waiter) -> Io {
        Io {
            mode,
            waiter,
            meter: Meter::new(mode.is_realtime()),
            origin_ns: 0,
            tick_ns: 1e6,
            deadline_ns: 0,
            gather_ns: 0,
        }
    }

    pub(crate) fn set_clock(&mut self, origin_ns: u64, plant_rate: f64) {
        self.origin_ns = origin_ns;
        self.tick_ns = 1e9 / plant_rate;
    }

    pub(crate) fn set_period(&mut self, deadline_ns: u64, period_ns: u64) {
        self.deadline_ns = deadline_ns;
        // A fifth of a period: long enough for every agent to have broadcast.
        self.gather_ns = period_ns / 5;
    }

    pub(crate) fn waiter(&mut self) -> &mut Waiter {
        &mut self.waiter
    }

    /// Gets what `poll` reports ready (`true`): in lockstep, waits until it is (by the
    /// `--wait` strategy; `what` names it for the watchdog and errors); in realtime, polls
    /// once and goes on with whatever there is.
    pub fn gather(
        &mut self,
        what: &dyn Fn() -> String,
        mut poll: impl FnMut() -> Result<bool, IpcError>,
    ) -> Result<(), WaitError> {
        match self.mode {
            Mode::Lockstep => self.waiter.wait(what, || Ok(poll()?.then_some(()))),
            Mode::Realtime => poll().map(|_| ()).map_err(WaitError::from),
        }
    }

    /// Realtime: sleeps until a fifth of the period after its deadline, by when every
    /// agent of the period has broadcast (measured on sim2-novel: reading the
    /// neighbours in the same instant as broadcasting left them a whole period old and
    /// tripled the error band). Lockstep: nothing (the gather after it waits). `None` on
    /// a stop request.
    pub fn settle(&mut self) -> Option<()> {
        match self.mode {
            Mode::Lockstep => Some(()),
            Mode::Realtime => sleep_until(self.deadline_ns + self.gather_ns),
        }
    }

    /// Realtime: the plant tick of the wall clock now (the last one begun).
    pub fn now_tick(&self) -> u64 {
        (monotonic_ns().saturating_sub(self.origin_ns) as f64 / self.tick_ns) as u64
    }

    /// The run clock now, ns (realtime sample ages).
    pub fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    /// The time origin of a realtime run, ns of the run clock.
    pub fn origin_ns(&self) -> u64 {
        self.origin_ns
    }

    /// How long a wait of the lockstep driver may last before the watchdog speaks.
    pub fn patience(&self) -> Option<Duration> {
        cohort_ipc::wait::watchdog()
    }
}
