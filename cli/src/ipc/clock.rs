//! Monotonic time stamps for `Header::send_time_ns`.

/// `CLOCK_MONOTONIC` in nanoseconds (the same clock in every process of the machine, so
/// receive time minus send time is the message's age).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
