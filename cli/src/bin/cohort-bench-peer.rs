//! `cohort-bench-peer`: the echo process of `cohort bench latency`. Not meant to be run by
//! hand: the benchmark starts one per transport x payload, next to its own executable, and
//! joins it by pid when the cell is done.

use clap::Parser;
use cohort_bench::peer::{PeerArgs, run};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-bench-peer",
    version,
    about = "Echo side of `cohort bench latency` (started by the benchmark, not by hand)",
    long_about = "Echo side of `cohort bench latency`: receives each message on one transport \
        (iceoryx2 through cohort's ports, a Unix domain socket or UDP on 127.0.0.1) and sends \
        the same bytes straight back, until the benchmark sends its stop (iceoryx2: a message \
        with sequence number u64::MAX; UDS: the stream closes; UDP: an empty datagram) or \
        the benchmark process dies. `cohort bench latency` starts one per transport x \
        payload with these flags; there is no reason to run it by hand."
)]
struct Args {
    #[command(flatten)]
    peer: PeerArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(&args.peer) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort-bench-peer: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
