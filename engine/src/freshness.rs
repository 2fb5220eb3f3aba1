//! How old a sample may be when it is used: the realtime link timeout (a neighbour's
//! broadcast or the leader's sample) and the plant's command timeout, as one pure rule on
//! ticks.
//!
//! Age is counted in ticks of the plant, from the tick of the state a sample was computed
//! from to the tick it is used at, so it is simulated time: the same on every host,
//! whatever the clocks, and zero in lockstep, where every sample used at tick `k` is of
//! tick `k`. Nothing is ever stale in lockstep, so the rule needs no mode switch.

/// A sample and the tick of the state it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    pub tick: u64,
    pub value: T,
}

impl<T> Stamped<T> {
    pub fn new(tick: u64, value: T) -> Self {
        Stamped { tick, value }
    }
}

/// The largest age, in ticks, a sample may have and still be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Freshness {
    pub max_age_ticks: u64,
}

impl Freshness {
    /// A timeout of `seconds` of simulated time at a step of `dt`: the ticks that fit in
    /// it (a sample exactly `seconds` old is still fresh).
    pub fn from_seconds(seconds: f64, dt: f64) -> Freshness {
        let ticks = (seconds / dt * (1.0 + 1e-12)).floor();
        Freshness {
            max_age_ticks: if ticks.is_finite() && ticks > 0.0 {
                ticks as u64
            } else {
                0
            },
        }
    }

    /// Whether a sample of tick `stamp` may be used at tick `now`. A sample from the
    /// future (its producer's clock ran ahead) is fresh.
    pub fn fresh(&self, stamp: u64, now: u64) -> bool {
        now.saturating_sub(stamp) <= self.max_age_ticks
    }

    /// The age of a sample of tick `stamp` at tick `now`, in ticks.
    pub fn age(stamp: u64, now: u64) -> u64 {
        now.saturating_sub(stamp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_timeout_counts_whole_ticks() {
        assert_eq!(Freshness::from_seconds(0.05, 0.001).max_age_ticks, 50);
        assert_eq!(Freshness::from_seconds(0.0205, 0.001).max_age_ticks, 20);
        assert_eq!(Freshness::from_seconds(0.0, 0.001).max_age_ticks, 0);
        assert_eq!(Freshness::from_seconds(f64::NAN, 0.001).max_age_ticks, 0);
    }

    #[test]
    fn samples_age_in_ticks() {
        let f = Freshness { max_age_ticks: 5 };
        assert!(f.fresh(10, 10), "a sample of the tick it is used at");
        assert!(f.fresh(5, 10), "exactly the timeout");
        assert!(!f.fresh(4, 10), "one tick past it");
        assert!(f.fresh(12, 10), "from a clock that runs ahead");
        assert_eq!(Freshness::age(4, 10), 6);
        // Lockstep: every sample is of the tick it is used at, so even a zero timeout
        // never leaves one out.
        let zero = Freshness { max_age_ticks: 0 };
        assert!((0..1000).all(|k| zero.fresh(k, k)));
    }
}
