//! Every binary of the `cohort` package answers `--help` and `--version`. (Being this
//! package's integration test also makes `cargo test --workspace` build its binaries,
//! which the end-to-end tests of the `tests` package run.)

use std::process::Command;

const BINARIES: [&str; 7] = [
    env!("CARGO_BIN_EXE_cohort"),
    env!("CARGO_BIN_EXE_cohort-plant"),
    env!("CARGO_BIN_EXE_cohort-leader"),
    env!("CARGO_BIN_EXE_cohort-topology"),
    env!("CARGO_BIN_EXE_cohort-recorder"),
    env!("CARGO_BIN_EXE_cohort-agent"),
    env!("CARGO_BIN_EXE_cohort-bench-peer"),
];

#[test]
fn every_binary_explains_itself() {
    for bin in BINARIES {
        for flag in ["--help", "--version"] {
            let o = Command::new(bin)
                .arg(flag)
                .output()
                .expect("running the binary");
            let text = String::from_utf8_lossy(&o.stdout);
            assert!(
                o.status.success(),
                "{bin} {flag}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(!text.trim().is_empty(), "{bin} {flag} printed nothing");
        }
    }
}

#[test]
fn role_flags_state_their_defaults() {
    let o = Command::new(env!("CARGO_BIN_EXE_cohort-agent"))
        .arg("--help")
        .output()
        .expect("running cohort-agent");
    let text = String::from_utf8_lossy(&o.stdout);
    for flag in ["--mode", "--wait", "--watchdog", "--start-timeout"] {
        let line = text
            .lines()
            .skip_while(|l| !l.contains(flag))
            .take(8)
            .collect::<Vec<_>>()
            .join(" ");
        assert!(line.contains("default"), "{flag} states no default: {line}");
    }
}
