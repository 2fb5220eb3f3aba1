#!/usr/bin/env bash
# Regenerates the figures the README shows, from a fresh in-process run of sim2-novel.
# Usage: bash scripts/readme-figures.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p cohort --bin cohort
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
./target/release/cohort run sim2-novel --engine in-process --out "$out/run" --report --quiet
cp "$out/run/figures/plane.png" docs/figures/sim2-novel-plane.png
cp "$out/run/figures/position_error.png" docs/figures/sim2-novel-position-error.png
echo "updated docs/figures/sim2-novel-plane.png and docs/figures/sim2-novel-position-error.png"
