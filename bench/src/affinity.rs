//! Pinning to one CPU for a measurement (`--cpus`), and which CPU a process last ran on.
//!
//! Where the two processes run decides what a wake-up costs: on one core it is a context
//! switch (a few us); across cores with the other one idle, the sleeping vCPU must be woken
//! first (tens of us on this VM). Unpinned, the scheduler picks, and may pick differently
//! from one row to the next; the JSON records where each side last ran.

use std::io;

/// The calling thread's CPU mask before [`pin`]; restored on drop.
pub struct Pinned {
    previous: libc::cpu_set_t,
}

/// Pins the calling thread to `cpu`.
pub fn pin(cpu: usize) -> io::Result<Pinned> {
    // SAFETY: `cpu_set_t` is a plain bit array (all-zero is the empty set); the calls get
    // its exact size and a valid pointer, and pid 0 means the calling thread.
    unsafe {
        let mut previous: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size_of::<libc::cpu_set_t>(), &mut previous) != 0 {
            return Err(io::Error::last_os_error());
        }
        set(cpu)?;
        Ok(Pinned { previous })
    }
}

/// Pins the calling thread to `cpu` for good (the peer process).
pub fn set(cpu: usize) -> io::Result<()> {
    if cpu >= 8 * size_of::<libc::cpu_set_t>() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPU {cpu} is out of range"),
        ));
    }
    // SAFETY: as in `pin`; `cpu` is within the set (checked above).
    unsafe {
        let mut one: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut one);
        if libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &one) != 0 {
            let e = io::Error::last_os_error();
            return Err(io::Error::new(
                e.kind(),
                format!("cannot pin to CPU {cpu}: {e}"),
            ));
        }
    }
    Ok(())
}

impl Drop for Pinned {
    fn drop(&mut self) {
        // SAFETY: restores a mask read by `sched_getaffinity`, with its exact size.
        unsafe {
            libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &self.previous);
        }
    }
}

/// The CPU the calling thread runs on.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: no arguments, no memory touched.
    let cpu = unsafe { libc::sched_getcpu() };
    usize::try_from(cpu).ok()
}

/// The CPU process `pid` last ran on (`/proc/<pid>/stat`, field 39).
pub fn last_cpu_of(pid: u32) -> Option<usize> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count from the
    // last `)`, after which field 3 comes first.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(39 - 3)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_runs_somewhere() {
        assert!(current_cpu().is_some());
        assert!(last_cpu_of(std::process::id()).is_some());
    }
}
