//! Children a failing test does not leave behind: [`SpawnGuarded::spawn_guarded`] spawns a
//! command and notes its pid for the spawning thread; if that thread panics (a failed
//! assertion, a timeout), a panic hook kills the children it noted that are still this
//! process's own (by pid, after checking in `/proc` that the pid's parent is us), so a
//! stuck `cohort run` or Python agent never keeps a core after its test has failed.
//! A child that ends normally is simply not found any more; one reaped by
//! [`crate::wait_output`] is forgotten.

use std::cell::RefCell;
use std::process::{Child, Command};
use std::sync::Once;

thread_local! {
    /// Pids of the children this thread spawned with [`SpawnGuarded::spawn_guarded`].
    static SPAWNED: RefCell<Vec<u32>> = const { RefCell::new(Vec::new()) };
}

/// [`Command::spawn`] whose child is killed if the spawning thread panics.
pub trait SpawnGuarded {
    fn spawn_guarded(&mut self) -> std::io::Result<Child>;
}

impl SpawnGuarded for Command {
    fn spawn_guarded(&mut self) -> std::io::Result<Child> {
        let child = self.spawn()?;
        guard(child.id());
        Ok(child)
    }
}

/// Notes `pid`, a child of this process, for the current thread.
pub fn guard(pid: u32) {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let before = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            kill_guarded();
            before(info);
        }));
    });
    SPAWNED.with(|s| s.borrow_mut().push(pid));
}

/// Forgets `pid` for the current thread: its child has been reaped, and the pid may be
/// given to another child of this process (of another test thread) that this thread's
/// panic must not kill.
pub fn unguard(pid: u32) {
    SPAWNED.with(|s| s.borrow_mut().retain(|&p| p != pid));
}

/// Kills the current thread's guarded children that are still running children of
/// this process (a reaped child's pid may have been given to another process since).
fn kill_guarded() {
    let pids = SPAWNED.with(|s| std::mem::take(&mut *s.borrow_mut()));
    let me = std::process::id();
    for pid in pids {
        if parent_and_state(pid).is_some_and(|(ppid, state)| ppid == me && state != 'Z') {
            crate::signal(pid, libc::SIGKILL);
        }
    }
}

/// The parent pid and state letter of process `pid`, from `/proc/<pid>/stat`.
pub fn parent_and_state(pid: u32) -> Option<(u32, char)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid ...": comm may hold spaces and parentheses, the last ')'
    // ends it.
    let mut rest = stat[stat.rfind(')')? + 1..].split_whitespace();
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    Some((ppid, state))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// The state of `pid` once it has settled into something other than running or
    /// sleeping, or its last state after `wait`.
    fn settled(pid: u32, wait: Duration) -> Option<char> {
        let deadline = Instant::now() + wait;
        loop {
            let state = parent_and_state(pid).map(|(_, s)| s);
            if !matches!(state, Some('S' | 'R')) || Instant::now() > deadline {
                return state;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    #[test]
    // Both children are reaped below, by pid, after their `Child`s are dropped.
    #[allow(clippy::zombie_processes)]
    fn a_panicking_thread_takes_its_guarded_children_with_it() {
        let (guarded, plain) = std::thread::spawn(|| {
            let guarded = Command::new("sleep")
                .arg("60")
                .spawn_guarded()
                .expect("sleep");
            // Control: a child spawned without the guard.
            let plain = Command::new("sleep").arg("60").spawn().expect("sleep");
            let pids = (guarded.id(), plain.id());
            // Hand the pids out through the panic, which drops both `Child`s unreaped.
            std::panic::panic_any(pids);
        })
        .join()
        .expect_err("the thread panicked")
        .downcast::<(u32, u32)>()
        .map(|b| *b)
        .expect("the pids");
        // Killed, and a zombie until reaped (its `Child` was dropped without a wait).
        assert_eq!(settled(guarded, Duration::from_secs(10)), Some('Z'));
        assert_eq!(settled(plain, Duration::from_millis(300)), Some('S'));
        crate::signal(plain, libc::SIGKILL);
        for pid in [guarded, plain] {
            // SAFETY: reaps our own children, whose `Child` handles are gone.
            unsafe {
                libc::waitpid(pid as libc::pid_t, std::ptr::null_mut(), 0);
            }
        }
    }

    #[test]
    #[allow(clippy::zombie_processes)]
    fn a_forgotten_pid_is_not_killed_by_a_later_panic() {
        // As if the child had been reaped and its pid given to another child since.
        let pid = std::thread::spawn(|| {
            let child = Command::new("sleep")
                .arg("60")
                .spawn_guarded()
                .expect("sleep");
            unguard(child.id());
            std::panic::panic_any(child.id());
        })
        .join()
        .expect_err("the thread panicked")
        .downcast::<u32>()
        .map(|b| *b)
        .expect("the pid");
        assert_eq!(settled(pid, Duration::from_millis(300)), Some('S'));
        crate::signal(pid, libc::SIGKILL);
        // SAFETY: reaps our own child, whose `Child` handle is gone.
        unsafe {
            libc::waitpid(pid as libc::pid_t, std::ptr::null_mut(), 0);
        }
    }
}
