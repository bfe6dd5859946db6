//! The multi-resolution map: L nested levels that move with the robot.

use nalgebra::Vector3;

use super::cell::{Cell, PointRecord};
use super::level::Level;
use super::occupancy::{CastScratch, PreparedEnd};
use super::window::for_each_key_in_a_not_b;
use super::{CellKey, MapConfig};
use crate::config::ConfigError;
use crate::surfel::Surfel;

/// One deskewed scan, already in the world frame.
#[derive(Clone, Copy, Debug)]
pub struct ScanUpdate<'a> {
    /// Sensor position in the world (the single ray origin of the scan).
    pub origin: Vector3<f64>,
    /// Returns, world frame.
    pub points: &'a [Vector3<f32>],
    /// Unit directions (world frame) of beams without a return: they clear free space up to
    /// `map.occupancy.no_return_clear_m`.
    pub no_return_dirs: &'a [Vector3<f32>],
    /// Identifier stored with every point.
    pub scan_id: u32,
    /// Time of the scan (s); must not go backwards.
    pub stamp_secs: f64,
    /// Whether to update occupancy by ray casting.
    pub ray_cast: bool,
}

/// The egocentric multi-resolution map (see the module documentation).
#[derive(Clone, Debug)]
pub struct MultiResMap {
    pub(super) config: MapConfig,
    pub(super) levels: Vec<Level>,
    pub(super) last_stamp: Option<f64>,
    pub(super) scratch: CastScratch,
    pub(super) points: Vec<PreparedEnd>,
    pub(super) free_ends: Vec<PreparedEnd>,
    /// Per level and slot, the points of the scan being inserted still to come into that cell
    /// (zero between scans; see `insert_points`).
    pub(super) arrivals: Vec<Vec<[u32; 2]>>,
}

/// Largest |key| a window centre may have: keeps every key computation far from i32 overflow.
const MAX_CENTRE_KEY: f64 = (1u32 << 28) as f64;

impl MultiResMap {
    /// A map centred on the world origin. Panics if `config` is invalid (validate it first, or
    /// use [`MultiResMap::try_new`]).
    pub fn new(config: MapConfig) -> Self {
        match Self::try_new(config) {
            Ok(map) => map,
            Err(e) => panic!("MultiResMap::new with an invalid config: {e}"),
        }
    }

    /// A map centred on the world origin, or the reason `config` is invalid.
    pub fn try_new(config: MapConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let n = config.cells_per_axis;
        let half = (n / 2) as i32;
        let levels = (0..config.levels)
            .map(|i| Level::new(n, config.cell_size(i), [-half; 3]))
            .collect();
        Ok(Self {
            scratch: CastScratch::default(),
            config,
            levels,
            last_stamp: None,
            points: Vec::new(),
            free_ends: Vec::new(),
            arrivals: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Number of levels.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Cell edge of `level` (m). Panics if `level >= num_levels()`.
    pub fn cell_size(&self, level: usize) -> f64 {
        self.levels[level].cell_size
    }

    /// World position of the map centre (the centre of level 0's window).
    pub fn centre(&self) -> Vector3<f64> {
        let (lo, hi) = self.levels[0].bounds();
        (lo + hi) * 0.5
    }

    /// World-frame bounds `(min, max)` of `level`'s window. Panics if `level` is out of range.
    pub fn level_bounds(&self, level: usize) -> (Vector3<f64>, Vector3<f64>) {
        self.levels[level].bounds()
    }

    /// Smallest key of `level`'s window per axis. Panics if `level` is out of range.
    pub fn level_min_key(&self, level: usize) -> CellKey {
        self.levels[level].min_key
    }

    /// Global key of the cell of `level` holding `p`: `floor(p · (1 / cell_size))` per axis.
    /// Panics if `level` is out of range.
    pub fn cell_key(&self, level: usize, p: &Vector3<f64>) -> CellKey {
        self.levels[level].key(p)
    }

    /// Whether `key` lies in `level`'s window (false for a level out of range).
    pub fn contains_key(&self, level: usize, key: CellKey) -> bool {
        self.levels.get(level).is_some_and(|l| l.contains(key))
    }

    /// Whether the 3×3×3 block around `key` lies inside `level`'s window.
    pub fn neighbourhood_inside(&self, level: usize, key: CellKey) -> bool {
        let Some(l) = self.levels.get(level) else {
            return false;
        };
        let n = l.n as i64;
        (0..3).all(|a| {
            let rel = i64::from(key[a]) - i64::from(l.min_key[a]);
            rel >= 1 && rel < n - 1
        })
    }

    /// The valid surfel of the cell, if any (cached; recomputed only after the cell changed).
    pub fn surfel(&self, level: usize, key: CellKey) -> Option<&Surfel> {
        let cell = self.levels.get(level)?.cell(key)?;
        cell.surfel.as_ref().map(|c| &c.surfel)
    }

    /// The buffered points of the cell, oldest first (empty for an empty or outside cell).
    pub fn cell_points(&self, level: usize, key: CellKey) -> Vec<PointRecord> {
        self.cell(level, key)
            .map(|c| c.points_oldest_first().copied().collect())
            .unwrap_or_default()
    }

    /// Every buffered point of `level`, in no particular order (empty for a level out of range).
    pub fn points_unsorted(&self, level: usize) -> Vec<PointRecord> {
        let Some(l) = self.levels.get(level) else {
            return Vec::new();
        };
        let live = l.index.iter().filter(|&&i| i != super::level::EMPTY);
        live.flat_map(|&i| l.cells[i as usize].ring.iter().copied())
            .collect()
    }

    /// Log-odds of the cell (`None` when never observed, outside, or `level` out of range).
    pub fn log_odds(&self, level: usize, key: CellKey) -> Option<f32> {
        let l = self.levels.get(level)?;
        if !l.contains(key) {
            return None;
        }
        let v = l.log_odds[l.slot(key)];
        (!v.is_nan()).then_some(v)
    }

    /// Refreshes the surfels of all dirty cells.
    pub(super) fn refresh_surfels(&mut self) {
        let (min_points, min_eig) = (
            self.config.surfel_min_points,
            self.config.surfel_min_eigenvalue_m2,
        );
        self.levels
            .iter_mut()
            .for_each(|l| l.refresh_dirty(min_points, min_eig));
    }

    pub(super) fn cell(&self, level: usize, key: CellKey) -> Option<&Cell> {
        self.levels.get(level)?.cell(key)
    }

    /// Number of allocated cells (cells holding points) on `level`.
    pub fn allocated_cells(&self, level: usize) -> usize {
        self.levels.get(level).map_or(0, Level::live_cells)
    }

    /// `true` when no level holds a point or an observed cell.
    pub fn is_empty(&self) -> bool {
        self.levels
            .iter()
            .all(|l| l.live_cells() == 0 && l.log_odds.iter().all(|v| v.is_nan()))
    }

    /// Forgets all points and occupancy (keeps the window position) and accepts any next stamp.
    pub fn clear(&mut self) {
        self.levels.iter_mut().for_each(Level::clear);
        self.last_stamp = None;
    }

    /// Forgets points and occupancy of every cell (at every level) that intersects the
    /// axis-aligned box `[min, max]` (so slightly more than the box is cleared).
    pub fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        if !(min.iter().chain(max.iter()).all(|v| v.is_finite())) {
            return;
        }
        for l in &mut self.levels {
            let n = l.n as i32;
            let (lo, hi) = (l.key(min), l.key(max));
            let m = l.min_key;
            let r = |a: usize| lo[a].max(m[a])..=hi[a].min(m[a] + n - 1);
            for x in r(0) {
                for y in r(1) {
                    for z in r(2) {
                        l.clear_key([x, y, z]);
                    }
                }
            }
        }
    }

    /// Moves the map so it stays centred on `position`: each level shifts by whole cells (never
    /// rotates) once `position` is more than its shift step from the level's centre, touching
    /// only the cells that leave and enter. Cells entering a fine level are refilled from the
    /// next coarser level: its points that fall in them, its log-odds when it is free, and when
    /// it is occupied for the refilled cells that received points. Non-finite or absurdly far
    /// positions (beyond 2^28 cells) are ignored.
    pub fn recentre(&mut self, position: &Vector3<f64>) {
        if !position.iter().all(|v| v.is_finite()) {
            return;
        }
        for i in (0..self.levels.len()).rev() {
            let Some(new_min) = self.shifted_min(i, position) else {
                continue;
            };
            let old_min = self.levels[i].min_key;
            if self.levels[i].shift_to(new_min) && i + 1 < self.levels.len() {
                self.refill(i, old_min);
            }
        }
        self.refresh_surfels();
    }

    /// Spacing of the window centres of `level` in its cells: every finer level's window is
    /// aligned to the next coarser grid (a coarse cell is wholly inside or outside it).
    fn centre_step(&self, level: usize) -> f64 {
        if level + 1 < self.levels.len() {
            2.0
        } else {
            1.0
        }
    }

    fn shifted_min(&self, i: usize, position: &Vector3<f64>) -> Option<CellKey> {
        let l = &self.levels[i];
        let g = self.centre_step(i);
        let half = (l.n / 2) as i32;
        let q = position * l.inv_cell;
        if q.iter().any(|v| v.abs() > MAX_CENTRE_KEY) {
            return None;
        }
        let far = (0..3).any(|a| (q[a] - f64::from(l.min_key[a] + half)).abs() > g);
        far.then(|| {
            let c = |a: usize| ((q[a] / g).round() * g) as i32 - half;
            [c(0), c(1), c(2)]
        })
    }

    /// Refills the cells that entered level `fine` from the next coarser level. Both windows
    /// are aligned to the coarser grid, so the entering cells form whole coarse cells: each is
    /// visited once, from its first child (all keys even).
    fn refill(&mut self, fine: usize, old_min: CellKey) {
        let (lower, upper) = self.levels.split_at_mut(fine + 1);
        let (f, c) = (&mut lower[fine], &upper[0]);
        let cap = self.config.points_per_cell;
        let occ = &self.config.occupancy;
        let new_min = f.min_key;
        for_each_key_in_a_not_b(new_min, old_min, f.n, |k| {
            if (k[0] | k[1] | k[2]) & 1 != 0 {
                return;
            }
            let ck = [k[0] >> 1, k[1] >> 1, k[2] >> 1];
            if !c.contains(ck) {
                return;
            }
            let mut got_points = 0u8;
            if let Some(cell) = c.cell(ck) {
                // The coarse cell's points keep its side (their own views are not stored).
                let view = cell.mean_view();
                for r in cell.points_oldest_first() {
                    let kf = f.key(&r.position());
                    f.insert(kf, *r, &view, cap, 0);
                    got_points |= 1 << (((kf[0] & 1) << 2) | ((kf[1] & 1) << 1) | (kf[2] & 1));
                }
            }
            let lc = c.log_odds[c.slot(ck)];
            for child in 0..8u8 {
                let kf = [
                    k[0] + i32::from(child >> 2),
                    k[1] + i32::from((child >> 1) & 1),
                    k[2] + i32::from(child & 1),
                ];
                if lc < occ.free_below
                    || (lc > occ.occupied_above && got_points & (1 << child) != 0)
                {
                    let slot = f.slot(kf);
                    f.log_odds[slot] = lc;
                }
            }
        });
    }

    /// Heap and inline bytes held by the map: [`MapMemory::total`].
    pub fn memory_bytes(&self) -> usize {
        self.memory().total()
    }

    /// Bytes held by the map, by kind.
    pub fn memory(&self) -> MapMemory {
        let cells = self.levels.iter().map(|l| {
            let rings: usize = l.cells.iter().map(|c| c.ring.capacity()).sum();
            l.cells.capacity() * std::mem::size_of::<Cell>()
                + rings * std::mem::size_of::<PointRecord>()
        });
        let dense = self.levels.iter().map(|l| {
            (l.index.capacity() + l.log_odds.capacity() + l.free.capacity() + l.dirty.capacity())
                * 4
        });
        let ends = self.points.capacity() + self.free_ends.capacity();
        let arrivals: usize = self.arrivals.iter().map(|a| a.capacity() * 8).sum();
        MapMemory {
            cells: cells.sum(),
            dense: dense.sum(),
            scratch: self.scratch.memory_bytes()
                + ends * std::mem::size_of::<PreparedEnd>()
                + arrivals,
            slab_cells: self.levels.iter().map(|l| l.cells.len()).sum(),
        }
    }
}

/// Memory held by a [`MultiResMap`], by kind (bytes). Bounded by configuration: at most
/// `levels · N³` cells of `points_per_cell` points each, dense arrays of `levels · N³` slots,
/// and scratch proportional to the largest scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MapMemory {
    /// Cells (including recycled ones) and their point buffers.
    pub cells: usize,
    /// Dense per-level arrays: cell index, log-odds, free and dirty lists.
    pub dense: usize,
    /// Ray-casting and per-scan buffers.
    pub scratch: usize,
    /// Cells in the slabs (live and recycled).
    pub slab_cells: usize,
}

impl MapMemory {
    /// All of it.
    pub fn total(&self) -> usize {
        self.cells + self.dense + self.scratch + std::mem::size_of::<MultiResMap>()
    }

    /// Bytes of cell storage per cell in the slabs.
    pub fn bytes_per_cell(&self) -> usize {
        self.cells / self.slab_cells.max(1)
    }
}
