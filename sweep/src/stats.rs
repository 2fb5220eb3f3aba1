//! The statistics of a campaign, as pure functions: median and quartiles (linear
//! interpolation between order statistics, R's type 7, what numpy and spreadsheets
//! use), and the Wilson score interval for the fraction of runs that met the bound.
//!
//! Wilson rather than the normal approximation: with a handful of seeds per point and
//! fractions at 0 or 1 (the interesting cases), `p +- z sqrt(p(1-p)/n)` collapses to a
//! zero-width interval, while Wilson's stays inside [0, 1] and honest.

use serde::Serialize;

/// z for a two-sided 95 % interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The `q`-quantile (0..=1) of `sorted` (ascending, finite), interpolated linearly.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// The median of `values` (any order; non-finite values are left out).
pub fn median(values: &[f64]) -> Option<f64> {
    Spread::of(values).map(|s| s.median)
}

/// Median, quartiles and extremes of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// How many finite values it is taken over.
    pub n: usize,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
}

impl Spread {
    /// Of the finite values among `values`; `None` if there is none.
    pub fn of(values: &[f64]) -> Option<Spread> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(Spread {
            n: v.len(),
            min: v[0],
            q1: quantile(&v, 0.25)?,
            median: quantile(&v, 0.5)?,
            q3: quantile(&v, 0.75)?,
            max: v[v.len() - 1],
        })
    }
}

/// The Wilson score interval of `successes` out of `n` at `z` (see [`Z95`]); `(0, 1)`
/// for `n = 0`, where nothing is known.
pub fn wilson(successes: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n_f = n as f64;
    let p = successes.min(n) as f64 / n_f;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n_f)) / (1.0 + z2 / n_f);
    let half = z / (1.0 + z2 / n_f) * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt();
    // Exactly 0 and 1 at the ends (rounding would leave 1e-17).
    let lo = if successes == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if successes >= n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn quantiles_interpolate_like_r_type_7() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 0.75), Some(3.25));
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(quantile(&[7.0], 0.3), Some(7.0));
        assert_eq!(quantile(&[], 0.5), None);
        // numpy.percentile([1, 3, 7, 15, 31], [25, 50, 75]) = 3, 7, 15
        let s = Spread::of(&[31.0, 7.0, 1.0, 15.0, 3.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (3.0, 7.0, 15.0));
        assert_eq!((s.min, s.max, s.n), (1.0, 31.0, 5));
    }

    #[test]
    fn the_median_leaves_out_non_finite_values() {
        assert_eq!(median(&[3.0, f64::NAN, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[f64::INFINITY]), None);
        assert_eq!(median(&[5.0, 1.0]), Some(3.0));
    }

    #[test]
    fn wilson_matches_known_values() {
        // Reference values: statsmodels proportion_confint(method="wilson").
        let (lo, hi) = wilson(5, 10, Z95);
        assert!(
            close(lo, 0.236_593, 1e-6) && close(hi, 0.763_407, 1e-6),
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20, Z95);
        assert_eq!(lo, 0.0);
        assert!(close(hi, 0.161_125, 1e-6), "{hi}");
        let (lo, hi) = wilson(20, 20, Z95);
        assert!(close(lo, 0.838_875, 1e-6), "{lo}");
        assert_eq!(hi, 1.0);
        let (lo, hi) = wilson(1, 4, Z95);
        assert!(
            close(lo, 0.045_587, 1e-6) && close(hi, 0.699_358, 1e-6),
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, Z95), (0.0, 1.0));
    }
}
