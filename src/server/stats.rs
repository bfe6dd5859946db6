//! The server's counters (since start, never reset) and timing windows, shared by its threads.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Monotonic counters, updated without locks from every thread.
#[derive(Debug, Default)]
pub struct Counters {
    /// Scans received on `scan`.
    pub scans_received: AtomicU64,
    /// Scans the pipeline processed.
    pub scans_processed: AtomicU64,
    /// Scans the pipeline rejected (registration failed).
    pub scans_failed: AtomicU64,
    /// Messages rejected as malformed (bad protobuf, NaN, over the limit).
    pub messages_malformed: AtomicU64,
    /// Odometry samples received on `odom`.
    pub odom_received: AtomicU64,
    /// Queries answered (with a result or an error).
    pub queries_answered: AtomicU64,
    /// Queries answered with an error.
    pub queries_failed: AtomicU64,
}

impl Counters {
    /// Adds one to `counter`.
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Reads `counter`.
    pub fn read(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// Summary of a timing window (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimingSummary {
    /// The most recent sample.
    pub last_ms: f64,
    /// Median of the window.
    pub median_ms: f64,
    /// 95th percentile of the window (nearest rank).
    pub p95_ms: f64,
    /// Maximum of the window.
    pub max_ms: f64,
    /// Samples in the window.
    pub samples: usize,
}

/// The most recent durations of one kind.
#[derive(Debug)]
pub struct TimingWindow {
    samples_ms: Mutex<VecDeque<f64>>,
    capacity: usize,
}

impl TimingWindow {
    /// A window of the last `capacity` samples.
    pub fn new(capacity: usize) -> Self {
        Self {
            samples_ms: Mutex::new(VecDeque::with_capacity(capacity)),
            capacity: capacity.max(1),
        }
    }

    /// Records one duration.
    pub fn record(&self, duration_ms: f64) {
        let mut samples = self.samples_ms.lock().unwrap_or_else(|p| p.into_inner());
        if samples.len() == self.capacity {
            samples.pop_front();
        }
        samples.push_back(duration_ms);
    }

    /// Last, median, p95 and max of the window (all 0 when empty).
    pub fn summary(&self) -> TimingSummary {
        let samples = self.samples_ms.lock().unwrap_or_else(|p| p.into_inner());
        let Some(&last_ms) = samples.back() else {
            return TimingSummary::default();
        };
        let mut sorted: Vec<f64> = samples.iter().copied().collect();
        sorted.sort_by(f64::total_cmp);
        TimingSummary {
            last_ms,
            median_ms: percentile(&sorted, 0.5),
            p95_ms: percentile(&sorted, 0.95),
            max_ms: sorted[sorted.len() - 1],
            samples: sorted.len(),
        }
    }
}

/// Nearest-rank percentile `q` in [0, 1] of sorted, non-empty `sorted`.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_keeps_the_most_recent_samples() {
        let window = TimingWindow::new(3);
        assert_eq!(window.summary().samples, 0);
        for ms in [100.0, 1.0, 3.0, 2.0] {
            window.record(ms);
        }
        let summary = window.summary();
        assert_eq!(summary.samples, 3);
        assert_eq!(summary.last_ms, 2.0);
        assert_eq!(summary.median_ms, 2.0);
        assert_eq!(summary.max_ms, 3.0);
    }

    #[test]
    fn nearest_rank_percentiles() {
        let sorted: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&sorted, 0.5), 50.0);
        assert_eq!(percentile(&sorted, 0.99), 99.0);
        assert_eq!(percentile(&sorted, 1.0), 100.0);
        assert_eq!(percentile(&sorted, 0.0), 1.0);
    }
}
