//! The iceoryx2 backend of the runtime's ports: [`IoxTransport`] opens a task's
//! subscribers and publishers on one run's node, and [`IoxWait`] waits
//! for a phase's inputs by the process's `--wait` strategy. Everything a task does with
//! them is `cohort-runtime`'s; this is only the carrying.

use cohort_ipc::transport::{PubSubFactory, Relay, receive, send};
use cohort_ipc::wait::WaitError as IpcWaitError;
use cohort_ipc::{IpcError, Pub, Run, Sub, Waiter, Wake};
use cohort_ipc_schema::{Message, Role, Service};
use cohort_runtime::drive::{Wait, WaitError};
use cohort_runtime::port::{PortError, Publish, Receive, Sample};
use cohort_runtime::ports::Transport;
use std::rc::Rc;

/// A task's ports on the iceoryx2 node of `run`.
pub struct IoxTransport<'a> {
    pub run: &'a Run,
    /// This host's tunnel, if one runs here: the publishers of services that cross hosts
    /// wake it (one notifier for the process: the event has a notifier per process).
    tunnel: Option<Rc<Wake>>,
}

impl<'a> IoxTransport<'a> {
    /// The ports of a task on `run`, waking this host's tunnel if there is one.
    pub fn new(run: &'a Run) -> Result<IoxTransport<'a>, IpcError> {
        Ok(IoxTransport {
            run,
            tunnel: run.tunnel_wake()?.map(Rc::new),
        })
    }
}

/// A transport error as a port error.
pub fn port_error(e: IpcError) -> PortError {
    PortError::transport(e)
}

struct IoxRx<T: Message> {
    sub: Sub<T>,
    name: String,
}

impl<T: Message> Receive<T> for IoxRx<T> {
    fn receive(&mut self) -> Result<Option<Sample<T>>, PortError> {
        Ok(receive(&self.sub, &self.name)
            .map_err(port_error)?
            .map(Sample::Owned))
    }
}

struct IoxTx<T: Message> {
    publisher: Pub<T>,
    name: String,
    wakes: Vec<Wake>,
    /// This host's tunnel, for a service that crosses hosts: it relays the sample as soon
    /// as it is woken instead of at its next period.
    tunnel: Option<Rc<Wake>>,
    /// An observed service's factory, which counts its subscribers (the others are
    /// always listened to: the run graph gives each of their slots to a role).
    counted: Option<PubSubFactory<T>>,
}

impl<T: Message> Publish<T> for IoxTx<T> {
    fn publish(&mut self, mut value: T) -> Result<(), PortError> {
        // The send time is the transport's: the age a consumer measures starts here.
        value.header_mut().send_time_ns = cohort_os::clock::monotonic_ns();
        send(&self.publisher, value, &self.name).map_err(port_error)?;
        self.wakes.iter().for_each(Wake::notify);
        if let Some(tunnel) = &self.tunnel {
            tunnel.notify();
        }
        Ok(())
    }

    fn listened(&self) -> bool {
        self.counted.as_ref().is_none_or(|f| {
            use iceoryx2::prelude::PortFactory as _;
            f.dynamic_config().number_of_subscribers() > 0
        })
    }
}

impl Transport for IoxTransport<'_> {
    fn receiver<T: Message>(
        &self,
        service: Service,
        buffer: usize,
    ) -> Result<Box<dyn Receive<T>>, PortError> {
        Ok(Box::new(IoxRx {
            sub: self
                .run
                .subscriber::<T>(service, buffer)
                .map_err(port_error)?,
            name: service.name(self.run.run_id()),
        }))
    }

    fn publisher<T: Message>(
        &self,
        service: Service,
        wakes: &[Role],
    ) -> Result<Box<dyn Publish<T>>, PortError> {
        let wakes = wakes
            .iter()
            .map(|r| self.run.wake_of(&r.wake()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(port_error)?;
        let counted = if service.observed() {
            Some(
                self.run
                    .pubsub::<T>(service, Relay::No)
                    .map_err(port_error)?,
            )
        } else {
            None
        };
        Ok(Box::new(IoxTx {
            publisher: self.run.publisher::<T>(service).map_err(port_error)?,
            name: service.name(self.run.run_id()),
            wakes,
            tunnel: self.tunnel.clone().filter(|_| service.crosses_hosts()),
            counted,
        }))
    }
}

/// The runtime's [`Wait`] by a process's [`Waiter`].
pub struct IoxWait(pub Waiter);

impl Wait for IoxWait {
    fn wait(
        &mut self,
        what: &dyn Fn() -> String,
        poll: &mut dyn FnMut() -> Result<bool, PortError>,
    ) -> Result<(), WaitError> {
        self.0
            .wait(what, || poll().map(|ready| ready.then_some(())))
            .map_err(wait_error)
    }

    fn wait_until(
        &mut self,
        deadline_ns: u64,
        poll: &mut dyn FnMut() -> Result<bool, PortError>,
    ) -> Result<bool, WaitError> {
        self.0
            .wait_until(deadline_ns, || poll().map(|ready| ready.then_some(())))
            .map(|came| came.is_some())
            .map_err(wait_error)
    }
}

fn wait_error(e: IpcWaitError<PortError>) -> WaitError {
    match e {
        IpcWaitError::Stopped => WaitError::Stopped,
        IpcWaitError::TimedOut(after, what) => WaitError::TimedOut(after, what),
        IpcWaitError::Poll(e) => WaitError::Port(e),
    }
}
