//! What every cohort process asks of the operating system, with no simulation and no
//! transport in it: the run clock behind every time stamp and realtime deadline
//! ([`clock`]), SIGINT/SIGTERM as a flag every loop polls ([`signals`]), and realtime
//! scheduling where the OS grants it ([`sched`]).

pub mod clock;
pub mod sched;
pub mod signals;
