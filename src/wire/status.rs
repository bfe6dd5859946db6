//! Telemetry on the wire.

use super::proto;
use crate::math::stats::TimingSummary;

impl From<&TimingSummary> for proto::TimingStats {
    fn from(s: &TimingSummary) -> Self {
        Self {
            last_ms: s.last_ms,
            median_ms: s.median_ms,
            p95_ms: s.p95_ms,
            max_ms: s.max_ms,
            samples: s.samples as u32,
        }
    }
}
