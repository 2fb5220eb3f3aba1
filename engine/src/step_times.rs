//! Per-call times of the steps' inner work: the control law and the safety filter of an
//! agent ([`crate::AgentStep::command`]) and the plant's range sensing. Collected only by
//! steps handed a [`StepTimes`] (`cohort bench safety` reads them off a real in-process
//! run); a step without one does not look at the clock.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::Instant;

/// What was timed, ns per call, in call order.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Timings {
    /// The control law alone (`Agent::step`: no links, no filter).
    pub law: Vec<f64>,
    /// One vehicle's range sensing (`sense_for`, the plant's side).
    pub sense: Vec<f64>,
    /// The safety filter when the nominal command passed its check.
    pub filter_idle: Vec<f64>,
    /// The safety filter when it changed the command or stopped the vehicle.
    pub filter_active: Vec<f64>,
}

/// Which series a call goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Series {
    Law,
    Sense,
    FilterIdle,
    FilterActive,
}

/// The timings the steps of one run share (single-threaded, as the in-process engine).
#[derive(Debug, Default, Clone)]
pub struct StepTimes(Rc<RefCell<Timings>>);

impl StepTimes {
    pub fn new() -> StepTimes {
        StepTimes::default()
    }

    /// Everything timed so far, leaving the series empty.
    pub fn take(&self) -> Timings {
        std::mem::take(&mut *self.0.borrow_mut())
    }
}

/// Calls `f`, and with `times` adds its time (each includes one `Instant::now` pair,
/// some 20-40 ns on Linux) to the series `series` picks from its result.
pub fn timed<R>(
    times: Option<&StepTimes>,
    f: impl FnOnce() -> R,
    series: impl FnOnce(&R) -> Series,
) -> R {
    let Some(times) = times else {
        return f();
    };
    let t0 = Instant::now();
    let r = f();
    let ns = t0.elapsed().as_nanos() as f64;
    let mut t = times.0.borrow_mut();
    match series(&r) {
        Series::Law => &mut t.law,
        Series::Sense => &mut t.sense,
        Series::FilterIdle => &mut t.filter_idle,
        Series::FilterActive => &mut t.filter_active,
    }
    .push(ns);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_step_with_times_records_and_each_call_lands_in_its_series() {
        assert_eq!(timed(None, || 3, |_| Series::Law), 3);
        let times = StepTimes::new();
        for active in [false, true, true] {
            timed(
                Some(&times),
                || active,
                |&a| {
                    if a {
                        Series::FilterActive
                    } else {
                        Series::FilterIdle
                    }
                },
            );
        }
        timed(Some(&times.clone()), || (), |_| Series::Sense);
        let t = times.take();
        assert_eq!(
            (
                t.law.len(),
                t.sense.len(),
                t.filter_idle.len(),
                t.filter_active.len()
            ),
            (0, 1, 1, 2)
        );
        assert!(t.sense[0] >= 0.0);
        assert_eq!(times.take(), Timings::default());
    }
}
