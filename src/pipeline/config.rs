//! Settings of the odometry pipeline (`[pipeline]` in the config file).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Pipeline settings: what happens around registration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Returns closer than this are dropped (the robot's own body) (m).
    pub min_range_m: f64,
    /// Voxel edge for subsampling the points registration sees (the map gets all); absent: all.
    pub registration_voxel_m: Option<f64>,
    /// Deskew every point by its time with the motion over the scan.
    pub deskew: bool,
    /// Update occupancy by ray casting when inserting a scan.
    pub ray_cast: bool,
    /// Points a scan needs after preprocessing.
    pub min_points: usize,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            registration_voxel_m: None,
            deskew: true,
            ray_cast: true,
            min_points: 100,
        }
    }
}

impl PipelineConfig {
    /// Rejects values the pipeline cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(ConfigError::invalid(
                "pipeline.min_range_m",
                "must be finite and ≥ 0",
            ));
        }
        if let Some(v) = self.registration_voxel_m
            && !(v.is_finite() && v > 0.0)
        {
            return Err(ConfigError::invalid(
                "pipeline.registration_voxel_m",
                "must be finite and > 0 (omit the key for no subsampling)",
            ));
        }
        if self.min_points == 0 {
            return Err(ConfigError::invalid("pipeline.min_points", "must be ≥ 1"));
        }
        Ok(())
    }
}
