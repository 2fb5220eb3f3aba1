//! The end of a launch: what the launcher adds to the run folder once every process has
//! ended, whatever the outcome. Realtime runs get `latency.json` (every process's timing
//! report merged with the launcher's bare timer loop, aborted runs included) and the
//! realtime verdict; a run that failed gets its cause in `summary.json` (the process that
//! died, or `interrupted`), and a summary at all when the recorder died before writing
//! one.

use std::path::Path;

use anyhow::Context;
use cohort_engine::Model;
use cohort_runfolder::{Granted, ProcessFailure, RealtimeSummary, Summary};

use super::supervise::{Failure, text};
use crate::band::{Band, attribute_stalls};
use cohort_runtime::timing::{LatencyReport, Part};

/// What the run's `summary.json` says, patched with what only the launcher knows.
pub struct Verdict<'a> {
    pub model: &'a Model,
    pub out: &'a Path,
    pub failure: Option<&'a Failure>,
    /// Deaths the run survived.
    pub survived: &'a [ProcessFailure],
    /// The last tick of the plant's clock.
    pub tick: u64,
    /// Realtime: the bound, the host's bare loop and the processes' timing reports.
    pub realtime: Option<(Band, Part, &'a [String])>,
    /// The roles processes cohort did not start took (`--external`).
    pub external: &'a [String],
}

impl Verdict<'_> {
    /// Writes `latency.json` (realtime) and the patched `summary.json`; returns the
    /// summary.
    pub fn write(&self) -> anyhow::Result<Summary> {
        let path = self.out.join(cohort_runfolder::SUMMARY);
        let mut summary = match cohort_runfolder::read_summary(&path) {
            Ok(s) => s,
            // The recorder died before writing it: the launcher's, from the scenario.
            Err(_) => {
                let mode = if self.realtime.is_some() {
                    "realtime"
                } else {
                    "lockstep"
                };
                let mut s = cohort_engine::summary_skeleton(self.model, "processes", mode);
                s.ticks_run = self.tick;
                s.outcome = "aborted: the recorder wrote no summary".into();
                s
            }
        };
        if let Some(failure) = self.failure {
            summary.outcome = match failure {
                Failure::Died(death) => {
                    summary.process_failure = Some(death.clone());
                    format!("aborted: {}", text(death))
                }
                Failure::Interrupted(signal) => format!(
                    "interrupted: signal {signal} ({}) at tick {}",
                    super::procs::signal_name(*signal),
                    self.tick
                ),
                Failure::Stalled(why) => format!("aborted: stalled: {why}"),
                Failure::Other(why) | Failure::Refused(why) => format!("aborted: {why}"),
            };
            // A run that did not end is not judged on the ticks it got to.
            summary.bound_met = false;
            summary.convergence_time_s = None;
        } else if summary.process_failure.is_none() {
            summary.process_failure = self.survived.first().cloned();
        }
        summary.external = self.external.to_vec();
        if let Some((band, host, roles)) = &self.realtime {
            let report = LatencyReport::merge(
                &self.out.join(cohort_runfolder::TIMING),
                roles,
                host.clone(),
            );
            let latency = self.out.join(cohort_runfolder::LATENCY);
            let text = serde_json::to_string_pretty(&report)?;
            cohort_runfolder::write_atomic(&latency, text.as_bytes())
                .with_context(|| format!("writing {}", latency.display()))?;
            let excused = attribute_stalls(
                &mut summary,
                &report.host.stalls,
                self.model.r.realtime.speed,
            );
            summary.realtime = Some(RealtimeSummary {
                tolerance_source: band.source.into(),
                emulated_band: band.emulated,
                lockstep_tolerance: self.model.r.tolerance,
                host_stalls: report.host.stalls.clone(),
                excused_excursions: excused,
                granted: report
                    .processes
                    .iter()
                    .map(|(role, p)| {
                        let g = Granted {
                            sched_fifo: p.sched.fifo,
                            priority: p.sched.priority,
                            sched_error: p.sched.fifo_error.clone(),
                            cpus: p.sched.cpus_requested.clone(),
                            cpus_granted: p.sched.cpus_granted,
                            memory_locked: p.sched.memory_locked,
                            deadline_misses: p.deadline_misses,
                        };
                        (role.clone(), g)
                    })
                    .collect(),
                missing_reports: report.missing.clone(),
                latency: cohort_runfolder::LATENCY.into(),
            });
        }
        cohort_runfolder::write_summary(&path, &summary)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(summary)
    }
}
