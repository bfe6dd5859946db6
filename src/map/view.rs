//! [`MapView`]: an immutable snapshot of the map's occupancy for queries.
//!
//! The view copies each level's dense log-odds array and derives a bitmap of *effective*
//! occupied cells: occupied, and not inside the next finer level's window (which is aligned to
//! this level's cells, so a cell is wholly inside or outside it). Together the levels form one
//! map: at a point, the finest level whose window contains it is authoritative.

use std::ops::Deref;

use nalgebra::Vector3;

use super::level::Level;
use super::window::Window;
use super::{CellKey, MultiResMap};

/// Occupancy state of a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OccupancyState {
    /// Log-odds above `occupied_above`.
    Occupied,
    /// Log-odds below `free_below`.
    Free,
    /// Never observed, or in between the thresholds.
    Unknown,
    /// Outside every level's window.
    Outside,
}

/// The answer of [`MapView::occupancy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occupancy {
    /// The state.
    pub state: OccupancyState,
    /// Log-odds of the cell (`None` when never observed or outside).
    pub log_odds: Option<f32>,
    /// The level that answered (`None` when outside).
    pub level: Option<usize>,
}

impl Occupancy {
    /// The answer outside every window.
    pub const OUTSIDE: Self = Self {
        state: OccupancyState::Outside,
        log_odds: None,
        level: None,
    };
}

/// One level of a view.
#[derive(Clone, Debug)]
pub(super) struct LevelView {
    /// The level's window (the view derefs to it).
    pub window: Window,
    pub log_odds: Vec<f32>,
    /// Per column (x slot, y slot): bit z slot set when the cell is effectively occupied.
    pub occupied: Vec<u64>,
    /// The same for effectively unknown cells (never observed, or between the thresholds).
    pub unknown: Vec<u64>,
}

/// How a ray or path query counts space that is unknown (or outside the map).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Unknown {
    /// Unknown space is free (optimistic, the default).
    #[default]
    Free,
    /// Unknown space, and space outside the map, is an obstacle (conservative).
    Occupied,
}

/// An immutable, `Send + Sync` snapshot of the map's occupancy; every query is in the world
/// frame and answers points outside the map instead of panicking.
#[derive(Clone, Debug)]
pub struct MapView {
    pub(super) levels: Vec<LevelView>,
    pub(super) occupied_above: f32,
    pub(super) free_below: f32,
    /// Stamp of the last integrated scan (s).
    pub stamp_secs: Option<f64>,
}

impl Deref for LevelView {
    type Target = Window;
    fn deref(&self) -> &Window {
        &self.window
    }
}

impl LevelView {
    fn new(l: &Level, finer: Option<&Level>, occupied_above: f32, free_below: f32) -> Self {
        let inner = finer.map(|f| f.min_key.map(|k| k >> 1));
        let n = l.n;
        let mut v = Self {
            window: l.window.clone(),
            log_odds: l.log_odds.clone(),
            occupied: vec![0; n * n],
            unknown: vec![0; n * n],
        };
        for (col, chunk) in v.log_odds.chunks_exact(n).enumerate() {
            let (mut occupied, mut unknown) = (0u64, 0u64);
            for (z, &lo) in chunk.iter().enumerate() {
                occupied |= u64::from(lo > occupied_above) << z;
                // NaN (never observed) compares false on both sides.
                unknown |= u64::from(!(lo > occupied_above || lo < free_below)) << z;
            }
            v.occupied[col] = occupied;
            v.unknown[col] = unknown;
        }
        // The finer level's window in this level's keys: `[lo, lo + N/2)` per axis.
        if let Some(inner) = inner {
            v.mask_inner(inner);
        }
        v
    }

    /// Clears the bits of cells covered by the finer level (it answers for them).
    fn mask_inner(&mut self, lo: CellKey) {
        let half = (self.n / 2) as i32;
        let zmask = self.z_mask(lo[2], lo[2] + half - 1);
        for x in lo[0]..lo[0] + half {
            for y in lo[1]..lo[1] + half {
                let col = self.column(x, y);
                self.occupied[col] &= !zmask;
                self.unknown[col] &= !zmask;
            }
        }
    }

    /// Index of the column of keys `(x, y)` in `occupied`.
    #[inline]
    pub fn column(&self, x: i32, y: i32) -> usize {
        let m = (self.n - 1) as i32;
        (((x & m) as usize) << self.bits) | (y & m) as usize
    }

    /// Bits of the z keys `lo..=hi` (inside the window, `hi - lo < N`) in a column word.
    #[inline]
    pub fn z_mask(&self, lo: i32, hi: i32) -> u64 {
        let n = self.n as u32;
        let len = (hi - lo + 1) as u32;
        let full = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        let m = if len >= 64 {
            u64::MAX
        } else {
            (1u64 << len) - 1
        };
        let s = (lo & (self.n as i32 - 1)) as u32;
        if n == 64 {
            m.rotate_left(s)
        } else if s == 0 {
            m & full
        } else {
            ((m << s) | (m >> (n - s))) & full
        }
    }

    /// The key in the window whose z slot is `slot`.
    #[inline]
    pub fn z_key(&self, slot: u32) -> i32 {
        let m = self.n as i32 - 1;
        let lo = self.min_key[2];
        lo + ((slot as i32 - lo) & m)
    }

    /// The column word of cells that block under `unknown`: occupied, and unknown ones too.
    #[inline]
    pub fn blocking_word(&self, col: usize, unknown: Unknown) -> u64 {
        match unknown {
            Unknown::Free => self.occupied[col],
            Unknown::Occupied => self.occupied[col] | self.unknown[col],
        }
    }

    /// Whether the cell `key` (inside the window) blocks under `unknown`. Cells that a finer
    /// level answers for never block here.
    #[inline]
    pub fn is_blocking(&self, key: CellKey, unknown: Unknown) -> bool {
        let m = self.n as i32 - 1;
        (self.blocking_word(self.column(key[0], key[1]), unknown) >> (key[2] & m)) & 1 == 1
    }
}

impl MultiResMap {
    /// An immutable snapshot for queries (copies the dense occupancy arrays; no points).
    pub fn view(&self) -> MapView {
        let occ = &self.config.occupancy;
        let levels = (0..self.levels.len())
            .map(|i| {
                let finer = i.checked_sub(1).map(|f| &self.levels[f]);
                LevelView::new(&self.levels[i], finer, occ.occupied_above, occ.free_below)
            })
            .collect();
        MapView {
            levels,
            occupied_above: occ.occupied_above,
            free_below: occ.free_below,
            stamp_secs: self.last_stamp,
        }
    }
}

impl MapView {
    /// Number of levels.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// The finest level whose window contains `p`, if any.
    pub fn level_at(&self, p: &Vector3<f64>) -> Option<usize> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.levels.iter().position(|l| l.contains(l.key(p)))
    }

    /// Occupancy at `p`, answered by the finest level whose window contains it. Unknown: never
    /// observed, or log-odds between the thresholds. Outside: no window contains `p` (or `p` is
    /// not finite).
    pub fn occupancy(&self, p: &Vector3<f64>) -> Occupancy {
        match self.level_at(p) {
            Some(level) => self.occupancy_inside(p, level),
            None => Occupancy::OUTSIDE,
        }
    }

    /// Occupancy at `p` on `level` (outside when that level's window does not contain `p`, or
    /// the level does not exist).
    pub fn occupancy_on_level(&self, p: &Vector3<f64>, level: usize) -> Occupancy {
        let inside = |l: &LevelView| p.iter().all(|v| v.is_finite()) && l.contains(l.key(p));
        match self.levels.get(level) {
            Some(l) if inside(l) => self.occupancy_inside(p, level),
            _ => Occupancy::OUTSIDE,
        }
    }

    /// Occupancy at `p`, which `level`'s window contains.
    #[inline]
    fn occupancy_inside(&self, p: &Vector3<f64>, level: usize) -> Occupancy {
        let l = &self.levels[level];
        let v = l.log_odds[l.slot(l.key(p))];
        let state = if v > self.occupied_above {
            OccupancyState::Occupied
        } else if v < self.free_below {
            OccupancyState::Free
        } else {
            OccupancyState::Unknown
        };
        Occupancy {
            state,
            log_odds: (!v.is_nan()).then_some(v),
            level: Some(level),
        }
    }

    /// [`MapView::occupancy`] for many points.
    pub fn occupancy_batch(&self, points: &[Vector3<f64>]) -> Vec<Occupancy> {
        points.iter().map(|p| self.occupancy(p)).collect()
    }

    /// World bounds `(min, max)` of `level`'s window (`None` for a level out of range).
    pub fn level_bounds(&self, level: usize) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.levels.get(level).map(|l| l.bounds())
    }

    /// The cells `level` answers for that are occupied (not those inside the next finer
    /// window, which answers for them), with their log-odds, sorted by key; empty for a level
    /// out of range.
    pub fn occupied_on_level(&self, level: usize) -> Vec<(CellKey, f32)> {
        let Some(l) = self.levels.get(level) else {
            return Vec::new();
        };
        let n = l.n as i32;
        let [kx, ky, kz] = l.min_key;
        let mut cells = Vec::new();
        for x in kx..kx + n {
            for y in ky..ky + n {
                let word = l.occupied[l.column(x, y)];
                if word == 0 {
                    continue;
                }
                for z in kz..kz + n {
                    if (word >> (z & (n - 1))) & 1 == 1 {
                        cells.push(([x, y, z], l.log_odds[l.slot([x, y, z])]));
                    }
                }
            }
        }
        cells
    }

    /// Heap bytes of the snapshot.
    pub fn memory_bytes(&self) -> usize {
        self.levels
            .iter()
            .map(|l| l.log_odds.capacity() * 4 + l.occupied.capacity() * 8)
            .sum()
    }
}
