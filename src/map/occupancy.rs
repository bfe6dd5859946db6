//! Occupancy update of one level by ray casting (log-odds, clamped).
//!
//! Per scan and level every cell is updated at most once: a *hit* if a return of the scan falls
//! in it, otherwise a *miss* if a ray crosses it (OctoMap's discrete update). A ray goes from
//! the scan origin to the centre of its end's cell at the finest level holding the end (at the
//! coarsest level for ends beyond the map): inside a level's window that is the level's own
//! cell; beyond it the coarser quantisation is the price of casting few rays. One ray is cast
//! per distinct target ([`CastMode::PerEndCell`]); one per point to the same targets
//! ([`CastMode::PerPoint`]) gives the same result, only slower. A cell with a valid surfel is
//! cleared only by a ray that passes within the configured Mahalanobis distance of the surfel.

use nalgebra::Vector3;

use super::cell::CachedSurfel;
use super::keyset::KeySet;
use super::level::{EMPTY, Level};
use super::raycast::walk;
use super::{CellKey, OccupancyConfig};
use crate::math::grid::{cell_centre, key_of};

/// How rays are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CastMode {
    /// One ray per distinct target cell per level (the default).
    PerEndCell,
    /// One ray per point, to the same targets: the naive reference, same result.
    PerPoint,
    /// One ray per point, to the point itself: the exact-geometry reference.
    PerPointExact,
}

/// What one level's update did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LevelCastReport {
    /// Rays cast.
    pub rays: usize,
    /// Cells updated as hit.
    pub hits: usize,
    /// Cells updated as miss.
    pub misses: usize,
}

/// A ray end with its keys: the level-0 key (coarser keys are `key0 >> level`) and the finest
/// level whose window holds it (the number of levels when none does).
#[derive(Clone, Copy, Debug)]
pub struct PreparedEnd {
    /// Position (world frame).
    pub p: Vector3<f64>,
    /// Key at level 0.
    pub key0: CellKey,
    /// Finest level holding it, or L.
    pub level: u8,
}

/// The key of level `j` from the level-0 key (cell edges double per level).
#[inline]
pub fn coarser(k: CellKey, j: usize) -> CellKey {
    [k[0] >> j, k[1] >> j, k[2] >> j]
}

/// Shared buffers (all levels have N³ slots).
#[derive(Clone, Debug, Default)]
pub struct CastScratch {
    stamp: u32,
    hit_stamp: Vec<u32>,
    clear_stamp: Vec<u32>,
    /// Per level: targets already queued by the current cast.
    target_stamp: Vec<Vec<u32>>,
    hits: Vec<u32>,
    clears: Vec<u32>,
    targets: Vec<(CellKey, Vector3<f64>)>,
    beyond: KeySet,
}

impl CastScratch {
    fn begin(&mut self, levels: usize, slots: usize) {
        if self.hit_stamp.len() != slots
            || self.target_stamp.len() != levels
            || self.stamp == u32::MAX
        {
            self.hit_stamp = vec![0; slots];
            self.clear_stamp = vec![0; slots];
            self.target_stamp = vec![vec![0; slots]; levels];
            self.stamp = 0;
        }
        self.stamp += 1;
        self.hits.clear();
        self.clears.clear();
        self.targets.clear();
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        let stamps: usize = self.target_stamp.iter().map(Vec::capacity).sum();
        (self.hit_stamp.capacity() + self.clear_stamp.capacity() + stamps) * 4
            + (self.hits.capacity() + self.clears.capacity()) * 4
            + self.targets.capacity() * std::mem::size_of::<(CellKey, Vector3<f64>)>()
            + self.beyond.memory_bytes()
    }
}

/// The rays of one scan.
pub struct CastInput<'a> {
    /// The single ray origin (world frame).
    pub origin: Vector3<f64>,
    /// Returns (a hit at their end).
    pub points: &'a [PreparedEnd],
    /// Ends of no-return beams (no hit).
    pub free_ends: &'a [PreparedEnd],
    /// Cell edge of every level (m).
    pub cell_sizes: &'a [f64],
}

/// Updates the occupancy of level `i` with one scan.
pub fn update_level(
    level: &mut Level,
    i: usize,
    s: &mut CastScratch,
    input: &CastInput,
    cfg: &OccupancyConfig,
    mode: CastMode,
) -> LevelCastReport {
    s.begin(input.cell_sizes.len(), level.log_odds.len());
    collect_targets(level, i, s, input, mode);
    let a = input.origin * level.inv_cell;
    let thr_sq = cfg.surfel_clearing_mahalanobis * cfg.surfel_clearing_mahalanobis;
    let targets = std::mem::take(&mut s.targets);
    for (stop, end) in &targets {
        let b = end * level.inv_cell;
        walk(level.min_key, level.n, &a, &b, *stop, |k| {
            consider_clearing(level, s, k, &input.origin, end, thr_sq)
        });
    }
    let rays = targets.len();
    s.targets = targets;
    apply(level, s, cfg);
    LevelCastReport {
        rays,
        hits: s.hits.len(),
        misses: s.clears.len(),
    }
}

fn collect_targets(
    level: &Level,
    i: usize,
    s: &mut CastScratch,
    input: &CastInput,
    mode: CastMode,
) {
    let dedupe = mode == CastMode::PerEndCell;
    let coarsest = input.cell_sizes.len() - 1;
    let ko = coarser(key_of(&input.origin, 1.0 / input.cell_sizes[0]), coarsest);
    let ends = input.points.iter().chain(input.free_ends);
    let beyond = ends.filter(|e| e.level as usize > coarsest).count();
    s.beyond.reset(if dedupe { beyond } else { 0 });
    let ends = input.points.iter().map(|e| (e, true));
    for (e, is_hit) in ends.chain(input.free_ends.iter().map(|e| (e, false))) {
        let a = e.level as usize;
        // The target cell: the end's own cell at level i inside the window, else its cell at
        // the finest level holding it (the coarsest beyond the map).
        let j = a.max(i).min(coarsest);
        let kj = coarser(e.key0, j);
        if is_hit && a <= i {
            let slot = level.slot(kj);
            if std::mem::replace(&mut s.hit_stamp[slot], s.stamp) != s.stamp {
                s.hits.push(slot as u32);
            }
        }
        let fresh = if !dedupe {
            true
        } else if a > coarsest {
            s.beyond.insert(pack(kj, ko))
        } else {
            let slot = level.slot(kj);
            std::mem::replace(&mut s.target_stamp[j][slot], s.stamp) != s.stamp
        };
        if fresh {
            let target = match mode {
                CastMode::PerPointExact => e.p,
                _ => cell_centre(kj, input.cell_sizes[j]),
            };
            s.targets.push((key_of(&target, level.inv_cell), target));
        }
    }
}

/// Packs a key relative to the origin's key (|offset| < 2^20 by validation).
fn pack(k: CellKey, ko: CellKey) -> u64 {
    let c = |a: usize| (((k[a] - ko[a]) + (1 << 20)) as u64) & 0x1f_ffff;
    (c(0) << 42) | (c(1) << 21) | c(2)
}

#[inline]
fn consider_clearing(
    level: &Level,
    s: &mut CastScratch,
    k: CellKey,
    origin: &Vector3<f64>,
    end: &Vector3<f64>,
    thr_sq: f64,
) {
    let slot = level.slot(k);
    if s.clear_stamp[slot] == s.stamp || s.hit_stamp[slot] == s.stamp {
        return;
    }
    let i = level.index[slot];
    if i != EMPTY
        && let Some(surfel) = &level.cells[i as usize].surfel
        && mahalanobis_sq_of_segment(surfel, origin, end) > thr_sq
    {
        return;
    }
    s.clear_stamp[slot] = s.stamp;
    s.clears.push(slot as u32);
}

/// Smallest squared Mahalanobis distance of the segment `a → b` to the surfel.
pub fn mahalanobis_sq_of_segment(s: &CachedSurfel, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let w = &s.information;
    let d = b - a;
    let r = a - s.surfel.mean;
    let wd = w * d;
    let dwd = d.dot(&wd);
    let t = if dwd > 0.0 {
        (-r.dot(&wd) / dwd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = r + d * t;
    x.dot(&(w * x))
}

fn apply(level: &mut Level, s: &CastScratch, cfg: &OccupancyConfig) {
    let upd = |l: f32, delta: f32| {
        let base = if l.is_nan() { 0.0 } else { l };
        (base + delta).clamp(cfg.clamp_min, cfg.clamp_max)
    };
    for &slot in &s.hits {
        let l = &mut level.log_odds[slot as usize];
        *l = upd(*l, cfg.hit);
    }
    for &slot in &s.clears {
        let l = &mut level.log_odds[slot as usize];
        *l = upd(*l, cfg.miss);
    }
}
