//! What one `integrate` call did, and why a scan was refused.

use super::occupancy::LevelCastReport;

/// Why a whole scan was refused (the map is unchanged).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ScanRejection {
    /// The stamp is NaN or infinite.
    #[error("scan stamp is not finite")]
    NonFiniteStamp,
    /// The stamp is earlier than the last integrated scan's.
    #[error("scan stamp {stamp} s is earlier than the last one, {last} s")]
    StaleStamp {
        /// This scan's stamp (s).
        stamp: f64,
        /// The last integrated stamp (s).
        last: f64,
    },
    /// The ray origin is NaN or infinite.
    #[error("scan origin is not finite")]
    NonFiniteOrigin,
    /// Neither points nor no-return beams.
    #[error("scan is empty")]
    Empty,
}

/// Per-scan counts of an `integrate` call.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IntegrateReport {
    /// `Some` when the whole scan was refused; all counts are then zero.
    pub rejected: Option<ScanRejection>,
    /// Points inserted into at least one level.
    pub inserted: usize,
    /// Points dropped for a NaN or infinite coordinate.
    pub dropped_non_finite: usize,
    /// Points dropped for lying farther than `max_range_m` from the origin.
    pub dropped_beyond_range: usize,
    /// Points inside the range but outside every level's window.
    pub dropped_outside_map: usize,
    /// No-return directions dropped (NaN, infinite or zero length).
    pub dropped_no_returns: usize,
    /// Per level: points inserted into it.
    pub inserted_per_level: Vec<usize>,
    /// Per level: ray casting counts (empty when ray casting was off).
    pub cast_per_level: Vec<LevelCastReport>,
}

impl IntegrateReport {
    /// All points and beams that were dropped.
    pub fn dropped(&self) -> usize {
        self.dropped_non_finite
            + self.dropped_beyond_range
            + self.dropped_outside_map
            + self.dropped_no_returns
    }
}
