//! The lockstep driver of one task in a process of its own: every tick `0..=N` in order,
//! each phase once its inputs of that tick are in (waiting by the [`Wait`] strategy). A
//! run-ahead task (the leader, the topology manager) publishes up to `LOOKAHEAD` ticks
//! ahead of the plant's clock and answers requests while it waits.

use std::cell::RefCell;

use cohort_ipc_schema::graph::LOOKAHEAD;

use super::{Clock, Links, Wait, WaitError, stopped};
use crate::port::PortError;
use crate::task::{Ctx, End, Flow, Phase, Ready, Schedule, Task};

/// Runs `task` in lockstep over ticks `0..=ticks`.
pub fn lockstep<T: Task>(
    task: &mut T,
    ctx: &mut Ctx,
    links: &mut Links,
    wait: &mut dyn Wait,
    ticks: u64,
) -> anyhow::Result<End> {
    let result = match task.schedule() {
        Schedule::Ahead { .. } => run_ahead(task, ctx, links, wait, ticks),
        _ => every_tick(task, ctx, links, wait, ticks),
    };
    match result {
        Err(e) if stopped(&e) => Ok(End::Stopped),
        other => other,
    }
}

fn every_tick<T: Task>(
    task: &mut T,
    ctx: &mut Ctx,
    links: &mut Links,
    wait: &mut dyn Wait,
    ticks: u64,
) -> anyhow::Result<End> {
    for k in 0..=ticks {
        for &phase in task.phases() {
            gather(task, Some(phase), k, ctx, links, wait)?;
            if let Flow::End(e) = task.process(phase, k, ctx)? {
                return Ok(e);
            }
        }
    }
    // What it needs to finish; a stop now ends the run as it stood.
    match gather(task, None, ticks + 1, ctx, links, wait) {
        Err(e) if stopped(&e) => Ok(End::Done),
        other => other.map(|()| End::Done),
    }
}

/// Waits until `phase` of tick `k` is ready (`None`: until the task may finish), taking
/// the loss notices that came in while waiting.
fn gather<T: Task>(
    task: &mut T,
    phase: Option<Phase>,
    k: u64,
    ctx: &mut Ctx,
    links: &mut Links,
    wait: &mut dyn Wait,
) -> anyhow::Result<()> {
    let ready = |task: &mut T, ctx: &Ctx| match phase {
        Some(phase) => task.ready(phase, k, ctx),
        None => task.ready_to_finish(ctx),
    };
    // Most phases are ready at once: no wait set up.
    if ready(task, ctx)? == Ready::Yes {
        return Ok(());
    }
    let cell = RefCell::new((task, ctx, links));
    let what = || {
        let guard = cell.borrow();
        match phase {
            Some(phase) => guard.0.awaits(phase, k),
            None => "the plant's end of run".to_string(),
        }
    };
    let mut poll = || -> Result<bool, PortError> {
        let mut guard = cell.borrow_mut();
        let (task, ctx, links) = &mut *guard;
        match ready(task, ctx)? {
            Ready::Yes => Ok(true),
            // Only while waiting: a lost vehicle's message is what we wait for.
            Ready::NotYet => links.read_lost(ctx).map(|()| false),
            Ready::Never => Err(PortError::OutOfStep {
                service: format!("a service of {}", task.role()),
                expected: k,
                got: k + 1,
            }),
        }
    };
    wait.wait(&what, &mut poll).map_err(|e| {
        let role = cell.borrow().0.role();
        anyhow::Error::new(e).context(format!("{role} at tick {k}"))
    })
}

/// Publishes ticks `0..LOOKAHEAD` at once, then, whenever the plant announces tick `c` on
/// its clock, up to `c + LOOKAHEAD - 1`; after the last tick it waits for the plant's
/// `DONE`, so that no subscriber sees its publisher vanish early. It serves requests while
/// it waits.
fn run_ahead<T: Task>(
    task: &mut T,
    ctx: &mut Ctx,
    links: &mut Links,
    wait: &mut dyn Wait,
    ticks: u64,
) -> anyhow::Result<End> {
    let mut next = 0u64;
    let advance = |task: &mut T, ctx: &mut Ctx, target: u64, next: &mut u64| {
        let target = target.min(ticks + 1);
        while *next < target {
            for &phase in task.phases() {
                if let Flow::End(e) = task.process(phase, *next, ctx)? {
                    return Ok(Some(e));
                }
            }
            *next += 1;
        }
        anyhow::Ok(None)
    };
    if let Some(e) = advance(task, ctx, LOOKAHEAD, &mut next)? {
        return Ok(e);
    }
    loop {
        let mut served = Ok(());
        let mut got = None;
        {
            let mut poll = || -> Result<bool, PortError> {
                if served.is_ok() {
                    served = task.serve(ctx);
                }
                if served.is_err() {
                    // Hand the error out below.
                    return Ok(true);
                }
                got = links.read_clock()?;
                Ok(got.is_some())
            };
            wait.wait(&|| "the plant's clock".to_string(), &mut poll)
                .map_err(|e: WaitError| anyhow::Error::new(e))?;
        }
        served?;
        match got {
            Some(Clock::Tick(t)) => {
                ctx.plant_tick = t;
                if let Some(e) = advance(task, ctx, t + LOOKAHEAD, &mut next)? {
                    return Ok(e);
                }
            }
            Some(Clock::End(e)) => return Ok(e),
            None => {}
        }
    }
}
