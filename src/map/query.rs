//! Obstacle queries on a [`MapView`]: nearest obstacle and obstacles in a box.
//!
//! An *obstacle* is an effectively occupied cell (see [`MapView`]), taken as its whole cube.
//! Unknown and free space are not obstacles (optimistic semantics); callers that must treat
//! unknown space as unsafe check [`MapView::occupancy`] as well.

use nalgebra::Vector3;

use super::CellKey;
use super::view::{LevelView, MapView, Unknown};

/// The nearest obstacle to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// Distance from the query point to the obstacle's cube (0 inside it) (m).
    pub distance: f64,
    /// The closest point of the obstacle's cube (world frame).
    pub point: Vector3<f64>,
    /// The level of the obstacle's cell.
    pub level: usize,
}

/// An occupied cell returned by [`MapView::obstacles_in_box`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// The level.
    pub level: usize,
    /// The cell's key at that level.
    pub key: CellKey,
    /// Centre of the cell (world frame).
    pub centre: Vector3<f64>,
    /// Edge of the cell (m).
    pub size: f64,
    /// Log-odds of the cell.
    pub log_odds: f32,
}

/// Calls `f(key)` for every effectively occupied cell of `l` with keys in `lo..=hi`, column by
/// column, skipping columns for which `skip(x, y)` is true.
#[inline]
pub(super) fn for_each_occupied(
    l: &LevelView,
    range: (CellKey, CellKey),
    skip: impl FnMut(i32, i32) -> bool,
    f: impl FnMut(CellKey),
) {
    for_each_blocking(l, range, Unknown::Free, skip, f);
}

/// [`for_each_occupied`] over the cells that block under `unknown` (occupied, or also unknown).
pub(super) fn for_each_blocking(
    l: &LevelView,
    (lo, hi): (CellKey, CellKey),
    unknown: Unknown,
    mut skip: impl FnMut(i32, i32) -> bool,
    mut f: impl FnMut(CellKey),
) {
    let zmask = l.z_mask(lo[2], hi[2]);
    for x in lo[0]..=hi[0] {
        for y in lo[1]..=hi[1] {
            let mut bits = l.blocking_word(l.column(x, y), unknown) & zmask;
            if bits == 0 || skip(x, y) {
                continue;
            }
            while bits != 0 {
                let z = l.z_key(bits.trailing_zeros());
                bits &= bits - 1;
                f([x, y, z]);
            }
        }
    }
}

/// Closest point of the cube `[lo, hi]` to `p`.
#[inline]
pub(super) fn closest_on_cube(
    p: &Vector3<f64>,
    (lo, hi): (Vector3<f64>, Vector3<f64>),
) -> Vector3<f64> {
    Vector3::new(
        p.x.clamp(lo.x, hi.x),
        p.y.clamp(lo.y, hi.y),
        p.z.clamp(lo.z, hi.z),
    )
}

impl MapView {
    /// The obstacle closest to `p` within `radius` (m), over all levels; `None` when there is
    /// none (also for non-finite input). `p` may lie outside the map: obstacles inside it
    /// within `radius` are still found. Ties go to the finer level.
    pub fn nearest_obstacle(&self, p: &Vector3<f64>, radius: f64) -> Option<Nearest> {
        if !(p.iter().all(|v| v.is_finite()) && radius.is_finite() && radius >= 0.0) {
            return None;
        }
        let mut best: Option<Nearest> = None;
        for (level, l) in self.levels.iter().enumerate() {
            let bound = best.map_or(radius, |b| b.distance);
            if level > 0 && inside_margin(&self.levels[level - 1], p, bound) {
                break;
            }
            nearest_in_level(l, level, p, bound, &mut best);
        }
        best
    }

    /// [`MapView::nearest_obstacle`] for many points.
    pub fn nearest_obstacle_batch(
        &self,
        points: &[Vector3<f64>],
        radius: f64,
    ) -> Vec<Option<Nearest>> {
        points
            .iter()
            .map(|p| self.nearest_obstacle(p, radius))
            .collect()
    }

    /// Obstacles whose cells intersect the box `[min, max]`, sorted by level then key
    /// (x, y, z), at most `max_results` of them (the first in that order).
    pub fn obstacles_in_box(
        &self,
        min: &Vector3<f64>,
        max: &Vector3<f64>,
        max_results: usize,
    ) -> Vec<Obstacle> {
        let mut out = Vec::new();
        if !min.iter().chain(max.iter()).all(|v| v.is_finite()) {
            return out;
        }
        for (level, l) in self.levels.iter().enumerate() {
            let Some(range) = l.key_range(min, max) else {
                continue;
            };
            for_each_occupied(
                l,
                range,
                |_, _| false,
                |key| {
                    let (lo, hi) = l.cube(key);
                    out.push(Obstacle {
                        level,
                        key,
                        centre: (lo + hi) * 0.5,
                        size: l.cell_size,
                        log_odds: l.log_odds[l.slot(key)],
                    });
                },
            );
        }
        out.sort_unstable_by_key(|o| (o.level, o.key));
        out.truncate(max_results);
        out
    }
}

/// Whether the ball `(p, r)` lies strictly inside the window of `l` (so no coarser obstacle,
/// all of which lie outside it, can be closer than `r`).
fn inside_margin(l: &LevelView, p: &Vector3<f64>, r: f64) -> bool {
    let (lo, hi) = l.bounds();
    (0..3).all(|a| p[a] - r > lo[a] && p[a] + r < hi[a])
}

/// Updates `best` with the obstacles of one level within `bound` of `p`, scanning columns in
/// rings of growing Chebyshev distance and stopping once a ring cannot be closer.
fn nearest_in_level(
    l: &LevelView,
    level: usize,
    p: &Vector3<f64>,
    bound: f64,
    best: &mut Option<Nearest>,
) {
    let r = Vector3::repeat(bound);
    let Some((lo, hi)) = l.key_range(&(p - r), &(p + r)) else {
        return;
    };
    let c = l.key(p);
    let (cx, cy) = (c[0].clamp(lo[0], hi[0]), c[1].clamp(lo[1], hi[1]));
    let zmask = l.z_mask(lo[2], hi[2]);
    let max_ring = (cx - lo[0]).max(hi[0] - cx).max(cy - lo[1]).max(hi[1] - cy);
    let s = l.cell_size;
    for ring in 0..=max_ring {
        let limit = best.map_or(bound, |b| b.distance);
        let ring_min = (f64::from(ring - 1) * s).max(0.0);
        if ring_min > limit {
            break;
        }
        for_each_ring_column(cx, cy, ring, (lo, hi), |x, y| {
            let mut bits = l.occupied[l.column(x, y)] & zmask;
            while bits != 0 {
                let key = [x, y, l.z_key(bits.trailing_zeros())];
                bits &= bits - 1;
                let q = closest_on_cube(p, l.cube(key));
                let d = (q - p).norm();
                let limit = best.map_or(bound, |b| b.distance);
                if d < limit || (d <= bound && best.is_none()) {
                    *best = Some(Nearest {
                        distance: d,
                        point: q,
                        level,
                    });
                }
            }
        });
    }
}

/// Calls `f(x, y)` for the columns at Chebyshev distance `ring` from `(cx, cy)` within the range.
#[inline]
fn for_each_ring_column(
    cx: i32,
    cy: i32,
    ring: i32,
    (lo, hi): (CellKey, CellKey),
    mut f: impl FnMut(i32, i32),
) {
    let inx = |x: i32| x >= lo[0] && x <= hi[0];
    let iny = |y: i32| y >= lo[1] && y <= hi[1];
    if ring == 0 {
        f(cx, cy);
        return;
    }
    for y in [cy - ring, cy + ring] {
        if iny(y) {
            for x in (cx - ring).max(lo[0])..=(cx + ring).min(hi[0]) {
                f(x, y);
            }
        }
    }
    for x in [cx - ring, cx + ring] {
        if inx(x) {
            for y in (cy - ring + 1).max(lo[1])..=(cy + ring - 1).min(hi[1]) {
                f(x, y);
            }
        }
    }
}
