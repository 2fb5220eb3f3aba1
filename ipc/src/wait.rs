//! How a lockstep process waits for the samples it needs (`--wait`).
//!
//! Measured on the 2-vCPU VM (BENCHMARKS.md, "Why lockstep processes poll"): waking a
//! sleeping process on the other core costs 40-60 us, a switch between runnable processes
//! about 2 us, so polling with `yield_now` beats sleeping by about 10x for a run that goes
//! as fast as it can, while sleeping is right for a process that is idle for long.
//!
//! * `block`: sleep on the process's own iceoryx2 wake event until a producer notifies it.
//! * `yield`: poll, `std::thread::yield_now()` between polls.
//! * `spin`: poll, a CPU spin hint between polls (only sensible with a core per process).
//! * `adaptive`: poll with yield for a short budget, then sleep on the wake event.
//!
//! Producers always notify their consumers' wake events; a process that only polls creates
//! no listener, so its notifications cost the producer nothing and never pile up in a socket
//! buffer nobody reads (the pitfall BENCHMARKS.md measured at 60x).

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::FileDescriptorBased;

use cohort_ipc_schema::Role;
use cohort_os::signals;

use crate::error::IpcError;
use crate::transport::{Run, Svc};
use crate::wake_flags::SleepFlag;
use crate::watchdog::{report_wait, watchdog};

/// The `--wait` strategies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitStrategy {
    /// Sleep on an iceoryx2 event until notified.
    Block,
    /// Poll, yielding the CPU between polls.
    Yield,
    /// Poll in a tight loop (needs a core per process).
    Spin,
    /// Poll with yield for a short budget, then sleep on the event.
    Adaptive,
}

impl WaitStrategy {
    /// The flag's spelling.
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Block => "block",
            WaitStrategy::Yield => "yield",
            WaitStrategy::Spin => "spin",
            WaitStrategy::Adaptive => "adaptive",
        }
    }

    fn sleeps(self) -> bool {
        matches!(self, WaitStrategy::Block | WaitStrategy::Adaptive)
    }
}

/// Default polling budget of `adaptive` before it sleeps, for the smallest runs.
pub const DEFAULT_BUDGET: Duration = Duration::from_micros(200);

/// Default polling budget of `adaptive` for a run of `processes` processes: with every
/// process yielding in turn, a tick's wait grows with their number, and sleeping too soon
/// costs a 40-60 us wake-up. Measured on 2 vCPUs: 200 us is best for 9 processes,
/// 1-3 ms for 68 (64 vehicles).
pub fn auto_budget(processes: usize) -> Duration {
    DEFAULT_BUDGET.max(Duration::from_micros(30 * processes as u64))
}

/// Longest single sleep: how often a sleeping process rechecks the stop flag even if no
/// notification comes.
const SLEEP_SLICE: Duration = Duration::from_millis(20);

/// Longest single sleep of [`Waiter::wait_until`]: a sample that comes without a
/// notification (a foreign producer that does not notify) is seen this late at worst.
pub const UNTIL_SLICE: Duration = Duration::from_micros(250);

/// Why a wait ended without its samples; `E` is the poll's own error.
#[derive(Debug, thiserror::Error)]
pub enum WaitError<E: std::error::Error + 'static = IpcError> {
    #[error("stopped by a signal or a stop request")]
    Stopped,
    #[error("timed out after {0:?} waiting for {1}")]
    TimedOut(Duration, String),
    #[error(transparent)]
    Poll(E),
}

/// One process's waiting machinery.
pub struct Waiter {
    strategy: WaitStrategy,
    budget: Duration,
    listener: Option<(Listener<Svc>, SleepFlag)>,
    /// Give up after this long without the samples (None: wait for ever; the supervisor
    /// ends a stuck run).
    patience: Option<Duration>,
    stats: WaitStats,
}

/// What a [`Waiter`] did, for the process's log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WaitStats {
    /// Completed waits.
    pub waits: u64,
    /// Waits whose samples were there at the first poll.
    pub immediate: u64,
    /// Times the process went to sleep on its wake event.
    pub sleeps: u64,
    /// Time spent waiting (polling or asleep), s.
    pub waited_s: f64,
}

impl Waiter {
    /// A waiter sleeping on the wake event of `role` when the strategy sleeps.
    pub fn new(run: &Run, role: Role, strategy: WaitStrategy) -> Result<Waiter, IpcError> {
        let listener = if strategy.sleeps() {
            Some((
                run.listener(&cohort_ipc_schema::names::wake(run.run_id(), &role.wake()))?,
                SleepFlag::new(run.flags().clone(), role.index()),
            ))
        } else {
            None
        };
        Ok(Waiter {
            strategy,
            budget: DEFAULT_BUDGET,
            listener,
            patience: None,
            stats: WaitStats::default(),
        })
    }

    /// Sets the polling budget of `adaptive`.
    pub fn with_budget(mut self, budget: Duration) -> Self {
        self.budget = budget;
        self
    }

    /// Gives up a wait after `patience`.
    pub fn with_patience(mut self, patience: Duration) -> Self {
        self.patience = Some(patience);
        self
    }

    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }

    pub fn stats(&self) -> WaitStats {
        self.stats
    }

    /// Calls `poll` until it yields a value, waiting between calls by the strategy.
    /// `what` names the awaited samples for a timeout message.
    pub fn wait<T, E: std::error::Error + 'static>(
        &mut self,
        what: &dyn Fn() -> String,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<T, WaitError<E>> {
        match self.wait_for(None, what, poll)? {
            Some(value) => Ok(value),
            None => unreachable!("a wait without a deadline ends with its value or an error"),
        }
    }

    /// The loop of [`Waiter::wait`] and [`Waiter::wait_until`]: with a deadline it sleeps
    /// between polls whatever the strategy, in slices that end by the deadline, and
    /// returns `None` there.
    fn wait_for<T, E: std::error::Error + 'static>(
        &mut self,
        deadline_ns: Option<u64>,
        what: &dyn Fn() -> String,
        mut poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, WaitError<E>> {
        let mut started: Option<Instant> = None;
        let mut reported = false;
        let mut polls = 0u32;
        loop {
            if let Some(value) = poll().map_err(WaitError::Poll)? {
                self.done(started, reported, what);
                return Ok(Some(value));
            }
            if signals::stop_requested() {
                return Err(WaitError::Stopped);
            }
            let start = *started.get_or_insert_with(Instant::now);
            let slice = match deadline_ns {
                Some(deadline) => {
                    let now = cohort_os::clock::monotonic_ns();
                    if now >= deadline {
                        return Ok(None);
                    }
                    Duration::from_nanos(deadline - now).min(UNTIL_SLICE)
                }
                None => SLEEP_SLICE,
            };
            polls = polls.wrapping_add(1);
            let sleeps = deadline_ns.is_some()
                || match self.strategy {
                    WaitStrategy::Block => true,
                    WaitStrategy::Adaptive => start.elapsed() >= self.budget,
                    WaitStrategy::Yield | WaitStrategy::Spin => false,
                };
            // The clock only now and then while polling (a loop of a microsecond or so);
            // before every sleep (a slice of up to 20 ms) always. A deadline bounds the
            // wait itself, so neither the watchdog nor the patience comes into play.
            if deadline_ns.is_none()
                && !reported
                && (sleeps || polls.is_multiple_of(1024))
                && let Some(after) = watchdog()
                && start.elapsed() >= after
            {
                reported = true;
                report_wait(&format!(
                    "waiting {:.1} s for {}",
                    start.elapsed().as_secs_f64(),
                    what()
                ));
            }
            if deadline_ns.is_none()
                && let Some(patience) = self.patience
                && start.elapsed() > patience
            {
                return Err(WaitError::TimedOut(patience, what()));
            }
            if sleeps {
                if let Some(value) = self.sleep(&mut poll, slice).map_err(WaitError::Poll)? {
                    self.done(started, reported, what);
                    return Ok(Some(value));
                }
            } else if self.strategy == WaitStrategy::Spin {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// A wait ended with its samples: counts it, and says so if the watchdog had spoken.
    fn done(&mut self, started: Option<Instant>, reported: bool, what: &dyn Fn() -> String) {
        if reported && let Some(t) = started {
            report_wait(&format!(
                "resumed after {:.1} s waiting for {}",
                t.elapsed().as_secs_f64(),
                what()
            ));
        }
        self.stats.waits += 1;
        match started {
            None => self.stats.immediate += 1,
            Some(t) => self.stats.waited_s += t.elapsed().as_secs_f64(),
        }
    }

    /// Calls `poll` until it yields a value or the run clock
    /// ([`cohort_os::clock::monotonic_ns`]) reaches `deadline_ns` (then `None`), asleep on
    /// the wake event between calls whatever the strategy, for at most [`UNTIL_SLICE`] at
    /// a time. A realtime controller woken by its sensor sample waits so; the deadline
    /// bounds it, so it has nothing to name for a watchdog or a timeout.
    pub fn wait_until<T, E: std::error::Error + 'static>(
        &mut self,
        deadline_ns: u64,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, WaitError<E>> {
        self.wait_for(Some(deadline_ns), &String::new, poll)
    }

    /// Announces the sleep, polls once more (a producer that published before seeing the
    /// announcement did not notify), then sleeps until notified or `slice` passed.
    fn sleep<T, E>(
        &mut self,
        poll: &mut impl FnMut() -> Result<Option<T>, E>,
        slice: Duration,
    ) -> Result<Option<T>, E> {
        let Some((listener, flag)) = &self.listener else {
            std::thread::yield_now();
            return Ok(None);
        };
        flag.announce();
        let polled = poll();
        if !matches!(polled, Ok(None)) {
            flag.withdraw();
            return polled;
        }
        // A stop signal just sends us back to the poll and the stop check. A notification
        // left over from an earlier sleep only costs one extra poll.
        sleep_on(&[listener], slice);
        flag.withdraw();
        self.stats.sleeps += 1;
        Ok(None)
    }
}

/// Something [`sleep_on`] can sleep on: an iceoryx2 listener of any service type.
pub trait Wakeup {
    /// The descriptor that becomes readable on a notification.
    fn descriptor(&self) -> i32;
    /// Takes the pending notifications: whether there were any.
    fn drain(&self) -> bool;
}

impl<S: iceoryx2::service::Service> Wakeup for Listener<S>
where
    Listener<S>: FileDescriptorBased,
{
    fn descriptor(&self) -> i32 {
        // SAFETY: the descriptor is the listener's, open while the listener (borrowed
        // here) lives; it is only polled, never closed or read.
        unsafe { self.file_descriptor().native_handle() }
    }

    fn drain(&self) -> bool {
        let mut any = false;
        let _ = self.try_wait(|_| any = true);
        any
    }
}

/// Sleeps until one of `wakeups` is notified or `slice` has passed, and takes the
/// notifications (a [`Waiter`]'s sleep; the tunnel's on its link's and its own wake-up).
/// Not a listener's own `timed_wait`: that is a socket receive timeout, which the kernel
/// rounds up to its tick (a 500 us timeout slept 12 ms on a 250 Hz kernel), and a
/// controller's deadline is often less than a millisecond away. `ppoll` on the listeners'
/// file descriptors keeps the slice to the microsecond (plus the scheduler's timer slack,
/// 50 us for a normal process). Returns which of them were notified, bit `i` for
/// `wakeups[i]`.
///
/// A listener is drained before the `ppoll` too, and a pending notification ends the
/// sleep before it starts. iceoryx2's event coalesces notifications: a notifier writes
/// to the socket only if the event is not already marked notified, and a listener's drain
/// can read the byte of a notification whose mark is set just after, which leaves the
/// event marked, its socket empty and every later notification silent until the next
/// drain (measured on the tunnel's link: 89 of ~1 500 arrivals woke the `ppoll`).
pub fn sleep_on(wakeups: &[&dyn Wakeup], slice: Duration) -> u64 {
    let drain = || {
        wakeups
            .iter()
            .enumerate()
            .filter(|(_, w)| w.drain())
            .fold(0u64, |bits, (i, _)| bits | 1 << i)
    };
    let pending = drain();
    if pending != 0 {
        return pending;
    }
    // On the stack: a role sleeps thousands of times a second. The bitmask holds 64.
    debug_assert!(wakeups.len() <= 64, "sleep_on takes at most 64 wake-ups");
    let unused = libc::pollfd {
        fd: -1,
        events: 0,
        revents: 0,
    };
    let mut pollfds = [unused; 64];
    for (p, w) in pollfds.iter_mut().zip(wakeups) {
        *p = libc::pollfd {
            fd: w.descriptor(),
            events: libc::POLLIN,
            revents: 0,
        };
    }
    let count = wakeups.len().min(pollfds.len());
    let timeout = libc::timespec {
        tv_sec: slice.as_secs() as libc::time_t,
        tv_nsec: slice.subsec_nanos() as libc::c_long,
    };
    // SAFETY: valid pollfds (their count passed along), a valid timespec, no signal mask.
    let ready = unsafe {
        libc::ppoll(
            pollfds.as_mut_ptr(),
            count as libc::nfds_t,
            &timeout,
            std::ptr::null(),
        )
    };
    if ready > 0 { drain() } else { 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_until_a_deadline_that_nothing_meets_ends_there_and_not_before() {
        let id = format!("wait-until-{}", std::process::id());
        let run = Run::join(&id, "test", 1).expect("joining");
        let mut waiter = Waiter::new(&run, Role::Agent(1), WaitStrategy::Block).expect("waiter");
        let mut late_us = Vec::new();
        for _ in 0..20 {
            let deadline = cohort_os::clock::monotonic_ns() + 500_000;
            let got = waiter
                .wait_until(deadline, || Ok::<Option<()>, std::io::Error>(None))
                .expect("no error");
            let now = cohort_os::clock::monotonic_ns();
            assert!(got.is_none() && now >= deadline);
            late_us.push((now - deadline) as f64 / 1e3);
        }
        assert!(waiter.stats().sleeps > 0, "a block waiter sleeps");
        late_us.sort_by(f64::total_cmp);
        // How late the end is, for the record (not asserted: a shared machine's figure).
        eprintln!("late past a 500 us deadline: median {:.0} us", late_us[10]);
        drop((waiter, run));
        assert_eq!(
            crate::housekeeping::remove_domain_counter(&id).expect("cleaning up"),
            Vec::<String>::new()
        );
    }
}
