#!/usr/bin/env bash
# Regenerates the figures the README shows, from fresh in-process runs of sim2-novel and sim2-car
# and the two example campaigns of `cohort sweep`.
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
./target/release/cohort run sim2-car --engine in-process --out "$out/car" --report --quiet
cp "$out/car/figures/plane.png" docs/figures/sim2-car-plane.png
cp "$out/car/figures/position_error.png" docs/figures/sim2-car-position-error.png
echo "updated docs/figures/sim2-car-plane.png and docs/figures/sim2-car-position-error.png"
# The README's two example campaigns (section "Campaigns").
./target/release/cohort sweep faults-link-outage --set 'faults.events[0].duration=0.5,1,2,3,4,5,6,7,8' \
    --out "$out/outage" --quiet
cp "$out/outage/figures/faults.events.0.duration-convergence.png" docs/figures/sweep-outage-convergence.png
./target/release/cohort sweep faults-random-links --seeds 0..50 \
    --set faults.loss.drop=0,0.1,0.2,0.3,0.4,0.5 --out "$out/drop" --quiet
cp "$out/drop/figures/faults.loss.drop-final-error.png" docs/figures/sweep-drop-final-error.png
cp "$out/drop/figures/error-vs-connected.png" docs/figures/sweep-drop-error-vs-connected.png
echo "updated docs/figures/sweep-*.png"
# Collision avoidance (section "Collision avoidance"): the paths of the crossing swap with
# and without the safety filter, and Sim. II with it; the red ring is the closest approach.
for s in crossing crossing-unsafe sim2-novel-safe; do
    ./target/release/cohort run "$s" --engine in-process --out "$out/$s" --report --quiet
    cp "$out/$s/figures/plane.png" "docs/figures/$s-plane.png"
done
echo "updated docs/figures/crossing-plane.png, crossing-unsafe-plane.png, sim2-novel-safe-plane.png"
