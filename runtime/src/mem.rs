//! In-memory mailboxes: the [`Transport`] of the in-process engine and of a task driven
//! alone in a test. One [`Bus`] per run; a publisher copies each sample into the mailbox
//! of every subscriber that exists when it publishes (as iceoryx2 with no history does),
//! in publication order. Single-threaded, like the in-process engine.

use std::any::Any;
use std::cell::RefCell;
use std::collections::{HashMap, VecDeque};
use std::rc::Rc;

use cohort_ipc_schema::{ControlRequest, ControlResponse, Message, Role, Service};

use crate::port::{PortError, Publish, Receive};
use crate::ports::{ControlServer, Transport};

type Mailbox<T> = Rc<RefCell<VecDeque<T>>>;

/// One service's subscribers.
struct Topic<T> {
    mailboxes: Vec<Mailbox<T>>,
}

/// The runtime-control requests of a run without a request-response service: a queue the
/// caller fills and the answers it reads back.
#[derive(Default)]
pub struct ControlQueue {
    pub requests: VecDeque<ControlRequest>,
    pub answers: Vec<ControlResponse>,
}

/// The mailboxes of one run.
#[derive(Default)]
pub struct Bus {
    topics: RefCell<HashMap<Service, Box<dyn Any>>>,
    control: Rc<RefCell<ControlQueue>>,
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
                mailboxes: Vec::new(),
            })))
        });
        entry
            .downcast_ref::<Rc<RefCell<Topic<T>>>>()
            .cloned()
            .ok_or_else(|| PortError::transport(WrongType(service, T::NAME)))
    }

    /// The runtime-control queue the topology manager's server reads.
    pub fn control(&self) -> Rc<RefCell<ControlQueue>> {
        self.control.clone()
    }
}

struct MemRx<T> {
    mailbox: Mailbox<T>,
}

impl<T> Receive<T> for MemRx<T> {
    fn receive(&mut self) -> Result<Option<T>, PortError> {
        Ok(self.mailbox.borrow_mut().pop_front())
    }
}

struct MemTx<T> {
    topic: Rc<RefCell<Topic<T>>>,
}

impl<T: Copy> Publish<T> for MemTx<T> {
    fn publish(&mut self, value: T) -> Result<(), PortError> {
        for mailbox in &self.topic.borrow().mailboxes {
            mailbox.borrow_mut().push_back(value);
        }
        Ok(())
    }
}

struct MemServer {
    queue: Rc<RefCell<ControlQueue>>,
}

impl ControlServer for MemServer {
    fn next(&mut self) -> Result<Option<ControlRequest>, PortError> {
        Ok(self.queue.borrow_mut().requests.pop_front())
    }

    fn answer(&mut self, response: ControlResponse) -> Result<(), PortError> {
        self.queue.borrow_mut().answers.push(response);
        Ok(())
    }
}

impl Transport for Bus {
    fn receiver<T: Message>(
        &self,
        service: Service,
        _buffer: usize,
    ) -> Result<Box<dyn Receive<T>>, PortError> {
        let mailbox: Mailbox<T> = Rc::default();
        self.topic::<T>(service)?
            .borrow_mut()
            .mailboxes
            .push(mailbox.clone());
        Ok(Box::new(MemRx { mailbox }))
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

    fn control_server(&self) -> Result<Box<dyn ControlServer>, PortError> {
        Ok(Box::new(MemServer {
            queue: self.control.clone(),
        }))
    }
}
