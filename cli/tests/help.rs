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
        // The flag's paragraph: from its line to the next flag's.
        // (clap indents a flag's line by 6 spaces and its text by 10.)
        let is_flag = |l: &str| l.starts_with("      -") || l.starts_with("  -");
        let mut lines = text
            .lines()
            .skip_while(|l| !(is_flag(l) && l.trim_start().starts_with(flag)));
        let first = lines.next().unwrap_or_default();
        let rest: Vec<&str> = lines.take_while(|l| !is_flag(l)).collect();
        let line = format!("{first} {}", rest.join(" "));
        assert!(line.contains("default"), "{flag} states no default: {line}");
    }
}
