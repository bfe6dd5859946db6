//! The crate's one set of order statistics: a percentile with one meaning everywhere (status
//! p95, `metrics.json` p95, soak and bench percentiles, plot colour ranges).

/// The `p`-th percentile (0–100) of `values` (any order) with linear interpolation between the
/// two nearest ranks (NumPy's default; the median of an even count is the mean of the two middle
/// values), `None` when empty. `p` outside 0–100 is clamped.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    percentile_of_sorted(&sorted, p)
}

/// [`percentile`] of values already sorted ascending (no copy).
pub fn percentile_of_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let rank = (p / 100.0).clamp(0.0, 1.0) * last as f64;
    let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (rank - lo as f64))
}

/// Last, median, 95th percentile and maximum of a window of durations (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimingSummary {
    /// The most recent sample.
    pub last_ms: f64,
    /// Median of the window.
    pub median_ms: f64,
    /// 95th percentile of the window ([`percentile`]).
    pub p95_ms: f64,
    /// Maximum of the window.
    pub max_ms: f64,
    /// Samples in the window.
    pub samples: usize,
}

impl TimingSummary {
    /// The summary of `samples_ms`, oldest first (all 0 when empty).
    pub fn of(samples_ms: &[f64]) -> Self {
        let Some(&last_ms) = samples_ms.last() else {
            return Self::default();
        };
        let mut sorted = samples_ms.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |p| percentile_of_sorted(&sorted, p).unwrap_or(0.0);
        Self {
            last_ms,
            median_ms: at(50.0),
            p95_ms: at(95.0),
            max_ms: at(100.0),
            samples: sorted.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolated_percentiles() {
        let values: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(percentile(&values, 50.0), Some(50.5));
        assert_eq!(percentile(&values, 0.0), Some(1.0));
        assert_eq!(percentile(&values, 100.0), Some(100.0));
        assert!((percentile(&values, 99.0).unwrap() - 99.01).abs() < 1e-9);
        assert_eq!(percentile(&[3.0, 1.0, 2.0], 50.0), Some(2.0));
        assert_eq!(percentile(&[], 50.0), None);
    }
}
