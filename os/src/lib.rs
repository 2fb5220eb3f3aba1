//! What every cohort process asks of the operating system, with no simulation and no
//! transport in it: the run clock behind every time stamp and realtime deadline
//! ([`clock`]), SIGINT/SIGTERM as a flag every loop polls ([`signals`]), realtime
//! scheduling where the OS grants it ([`sched`]), and CPUs kept out of their idle sleep
//! while a realtime run lasts ([`awake`]).

pub mod awake;
pub mod clock;
pub mod sched;
pub mod signals;
