//! The realtime driver of one task in a process of its own: the task's phases on its own
//! absolute-deadline timer ([`Pacer`]), with whatever its inboxes hold (the newest
//! samples; the recorder's reassembled ticks). It never waits for an input.
//!
//! * The plant ([`Schedule::EveryTick`]) runs tick `n` at deadline `n`, catching up after a
//!   stall: every tick must be integrated.
//! * A controller ([`Schedule::NewestTick`]) runs the tick of the wall clock at each
//!   deadline, its first phase at the deadline and the next a fifth of a period later, by
//!   when every agent of the period has broadcast (measured on sim2-novel: reading the
//!   neighbours in the same instant as broadcasting left them a whole period old and
//!   tripled the error band).
//! * A controller woken by its sensor sample ([`Schedule::Triggered`]) sleeps until the
//!   plant's deadline for each control tick, then on its wake event until that tick's
//!   sample is in (the plant's publisher notifies it), runs its first phase at once, and
//!   each later phase as soon as its inputs of that tick are in (the neighbours, woken by
//!   the same tick's samples, broadcast within tens of microseconds), or with what there is
//!   half a control period after the deadline. A tick whose sample does not come by then
//!   is skipped (`trigger_missed` in its timing report).
//! * The recorder ([`Schedule::Drain`]) records every tick that has come in completely,
//!   skipping one an overflow broke.
//! * A run-ahead task ([`Schedule::Ahead`]) publishes every tick up to the wall clock's.

use super::{Clock, Links, Wait};
use crate::task::{Ctx, End, Flow, Ready, Schedule, Task};
use crate::timing::{Pacer, sleep_until};
use cohort_os::clock::monotonic_ns;

/// The run's clock in realtime: the time origin `t = 0` (ns of the run clock) and the
/// plant's rate, which sets the ticks.
#[derive(Debug, Clone, Copy)]
pub struct Clocked {
    pub origin_ns: u64,
    pub plant_rate: f64,
}

impl Clocked {
    /// The plant tick of the wall clock now (the last one begun).
    fn now_tick(&self) -> u64 {
        (monotonic_ns().saturating_sub(self.origin_ns) as f64 * self.plant_rate / 1e9) as u64
    }
}

/// Runs `task` on its realtime timer until it ends, the plant's clock says the run is
/// over (run-ahead tasks), or the launcher stops it; `wait` is how a task woken by its
/// samples sleeps until they come. Returns how it ended, the loop's timing and its rate.
pub fn realtime<T: Task>(
    task: &mut T,
    ctx: &mut Ctx,
    links: &mut Links,
    wait: &mut dyn Wait,
    ticks: u64,
    clock: Clocked,
) -> anyhow::Result<(End, Pacer, f64)> {
    let schedule = task.schedule();
    let rate = schedule.rate_hz();
    let (catch_up, phase) = match schedule {
        Schedule::EveryTick { phase, .. } => (true, phase),
        Schedule::NewestTick { phase, .. } | Schedule::Drain { phase, .. } => (false, phase),
        // Deadline n is the plant's for tick n * stride: the sample is due then.
        Schedule::Triggered { .. } | Schedule::Ahead { .. } => (false, 0.0),
    };
    let plant_period = 1e9 / clock.plant_rate;
    let mut pacer = Pacer::new(
        rate,
        clock.origin_ns + (phase * plant_period) as u64,
        catch_up,
    );
    // The next tick of a run-ahead task or of the recorder.
    let mut next = 0u64;
    let end = loop {
        let Some(n) = pacer.wait() else {
            break End::Stopped;
        };
        let mut clock_end = None;
        while let Some(message) = links.read_clock()? {
            match message {
                Clock::Tick(t) => ctx.plant_tick = t,
                Clock::End(e) => clock_end = Some(e),
            }
        }
        links.read_lost(ctx)?;
        task.serve(ctx)?;
        let flow = match schedule {
            Schedule::Ahead { .. } => {
                // Every tick up to the wall clock's; once the plant's end is in, every
                // tick up to it: the recorder waits for each of them, and this task's
                // wall-clock tick may still be short of the end when the end arrives.
                let now = match clock_end {
                    Some(End::Done) => ticks,
                    Some(End::Diverged(tick)) => tick.min(ticks),
                    _ => clock.now_tick().min(ticks),
                };
                let mut flow = Flow::Next;
                while next <= now && flow == Flow::Next {
                    flow = phases(task, next, ctx, None)?;
                    next += 1;
                }
                flow
            }
            Schedule::EveryTick { .. } if n > ticks => Flow::End(End::Done),
            Schedule::EveryTick { .. } => phases(task, n, ctx, None)?,
            Schedule::NewestTick { .. } => {
                // A fifth of a period after the deadline for the phases after the first.
                let settle = pacer.deadline(n) + pacer.period_ns() / 5;
                phases(task, clock.now_tick().min(ticks), ctx, Some(settle))?
            }
            Schedule::Triggered { stride, .. } => {
                let give_up = pacer.deadline(n) + pacer.period_ns() / 2;
                on_samples(task, (n * stride).min(ticks), ctx, wait, give_up)?
            }
            Schedule::Drain { .. } => drain(task, &mut next, ticks, ctx)?,
        };
        if let Flow::End(e) = flow {
            break e;
        }
        if task.over() {
            break End::Done;
        }
        if let Some(e) = clock_end {
            break e;
        }
        if links.stop_sent()? {
            break End::Done;
        }
    };
    Ok((end, pacer, rate))
}

/// Every phase of tick `k` with what there is; `settle`: when the phases after the first
/// may start.
fn phases<T: Task>(
    task: &mut T,
    k: u64,
    ctx: &mut Ctx,
    settle: Option<u64>,
) -> anyhow::Result<Flow> {
    for (i, &phase) in task.phases().iter().enumerate() {
        if i > 0
            && let Some(at) = settle
            && sleep_until(at).is_none()
        {
            return Ok(Flow::End(End::Stopped));
        }
        // Polls the inboxes; whatever they hold is what the phase gets.
        task.ready(phase, k, ctx)?;
        if let Flow::End(e) = task.process(phase, k, ctx)? {
            return Ok(Flow::End(e));
        }
    }
    Ok(Flow::Next)
}

/// Every phase of tick `k`, each as soon as its inputs of tick `k` are in, asleep until
/// then; by `give_up` (run clock, ns) the first phase's tick is skipped, a later phase
/// goes with what there is.
fn on_samples<T: Task>(
    task: &mut T,
    k: u64,
    ctx: &mut Ctx,
    wait: &mut dyn Wait,
    give_up: u64,
) -> anyhow::Result<Flow> {
    for (i, &phase) in task.phases().iter().enumerate() {
        let came =
            match wait.wait_until(
                give_up,
                &mut || Ok(task.ready(phase, k, ctx)? == Ready::Yes),
            ) {
                Ok(came) => came,
                Err(super::WaitError::Stopped) => return Ok(Flow::End(End::Stopped)),
                Err(e) => return Err(e.into()),
            };
        if !came && i == 0 {
            ctx.count("trigger_missed", 1);
            return Ok(Flow::Next);
        }
        if let Flow::End(e) = task.process(phase, k, ctx)? {
            return Ok(Flow::End(e));
        }
    }
    Ok(Flow::Next)
}

/// Every tick from `next` on that has come in completely; a broken one is skipped.
fn drain<T: Task>(task: &mut T, next: &mut u64, ticks: u64, ctx: &mut Ctx) -> anyhow::Result<Flow> {
    while *next <= ticks {
        for &phase in task.phases() {
            match task.ready(phase, *next, ctx)? {
                Ready::Yes => {
                    if let Flow::End(e) = task.process(phase, *next, ctx)? {
                        return Ok(Flow::End(e));
                    }
                }
                Ready::NotYet => return Ok(Flow::Next),
                // Skipped: the recorder counts the gap.
                Ready::Never => {}
            }
        }
        *next += 1;
    }
    Ok(Flow::Next)
}
