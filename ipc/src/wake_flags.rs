//! "Is anybody asleep?" flags, so that a producer pays for an iceoryx2 notification (a
//! datagram, plus the `fcntl`/`recvfrom` churn on both sides: about 80 system calls per
//! tick for 5 vehicles, measured with `strace -c`) only when its consumer really sleeps.
//!
//! One small shared-memory segment per run, `/dev/shm/cohort_<run-id>_wake_flags`, holds one
//! cache-line-padded `u32` per process index (see `cohort_ipc_schema::process_index`). The
//! protocol is the classic store/fence/load pair (as with a futex waiter count):
//!
//! * consumer, before it sleeps: `flag = 1; fence(SeqCst); poll again`, sleep only if the
//!   poll still finds nothing; `flag = 0` after waking;
//! * producer, after it published: `fence(SeqCst); if flag != 0 && swap(flag, 0) != 0 {
//!   notify }`.
//!
//! Either the consumer's second poll sees the sample or a producer sees the flag, so no
//! wake-up is lost; the first producer to see it takes it, so a sleeper gets one
//! notification however many producers publish for it (others find it awake, polling,
//! which sees their samples); and a consumer that polls (yield, spin, the fast path of
//! adaptive) never receives a notification at all. The launcher removes the segment with the run.
//!
//! The same slot carries a process's start-up words: the pid it writes once its ports are
//! up (word 1), which the launcher polls for the processes it started, and the pid the
//! launcher acknowledged (word 2), after which the process stops repeating its `ready`
//! notification. Only cohort's own processes use them; a foreign process notifies `ready`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering, fence};

use cohort_ipc_schema::{domain_prefix, process_index};

use crate::error::IpcError;

/// Bytes per flag: one cache line, so processes never contend on a shared line.
pub const SLOT: usize = 64;
const SLOTS: usize = process_index::TUNNEL + 1;
/// Start-up words of a slot, after the wake flag (word 0): the ready process's pid, and
/// the pid the launcher acknowledged.
const READY: usize = 1;
const ACK: usize = 2;
pub const SIZE: usize = SLOT * SLOTS;

/// File name (in `/dev/shm`) of a domain's wake flags (one per host: a wake flag only
/// means something to the processes of its own machine).
pub fn segment_name(domain: &str) -> String {
    format!("{}wake_flags", domain_prefix(domain))
}

/// The mapped flag segment of one run.
pub struct WakeFlags {
    base: *mut u8,
}

// SAFETY: the mapping is only ever accessed through `AtomicU32`s, which are Sync.
unsafe impl Send for WakeFlags {}
// SAFETY: as above.
unsafe impl Sync for WakeFlags {}

impl WakeFlags {
    /// Opens (creating if needed) the run's flag segment.
    pub fn open(domain: &str) -> Result<Arc<WakeFlags>, IpcError> {
        let name = segment_name(domain);
        let fail = |what: &'static str| IpcError::Iceoryx {
            what,
            service: format!("/dev/shm/{name}"),
            detail: std::io::Error::last_os_error().to_string(),
        };
        let c_name = std::ffi::CString::new(format!("/{name}")).map_err(|_| IpcError::Iceoryx {
            what: "wake flag segment name",
            service: name.clone(),
            detail: "contains a NUL byte".into(),
        })?;
        // SAFETY: plain POSIX calls on a NUL-terminated name; the result is checked. Two
        // processes may create it at once: O_CREAT without O_EXCL opens the same object,
        // and ftruncate to the same size is idempotent (new bytes read as zero).
        unsafe {
            let fd = libc::shm_open(c_name.as_ptr(), libc::O_RDWR | libc::O_CREAT, 0o600);
            if fd < 0 {
                return Err(fail("opening the wake flag segment"));
            }
            if libc::ftruncate(fd, SIZE as libc::off_t) != 0 {
                libc::close(fd);
                return Err(fail("sizing the wake flag segment"));
            }
            let base = libc::mmap(
                std::ptr::null_mut(),
                SIZE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            );
            libc::close(fd);
            if base == libc::MAP_FAILED {
                return Err(fail("mapping the wake flag segment"));
            }
            Ok(Arc::new(WakeFlags {
                base: base.cast::<u8>(),
            }))
        }
    }

    /// The flag of process `index`.
    pub fn flag(&self, index: usize) -> &AtomicU32 {
        assert!(index < SLOTS, "process index {index} out of range");
        // SAFETY: in bounds of the mapping (checked above), 64-byte aligned (mmap is page
        // aligned), and the mapping lives as long as `self`.
        unsafe { &*self.base.add(index * SLOT).cast::<AtomicU32>() }
    }

    /// The start-up word of process `index` at byte offset `4 * word` of its slot (the
    /// wake flag is word 0).
    fn word(&self, index: usize, word: usize) -> &AtomicU32 {
        assert!(index < SLOTS, "process index {index} out of range");
        // SAFETY: in bounds (a slot is 64 bytes, `word` is 1 or 2), 4-byte aligned, and the
        // mapping lives as long as `self`.
        unsafe { &*self.base.add(index * SLOT + 4 * word).cast::<AtomicU32>() }
    }

    /// A process of index `index` says it is ready: it writes its pid into its slot (word
    /// 1). The launcher polls these words for the processes it started, so a ready
    /// notification lost to a full event socket (64 agents notify at once, and the socket
    /// holds 10 datagrams) costs nothing.
    pub fn set_ready(&self, index: usize, pid: u32) {
        self.word(index, READY).store(pid, Ordering::Release);
    }

    /// The pid process `index` wrote with [`WakeFlags::set_ready`] (0: none).
    pub fn ready_pid(&self, index: usize) -> u32 {
        self.word(index, READY).load(Ordering::Acquire)
    }

    /// The launcher has seen process `index` (of pid `pid`) ready (word 2): it may stop
    /// repeating its ready notification.
    pub fn acknowledge(&self, index: usize, pid: u32) {
        self.word(index, ACK).store(pid, Ordering::Release);
    }

    /// The pid the launcher acknowledged for process `index` (0: none yet).
    pub fn acknowledged(&self, index: usize) -> u32 {
        self.word(index, ACK).load(Ordering::Acquire)
    }

    /// Clears the start-up words of process `index`, before it is started (words a
    /// process of an earlier run with this id left must not count).
    pub fn clear_start(&self, index: usize) {
        self.word(index, READY).store(0, Ordering::Release);
        self.word(index, ACK).store(0, Ordering::Release);
    }

    /// Removes the run's segment name (mappings stay valid until unmapped).
    pub fn unlink(domain: &str) {
        if let Ok(c_name) = std::ffi::CString::new(format!("/{}", segment_name(domain))) {
            // SAFETY: NUL-terminated name; failure (already gone) is harmless.
            unsafe {
                libc::shm_unlink(c_name.as_ptr());
            }
        }
    }
}

impl Drop for WakeFlags {
    fn drop(&mut self) {
        // SAFETY: `base` came from a successful mmap of SIZE bytes, unmapped only here.
        unsafe {
            libc::munmap(self.base.cast(), SIZE);
        }
    }
}

/// A consumer's side: announce sleep, then withdraw it.
pub struct SleepFlag {
    flags: Arc<WakeFlags>,
    index: usize,
}

impl SleepFlag {
    pub fn new(flags: Arc<WakeFlags>, index: usize) -> Self {
        SleepFlag { flags, index }
    }

    /// Announces that this process is about to sleep. Poll once more after this.
    pub fn announce(&self) {
        self.flags.flag(self.index).store(1, Ordering::Relaxed);
        fence(Ordering::SeqCst);
    }

    /// Withdraws the announcement after waking.
    pub fn withdraw(&self) {
        self.flags.flag(self.index).store(0, Ordering::Relaxed);
    }
}

/// A producer's side: is the consumer asleep (or about to be)?
#[derive(Clone)]
pub struct PeerFlag {
    flags: Arc<WakeFlags>,
    index: usize,
}

impl PeerFlag {
    pub fn new(flags: Arc<WakeFlags>, index: usize) -> Self {
        PeerFlag { flags, index }
    }

    /// Call after publishing: true if this producer must notify the consumer. Only the
    /// first producer to find it asleep is told to (it takes the flag), so a sleeper gets
    /// one notification however many producers publish for it: an event socket holds
    /// only a few datagrams (Linux's `max_dgram_qlen` is 10), and with 64 agents notifying
    /// the plant every further one failed, each failure logged by iceoryx2 at length.
    pub fn asleep(&self) -> bool {
        fence(Ordering::SeqCst);
        let flag = self.flags.flag(self.index);
        // A load first: while the consumer polls, producers only read the line.
        flag.load(Ordering::Relaxed) != 0 && flag.swap(0, Ordering::SeqCst) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sleeper_is_notified_once_however_many_producers_publish() {
        let domain = format!("wf{}", std::process::id());
        let flags = WakeFlags::open(&domain).expect("segment");
        let consumer = SleepFlag::new(flags.clone(), 65);
        let producers: Vec<PeerFlag> = (0..64).map(|_| PeerFlag::new(flags.clone(), 65)).collect();
        // Polling: nobody notifies.
        assert_eq!(producers.iter().filter(|p| p.asleep()).count(), 0);
        // Asleep: the first producer notifies, the others find it taken.
        consumer.announce();
        assert_eq!(producers.iter().filter(|p| p.asleep()).count(), 1);
        // Awake again and asleep again: one more.
        consumer.withdraw();
        consumer.announce();
        assert_eq!(producers.iter().filter(|p| p.asleep()).count(), 1);
        WakeFlags::unlink(&domain);
    }

    #[test]
    fn ready_and_acknowledged_pids_are_kept_per_process_apart_from_the_wake_flag() {
        let domain = format!("wfr{}", std::process::id());
        let flags = WakeFlags::open(&domain).expect("segment");
        assert_eq!((flags.ready_pid(3), flags.acknowledged(3)), (0, 0));
        flags.set_ready(3, 4242);
        flags.acknowledge(3, 4242);
        assert_eq!((flags.ready_pid(3), flags.acknowledged(3)), (4242, 4242));
        // Control: its neighbours' words and its own wake flag are untouched.
        assert_eq!((flags.ready_pid(2), flags.ready_pid(4)), (0, 0));
        assert_eq!(flags.flag(3).load(Ordering::Relaxed), 0);
        flags.clear_start(3);
        assert_eq!((flags.ready_pid(3), flags.acknowledged(3)), (0, 0));
        WakeFlags::unlink(&domain);
    }
}
