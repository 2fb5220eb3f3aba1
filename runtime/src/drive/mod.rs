//! The drivers, which own the loop of a task and hand it its inputs: [`lockstep`] and
//! [`realtime`] drive one task in a process of its own, [`in_process`] every task of a
//! run in one loop. A driver decides when a phase runs and how its inputs are gathered
//! (by the policies its ports were opened with); the task only says whether they are
//! there ([`Task::ready`]) and computes ([`Task::process`]).
//!
//! What a driver reads for itself, not for its task, comes in its [`Links`]: the plant's
//! clock (the run-ahead tasks follow it), the `vehicle-lost` notices (so that nobody waits
//! for a vehicle whose process is gone) and the launcher's STOP.

pub mod in_process;
mod lockstep;
mod realtime;

use std::time::Duration;

use cohort_ipc_schema::{RunCommand, RunControl};

pub use lockstep::lockstep;
pub use realtime::{Clocked, realtime};

use crate::port::{Inbox, PortError};
use crate::task::{Ctx, End};

/// How a lockstep driver waits for a phase's inputs (`--wait`: poll, yield, sleep on a
/// wake event); the process engine's transport provides it.
pub trait Wait {
    /// Calls `poll` until it returns true, waiting between calls by the strategy. `what`
    /// names what is awaited, for the watchdog's report and a timeout.
    fn wait(
        &mut self,
        what: &dyn Fn() -> String,
        poll: &mut dyn FnMut() -> Result<bool, PortError>,
    ) -> Result<(), WaitError>;

    /// Calls `poll` until it returns true or the run clock
    /// ([`cohort_os::clock::monotonic_ns`]) reaches `deadline_ns`, asleep between calls
    /// whatever the strategy (a realtime controller woken by its samples); whether `poll`
    /// returned true. The deadline bounds it: no watchdog report, no timeout.
    fn wait_until(
        &mut self,
        deadline_ns: u64,
        poll: &mut dyn FnMut() -> Result<bool, PortError>,
    ) -> Result<bool, WaitError>;
}

/// Why a wait ended without its inputs.
#[derive(Debug, thiserror::Error)]
pub enum WaitError {
    #[error("stopped by a signal or a stop request")]
    Stopped,
    #[error("timed out after {0:?} waiting for {1}")]
    TimedOut(Duration, String),
    #[error(transparent)]
    Port(#[from] PortError),
}

/// What a driver reads for itself.
#[derive(Default)]
pub struct Links {
    /// The plant's clock (TICK, DONE, DIVERGED), which a run-ahead task follows.
    pub clock: Option<Inbox<RunControl>>,
    /// The `vehicle-lost` notices of the topology manager.
    pub lost: Option<Inbox<RunControl>>,
    /// Whether the launcher has sent STOP (the run is over).
    pub stop: Option<Box<dyn FnMut() -> anyhow::Result<bool>>>,
}

/// What the plant's clock says to a run-ahead task.
enum Clock {
    Tick(u64),
    End(End),
}

impl Links {
    /// Takes the `vehicle-lost` notices that came into `ctx.lost`.
    fn read_lost(&mut self, ctx: &mut Ctx) -> Result<(), PortError> {
        if let Some(lost) = &mut self.lost {
            lost.drain()?;
            while let Some(msg) = lost.take() {
                if let Some(RunCommand::VehicleLost { vehicle, .. }) = RunCommand::of(&msg) {
                    ctx.lost |= 1 << (vehicle - 1);
                }
            }
        }
        Ok(())
    }

    /// The next message of the plant's clock, if one came.
    fn read_clock(&mut self) -> Result<Option<Clock>, PortError> {
        let Some(clock) = &mut self.clock else {
            return Ok(None);
        };
        clock.drain()?;
        while let Some(msg) = clock.take() {
            match RunCommand::of(&msg) {
                Some(RunCommand::Tick(t)) => return Ok(Some(Clock::Tick(t))),
                Some(RunCommand::Done { .. }) => return Ok(Some(Clock::End(End::Done))),
                Some(RunCommand::Diverged { tick, .. }) => {
                    return Ok(Some(Clock::End(End::Diverged(tick))));
                }
                _ => {}
            }
        }
        Ok(None)
    }

    fn stop_sent(&mut self) -> anyhow::Result<bool> {
        match &mut self.stop {
            Some(stop) => stop(),
            None => Ok(false),
        }
    }
}

/// Whether `e` is a wait cut short by a stop request.
fn stopped(e: &anyhow::Error) -> bool {
    e.chain()
        .any(|c| matches!(c.downcast_ref::<WaitError>(), Some(WaitError::Stopped)))
}
