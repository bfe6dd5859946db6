//! The egocentric multi-resolution grid map.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Geometry and cell contents of the multi-resolution map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapConfig {
    /// Number of levels L (level 0 finest).
    pub levels: usize,
    /// Cells per axis N on every level (even).
    pub cells_per_axis: usize,
    /// Cell edge of level 0 (m); level i has `finest_cell_m · 2^i`.
    pub finest_cell_m: f64,
    /// Capacity of a cell's point ring buffer.
    pub points_per_cell: usize,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            levels: 3,
            cells_per_axis: 32,
            finest_cell_m: 0.5,
            points_per_cell: 100,
        }
    }
}

impl MapConfig {
    /// Rejects values the map cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=8).contains(&self.levels) {
            return Err(ConfigError::invalid("map.levels", "must be 1..=8"));
        }
        Ok(())
    }
}
