//! Series extraction: from the parsed trajectory to the exact `(t, value)` series
//! behind each figure, and the decimation used only for drawing.
//!
//! Everything here is plain data in, plain data out, so that tests can check that a
//! plotted series is exactly the CSV column (or the formula of the columns) it claims.

use std::collections::{BTreeMap, HashMap};

use super::run::{Event, Track, Trajectory};

/// A time series.
pub type Series = Vec<(f64, f64)>;

/// One column of one track as a time series (`None` if the column does not exist).
pub fn track_column(traj: &Trajectory, track: &Track, column: &str) -> Option<Series> {
    let c = traj.column(column)?;
    Some(
        track
            .t
            .iter()
            .copied()
            .zip(track.values[c].iter().copied())
            .collect(),
    )
}

/// A column for every follower, ascending vehicle id.
pub fn per_follower(traj: &Trajectory, column: &str) -> Vec<(usize, Series)> {
    traj.followers()
        .filter_map(|(v, track)| track_column(traj, track, column).map(|s| (v, s)))
        .collect()
}

/// A column of the virtual leader (vehicle 0), if the run recorded it.
pub fn leader_column(traj: &Trajectory, column: &str) -> Option<Series> {
    track_column(traj, traj.leader()?, column)
}

/// `th0 - th_j` for every follower. This is the `heading_error` column by definition
/// (`theta_ref - theta`, signed, taken to `[-pi, pi]` by the recorder); it is computed
/// from `theta_ref - theta`, unwrapped, only when that column is absent.
pub fn heading_differences(traj: &Trajectory) -> Vec<(usize, Series)> {
    if traj.column("heading_error").is_some() {
        return per_follower(traj, "heading_error");
    }
    difference(traj, "theta_ref", "theta")
}

/// `a - b` per follower.
pub fn difference(traj: &Trajectory, a: &str, b: &str) -> Vec<(usize, Series)> {
    let (Some(ca), Some(cb)) = (traj.column(a), traj.column(b)) else {
        return Vec::new();
    };
    traj.followers()
        .map(|(v, track)| {
            let s = track
                .t
                .iter()
                .zip(track.values[ca].iter().zip(&track.values[cb]))
                .map(|(&t, (&x, &y))| (t, x - y))
                .collect();
            (v, s)
        })
        .collect()
}

/// `|value|` of every point.
pub fn absolute(series: &[(usize, Series)]) -> Vec<(usize, Series)> {
    series
        .iter()
        .map(|(v, s)| (*v, s.iter().map(|&(t, y)| (t, y.abs())).collect()))
        .collect()
}

/// The pointwise maximum over vehicles, at the ticks every vehicle has (matched by
/// time, which is `tick * dt` and therefore identical across vehicles).
pub fn max_over(series: &[(usize, Series)]) -> Series {
    let mut by_time: BTreeMap<u64, (f64, f64, usize)> = BTreeMap::new();
    for (_, s) in series {
        for &(t, y) in s {
            let e = by_time
                .entry(t.to_bits())
                .or_insert((t, f64::NEG_INFINITY, 0));
            e.1 = e.1.max(y);
            e.2 += 1;
        }
    }
    let n = series.len();
    let mut out: Series = by_time
        .into_values()
        .filter(|&(_, _, count)| count == n)
        .map(|(t, y, _)| (t, y))
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Which plane axis a centroid is taken along.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
}

/// The centroid of `x_j - px_j` over the followers, and the leader's `x0`, over time
/// (thesis Figs 4.6/4.7: the centroid of the de-offset positions tracks the leader).
#[derive(Debug, Clone, PartialEq)]
pub struct Centroid {
    pub centroid: Series,
    pub leader: Series,
}

/// Computes [`Centroid`] along `axis`. The offset is taken from the data,
/// `px_j = x_ref_j - x0` at the same tick, so the figure shows what the run used.
/// Only ticks at which the leader and every follower have a row are used: averaging
/// over fewer vehicles at a dropped sample would show a jump that is not in the run.
/// Without leader rows, `x0 = x_ref_j - px_j` is recovered from `offsets`.
pub fn centroid(traj: &Trajectory, axis: Axis, offsets: Option<&[[f64; 2]]>) -> Option<Centroid> {
    let (pos, reference, k) = match axis {
        Axis::X => ("x", "x_ref", 0),
        Axis::Y => ("y", "y_ref", 1),
    };
    let cp = traj.column(pos)?;
    let cr = traj.column(reference)?;
    let followers: Vec<(usize, &Track)> = traj.followers().collect();
    let n = followers.len();
    // tick -> (t, leader coordinate)
    let leader: HashMap<u64, (f64, f64)> = match traj.leader() {
        Some(track) => track
            .tick
            .iter()
            .zip(&track.t)
            .zip(&track.values[cp])
            .map(|((&tick, &t), &x0)| (tick, (t, x0)))
            .collect(),
        None => {
            // x0 = x_ref_1 - px_1 from the first follower that has an offset.
            let offsets = offsets?;
            let (v, track) = followers.first()?;
            let p = offsets.get(v - 1)?[k];
            track
                .tick
                .iter()
                .zip(&track.t)
                .zip(&track.values[cr])
                .map(|((&tick, &t), &r)| (tick, (t, r - p)))
                .collect()
        }
    };
    // tick -> (sum of x_j - px_j, count)
    let mut sums: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
    for (_, track) in &followers {
        for ((&tick, &x), &r) in track
            .tick
            .iter()
            .zip(&track.values[cp])
            .zip(&track.values[cr])
        {
            let Some(&(_, x0)) = leader.get(&tick) else {
                continue;
            };
            let px = r - x0;
            let e = sums.entry(tick).or_insert((0.0, 0));
            e.0 += x - px;
            e.1 += 1;
        }
    }
    let mut out = Centroid {
        centroid: Vec::new(),
        leader: Vec::new(),
    };
    for (tick, (sum, count)) in sums {
        if count != n {
            continue;
        }
        let (t, x0) = leader[&tick];
        out.centroid.push((t, sum / n as f64));
        out.leader.push((t, x0));
    }
    Some(out)
}

/// `(x, y)` of one track.
pub fn path(traj: &Trajectory, track: &Track) -> Option<Vec<(f64, f64)>> {
    let cx = traj.column("x")?;
    let cy = traj.column("y")?;
    Some(
        track.values[cx]
            .iter()
            .copied()
            .zip(track.values[cy].iter().copied())
            .collect(),
    )
}

/// The pose of every follower (and of the leader) at one recorded tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub t: f64,
    pub leader: Option<[f64; 3]>,
    /// `(vehicle, [x, y, theta], [px, py])`, ascending vehicle id.
    pub vehicles: Vec<(usize, [f64; 3], [f64; 2])>,
}

/// The snapshot at the recorded tick nearest to `at` (ties to the earlier one).
pub fn snapshot(traj: &Trajectory, at: f64) -> Option<Snapshot> {
    let cols = ["x", "y", "theta", "x_ref", "y_ref"].map(|c| traj.column(c));
    let [Some(cx), Some(cy), Some(ct), Some(crx), Some(cry)] = cols else {
        return None;
    };
    let followers: Vec<(usize, &Track)> = traj.followers().collect();
    let (_, first) = followers.first()?;
    if first.is_empty() {
        return None;
    }
    // The candidate tick: the first follower's row nearest to `at`.
    let k = first.t.partition_point(|&t| t < at);
    let i = match (k.checked_sub(1), (k < first.len()).then_some(k)) {
        (Some(a), Some(b)) => {
            if (at - first.t[a]) <= (first.t[b] - at) {
                a
            } else {
                b
            }
        }
        (Some(a), None) => a,
        (None, Some(b)) => b,
        (None, None) => return None,
    };
    let tick = first.tick[i];
    let row = |track: &Track| track.tick.binary_search(&tick).ok();
    let leader = traj
        .leader()
        .and_then(|l| row(l).map(|i| [l.values[cx][i], l.values[cy][i], l.values[ct][i]]));
    let mut vehicles = Vec::new();
    for (v, track) in &followers {
        let i = row(track)?;
        let pose = [
            track.values[cx][i],
            track.values[cy][i],
            track.values[ct][i],
        ];
        let offset = match leader {
            Some([x0, y0, _]) => [track.values[crx][i] - x0, track.values[cry][i] - y0],
            None => [f64::NAN, f64::NAN],
        };
        vehicles.push((*v, pose, offset));
    }
    Some(Snapshot {
        t: first.t[i],
        leader,
        vehicles,
    })
}

/// The instants at which the plane figure draws the formation: dense early, where the
/// formation converges, then spread to the end.
pub fn snapshot_times(t0: f64, t1: f64) -> Vec<f64> {
    const FRACTIONS: [f64; 7] = [0.0, 0.04, 0.1, 0.2, 0.4, 0.7, 1.0];
    let mut out: Vec<f64> = FRACTIONS.iter().map(|f| t0 + f * (t1 - t0)).collect();
    out.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    out
}

/// The order in which to join the vehicles into the formation polygon: by the angle of
/// each offset around the offsets' mean, so that any formation draws as a simple polygon.
pub fn polygon_order(offsets: &[(usize, [f64; 2])]) -> Vec<usize> {
    let n = offsets.len().max(1) as f64;
    let cx = offsets.iter().map(|(_, p)| p[0]).sum::<f64>() / n;
    let cy = offsets.iter().map(|(_, p)| p[1]).sum::<f64>() / n;
    let mut keyed: Vec<(f64, usize)> = offsets
        .iter()
        .map(|(v, p)| {
            let a = (p[1] - cy).atan2(p[0] - cx);
            (if a.is_finite() { a } else { 0.0 }, *v)
        })
        .collect();
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    keyed.into_iter().map(|(_, v)| v).collect()
}

/// One interval of the topology timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub from: f64,
    pub to: f64,
    /// The graph in force (`graph=` of the switch event, else its whole detail).
    pub label: String,
    /// Whether a spanning tree rooted at the leader existed, when the event says.
    pub spanning_tree: Option<bool>,
}

/// The topology timeline from the `switch` events: each one holds until the next, the
/// last until `end`. Empty when the run has no switch events.
pub fn switch_timeline(events: &[Event], end: f64) -> Vec<Segment> {
    let switches: Vec<&Event> = events.iter().filter(|e| e.kind == "switch").collect();
    let mut out = Vec::new();
    for (k, e) in switches.iter().enumerate() {
        let to = switches.get(k + 1).map_or(end.max(e.t), |n| n.t);
        let label = e.detail_value("graph").map_or_else(
            || {
                // No graph name: the detail without the spanning-tree flag names it.
                let rest: Vec<&str> = e
                    .detail
                    .split_whitespace()
                    .filter(|w| !w.starts_with("spanning_tree="))
                    .collect();
                if rest.is_empty() {
                    "(unnamed)".to_string()
                } else {
                    rest.join(" ")
                }
            },
            str::to_string,
        );
        let spanning_tree = e.detail_value("spanning_tree").and_then(|v| match v {
            "true" | "1" | "yes" => Some(true),
            "false" | "0" | "no" => Some(false),
            _ => None,
        });
        out.push(Segment {
            from: e.t,
            to,
            label,
            spanning_tree,
        });
    }
    out
}

/// Merges adjacent intervals in which no spanning tree existed.
pub fn no_spanning_tree_spans(segments: &[Segment]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for s in segments.iter().filter(|s| s.spanning_tree == Some(false)) {
        match out.last_mut() {
            Some(last) if (last.1 - s.from).abs() < 1e-12 => last.1 = s.to,
            _ => out.push((s.from, s.to)),
        }
    }
    out
}

/// Reduces a series for drawing to at most about `max_points` points. Each of
/// `max_points / 2` equal-count buckets keeps its minimum and its maximum in time
/// order, so the envelope (peaks, chattering bands, spikes) survives, which plain
/// striding would lose. Non-finite points are dropped: they cannot be drawn.
pub fn decimate(series: &[(f64, f64)], max_points: usize) -> Series {
    let finite: Vec<(f64, f64)> = series
        .iter()
        .copied()
        .filter(|(t, y)| t.is_finite() && y.is_finite())
        .collect();
    let buckets = (max_points / 2).max(1);
    if finite.len() <= max_points.max(2) {
        return finite;
    }
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let len = finite.len();
    for b in 0..buckets {
        let lo = b * len / buckets;
        let hi = ((b + 1) * len / buckets).max(lo + 1);
        let chunk = &finite[lo..hi];
        let (mut imin, mut imax) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[imin].1 {
                imin = i;
            }
            if p.1 > chunk[imax].1 {
                imax = i;
            }
        }
        let (a, b) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    // The last point, so that a curve ends where the run ends.
    if let Some(&last) = finite.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

/// Decimates a path in the plane (no natural y to keep extremes of): by striding,
/// always keeping the first and the last point.
pub fn decimate_path(path: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    let finite: Vec<(f64, f64)> = path
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if finite.len() <= max_points.max(2) {
        return finite;
    }
    let step = finite.len().div_ceil(max_points.max(2) - 1);
    let mut out: Vec<(f64, f64)> = finite.iter().step_by(step).copied().collect();
    if let Some(&last) = finite.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(t: f64, kind: &str, detail: &str) -> Event {
        Event {
            tick: (t * 1000.0) as u64,
            t,
            kind: kind.into(),
            detail: detail.into(),
        }
    }

    #[test]
    fn decimate_keeps_short_series_and_the_envelope_of_long_ones() {
        let short: Series = (0..10).map(|i| (i as f64, i as f64)).collect();
        assert_eq!(decimate(&short, 2000), short);

        // A chattering signal: a plain stride would alias it away.
        let long: Series = (0..100_000)
            .map(|i| {
                (
                    i as f64 * 1e-3,
                    if i % 2 == 0 { 1.0 } else { -1.0 } * (1.0 + i as f64 * 1e-6),
                )
            })
            .collect();
        let d = decimate(&long, 2000);
        assert!(d.len() <= 2001, "{}", d.len());
        assert!(
            d.iter().all(|p| long.contains(p)),
            "drawn points are data points"
        );
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0), "in time order");
        let max = long.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = long.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert!(d.iter().any(|p| p.1 == max) && d.iter().any(|p| p.1 == min));
        assert_eq!(d.last(), long.last());
        // Every bucket shows both signs: the band is drawn, not a line.
        assert!(d.iter().filter(|p| p.1 < 0.0).count() >= 999);
    }

    #[test]
    fn decimate_drops_points_that_cannot_be_drawn() {
        let s = vec![
            (0.0, 1.0),
            (1.0, f64::NAN),
            (2.0, f64::INFINITY),
            (3.0, 2.0),
        ];
        assert_eq!(decimate(&s, 100), vec![(0.0, 1.0), (3.0, 2.0)]);
        let p = decimate_path(&(0..5000).map(|i| (i as f64, 0.0)).collect::<Vec<_>>(), 100);
        assert!(p.len() <= 101);
        assert_eq!(p.first(), Some(&(0.0, 0.0)));
        assert_eq!(p.last(), Some(&(4999.0, 0.0)));
    }

    #[test]
    fn switch_events_make_a_timeline() {
        let events = vec![
            event(0.0, "switch", "graph=G1 spanning_tree=false"),
            event(0.5, "warning", "whatever"),
            event(0.5, "switch", "graph=G2 spanning_tree=false"),
            event(1.0, "switch", "graph=G1 spanning_tree=true"),
            event(2.0, "switch", "links=1<-0,2<-1"),
        ];
        let tl = switch_timeline(&events, 3.0);
        assert_eq!(tl.len(), 4);
        assert_eq!(
            (tl[0].from, tl[0].to, tl[0].label.as_str()),
            (0.0, 0.5, "G1")
        );
        assert_eq!(tl[1].spanning_tree, Some(false));
        assert_eq!(tl[2].spanning_tree, Some(true));
        assert_eq!((tl[3].label.as_str(), tl[3].to), ("links=1<-0,2<-1", 3.0));
        assert_eq!(tl[3].spanning_tree, None);
        assert_eq!(no_spanning_tree_spans(&tl), vec![(0.0, 1.0)]);
        assert!(switch_timeline(&events[1..2], 3.0).is_empty());
    }

    #[test]
    fn polygon_order_goes_around_the_centre() {
        // A square given out of order.
        let offsets = [
            (1, [1.0, 1.0]),
            (2, [-1.0, -1.0]),
            (3, [-1.0, 1.0]),
            (4, [1.0, -1.0]),
        ];
        assert_eq!(polygon_order(&offsets), vec![2, 4, 1, 3]);
    }

    #[test]
    fn max_over_uses_the_common_ticks() {
        let a = (1, vec![(0.0, 1.0), (0.1, 5.0), (0.2, 0.5)]);
        let b = (2, vec![(0.0, 2.0), (0.2, 0.7)]);
        assert_eq!(max_over(&[a, b]), vec![(0.0, 2.0), (0.2, 0.7)]);
    }
}
