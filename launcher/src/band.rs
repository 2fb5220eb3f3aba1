//! The bound a realtime run is judged against, and what a host stall does to it.
//!
//! A controller at 200 Hz cannot hold the band a 1 kHz one holds: the sign-chattering
//! band of the sliding-mode estimators grows with the control period (sim2-novel: 0.019 m
//! at 1 kHz, 0.094 m at 200 Hz). So a realtime run is judged against `[realtime]
//! tolerance` when the scenario states it, and otherwise against three times the band
//! the same control rate reaches in process without delay or jitter
//! ([`emulated_band`]: the in-process engine's slow-control option), never below the
//! scenario's `[check]` tolerance. The launcher computes it before the start and writes
//! it into the run folder's scenario, so that every process and every later reader
//! uses the same bound.
//!
//! A stall of the host (seen by the launcher's bare timer loop, so the host's and not
//! cohort's) holds every process for its length; the error excursion that follows it is
//! named next to the stall in `summary.json` and does not count against the bound
//! ([`attribute_stalls`]).

use std::path::Path;

use cohort_engine::{Model, Overrides};
use cohort_runfolder::{Stall, Summary};
use cohort_runtime::Options;

/// How many times the emulated band the default realtime tolerance allows: the delay of
/// a realtime loop (a sample is up to a period old, a command waits for the next plant
/// tick) and its jitter, measured at 1.8x the band on sim2-novel with the agents
/// phase-aligned.
pub const BAND_FACTOR: f64 = 3.0;

/// How long after a host stall an excursion counts as the stall's: the novel law's
/// estimators take up to 1.2 s to settle again after a command was held through a stall.
pub const RECOVERY_S: f64 = 2.0;

/// The bound of a realtime run and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    pub position: f64,
    pub heading: Option<f64>,
    /// `scenario` or `emulated`.
    pub source: &'static str,
    /// The emulation's band (position, heading), when it ran.
    pub emulated: Option<(f64, f64)>,
}

/// How many plant ticks one control period of `m`'s realtime agents spans.
pub fn control_every(m: &Model) -> u64 {
    let rt = m.r.realtime;
    (rt.plant_rate / rt.agent_rate).round().max(1.0) as u64
}

/// The band `m`'s realtime control rate reaches without delay or jitter: the largest
/// position and heading errors after the settle time of an in-process run with the
/// agents every [`control_every`] ticks. `dir` takes the emulated run's folder (only its
/// first and last rows are written).
pub fn emulated_band(m: &Model, dir: &Path) -> anyhow::Result<(f64, f64)> {
    let sparse = m.with_overrides(&Overrides {
        record_every: Some(m.ticks().max(1)),
        ..Overrides::default()
    })?;
    let options = Options {
        control_every: control_every(m),
        ..Options::default()
    };
    let s =
        cohort_runtime::run_in_process_opts(&sparse, dir, &options, &mut |_, _| {}, &mut |_| {})?;
    Ok((
        s.max_position_error_after_settle,
        s.max_heading_error_after_settle,
    ))
}

/// The bound a realtime run of `m` is judged against: the scenario's `[realtime]
/// tolerance`, or [`BAND_FACTOR`] times the emulated band, at least `[check]`'s.
pub fn realtime_band(m: &Model, dir: &Path) -> anyhow::Result<Band> {
    let rt = m.r.realtime;
    if let Some(position) = rt.tolerance {
        return Ok(Band {
            position,
            heading: rt.heading_tolerance.or(m.r.heading_tolerance),
            source: "scenario",
            emulated: None,
        });
    }
    let (pos, head) = emulated_band(m, dir)?;
    Ok(Band {
        position: (BAND_FACTOR * pos).max(m.r.tolerance),
        heading: m.r.heading_tolerance.map(|h| (BAND_FACTOR * head).max(h)),
        source: "emulated",
        emulated: Some((pos, head)),
    })
}

/// Names, next to every excursion of `summary`, the host stall it followed, and judges
/// the bound again: a run whose every excursion was the host's met it. An excursion is
/// the host's when it lies wholly within the recovery windows of host stalls (a stall's
/// window runs from its start to [`RECOVERY_S`] after its end; windows that overlap join):
/// one that outlasts them is the control's, however it began. Stall times are wall
/// seconds from the run's origin, turned into simulated time by `speed`. The stall named
/// is the longest whose window holds the excursion's start. Returns how many excursions
/// were the host's.
pub fn attribute_stalls(summary: &mut Summary, host_stalls: &[Stall], speed: f64) -> u64 {
    let window = |s: &Stall| {
        let start = s.t * speed;
        (
            start - 0.005,
            start + s.length_ms * 1e-3 * speed + RECOVERY_S,
        )
    };
    let mut windows: Vec<(f64, f64)> = host_stalls.iter().map(window).collect();
    windows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut joined: Vec<(f64, f64)> = Vec::with_capacity(windows.len());
    for (from, to) in windows {
        match joined.last_mut() {
            Some(last) if from <= last.1 => last.1 = last.1.max(to),
            _ => joined.push((from, to)),
        }
    }
    let mut excused = 0;
    for e in &mut summary.excursions {
        let covered = joined.iter().any(|&(a, b)| a <= e.from && e.to <= b);
        e.after_host_stall = host_stalls
            .iter()
            .filter(|s| covered && (window(s).0..=window(s).1).contains(&e.from))
            .max_by(|a, b| a.length_ms.total_cmp(&b.length_ms))
            .copied();
        excused += u64::from(e.after_host_stall.is_some());
    }
    let all_listed = summary.excursions.len() as u64 == summary.excursion_count;
    let completed = summary.outcome == "completed";
    let settled = summary
        .settle_time
        .is_none_or(|t| summary.ticks_run as f64 * summary.dt >= t);
    if !summary.bound_met
        && completed
        && settled
        && summary.expect == "converge"
        && summary.excursion_count > 0
        && all_listed
        && excused == summary.excursion_count
        && summary.lost_vehicles.len() < summary.vehicles
    {
        summary.bound_met = true;
    }
    excused
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_runfolder::Excursion;

    fn summary(excursions: Vec<Excursion>) -> Summary {
        Summary {
            outcome: "completed".into(),
            expect: "converge".into(),
            vehicles: 5,
            dt: 0.001,
            ticks_run: 20_000,
            settle_time: Some(10.0),
            excursion_count: excursions.len() as u64,
            excursions,
            ..Summary::default()
        }
    }

    fn excursion(from: f64) -> Excursion {
        Excursion {
            from,
            to: from + 0.5,
            peak: 1.0,
            ..Excursion::default()
        }
    }

    #[test]
    fn an_excursion_after_a_host_stall_is_the_hosts() {
        let stall = Stall {
            t: 12.0,
            length_ms: 50.0,
        };
        let mut s = summary(vec![excursion(12.03)]);
        assert_eq!(attribute_stalls(&mut s, &[stall], 1.0), 1);
        assert!(s.bound_met);
        assert_eq!(s.excursions[0].after_host_stall, Some(stall));
    }

    #[test]
    fn an_excursion_without_a_stall_still_fails_the_bound() {
        let stall = Stall {
            t: 12.0,
            length_ms: 50.0,
        };
        // One excursion long after the stall, one before it.
        let mut s = summary(vec![excursion(11.0), excursion(15.0)]);
        assert_eq!(attribute_stalls(&mut s, &[stall], 1.0), 0);
        assert!(!s.bound_met);
        // And one that is the stall's does not excuse the other.
        let mut s = summary(vec![excursion(12.1), excursion(15.0)]);
        assert_eq!(attribute_stalls(&mut s, &[stall], 1.0), 1);
        assert!(!s.bound_met);
    }

    #[test]
    fn an_excursion_that_outlasts_the_recovery_is_the_controls() {
        let stall = |t| Stall { t, length_ms: 50.0 };
        // Begins right after the stall but lasts past its recovery window (12.05 + 2 s).
        let mut long = excursion(12.03);
        long.to = 14.5;
        let mut s = summary(vec![long]);
        assert_eq!(attribute_stalls(&mut s, &[stall(12.0)], 1.0), 0);
        assert!(!s.bound_met);
        assert_eq!(s.excursions[0].after_host_stall, None);
        // Control: a second stall whose window joins the first's covers it.
        let mut s = summary(vec![long]);
        assert_eq!(
            attribute_stalls(&mut s, &[stall(13.5), stall(12.0)], 1.0),
            1
        );
        assert!(s.bound_met);
        assert_eq!(s.excursions[0].after_host_stall, Some(stall(12.0)));
    }

    #[test]
    fn stall_times_follow_the_speed() {
        let stall = Stall {
            t: 10.0,
            length_ms: 20.0,
        };
        // At half speed, 10 s of wall time are 5 s of simulated time.
        let mut s = summary(vec![excursion(5.01)]);
        assert_eq!(attribute_stalls(&mut s, &[stall], 0.5), 1);
        let mut s = summary(vec![excursion(10.01)]);
        assert_eq!(attribute_stalls(&mut s, &[stall], 0.5), 0);
    }

    #[test]
    fn the_band_is_three_times_the_emulated_one() {
        let m = Model::load_with(
            "sim2-novel",
            &Overrides {
                duration: Some(12.0),
                ..Overrides::default()
            },
        )
        .expect("built-in");
        assert_eq!(control_every(&m), 5, "200 Hz agents against a 1 kHz plant");
        let dir = tempfile::tempdir().expect("temp dir");
        let band = realtime_band(&m, dir.path()).expect("emulation");
        let (pos, _) = band.emulated.expect("emulated");
        assert_eq!(band.source, "emulated");
        assert!((band.position - 3.0 * pos).abs() < 1e-12 || band.position == m.r.tolerance);
        // The 200 Hz band is wider than the 1 kHz bound of the scenario.
        assert!(pos > m.r.tolerance, "{pos}");
        // A stated tolerance wins.
        let stated = m
            .with_overrides(&Overrides {
                realtime_tolerance: Some((0.5, Some(0.1))),
                ..Overrides::default()
            })
            .expect("override");
        let band = realtime_band(&stated, dir.path()).expect("stated");
        assert_eq!(
            (band.position, band.heading, band.source),
            (0.5, Some(0.1), "scenario")
        );
    }
}
