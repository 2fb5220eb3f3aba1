//! An observer of a live run: a process that joins the run's domain as node `observer`,
//! opens (never creates) the recorder's `observe/frame` and `observe/events` and reads
//! them at its own pace. Both services overwrite their oldest sample, so an observer never
//! holds the run; each has `OBSERVERS` slots of its own, so it never takes a role's.

use std::time::{Duration, Instant};

use cohort_ipc_schema::graph::OBSERVER_NODE;
use cohort_ipc_schema::{EventRecord, Frame, Service};

use crate::error::{IpcError, iox};
use crate::transport::{PubSubFactory, Run, Sub, receive};

/// How often [`Observer::open`] looks for the run's services while it waits.
const RETRY: Duration = Duration::from_millis(50);

/// Why an observer could not attach.
#[derive(Debug, thiserror::Error)]
pub enum ObserveError {
    #[error(
        "no live run {run_id} on this host: its recorder's observe/frame did not appear within {waited:.0?}"
    )]
    NoRun { run_id: String, waited: Duration },
    #[error("run {run_id} has no observer slot left ({slots} observers at most): {detail}")]
    NoSlot {
        run_id: String,
        slots: usize,
        detail: String,
    },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// A row of `events.csv` as an observer reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedEvent {
    pub tick: u64,
    /// Its simulated time, s.
    pub t: f64,
    pub kind: String,
    pub detail: String,
}

/// The two subscriptions of an observer and their services.
struct Ports {
    frames: Sub<Frame>,
    events: Sub<EventRecord>,
    _services: (PubSubFactory<Frame>, PubSubFactory<EventRecord>),
}

/// An observer of one run: its ports and the node that holds them.
pub struct Observer {
    // Taken apart in order when dropped: the ports, the node, then the run's leftovers.
    ports: Option<Ports>,
    run: Option<Run>,
    domain: String,
    run_id: String,
}

impl Observer {
    /// Attaches to run `run_id`, waiting up to `wait` for its recorder's services, with a
    /// buffer of `frame_buffer` frames (at most the service's).
    pub fn open(run_id: &str, frame_buffer: usize, wait: Duration) -> Result<Self, ObserveError> {
        // The vehicle count only sizes services this process never creates.
        let run = Run::join_mode(run_id, OBSERVER_NODE, 0, true)?;
        let started = Instant::now();
        let (frames, events) = loop {
            let frames = run.open_observed::<Frame>(Service::Frame)?;
            let events = run.open_observed::<EventRecord>(Service::ObservedEvents)?;
            if let (Some(f), Some(e)) = (frames, events) {
                break (f, e);
            }
            if started.elapsed() >= wait {
                let domain = run.domain().to_string();
                drop(run);
                leave(&domain);
                return Err(ObserveError::NoRun {
                    run_id: run_id.to_string(),
                    waited: wait,
                });
            }
            std::thread::sleep(RETRY);
        };
        let slot = |detail: String| ObserveError::NoSlot {
            run_id: run_id.to_string(),
            slots: cohort_ipc_schema::graph::OBSERVERS,
            detail,
        };
        let frame_buffer = frame_buffer.clamp(1, Service::Frame.max_buffer());
        let frame_sub = frames
            .subscriber_builder()
            .buffer_size(frame_buffer)
            .create()
            .map_err(|e| slot(format!("{e:?}")))?;
        let event_sub = events
            .subscriber_builder()
            .buffer_size(Service::ObservedEvents.max_buffer())
            .create()
            .map_err(|e| slot(format!("{e:?}")))?;
        Ok(Observer {
            ports: Some(Ports {
                frames: frame_sub,
                events: event_sub,
                _services: (frames, events),
            }),
            domain: run.domain().to_string(),
            run_id: run_id.to_string(),
            run: Some(run),
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// The oldest frame not read yet (older ones than the buffer holds were overwritten).
    pub fn next_frame(&self) -> Result<Option<Frame>, IpcError> {
        match &self.ports {
            Some(p) => receive(&p.frames, "observe/frame"),
            None => Ok(None),
        }
    }

    /// The newest frame that came, reading every one before it.
    pub fn newest_frame(&self) -> Result<Option<Frame>, IpcError> {
        let mut newest = None;
        while let Some(f) = self.next_frame()? {
            newest = Some(f);
        }
        Ok(newest)
    }

    /// The next `events.csv` row written.
    pub fn next_event(&self) -> Result<Option<ObservedEvent>, IpcError> {
        let Some(p) = &self.ports else {
            return Ok(None);
        };
        let Some(e) = receive(&p.events, "observe/events")? else {
            return Ok(None);
        };
        let text = |r: Result<&str, _>| {
            r.map(str::to_string)
                .map_err(|err| iox("reading an event", "observe/events", err))
        };
        Ok(Some(ObservedEvent {
            tick: e.header.tick,
            t: e.header.sim_time,
            kind: text(e.kind())?,
            detail: text(e.detail())?,
        }))
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        drop(self.ports.take());
        drop(self.run.take());
        leave(&self.domain);
    }
}

/// The last process out of a run (an observer that outlived it, or one that waited for a
/// run that never came) removes its files, as the launcher would have.
fn leave(domain: &str) {
    let _ = crate::housekeeping::cleanup_dead_nodes(domain);
    let _ = crate::housekeeping::remove_domain_counter(domain);
}
