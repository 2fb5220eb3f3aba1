//! Temporary driver for `cohort::bench::latency` until `cohort bench latency` is wired.

use clap::Parser;

#[derive(Parser, Debug)]
struct Cli {
    #[command(flatten)]
    args: cohort::bench::LatencyArgs,
}

fn main() -> anyhow::Result<()> {
    cohort::bench::latency(&Cli::parse().args).map(|_| ())
}
