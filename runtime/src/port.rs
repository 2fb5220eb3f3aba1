//! A task's ports, whatever carries their samples: an [`Inbox`] (one subscription and what
//! it holds, by the [`Policy`] its driver chose) and an [`Outbox`] (the publisher of a
//! service). The carrying is a transport's ([`crate::ports::Transport`]): iceoryx2 shared
//! memory in the process engine, in-memory mailboxes in the in-process engine and in a
//! task's unit tests.
//!
//! The policy is the one thing in which reading differs between the drivers: in lockstep
//! an inbox delivers every tick's sample in order and a phase is ready once the sample of
//! its tick is in; in realtime it holds the newest sample, whatever its tick; the realtime
//! recorder reassembles ticks from a queue. A task asks the same questions of every inbox
//! ("is tick `k` in?", "what do you hold?") and never learns which policy answers.

use std::collections::VecDeque;
use std::ops::Deref;
use std::rc::Rc;

use cohort_ipc_schema::{Message, Service};

use crate::timing::Probe;

/// Why a port could not be opened, read or written.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error(
        "protocol violation on {service}: expected tick {expected}, received tick {got} \
         (a process of this run is out of step)"
    )]
    OutOfStep {
        service: String,
        expected: u64,
        got: u64,
    },
    #[error("{role} has no port on {service}: the run graph does not wire it so")]
    NotWired { role: String, service: String },
    /// The transport's own error, with the service it concerns.
    #[error(transparent)]
    Transport(Box<dyn std::error::Error + Send + Sync>),
}

impl PortError {
    /// A transport error.
    pub fn transport(e: impl std::error::Error + Send + Sync + 'static) -> PortError {
        PortError::Transport(Box::new(e))
    }
}

/// A received sample: the subscriber's own copy (iceoryx2's are copied out of shared
/// memory, which the publisher reuses), or one that every in-memory subscriber of its
/// service shares. Samples are hundreds of bytes and the in-process engine moves hundreds
/// of them a tick: sharing them saves a copy per subscriber, twice.
#[derive(Debug, Clone)]
pub enum Sample<T> {
    Owned(T),
    Shared(Rc<T>),
}

impl<T: Copy> Sample<T> {
    /// The value.
    pub fn into_inner(self) -> T {
        match self {
            Sample::Owned(v) => v,
            Sample::Shared(v) => *v,
        }
    }
}

impl<T> Deref for Sample<T> {
    type Target = T;

    fn deref(&self) -> &T {
        match self {
            Sample::Owned(v) => v,
            Sample::Shared(v) => v,
        }
    }
}

/// The receiving end of one subscription, as a transport provides it.
pub trait Receive<T> {
    /// The next sample, if one came.
    fn receive(&mut self) -> Result<Option<Sample<T>>, PortError>;

    /// The next sample, if one came, into `slot` (which keeps what it held otherwise);
    /// whether one came. A transport whose samples are shared overrides it, so that a
    /// sample is not moved whole on its way in.
    fn receive_into(&mut self, slot: &mut Option<Sample<T>>) -> Result<bool, PortError> {
        Ok(match self.receive()? {
            Some(v) => {
                *slot = Some(v);
                true
            }
            None => false,
        })
    }
}

/// The sending end of a service, as a transport provides it: it stamps the send time and
/// wakes the consumers the run graph names.
pub trait Publish<T> {
    fn publish(&mut self, value: T) -> Result<(), PortError>;

    /// Whether anyone subscribes now (a sample nobody reads need not be made: an
    /// observer's frame).
    fn listened(&self) -> bool {
        true
    }
}

/// How an [`Inbox`] delivers samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Every sample in tick order: tick `k` is in once the sample of tick `k` is; a sample
    /// past the tick asked for is a protocol error (lockstep).
    Exact,
    /// The newest sample, whatever its tick, and never waited for: always "in", the
    /// task uses what there is, if anything (realtime).
    Newest,
    /// As [`Policy::Newest`], except that a sample of tick `k` or later already held is
    /// kept for tick `k` (what came after it is of a later tick): the realtime recorder's
    /// commands, read for ticks it records behind the wall clock. Not for a task on its
    /// own clock: one whose clock runs behind the sender's (another host's) would keep a
    /// sample a whole period longer.
    NewestUpTo,
    /// As [`Policy::Newest`], except that tick `k` is in only once the sample held is of
    /// tick `k` or later: what a controller woken by its samples waits for (realtime,
    /// `Schedule::Triggered`), which then still uses the newest it has.
    NewestFrom,
    /// A queue in tick order: tick `k` is in while a sample of tick `k` is queued, and
    /// missed once the queue has passed it (the realtime recorder, which reassembles
    /// ticks).
    Queue,
}

/// One subscription and the samples it holds.
pub struct Inbox<T: Message> {
    rx: Box<dyn Receive<T>>,
    service: Service,
    name: String,
    policy: Policy,
    /// Exact and Newest: the sample held.
    held: Option<Sample<T>>,
    /// Queue: every sample not yet taken, in arrival (= tick) order.
    queue: VecDeque<Sample<T>>,
    /// Queue: at most this many are kept, the oldest dropped first.
    bound: usize,
    probe: Option<Probe>,
}

impl<T: Message> Inbox<T> {
    pub fn new(rx: Box<dyn Receive<T>>, service: Service, name: String, policy: Policy) -> Self {
        Inbox {
            rx,
            service,
            name,
            policy,
            held: None,
            queue: VecDeque::new(),
            bound: usize::MAX,
            probe: None,
        }
    }

    /// Keeps at most `n` samples queued ([`Policy::Queue`]), dropping the oldest, as a
    /// subscriber buffer that overwrites its oldest sample does: a realtime recorder that
    /// waits for a late tick holds no more than its transport would, however long it
    /// waits. (Lockstep queues are not bounded: there nothing may be lost.)
    pub fn with_bound(mut self, n: usize) -> Self {
        self.bound = n.max(1);
        self
    }

    /// Measures the samples [`Inbox::used`] hands out (the realtime driver's meter).
    pub fn with_probe(mut self, probe: Probe) -> Self {
        self.probe = Some(probe);
        self
    }

    pub fn service(&self) -> Service {
        self.service
    }

    /// The service's full name, for messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn policy(&self) -> Policy {
        self.policy
    }

    /// Receives what the policy asks for at tick `k`; whether the inbox now holds what
    /// tick `k` needs: with [`Policy::Exact`] and [`Policy::Queue`] the sample of tick
    /// `k`; with [`Policy::Newest`] and [`Policy::NewestUpTo`] always (whatever it holds, if
    /// anything).
    pub fn poll(&mut self, k: u64) -> Result<bool, PortError> {
        match self.policy {
            Policy::Exact => loop {
                if let Some(v) = &self.held
                    && v.tick() >= k
                {
                    return if v.tick() == k {
                        Ok(true)
                    } else {
                        Err(PortError::OutOfStep {
                            service: self.name.clone(),
                            expected: k,
                            got: v.tick(),
                        })
                    };
                }
                if !self.rx.receive_into(&mut self.held)? {
                    return Ok(false);
                }
            },
            Policy::Newest => {
                self.drain()?;
                Ok(true)
            }
            Policy::NewestFrom => {
                self.drain()?;
                Ok(self.held.as_ref().is_some_and(|v| v.tick() >= k))
            }
            Policy::NewestUpTo => {
                // Not worth a receive either (see below).
                if self.held.as_ref().is_none_or(|v| v.tick() < k) {
                    self.drain()?;
                }
                Ok(true)
            }
            Policy::Queue => {
                // A receive costs a pass over the subscriber's connections even when
                // nothing came (most of a realtime recorder's time in a debug build): a
                // queue that already reaches tick `k` has what `k` needs, since what
                // comes later is of later ticks. A recorder catching up then reads its
                // queues instead of polling the transport for every tick.
                if self.queue.back().is_none_or(|v| v.tick() < k) {
                    self.drain()?;
                }
                while self.queue.front().is_some_and(|v| v.tick() < k) {
                    self.queue.pop_front();
                }
                Ok(self.queue.front().is_some_and(|v| v.tick() == k))
            }
        }
    }

    /// Receives everything that came, keeping it by the policy (with [`Policy::Exact`]:
    /// as [`Policy::Newest`], the last one; only for an inbox read without a tick in
    /// mind).
    pub fn drain(&mut self) -> Result<(), PortError> {
        match self.policy {
            Policy::Queue => {
                while let Some(v) = self.rx.receive()? {
                    if self.queue.len() >= self.bound {
                        self.queue.pop_front();
                    }
                    self.queue.push_back(v);
                }
            }
            Policy::Exact | Policy::Newest | Policy::NewestUpTo | Policy::NewestFrom => {
                while self.rx.receive_into(&mut self.held)? {}
            }
        }
        Ok(())
    }

    /// Whether tick `k` can no longer come in ([`Policy::Queue`]: the queue has passed it,
    /// an overflow dropped it).
    pub fn missed(&self, k: u64) -> bool {
        self.policy == Policy::Queue && self.queue.front().is_some_and(|v| v.tick() > k)
    }

    /// The sample held: after a successful [`Inbox::poll`] of `k`, with [`Policy::Exact`]
    /// and [`Policy::Queue`] tick `k`'s.
    pub fn latest(&self) -> Option<&T> {
        match self.policy {
            Policy::Queue => self.queue.front().map(Deref::deref),
            Policy::Exact | Policy::Newest | Policy::NewestUpTo | Policy::NewestFrom => {
                self.held.as_deref()
            }
        }
    }

    /// The sample held, if it is of tick `k`.
    pub fn at(&self, k: u64) -> Option<&T> {
        self.latest().filter(|v| v.tick() == k)
    }

    /// The sample a phase of tick `k` uses (see [`Inbox::latest`]): the driver's meter, if
    /// it has one here, takes its age.
    pub fn used(&self, k: u64) -> Option<&T> {
        let sample = self.latest();
        if let Some(probe) = &self.probe {
            probe.used(k, sample.map(|s| (s.tick(), s.header().send_time_ns)));
        }
        sample
    }

    /// Reads the sample held with `f` and lets it go, as [`Inbox::take`] without moving the
    /// whole sample (a phase that needs a part of it).
    pub fn take_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Option<R> {
        let r = self.latest().map(f);
        match self.policy {
            Policy::Queue => drop(self.queue.pop_front()),
            Policy::Exact | Policy::Newest | Policy::NewestUpTo | Policy::NewestFrom => {
                self.held = None
            }
        }
        r
    }

    /// Takes the sample held away (the next [`Inbox::poll`] receives again).
    pub fn take(&mut self) -> Option<T> {
        match self.policy {
            Policy::Queue => self.queue.pop_front(),
            Policy::Exact | Policy::Newest | Policy::NewestUpTo | Policy::NewestFrom => {
                self.held.take()
            }
        }
        .map(Sample::into_inner)
    }

    /// How many samples a [`Policy::Queue`] inbox holds.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }

    /// The samples a [`Policy::Queue`] inbox holds, oldest first.
    pub fn queue(&self) -> impl Iterator<Item = &T> {
        self.queue.iter().map(Deref::deref)
    }
}

/// The one publisher of a service.
pub struct Outbox<T: Message> {
    tx: Box<dyn Publish<T>>,
    service: Service,
    probe: Option<Probe>,
}

impl<T: Message> Outbox<T> {
    pub fn new(tx: Box<dyn Publish<T>>, service: Service) -> Self {
        Outbox {
            tx,
            service,
            probe: None,
        }
    }

    /// Remembers when each tick's sample was published (the realtime driver's end-to-end
    /// measurement of the answers to it).
    pub fn with_probe(mut self, probe: Probe) -> Self {
        self.probe = Some(probe);
        self
    }

    pub fn service(&self) -> Service {
        self.service
    }

    /// Whether any subscriber is there to read what it sends.
    pub fn listened(&self) -> bool {
        self.tx.listened()
    }

    /// Publishes `value` (the transport stamps its send time and wakes whoever sleeps on
    /// it).
    pub fn send(&mut self, value: T) -> Result<(), PortError> {
        let tick = value.tick();
        self.tx.publish(value)?;
        if let Some(probe) = &self.probe {
            probe.sent(tick);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_ipc_schema::Broadcast;
    use std::cell::Cell;

    /// Hands out the ticks it was given and counts every receive, empty ones too.
    struct Counting {
        ticks: VecDeque<u64>,
        receives: Rc<Cell<usize>>,
    }

    impl Receive<Broadcast> for Counting {
        fn receive(&mut self) -> Result<Option<Sample<Broadcast>>, PortError> {
            self.receives.set(self.receives.get() + 1);
            Ok(self.ticks.pop_front().map(|k| {
                Sample::Owned(crate::wire::broadcast_msg(
                    1,
                    k,
                    0.0,
                    [0.0; cohort_agents::BROADCAST_LEN],
                ))
            }))
        }
    }

    fn inbox(policy: Policy, ticks: &[u64]) -> (Inbox<Broadcast>, Rc<Cell<usize>>) {
        let receives = Rc::new(Cell::new(0));
        let rx = Counting {
            ticks: ticks.iter().copied().collect(),
            receives: receives.clone(),
        };
        let service = Service::Broadcast(1);
        (
            Inbox::new(Box::new(rx), service, "b".into(), policy),
            receives,
        )
    }

    #[test]
    fn a_queue_that_reaches_the_tick_asked_for_does_not_receive() {
        let (mut q, receives) = inbox(Policy::Queue, &[3, 4, 5]);
        assert!(!q.poll(2).unwrap(), "tick 2 is not in");
        // Three samples and the empty receive that ends the drain.
        assert_eq!(receives.get(), 4);
        assert!(q.missed(2));
        assert!(q.poll(3).unwrap() && q.poll(4).unwrap() && q.poll(5).unwrap());
        assert_eq!(receives.get(), 4, "ticks 3..=5 were queued already");
        assert_eq!(q.latest().map(|b| b.header.tick), Some(5));
        // Control: past what is queued, it asks the transport again.
        assert!(!q.poll(6).unwrap());
        assert_eq!(receives.get(), 5);
    }

    #[test]
    fn the_newest_sample_of_the_tick_or_later_is_kept_without_a_receive() {
        let (mut n, receives) = inbox(Policy::NewestUpTo, &[7, 8]);
        assert!(n.poll(5).unwrap());
        assert_eq!(n.latest().map(|b| b.header.tick), Some(8));
        assert_eq!(receives.get(), 3);
        assert!(n.poll(8).unwrap());
        assert_eq!(receives.get(), 3, "tick 8 is held");
        // Control: a later tick asks for a newer sample.
        assert!(n.poll(9).unwrap());
        assert_eq!(receives.get(), 4);
        // Newest always asks: a task on its own clock takes whatever came.
        let (mut n, receives) = inbox(Policy::Newest, &[7]);
        assert!(n.poll(5).unwrap() && n.poll(5).unwrap());
        assert_eq!(receives.get(), 3);
    }

    #[test]
    fn a_triggered_inbox_is_in_once_it_holds_the_tick_or_a_later_one() {
        let (mut n, _) = inbox(Policy::NewestFrom, &[4, 5]);
        assert!(n.poll(5).unwrap(), "tick 5 came");
        assert_eq!(n.latest().map(|b| b.header.tick), Some(5));
        // A later one held counts for an earlier tick, and it is what the phase uses.
        assert!(n.poll(3).unwrap());
        assert_eq!(n.used(3).map(|b| b.header.tick), Some(5));
        // Control: tick 6 has not come; the newest is still held for the phase to use.
        assert!(!n.poll(6).unwrap());
        assert_eq!(n.latest().map(|b| b.header.tick), Some(5));
        // Newest, asked the same, says in without tick 6.
        let (mut n, _) = inbox(Policy::Newest, &[4, 5]);
        assert!(n.poll(6).unwrap());
    }
}
