//! Summary statistics of a list of errors.

use serde::{Deserialize, Serialize};

/// Median, RMSE, maximum and mean of a list of non-negative errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// The middle value (mean of the two middle ones for an even count).
    pub median: f64,
    /// `sqrt(mean(e²))`.
    pub rmse: f64,
    /// The largest value.
    pub max: f64,
    /// The arithmetic mean.
    pub mean: f64,
}

impl ErrorStats {
    /// The statistics of `values`, `None` when empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        Some(Self {
            median: percentile(values, 50.0)?,
            rmse: (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            mean: values.iter().sum::<f64>() / n,
        })
    }
}

/// The crate's one percentile (0–100, interpolated), defined in [`crate::math::stats`].
pub use crate::math::stats::percentile;
