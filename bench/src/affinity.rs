//! Pinning to one CPU for a measurement (`--cpus`), and which CPU a process last ran on.
//!
//! Where the two processes run decides what a wake-up costs: on one core it is a context
//! switch (a few us); across cores with the other one idle, the sleeping vCPU must be woken
//! first (tens of us on this VM). Unpinned, the scheduler picks, and may pick differently
//! from one row to the next; the JSON records where each side last ran.

use std::io;

/// The calling thread's CPUs before [`pin`]; restored on drop.
pub struct Pinned {
    previous: Vec<usize>,
}

/// Pins the calling thread to `cpu`.
pub fn pin(cpu: usize) -> io::Result<Pinned> {
    let previous = cohort_os::sched::allowed_cpus()?;
    set(cpu)?;
    Ok(Pinned { previous })
}

/// Pins the calling thread to `cpu` for good (the peer process).
pub fn set(cpu: usize) -> io::Result<()> {
    if cpu >= 8 * size_of::<libc::cpu_set_t>() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPU {cpu} is out of range"),
        ));
    }
    cohort_os::sched::set_affinity(&[cpu])
        .map_err(|e| io::Error::new(e.kind(), format!("cannot pin to CPU {cpu}: {e}")))
}

impl Drop for Pinned {
    fn drop(&mut self) {
        let _ = cohort_os::sched::set_affinity(&self.previous);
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
