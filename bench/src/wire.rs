//! What the two processes of `cohort bench latency` agree on: the payloads, the
//! transports, the service names and the markers of the ping-pong protocol.
//!
//! The iceoryx2 rows use cohort's own ports (`ipc::Run::publisher` / `subscriber`, the
//! same limits, back-pressure and schema attribute as a real run) and cohort's own waiting
//! (`ipc::Waiter` on the wake events of `plant` and `vehicle/1`), so they measure what a run
//! pays for a sensor sample going from the plant to an agent and back. The socket rows send
//! the very same bytes (the in-memory image of the same message).

use cohort_ipc_schema::{
    Header, MAX_SENSED, MAX_VEHICLES, Role, SensorSample, Service, Topology, names, source,
};
use iceoryx2::prelude::ZeroCopySend;

/// Sequence number of the peer's "my ports are up" message (iceoryx2 rows).
pub const READY: u64 = u64::MAX - 1;
/// Sequence number that tells the peer to exit (iceoryx2 rows). The socket rows end by
/// closing the stream (UDS) or by an empty datagram (UDP).
pub const STOP: u64 = u64::MAX;

/// Where the sequence number sits in every payload's bytes: `header.tick`, and every
/// payload starts with its header.
pub const SEQ_OFFSET: usize = core::mem::offset_of!(Header, tick);

/// Largest UDP datagram the benchmark sends. A UDP datagram holds at most 65,507 bytes,
/// so the 64 KiB payload travels as two datagrams of 32 KiB each way.
pub const UDP_CHUNK: usize = 32 * 1024;

/// Bytes of the large payload.
pub const BLOB_LEN: usize = 64 * 1024;

/// The role whose wake event the measuring process waits on (it plays the plant).
pub const SELF_WAKE: Role = Role::Plant;
/// The role whose wake event the peer waits on (it plays agent 1).
pub const PEER_WAKE: Role = Role::Agent(1);

/// The payloads measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Payload {
    /// `SensorSample`, 408 bytes: the plant's measurement of one vehicle.
    Sensor,
    /// `Topology`, 576 bytes: the link masks in force.
    Topology,
    /// A 64 KiB message (65,536 bytes): a header and opaque bytes.
    #[value(name = "64k")]
    #[serde(rename = "64k")]
    Blob64k,
}

impl Payload {
    /// The flag's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Payload::Sensor => "sensor",
            Payload::Topology => "topology",
            Payload::Blob64k => "64k",
        }
    }

    /// Bytes on the wire.
    pub fn bytes(self) -> usize {
        match self {
            Payload::Sensor => size_of::<SensorSample>(),
            Payload::Topology => size_of::<Topology>(),
            Payload::Blob64k => size_of::<Blob>(),
        }
    }

    /// Whether it takes the smaller sample count (`--samples-large`).
    pub fn is_large(self) -> bool {
        matches!(self, Payload::Blob64k)
    }
}

/// The transports measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 through cohort's ports, both sides polling (`--poll`).
    IoxPoll,
    /// iceoryx2 through cohort's ports, both sides sleeping on an iceoryx2 event.
    IoxEvent,
    /// A Unix domain stream socket, blocking reads.
    Uds,
    /// UDP on 127.0.0.1, blocking reads.
    Udp,
    /// A Unix domain stream socket, non-blocking reads polled as `--poll` says.
    UdsPoll,
    /// UDP on 127.0.0.1, non-blocking reads polled as `--poll` says.
    UdpPoll,
}

impl Transport {
    /// The flag's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Transport::IoxPoll => "iox-poll",
            Transport::IoxEvent => "iox-event",
            Transport::Uds => "uds",
            Transport::Udp => "udp",
            Transport::UdsPoll => "uds-poll",
            Transport::UdpPoll => "udp-poll",
        }
    }

    /// The table's spelling.
    pub fn label(self, poll: PollMode) -> String {
        match self {
            Transport::IoxPoll => format!("iceoryx2 poll+{}", poll.name()),
            Transport::IoxEvent => "iceoryx2 event".to_string(),
            Transport::Uds => "UDS blocking".to_string(),
            Transport::Udp => "UDP blocking".to_string(),
            Transport::UdsPoll => format!("UDS poll+{}", poll.name()),
            Transport::UdpPoll => format!("UDP poll+{}", poll.name()),
        }
    }

    /// Whether it goes through iceoryx2.
    pub fn is_iceoryx(self) -> bool {
        matches!(self, Transport::IoxPoll | Transport::IoxEvent)
    }

    /// Whether the sockets are polled rather than blocking.
    pub fn polls_socket(self) -> bool {
        matches!(self, Transport::UdsPoll | Transport::UdpPoll)
    }
}

/// How a polling side waits between two polls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PollMode {
    /// `std::thread::yield_now()`: leaves the core to whoever needs it (cohort's `--wait
    /// yield`).
    Yield,
    /// A CPU spin hint: lowest latency, but only fair with a core per process.
    Spin,
}

impl PollMode {
    /// The flag's spelling.
    pub fn name(self) -> &'static str {
        match self {
            PollMode::Yield => "yield",
            PollMode::Spin => "spin",
        }
    }

    /// Waits between two polls.
    pub fn pause(self) {
        match self {
            PollMode::Yield => std::thread::yield_now(),
            PollMode::Spin => std::hint::spin_loop(),
        }
    }

    /// cohort's `--wait` strategy for this mode.
    pub fn strategy(self) -> cohort_ipc::WaitStrategy {
        match self {
            PollMode::Yield => cohort_ipc::WaitStrategy::Yield,
            PollMode::Spin => cohort_ipc::WaitStrategy::Spin,
        }
    }
}

/// The 64 KiB payload: a cohort header and opaque bytes. It has no cohort service of its
/// own; it stands for a large message (a point cloud, a map tile).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("cohort::bench::Blob64k")]
#[repr(C)]
pub struct Blob {
    pub header: Header,
    pub bytes: [u8; BLOB_LEN - size_of::<Header>()],
}

// `bytes_of` reads every byte of a message: none may be padding.
const _: () = assert!(size_of::<Blob>() == BLOB_LEN && align_of::<Blob>() == 8);
const _: () = assert!(size_of::<SensorSample>() == 32 + 4 + 4 + 5 * 8 + 8 + MAX_SENSED * (4 + 16));
const _: () = assert!(size_of::<Topology>() == 32 + 4 + 4 + 8 + MAX_VEHICLES * 8 + 8 + 8);

/// A payload type of the benchmark.
pub trait Message: std::fmt::Debug + Copy + ZeroCopySend + 'static {
    /// The run-graph service whose limits its ports get.
    const LIKE: Service;
    /// A typical message.
    fn prototype() -> Self;
    fn seq(&self) -> u64;
    fn set_seq(&mut self, seq: u64);
}

impl Message for SensorSample {
    const LIKE: Service = Service::Sensor(1);

    fn prototype() -> Self {
        SensorSample {
            header: Header::new(source::PLANT, 0, 0.0, 0),
            vehicle: 1,
            alive: 1,
            state: [1.5, -0.25, 0.785, 0.4, 0.01],
            sensed: 0,
            reserved: 0,
            sensed_vehicles: [0; cohort_ipc_schema::MAX_SENSED],
            sensed_rel: [[0.0; 2]; cohort_ipc_schema::MAX_SENSED],
        }
    }

    fn seq(&self) -> u64 {
        self.header.tick
    }

    fn set_seq(&mut self, seq: u64) {
        self.header.tick = seq;
    }
}

impl Message for Topology {
    const LIKE: Service = Service::Topology;

    fn prototype() -> Self {
        // Five vehicles in a chain, the first hearing the leader: a typical scenario graph.
        let mut links = [0u64; MAX_VEHICLES];
        for (j, row) in links.iter_mut().enumerate().take(5).skip(1) {
            *row = 1 << (j - 1);
        }
        Topology {
            header: Header::new(source::TOPOLOGY, 0, 0.0, 0),
            graph: 0,
            events: 0,
            epoch: 1,
            links,
            leader_links: 1,
            alive: 0b1_1111,
        }
    }

    fn seq(&self) -> u64 {
        self.header.tick
    }

    fn set_seq(&mut self, seq: u64) {
        self.header.tick = seq;
    }
}

impl Message for Blob {
    // A broadcast's buffer (4 samples) keeps its shared-memory segment near 1 MB; the
    // sensor's recorder-sized buffer would map 64 MB for it.
    const LIKE: Service = Service::Broadcast(1);

    fn prototype() -> Self {
        let mut bytes = [0u8; BLOB_LEN - size_of::<Header>()];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = (i % 251) as u8;
        }
        Blob {
            header: Header::new(source::TOOL, 0, 0.0, 0),
            bytes,
        }
    }

    fn seq(&self) -> u64 {
        self.header.tick
    }

    fn set_seq(&mut self, seq: u64) {
        self.header.tick = seq;
    }
}

/// The in-memory image of a message: what the socket rows send.
pub fn bytes_of<T: Message>(value: &T) -> Vec<u8> {
    // SAFETY: every `Message` is `#[repr(C)]` from integers, floats and arrays of them with
    // no padding (asserted above and in cohort-ipc-schema), so all `size_of::<T>()` bytes
    // behind the reference are initialised; the slice lives no longer than the borrow.
    let bytes =
        unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) };
    bytes.to_vec()
}

/// Writes a sequence number into a message image.
pub fn set_seq_bytes(bytes: &mut [u8], seq: u64) {
    bytes[SEQ_OFFSET..SEQ_OFFSET + 8].copy_from_slice(&seq.to_ne_bytes());
}

/// Reads the sequence number of a message image.
pub fn seq_of_bytes(bytes: &[u8]) -> u64 {
    let mut raw = [0u8; 8];
    raw.copy_from_slice(&bytes[SEQ_OFFSET..SEQ_OFFSET + 8]);
    u64::from_ne_bytes(raw)
}

/// The service the measuring process publishes on: the payload's real cohort service.
pub fn ping_service(run_id: &str, payload: Payload) -> String {
    match payload {
        Payload::Sensor => names::sensor(run_id, 1),
        Payload::Topology => names::topology(run_id),
        Payload::Blob64k => format!("{}/bench/blob", names::root(run_id)),
    }
}

/// The service the peer echoes on.
pub fn echo_service(run_id: &str) -> String {
    format!("{}/bench/echo", names::root(run_id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_carry_the_sequence_number_where_the_struct_does() {
        let mut s = SensorSample::prototype();
        s.set_seq(42);
        let bytes = bytes_of(&s);
        assert_eq!(bytes.len(), 408);
        assert_eq!(seq_of_bytes(&bytes), 42);
        let mut t = Topology::prototype();
        t.set_seq(7);
        assert_eq!(seq_of_bytes(&bytes_of(&t)), 7);
        assert_eq!(Payload::Blob64k.bytes(), 65_536);
    }
}
