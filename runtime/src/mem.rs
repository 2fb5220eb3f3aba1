//! In-memory mailboxes: the [`Transport`] of the in-process engine and of a task driven
//! alone in a test. One [`Bus`] per run. A service keeps each sample once, shared, until
//! every subscriber that existed when it was published (as iceoryx2 with no history does)
//! has read it; each subscriber reads them in publication order. Single-threaded, like
//! the in-process engine.
//!
//! The in-process engine moves hundreds of samples a tick, each hundreds of bytes, to up to
//! 65 subscribers: a sample is copied once, into an allocation the service reuses once
//! every subscriber has let go of it, and a subscriber's read is a cursor step and a
//! reference count.

use std::any::Any;
use std::cell::{Cell, RefCell};
use std::collections::{HashMap, VecDeque};
use std::rc::Rc;

use cohort_ipc_schema::{Message, Role, Service};

use crate::port::{PortError, Publish, Receive, Sample};
use crate::ports::Transport;

/// A subscriber that is gone: it holds nothing back.
const GONE: u64 = u64::MAX;

/// How many spent samples a service keeps for reuse.
const SPARES: usize = 8;

/// One service: the samples some subscriber has yet to read, and each subscriber's place.
struct Topic<T> {
    /// Oldest first; `base` is the sequence number of the first.
    ring: VecDeque<Rc<T>>,
    base: u64,
    /// Per subscriber: the sequence number of the next sample it reads ([`GONE`]: dropped).
    cursors: Vec<Cell<u64>>,
    /// Samples every subscriber has read, to be written over once nobody holds them.
    spare: Vec<Rc<T>>,
}

impl<T> Topic<T> {
    /// The sequence number the next sample gets.
    fn end(&self) -> u64 {
        self.base + self.ring.len() as u64
    }

    /// Lets go of the samples every subscriber has read.
    fn trim(&mut self) {
        let read = self.cursors.iter().map(Cell::get).min().unwrap_or(GONE);
        while self.base < read
            && let Some(sample) = self.ring.pop_front()
        {
            self.base += 1;
            if self.spare.len() < SPARES {
                self.spare.push(sample);
            }
        }
    }

    /// `value` in an allocation nobody holds any more, or a new one.
    fn shared(&mut self, value: T) -> Rc<T> {
        for (i, spare) in self.spare.iter_mut().enumerate() {
            if let Some(slot) = Rc::get_mut(spare) {
                *slot = value;
                return self.spare.swap_remove(i);
            }
        }
        Rc::new(value)
    }
}

/// The mailboxes of one run.
#[derive(Default)]
pub struct Bus {
    topics: RefCell<HashMap<Service, Box<dyn Any>>>,
}

/// The payload type of `service` is not the one it was first opened with.
#[derive(Debug, thiserror::Error)]
#[error("in-memory service {0:?} carries another type than {1}")]
struct WrongType(Service, &'static str);

impl Bus {
    pub fn new() -> Bus {
        Bus::default()
    }

    fn topic<T: Message>(&self, service: Service) -> Result<Rc<RefCell<Topic<T>>>, PortError> {
        let mut topics = self.topics.borrow_mut();
        let entry = topics.entry(service).or_insert_with(|| {
            Box::new(Rc::new(RefCell::new(Topic::<T> {
                ring: VecDeque::new(),
                base: 0,
                cursors: Vec::new(),
                spare: Vec::new(),
            })))
        });
        entry
            .downcast_ref::<Rc<RefCell<Topic<T>>>>()
            .cloned()
            .ok_or_else(|| PortError::transport(WrongType(service, T::NAME)))
    }
}

struct MemRx<T> {
    topic: Rc<RefCell<Topic<T>>>,
    /// Its cursor in the topic.
    id: usize,
}

impl<T> MemRx<T> {
    fn next(&mut self) -> Option<Rc<T>> {
        let topic = self.topic.borrow();
        let cursor = &topic.cursors[self.id];
        let at = cursor.get();
        let sample = topic.ring.get((at - topic.base) as usize)?;
        cursor.set(at + 1);
        Some(sample.clone())
    }
}

impl<T> Receive<T> for MemRx<T> {
    fn receive(&mut self) -> Result<Option<Sample<T>>, PortError> {
        Ok(self.next().map(Sample::Shared))
    }

    fn receive_into(&mut self, slot: &mut Option<Sample<T>>) -> Result<bool, PortError> {
        Ok(match self.next() {
            Some(v) => {
                *slot = Some(Sample::Shared(v));
                true
            }
            None => false,
        })
    }
}

impl<T> Drop for MemRx<T> {
    fn drop(&mut self) {
        if let Ok(topic) = self.topic.try_borrow() {
            topic.cursors[self.id].set(GONE);
        }
    }
}

struct MemTx<T> {
    topic: Rc<RefCell<Topic<T>>>,
}

impl<T: Copy> Publish<T> for MemTx<T> {
    fn publish(&mut self, value: T) -> Result<(), PortError> {
        let mut topic = self.topic.borrow_mut();
        topic.trim();
        // Nobody to read it (iceoryx2 without history drops it too).
        if topic.cursors.iter().all(|c| c.get() == GONE) {
            return Ok(());
        }
        let sample = topic.shared(value);
        topic.ring.push_back(sample);
        Ok(())
    }

    fn listened(&self) -> bool {
        self.topic.borrow().cursors.iter().any(|c| c.get() != GONE)
    }
}

impl Transport for Bus {
    fn receiver<T: Message>(
        &self,
        service: Service,
        _buffer: usize,
    ) -> Result<Box<dyn Receive<T>>, PortError> {
        let topic = self.topic::<T>(service)?;
        let id = {
            let mut t = topic.borrow_mut();
            // It reads what is published from now on.
            let end = t.end();
            t.cursors.push(Cell::new(end));
            t.cursors.len() - 1
        };
        Ok(Box::new(MemRx { topic, id }))
    }

    fn publisher<T: Message>(
        &self,
        service: Service,
        _wakes: &[Role],
    ) -> Result<Box<dyn Publish<T>>, PortError> {
        Ok(Box::new(MemTx {
            topic: self.topic::<T>(service)?,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_ipc_schema::Broadcast;

    fn sample(tick: u64) -> Broadcast {
        let mut b = crate::wire::broadcast_msg(1, tick, 0.0, [0.0; cohort_agents::BROADCAST_LEN]);
        b.values[0] = tick as f64;
        b
    }

    fn ticks(rx: &mut Box<dyn Receive<Broadcast>>) -> Vec<u64> {
        std::iter::from_fn(|| rx.receive().ok().flatten().map(|s| s.header.tick)).collect()
    }

    #[test]
    fn every_subscriber_reads_what_came_after_it_in_order() {
        let bus = Bus::new();
        let service = Service::Broadcast(1);
        let mut tx = bus.publisher::<Broadcast>(service, &[]).unwrap();
        tx.publish(sample(0)).unwrap();
        let mut a = bus.receiver::<Broadcast>(service, 1).unwrap();
        tx.publish(sample(1)).unwrap();
        let mut b = bus.receiver::<Broadcast>(service, 1).unwrap();
        for k in 2..5 {
            tx.publish(sample(k)).unwrap();
        }
        assert_eq!(ticks(&mut a), [1, 2, 3, 4]);
        assert_eq!(ticks(&mut b), [2, 3, 4]);
        tx.publish(sample(5)).unwrap();
        assert_eq!(ticks(&mut a), [5]);
        assert_eq!(ticks(&mut b), [5]);
    }

    #[test]
    fn a_sample_held_keeps_its_value_while_the_service_reuses_memory() {
        let bus = Bus::new();
        let service = Service::Broadcast(1);
        let mut tx = bus.publisher::<Broadcast>(service, &[]).unwrap();
        let mut rx = bus.receiver::<Broadcast>(service, 1).unwrap();
        tx.publish(sample(0)).unwrap();
        let held = rx.receive().unwrap().unwrap();
        for k in 1..50 {
            tx.publish(sample(k)).unwrap();
            let next = rx.receive().unwrap().unwrap();
            assert_eq!(next.values[0], k as f64);
        }
        assert_eq!((held.header.tick, held.values[0]), (0, 0.0));
    }

    #[test]
    fn a_dropped_subscriber_holds_nothing_back() {
        let bus = Bus::new();
        let service = Service::Broadcast(1);
        let mut tx = bus.publisher::<Broadcast>(service, &[]).unwrap();
        let mut kept = bus.receiver::<Broadcast>(service, 1).unwrap();
        let gone = bus.receiver::<Broadcast>(service, 1).unwrap();
        for k in 0..10 {
            tx.publish(sample(k)).unwrap();
            kept.receive().unwrap();
        }
        let topic = bus.topic::<Broadcast>(service).unwrap();
        // Unread by `gone`: all ten wait for it.
        assert_eq!(topic.borrow().ring.len(), 10);
        drop(gone);
        tx.publish(sample(10)).unwrap();
        assert_eq!(topic.borrow().ring.len(), 1);
        assert_eq!(ticks(&mut kept), [10]);
    }
}
