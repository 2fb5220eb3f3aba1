//! Generated fleets: Simulation II (`sim2-novel`) scaled to `n` vehicles, for benchmarks
//! and for the built-in `sim2-novel-64`, whose file is exactly `novel_fleet_toml(64)`.
//!
//! What stays from sim2-novel: the novel law and its gains (alpha1 = 2, ku = 4,
//! rho1 = rho2 = 2), the circling leader (radius 2, omega 0.5), dt = 1 ms, seed 0, the
//! polygon formation's phase (pi/2). What scales:
//!
//! * **Graph**: sim2-novel's five-vehicle pattern `1<-0, 2<-1, 3<-1, 4<-3, 5<-4, 2<-5`
//!   (a tree plus the edge `2<-5`, which closes an undirected cycle) repeated in blocks of
//!   five. Block `b` (vehicles `5b+1 ..= 5b+5`) has the edges `5b+2<-5b+1, 5b+3<-5b+1,
//!   5b+4<-5b+3, 5b+5<-5b+4, 5b+2<-5b+5`, and its first vehicle listens to the previous
//!   block's first vehicle (`5b+1 <- 5(b-1)+1`); only vehicle 1 listens to the leader
//!   (`1<-0`). A last, partial block keeps the edges among the vehicles it has. Every
//!   vehicle is reached from the leader along `0 -> 1 -> 6 -> 11 -> ...` and then inside
//!   its block, so the graph has a spanning tree rooted at the leader; its depth grows as
//!   `n / 5 + 4`, so information from the leader takes longer to reach the last block
//!   and the fleet converges more slowly than sim2-novel.
//! * **Formation**: `polygon(n, r)` with `r = max(0.5, 0.1 n)` m: neighbours on the
//!   polygon stay about `2 pi r / n = 0.63` m apart, so vehicles do not overlap (for
//!   n = 5 it is sim2-novel's 0.5 m).
//! * **Start poses**: deterministic, no randomness: a sunflower (Vogel) spiral, vehicle
//!   `k` (0-based) at radius `(r + 2) sqrt((k + 0.5) / n)` and angle `k` times the golden
//!   angle, heading `k` times 1 rad wrapped to (-pi, pi]. The spiral spreads the fleet
//!   evenly over a disc a little larger than the formation, so start poses are far from
//!   their slots (the law has work to do) and no two coincide. Printed to 4 decimals,
//!   so the text does not depend on the last bit of the platform's `sin`/`cos`.
//! * **Check**: the bound measured with the in-process engine for n = 64 (see
//!   [`novel_fleet_check`]); the same bound is written for every n, generous enough for
//!   smaller fleets, which converge sooner.

use std::f64::consts::{PI, TAU};
use std::fmt::Write;

/// Vehicles per block of the repeated sim2-novel graph.
pub const BLOCK: usize = 5;

/// The `[check]` written by [`novel_fleet_toml`]: (duration s, settle_time s, position
/// tolerance m, heading tolerance rad).
///
/// Measured in-process at n = 64 (release, 2026-12-12): the estimators settle block by
/// block down the chain (the worst position error is a transient of ~130 m at t = 1 s,
/// still 5 m at 15 s), the error stays below 0.05 m from 19.9 s on, and from 21 s on it
/// is sim2-novel's sampled sliding-mode chattering band: at most 0.028 m and 0.0069 rad.
/// The tolerances leave 1.4-1.8x over that band; 16 and 30 vehicles meet the same bound
/// from 10.4 s and 12.7 s on.
pub fn novel_fleet_check() -> (f64, f64, f64, f64) {
    (30.0, 22.0, 0.05, 0.01)
}

/// The formation radius for `n` vehicles, m.
pub fn novel_fleet_radius(n: usize) -> f64 {
    // n / 10 (not 0.1 * n): correctly rounded, so it prints as written.
    (n as f64 / 10.0).max(0.5)
}

/// The edges of the fleet's graph, `"receiver<-sender"` with 0 the leader (see the
/// module doc for the rule).
pub fn novel_fleet_edges(n: usize) -> Vec<String> {
    let mut edges = Vec::new();
    if n == 0 {
        return edges;
    }
    for first in (1..=n).step_by(BLOCK) {
        // The block's root: the leader for block 0, else the previous block's first.
        let upstream = first.saturating_sub(BLOCK);
        edges.push(format!("{first}<-{upstream}"));
        // sim2-novel's pattern inside the block, offset to its first vehicle.
        for (to, from) in [(2, 1), (3, 1), (4, 3), (5, 4), (2, 5)] {
            let (to, from) = (first + to - 1, first + from - 1);
            if to <= n && from <= n {
                edges.push(format!("{to}<-{from}"));
            }
        }
    }
    edges
}

/// The start poses `[x, y, th]`, vehicle 1 first (see the module doc).
pub fn novel_fleet_initial(n: usize) -> Vec<[f64; 3]> {
    let golden = PI * (3.0 - 5f64.sqrt());
    let spread = novel_fleet_radius(n) + 2.0;
    (0..n)
        .map(|k| {
            let rho = spread * ((k as f64 + 0.5) / n as f64).sqrt();
            let a = golden * k as f64;
            // Heading k rad, wrapped to (-pi, pi].
            let th = PI - (PI - k as f64).rem_euclid(TAU);
            [rho * a.cos(), rho * a.sin(), th]
        })
        .collect()
}

/// Rounds to 4 decimals for printing; `-0.0000` becomes `0.0000`.
fn fixed(x: f64) -> String {
    let s = format!("{x:.4}");
    if s == "-0.0000" { "0.0000".into() } else { s }
}

/// The scenario file of sim2-novel scaled to `n` vehicles, named `sim2-novel-<n>`; see
/// the module doc for what is kept and what scales. `n = 0` is taken as 1; past 64 the
/// text is written but does not resolve (the IPC messages hold at most 64 vehicles).
pub fn novel_fleet_toml(n: usize) -> String {
    let n = n.max(1);
    let r = novel_fleet_radius(n);
    let (duration, settle, tolerance, heading) = novel_fleet_check();
    let mut t = String::new();
    // `write!` to a String cannot fail.
    let _ = writeln!(
        t,
        "# Simulation II (sim2-novel) scaled to {n} vehicles: the novel law (Thm 4.8-4.10) with\n\
         # sim2-novel's gains, leader and timing; its 5-vehicle graph repeated in blocks of 5,\n\
         # each block's first vehicle listening to the previous block's first (only vehicle 1\n\
         # hears the leader), formation polygon({n}, {r}), start poses on a sunflower spiral.\n\
         # Generated by cohort_scenario::novel_fleet_toml({n}) (scenario/src/fleet.rs); a test\n\
         # checks this file equals it, so regenerate rather than edit:\n\
         #   cargo run -p cohort-scenario --example regenerate_fleet\n\
         # Must show: position error < {tolerance} m and heading error < {heading} rad from\n\
         # t = {settle} s on (the chain of blocks is deep, so it settles later than sim2-novel).\n\
         # Used by `cohort bench lockstep` for its larger fleets."
    );
    let _ = writeln!(t, "name = \"sim2-novel-{n}\"");
    let _ = writeln!(
        t,
        "description = \"Novel law (Thm 4.8-4.10), {n} unicycles, circle leader, sim2-novel's graph in blocks of 5\""
    );
    let _ = writeln!(t, "thesis = \"Sim. II (scaled to {n} vehicles)\"");
    let _ = writeln!(t, "seed = 0\n");
    let _ = writeln!(
        t,
        "[timing]\ndt = 0.001\nduration = {duration:.1}\nrecord_every = 1\n"
    );
    let _ = writeln!(
        t,
        "[check]\ntolerance = {tolerance}\nheading_tolerance = {heading}\nsettle_time = {settle:.1}\n"
    );
    let _ = writeln!(
        t,
        "[leader]\nkind = \"circle\"\ncenter = [0.0, 0.0]\nradius = 2.0\nomega = 0.5\n"
    );
    let _ = writeln!(
        t,
        "[agents]\nmodel = \"unicycle\"\ncount = {n}\ninitial = ["
    );
    for [x, y, th] in novel_fleet_initial(n) {
        let _ = writeln!(t, "    [{}, {}, {}],", fixed(x), fixed(y), fixed(th));
    }
    let _ = writeln!(t, "]");
    let _ = writeln!(
        t,
        "formation = {{ polygon = {{ radius = {r:?}, phase = 1.5707963267948966 }} }}\n"
    );
    let _ = writeln!(
        t,
        "[law]\nkind = \"novel\"\nalpha1 = 2.0\nku = 4.0\nrho1 = 2.0\nrho2 = 2.0\n"
    );
    let _ = writeln!(t, "[graph]\nedges = [");
    for e in novel_fleet_edges(n) {
        let _ = writeln!(t, "    \"{e}\",");
    }
    let _ = writeln!(t, "]");
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_follow_the_block_rule() {
        assert_eq!(
            novel_fleet_edges(5),
            ["1<-0", "2<-1", "3<-1", "4<-3", "5<-4", "2<-5"]
        );
        let e = novel_fleet_edges(8);
        assert!(e.contains(&"6<-1".to_string()));
        assert!(e.contains(&"7<-6".to_string()) && e.contains(&"8<-6".to_string()));
        // No edge to or from a vehicle past n.
        assert!(!e.iter().any(|s| s.contains('9')));
        assert_eq!(novel_fleet_edges(1), ["1<-0"]);
    }

    #[test]
    fn start_poses_are_apart() {
        let p = novel_fleet_initial(64);
        for i in 0..p.len() {
            assert!(p[i][2] > -PI && p[i][2] <= PI);
            for j in 0..i {
                let d = (p[i][0] - p[j][0]).hypot(p[i][1] - p[j][1]);
                assert!(d > 0.5, "{i} and {j}: {d}");
            }
        }
    }
}
