//! Occupancy update of one level by ray casting (log-odds, clamped).
//!
//! Per scan and level every cell is updated at most once: a *hit* if a return of the scan falls
//! in it, otherwise a *miss* if a ray crosses it (OctoMap's discrete update). Rays are cast from
//! the scan origin to the centre of each distinct end cell ([`CastMode::PerEndCell`]); casting one
//! ray per point to the same centres ([`CastMode::PerPoint`]) gives the same result, only slower.
//! A cell with a valid surfel is cleared only by a ray that passes within the configured
//! Mahalanobis distance of the surfel.

use nalgebra::Vector3;

use super::cell::CachedSurfel;
use super::level::{EMPTY, Level};
use super::raycast::walk;
use super::{CellKey, OccupancyConfig};

/// How rays are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CastMode {
    /// One ray per distinct end cell per level, to the end cell's centre (the default).
    PerEndCell,
    /// One ray per point, to its end cell's centre: the naive reference, same result.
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

/// The rays of one scan, in the world frame.
pub struct CastInput<'a> {
    /// The single ray origin.
    pub origin: Vector3<f64>,
    /// Returns (hits at their end).
    pub points: &'a [Vector3<f64>],
    /// Ends of no-return beams (no hit at their end).
    pub free_ends: &'a [Vector3<f64>],
}

/// Reusable per-level buffers.
#[derive(Clone, Debug, Default)]
pub struct CastScratch {
    hit_stamp: Vec<u32>,
    clear_stamp: Vec<u32>,
    stamp: u32,
    hits: Vec<u32>,
    clears: Vec<u32>,
    targets: Vec<(CellKey, Vector3<f64>)>,
    seen: KeySet,
}

impl CastScratch {
    fn begin(&mut self, slots: usize) {
        if self.hit_stamp.len() != slots || self.stamp == u32::MAX {
            self.hit_stamp = vec![0; slots];
            self.clear_stamp = vec![0; slots];
            self.stamp = 0;
        }
        self.stamp += 1;
        self.hits.clear();
        self.clears.clear();
        self.targets.clear();
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        (self.hit_stamp.capacity() + self.clear_stamp.capacity()) * 4
            + (self.hits.capacity() + self.clears.capacity()) * 4
            + self.targets.capacity() * std::mem::size_of::<(CellKey, Vector3<f64>)>()
            + self.seen.slots.capacity() * 8
    }
}

/// Updates the occupancy of `level` with one scan.
pub fn update_level(
    level: &mut Level,
    s: &mut CastScratch,
    input: &CastInput,
    cfg: &OccupancyConfig,
    mode: CastMode,
) -> LevelCastReport {
    s.begin(level.log_odds.len());
    mark_hits(level, s, input.points);
    collect_targets(level, s, input, mode);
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

fn mark_hits(level: &Level, s: &mut CastScratch, points: &[Vector3<f64>]) {
    for p in points {
        let k = level.key(p);
        if level.contains(k) {
            let slot = level.slot(k);
            if s.hit_stamp[slot] != s.stamp {
                s.hit_stamp[slot] = s.stamp;
                s.hits.push(slot as u32);
            }
        }
    }
}

fn collect_targets(level: &Level, s: &mut CastScratch, input: &CastInput, mode: CastMode) {
    let ko = level.key(&input.origin);
    let total = input.points.len() + input.free_ends.len();
    s.seen.reset(total);
    let ends = input.points.iter().map(|p| (p, true));
    let ends = ends.chain(input.free_ends.iter().map(|p| (p, false)));
    for (p, is_hit) in ends {
        let k = level.key(p);
        let target = match mode {
            CastMode::PerPointExact => *p,
            _ => level.centre(k),
        };
        if mode == CastMode::PerEndCell && !s.seen.insert(pack(k, ko, is_hit)) {
            continue;
        }
        s.targets.push((k, target));
    }
}

/// Packs a key relative to the origin's key (|offset| < 2^20 by validation) and the ray kind.
fn pack(k: CellKey, ko: CellKey, is_hit: bool) -> u64 {
    let c = |a: usize| (((k[a] - ko[a]) + (1 << 20)) as u64) & 0x1f_ffff;
    (c(0) << 43) | (c(1) << 22) | (c(2) << 1) | u64::from(is_hit)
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
    if i != EMPTY {
        let cell = &level.cells[i as usize];
        if let Some(surfel) = &cell.surfel
            && mahalanobis_sq_of_segment(surfel, origin, end) > thr_sq
        {
            return;
        }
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

/// A small open-addressing set of `u64` (never holding `u64::MAX`).
#[derive(Clone, Debug, Default)]
struct KeySet {
    slots: Vec<u64>,
}

impl KeySet {
    fn reset(&mut self, expected: usize) {
        let cap = (expected * 2).next_power_of_two().max(64);
        if self.slots.len() != cap {
            self.slots = vec![u64::MAX; cap];
        } else {
            self.slots.fill(u64::MAX);
        }
    }

    /// Inserts `v`; `true` if it was not present.
    #[inline]
    fn insert(&mut self, v: u64) -> bool {
        let mask = self.slots.len() - 1;
        let mut i = (v.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 20) as usize & mask;
        loop {
            match self.slots[i] {
                u64::MAX => {
                    self.slots[i] = v;
                    return true;
                }
                x if x == v => return false,
                _ => i = (i + 1) & mask,
            }
        }
    }
}
