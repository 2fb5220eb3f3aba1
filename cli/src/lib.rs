//! Library half of the `cohort` package, shared by the `cohort` binary and the process
//! binaries in `src/bin/` (`cohort-plant`, `cohort-agent`, ...): the iceoryx2 transport and
//! the process launcher.

pub mod bench;
pub mod control;
pub mod ipc;
pub mod launcher;
pub mod realtime;
