//! A task's ports: [`Inbox`] (a subscriber and the sample it holds) and [`Outbox`] (the
//! one publisher of a service and the consumers it wakes), opened through [`Ports`],
//! which picks buffer sizes and the reading [`Policy`] from the run's mode.
//!
//! The policy is the one thing in which reading differs between the modes: in lockstep an
//! inbox delivers every tick's sample in order and a task waits for the one of tick `k`;
//! in realtime it holds the newest sample, whatever its tick, and a task takes what is
//! there.

use cohort_engine::Stamped;
use cohort_ipc::transport::{
    AHEAD_BUFFER, LOCKSTEP_BUFFER, RECORDER_BUFFER, Ticked, receive, send,
};
use cohort_ipc::{IpcError, Kind, Pub, Run, Sub, Wake};

use crate::args::Mode;

/// Subscriber buffer of a realtime consumer that only wants the newest sample.
pub const NEWEST: usize = 4;

/// How an [`Inbox`] delivers samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Lockstep: every sample in tick order. [`Inbox::poll`] receives up to tick `k` and
    /// says whether tick `k`'s is in; a sample past `k` is a protocol error.
    Exact,
    /// Realtime: the newest sample, whatever its tick.
    Newest,
}

/// How far a consumer may lag behind its producer (lockstep), which sizes its buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Depth {
    /// A tick or two: the lockstep step of a role that waits for its producer.
    Step,
    /// The producer runs up to `LOOKAHEAD` ticks ahead (the leader, the topology).
    Ahead,
    /// The recorder, which may lag by a buffer's worth before it holds anyone back.
    Record,
}

/// The subscriber buffer and reading policy of an inbox of `depth` in `mode` (also what
/// `cohort schema` tells a foreign process to ask for).
pub fn inbox_setup(mode: Mode, depth: Depth) -> (usize, Policy) {
    match (mode, depth) {
        (Mode::Lockstep, Depth::Step) => (LOCKSTEP_BUFFER, Policy::Exact),
        (Mode::Lockstep, Depth::Ahead) => (AHEAD_BUFFER, Policy::Exact),
        (Mode::Lockstep, Depth::Record) => (RECORDER_BUFFER, Policy::Exact),
        (Mode::Realtime, Depth::Record) => (RECORDER_BUFFER, Policy::Newest),
        (Mode::Realtime, _) => (NEWEST, Policy::Newest),
    }
}

/// One subscriber and the newest sample it received.
pub struct Inbox<T: Ticked> {
    sub: Sub<T>,
    name: String,
    policy: Policy,
    latest: Option<T>,
}

impl<T: Ticked> Inbox<T> {
    /// Receives what the policy asks for at tick `k`; whether the inbox now holds what
    /// tick `k` needs: in lockstep the sample of tick `k`, in realtime any sample.
    pub fn poll(&mut self, k: u64) -> Result<bool, IpcError> {
        match self.policy {
            Policy::Exact => loop {
                if let Some(v) = &self.latest
                    && v.tick() >= k
                {
                    return if v.tick() == k {
                        Ok(true)
                    } else {
                        Err(IpcError::OutOfStep {
                            service: self.name.clone(),
                            expected: k,
                            got: v.tick(),
                        })
                    };
                }
                match receive(&self.sub, &self.name)? {
                    Some(v) => self.latest = Some(v),
                    None => return Ok(false),
                }
            },
            Policy::Newest => {
                while let Some(v) = receive(&self.sub, &self.name)? {
                    self.latest = Some(v);
                }
                Ok(self.latest.is_some())
            }
        }
    }

    /// The sample held (in lockstep, after a successful [`Inbox::poll`] of `k`: tick
    /// `k`'s).
    pub fn latest(&self) -> Option<&T> {
        self.latest.as_ref()
    }

    /// The sample held with its tick.
    pub fn stamped(&self) -> Option<Stamped<T>> {
        self.latest.map(|v| Stamped::new(v.tick(), v))
    }

    /// Gives the held sample away (the recorder, which takes each tick's once).
    pub fn take(&mut self) -> Option<T> {
        self.latest.take()
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

/// The one publisher of a service, and the consumers it wakes.
pub struct Outbox<T: Ticked> {
    publisher: Pub<T>,
    name: String,
    wakes: Vec<Wake>,
}

impl<T: Ticked> Outbox<T> {
    /// Publishes `value` (without waking anyone: see [`Outbox::wake`]).
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        send(&self.publisher, value, &self.name)
    }

    /// Publishes `value` and wakes its consumers.
    pub fn send_and_wake(&self, value: T) -> Result<(), IpcError> {
        self.send(value)?;
        self.wake();
        Ok(())
    }

    /// Wakes the consumers that sleep (a no-op for those that poll).
    pub fn wake(&self) {
        self.wakes.iter().for_each(Wake::notify);
    }

    /// Also wakes `who` after each send (see [`Run::wake_of`]).
    pub fn waking(mut self, wakes: Vec<Wake>) -> Self {
        self.wakes.extend(wakes);
        self
    }
}

/// Opens a task's ports with the buffer sizes and reading policy of the run's mode.
pub struct Ports<'a> {
    pub run: &'a Run,
    pub mode: Mode,
}

impl Ports<'_> {
    /// An inbox on `service`.
    pub fn inbox<T: Ticked>(
        &self,
        service: String,
        kind: Kind,
        depth: Depth,
    ) -> Result<Inbox<T>, IpcError> {
        let (buffer, policy) = inbox_setup(self.mode, depth);
        Ok(Inbox {
            sub: self.run.subscriber(&service, kind, buffer)?,
            name: service,
            policy,
            latest: None,
        })
    }

    /// A plain subscriber of `service` with the recorder's buffer.
    pub fn recording<T: Ticked>(&self, service: &str, kind: Kind) -> Result<Sub<T>, IpcError> {
        self.run.subscriber(service, kind, RECORDER_BUFFER)
    }

    /// The publisher of `service`.
    pub fn outbox<T: Ticked>(&self, service: String, kind: Kind) -> Result<Outbox<T>, IpcError> {
        Ok(Outbox {
            publisher: self.run.publisher(&service, kind)?,
            name: service,
            wakes: Vec::new(),
        })
    }

    /// The wake notifiers of `who` (`plant`, `vehicle/<j>`, ...).
    pub fn wakes<'w>(&self, who: impl IntoIterator<Item = &'w str>) -> Result<Vec<Wake>, IpcError> {
        who.into_iter().map(|w| self.run.wake_of(w)).collect()
    }
}
