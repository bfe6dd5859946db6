//! The map's configuration: geometry, cell contents and occupancy.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Geometry and cell contents of the multi-resolution map.
///
/// The default is the MAV rotating-2D profile (`config/egomap.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapConfig {
    /// Number of levels L (level 0 finest), 1..=8.
    pub levels: usize,
    /// Cells per axis N on every level: a power of two in 16..=64 (ring addressing by mask,
    /// one 64-bit occupancy word per column).
    pub cells_per_axis: usize,
    /// Cell edge of level 0 (m); level i has `finest_cell_m · 2^i`.
    pub finest_cell_m: f64,
    /// Capacity of a cell's point ring buffer (the oldest point is evicted when full).
    pub points_per_cell: usize,
    /// Most points one scan inserts into one cell, evenly chosen over its arrivals there (at
    /// `points_per_cell` or above: the scan's newest `points_per_cell`, no choice). A near
    /// cell gets hundreds of points a scan; without a cap they fill the ring alone and the
    /// next scan registers against this one scan only.
    pub scan_points_per_cell: usize,
    /// Points a cell needs before its surfel is valid.
    pub surfel_min_points: u32,
    /// A surfel is valid only if its second-smallest covariance eigenvalue exceeds this (m²).
    pub surfel_min_eigenvalue_m2: f64,
    /// Returns farther than this from the scan origin are dropped (m).
    pub max_range_m: f64,
    /// Occupancy by ray casting.
    pub occupancy: OccupancyConfig,
}

/// Log-odds occupancy updated by ray casting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancyConfig {
    /// Log-odds added to a cell that holds a return of the scan (> 0).
    pub hit: f32,
    /// Log-odds added to a cell a ray passes through (< 0).
    pub miss: f32,
    /// Lower clamp of the log-odds (< 0).
    pub clamp_min: f32,
    /// Upper clamp of the log-odds (> 0).
    pub clamp_max: f32,
    /// A cell is occupied when its log-odds is above this.
    pub occupied_above: f32,
    /// A cell is free when its log-odds is below this (≤ `occupied_above`); in between: unknown.
    pub free_below: f32,
    /// A ray clears a cell holding a valid surfel only if it passes within this Mahalanobis
    /// distance of the surfel (grazing rays do not erase walls and ground).
    pub surfel_clearing_mahalanobis: f64,
    /// Beams without a return clear free space up to this range (m); 0 disables.
    pub no_return_clear_m: f64,
    /// Half-life of the log-odds decay towards 0 (s); absent: no decay.
    pub decay_half_life_secs: Option<f64>,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            levels: 3,
            cells_per_axis: 32,
            finest_cell_m: 0.5,
            points_per_cell: 64,
            scan_points_per_cell: 16,
            surfel_min_points: 10,
            surfel_min_eigenvalue_m2: 1e-6,
            max_range_m: 30.0,
            occupancy: OccupancyConfig::default(),
        }
    }
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        Self {
            hit: 0.85,
            miss: -0.4,
            clamp_min: -2.0,
            clamp_max: 3.5,
            occupied_above: 0.0,
            free_below: 0.0,
            surfel_clearing_mahalanobis: 1.0,
            no_return_clear_m: 10.0,
            decay_half_life_secs: None,
        }
    }
}

fn check(ok: bool, key: &str, reason: &str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, reason))
    }
}

fn finite_in(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

impl MapConfig {
    /// Rejects values the map cannot work with (never repairs them).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            (1..=8).contains(&self.levels),
            "map.levels",
            "must be 1..=8",
        )?;
        let n = self.cells_per_axis;
        check(
            n.is_power_of_two() && (16..=64).contains(&n),
            "map.cells_per_axis",
            "must be a power of two in 16..=64",
        )?;
        check(
            finite_in(self.finest_cell_m, 0.01, 100.0),
            "map.finest_cell_m",
            "must be a finite number in [0.01, 100] m",
        )?;
        check(
            (1..=4096).contains(&self.points_per_cell),
            "map.points_per_cell",
            "must be 1..=4096",
        )?;
        check(
            self.scan_points_per_cell >= 1,
            "map.scan_points_per_cell",
            "must be at least 1",
        )?;
        check(
            self.surfel_min_points >= 3,
            "map.surfel_min_points",
            "must be at least 3",
        )?;
        check(
            finite_in(self.surfel_min_eigenvalue_m2, 0.0, 1e3),
            "map.surfel_min_eigenvalue_m2",
            "must be a finite number in [0, 1000] m²",
        )?;
        // Keys relative to a level stay well inside 20 bits (ray-end deduplication packs them).
        let max_cells = self.max_range_m / self.finest_cell_m;
        check(
            self.max_range_m.is_finite() && self.max_range_m > 0.0 && max_cells < 250_000.0,
            "map.max_range_m",
            "must be positive, finite and below 250000 finest cells",
        )?;
        self.occupancy.validate()?;
        check(
            self.occupancy.no_return_clear_m <= self.max_range_m,
            "map.occupancy.no_return_clear_m",
            "must not exceed map.max_range_m",
        )
    }

    /// Cell edge of `level` (m).
    pub fn cell_size(&self, level: usize) -> f64 {
        self.finest_cell_m * f64::from(1u32 << level)
    }
}

impl OccupancyConfig {
    /// Rejects values the occupancy update cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let k = |s: &str| format!("map.occupancy.{s}");
        let fin = |v: f32| v.is_finite();
        check(fin(self.hit) && self.hit > 0.0, &k("hit"), "must be > 0")?;
        check(fin(self.miss) && self.miss < 0.0, &k("miss"), "must be < 0")?;
        check(
            fin(self.clamp_min) && self.clamp_min < 0.0,
            &k("clamp_min"),
            "must be < 0",
        )?;
        check(
            fin(self.clamp_max) && self.clamp_max > 0.0,
            &k("clamp_max"),
            "must be > 0",
        )?;
        let inside = |v: f32| fin(v) && v >= self.clamp_min && v <= self.clamp_max;
        check(
            inside(self.occupied_above),
            &k("occupied_above"),
            "must lie within [clamp_min, clamp_max]",
        )?;
        check(
            inside(self.free_below) && self.free_below <= self.occupied_above,
            &k("free_below"),
            "must lie within [clamp_min, occupied_above]",
        )?;
        check(
            finite_in(self.surfel_clearing_mahalanobis, 0.0, 1e3),
            &k("surfel_clearing_mahalanobis"),
            "must be a finite number in [0, 1000]",
        )?;
        check(
            finite_in(self.no_return_clear_m, 0.0, 1e4),
            &k("no_return_clear_m"),
            "must be a finite number in [0, 10000] m",
        )?;
        if let Some(h) = self.decay_half_life_secs {
            check(
                h.is_finite() && h > 0.0,
                &k("decay_half_life_secs"),
                "must be positive and finite (omit the key for no decay)",
            )?;
        }
        Ok(())
    }
}
