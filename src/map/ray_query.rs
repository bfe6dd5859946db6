//! Ray and path queries on a [`MapView`] (obstacles as in [`super::query`]: effectively
//! occupied cells; unknown space, and space outside the map, is an obstacle only under
//! [`Unknown::Occupied`]).

use nalgebra::Vector3;

use super::query::{closest_on_cube, for_each_blocking};
use super::raycast::first_cell;
use super::view::{LevelView, MapView, OccupancyState, Unknown};

/// The first obstacle along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance from the origin to where the ray enters the obstacle's cell (m).
    pub distance: f64,
    /// That entry point (world frame).
    pub point: Vector3<f64>,
    /// The level of the obstacle's cell.
    pub level: usize,
    /// What stopped the ray: an occupied cell, or under [`Unknown::Occupied`] an unknown cell
    /// or the edge of the map (`Outside`).
    pub state: OccupancyState,
}

/// The answer of [`MapView::check_path`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathCheck {
    /// No point of the path comes within the radius of an obstacle.
    Clear,
    /// The first point of the path within the radius of an obstacle.
    Collision {
        /// Index of the segment `waypoints[segment] → waypoints[segment + 1]` (0 for a
        /// single waypoint).
        segment: usize,
        /// The first colliding point of the path (world frame).
        point: Vector3<f64>,
        /// Path length from the first waypoint to `point` (m).
        distance: f64,
    },
}

/// Bisection steps for the first contact of a segment with an inflated cube (2^-48 of it).
const CONTACT_STEPS: usize = 48;

impl MapView {
    /// The first obstacle along the ray `origin + t·dir`, `0 ≤ t ≤ max_range` (`dir` need not be
    /// unit; distances are in metres along it). At each point the finest level whose window
    /// holds it answers; the ray ends where it leaves the map. `None`: no obstacle, or
    /// non-finite or zero input. Unknown space is free ([`MapView::raycast_with`] for the
    /// conservative policy).
    pub fn raycast(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
    ) -> Option<RayHit> {
        self.raycast_with(origin, dir, max_range, Unknown::Free)
    }

    /// [`MapView::raycast`] with a policy for unknown space. Under [`Unknown::Occupied`] an
    /// unknown cell stops the ray like an occupied one, and so does leaving the map (the hit is
    /// where the ray leaves it, reported on the coarsest level).
    pub fn raycast_with(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        unknown: Unknown,
    ) -> Option<RayHit> {
        let norm = dir.norm();
        let finite = origin.iter().chain(dir.iter()).all(|v| v.is_finite());
        if !(finite && norm > 0.0 && max_range.is_finite() && max_range >= 0.0) {
            return None;
        }
        let d = dir / norm;
        let mut cuts = vec![0.0, max_range];
        for l in &self.levels {
            let (lo, hi) = l.bounds();
            if let Some((a, b)) = slab(origin, &d, &lo, &hi, max_range) {
                cuts.extend([a, b]);
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        for w in cuts.windows(2) {
            let (t0, t1) = (w[0], w[1]);
            let Some(level) = self.level_at(&(origin + d * (0.5 * (t0 + t1)))) else {
                if unknown == Unknown::Occupied && t1 > t0 {
                    return Some(RayHit {
                        distance: t0,
                        point: origin + d * t0,
                        level: self.levels.len().saturating_sub(1),
                        state: OccupancyState::Outside,
                    });
                }
                continue;
            };
            let l = &self.levels[level];
            if let Some(hit) = hit_in_piece(l, level, origin, &d, (t0, t1), unknown) {
                return Some(hit);
            }
        }
        None
    }

    /// [`MapView::raycast`] for many rays `(origin, dir)`.
    pub fn raycast_batch(
        &self,
        rays: &[(Vector3<f64>, Vector3<f64>)],
        max_range: f64,
    ) -> Vec<Option<RayHit>> {
        self.raycast_batch_with(rays, max_range, Unknown::Free)
    }

    /// [`MapView::raycast_with`] for many rays `(origin, dir)`.
    pub fn raycast_batch_with(
        &self,
        rays: &[(Vector3<f64>, Vector3<f64>)],
        max_range: f64,
        unknown: Unknown,
    ) -> Vec<Option<RayHit>> {
        rays.iter()
            .map(|(o, d)| self.raycast_with(o, d, max_range, unknown))
            .collect()
    }

    /// The first point of the polyline `waypoints` that comes within `radius` of an obstacle
    /// (a swept sphere). Empty or non-finite input is [`PathCheck::Clear`]. Unknown space is free
    /// ([`MapView::check_path_with`] for the conservative policy).
    pub fn check_path(&self, waypoints: &[Vector3<f64>], radius: f64) -> PathCheck {
        self.check_path_with(waypoints, radius, Unknown::Free)
    }

    /// [`MapView::check_path`] with a policy for unknown space. Under [`Unknown::Occupied`] the
    /// sphere also collides with unknown cells and with the outside of the map (it must stay
    /// `radius` inside the coarsest window).
    pub fn check_path_with(
        &self,
        waypoints: &[Vector3<f64>],
        radius: f64,
        unknown: Unknown,
    ) -> PathCheck {
        let finite = waypoints.iter().all(|w| w.iter().all(|v| v.is_finite()));
        if !(finite && radius.is_finite() && radius >= 0.0) || waypoints.is_empty() {
            return PathCheck::Clear;
        }
        let single = [waypoints[0], waypoints[0]];
        let pairs: &[Vector3<f64>] = if waypoints.len() == 1 {
            &single
        } else {
            waypoints
        };
        let mut travelled = 0.0;
        for (segment, w) in pairs.windows(2).enumerate() {
            if let Some(t) = self.first_contact_on_segment(&w[0], &w[1], radius, unknown) {
                let point = w[0] + (w[1] - w[0]) * t;
                let distance = travelled + (point - w[0]).norm();
                return PathCheck::Collision {
                    segment,
                    point,
                    distance,
                };
            }
            travelled += (w[1] - w[0]).norm();
        }
        PathCheck::Clear
    }

    /// [`MapView::check_path`] for many paths with one radius.
    pub fn check_path_batch(&self, paths: &[Vec<Vector3<f64>>], radius: f64) -> Vec<PathCheck> {
        self.check_path_batch_with(paths, radius, Unknown::Free)
    }

    /// [`MapView::check_path_with`] for many paths with one radius.
    pub fn check_path_batch_with(
        &self,
        paths: &[Vec<Vector3<f64>>],
        radius: f64,
        unknown: Unknown,
    ) -> Vec<PathCheck> {
        paths
            .iter()
            .map(|p| self.check_path_with(p, radius, unknown))
            .collect()
    }

    /// Smallest `t ∈ [0, 1]` with `a + t(b − a)` within `radius` of an obstacle (or, under
    /// [`Unknown::Occupied`], of unknown space or the map's edge).
    fn first_contact_on_segment(
        &self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        radius: f64,
        unknown: Unknown,
    ) -> Option<f64> {
        let leaves = match unknown {
            Unknown::Free => None,
            Unknown::Occupied => self.leaves_map(a, b, radius),
        };
        // Obstacles lie inside the coarsest window: search only the piece of the segment within
        // `radius` of it, so that the search's resolution is the map's, not the segment's (a
        // segment of 10^21 m otherwise steps over a wall).
        let (lo, hi) = self.levels.last()?.bounds();
        let r = Vector3::repeat(radius);
        let d = b - a;
        let Some((t0, t1)) = slab(a, &d, &(lo - r), &(hi + r), 1.0) else {
            return leaves;
        };
        let (a, b) = (a + d * t0, a + d * t1);
        let on_piece = self.first_contact_on_piece(&a, &b, radius, unknown);
        let contact = on_piece.map(|u| t0 + u * (t1 - t0));
        match (leaves, contact) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, y) => x.or(y),
        }
    }

    /// Smallest `t ∈ [0, 1]` with `a + t(b − a)` within `radius` of a blocking cell.
    fn first_contact_on_piece(
        &self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        radius: f64,
        unknown: Unknown,
    ) -> Option<f64> {
        let r = Vector3::repeat(radius);
        let (min, max) = (a.inf(b) - r, a.sup(b) + r);
        let mut best: Option<f64> = None;
        for l in &self.levels {
            let Some(range) = l.key_range(&min, &max) else {
                continue;
            };
            let half_diag = 0.5 * 3f64.sqrt() * l.cell_size;
            for_each_blocking(
                l,
                range,
                unknown,
                |_, _| false,
                |key| {
                    let cube = l.cube(key);
                    let centre = (cube.0 + cube.1) * 0.5;
                    if point_segment_distance(&centre, a, b) > radius + half_diag {
                        return;
                    }
                    let upto = best.unwrap_or(1.0);
                    if let Some(t) = first_contact(a, b, cube, radius, upto) {
                        best = Some(best.map_or(t, |x| x.min(t)));
                    }
                },
            );
        }
        best
    }

    /// Smallest `t ∈ [0, 1]` where the sphere of `radius` at `a + t(b − a)` reaches outside the
    /// coarsest window (the whole map), if it does.
    fn leaves_map(&self, a: &Vector3<f64>, b: &Vector3<f64>, radius: f64) -> Option<f64> {
        let (lo, hi) = self.levels.last()?.bounds();
        let r = Vector3::repeat(radius);
        let (lo, hi) = (lo + r, hi - r);
        if (0..3).any(|k| lo[k] > hi[k]) {
            return Some(0.0); // the sphere is wider than the map
        }
        // The part of the segment inside the shrunk box; a box is convex, so once out, out.
        match slab(a, &(b - a), &lo, &hi, 1.0) {
            Some((t0, t1)) if t0 <= 0.0 => (t1 < 1.0).then_some(t1),
            _ => Some(0.0),
        }
    }
}

/// The parameter interval `[t0, t1] ⊂ [0, t_max]` of `o + t·d` inside the box `[lo, hi]`.
fn slab(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
    t_max: f64,
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, t_max);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] >= hi[a] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 < t1).then_some((t0, t1))
}

/// The first blocking cell of `l` on the piece `t0..t1` of the ray.
fn hit_in_piece(
    l: &LevelView,
    level: usize,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    (t0, t1): (f64, f64),
    unknown: Unknown,
) -> Option<RayHit> {
    let a = (o + d * t0) * l.inv_cell;
    let b = (o + d * t1) * l.inv_cell;
    let (key, u) = first_cell(l.min_key, l.n, &a, &b, |k| l.is_blocking(k, unknown))?;
    let distance = t0 + u * (t1 - t0);
    Some(RayHit {
        distance,
        point: o + d * distance,
        level,
        state: if l.is_blocking(key, Unknown::Free) {
            OccupancyState::Occupied
        } else {
            OccupancyState::Unknown
        },
    })
}

fn point_segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = b - a;
    let len_sq = d.norm_squared();
    let t = if len_sq > 0.0 {
        ((p - a).dot(&d) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm()
}

/// Smallest `t ∈ [0, upto]` with `dist(a + t(b − a), cube) ≤ radius`. The distance to a convex
/// set is convex along a line, so the contact set is an interval: locate its minimum by
/// golden-section search, then the interval's start by bisection.
pub fn first_contact(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    cube: (Vector3<f64>, Vector3<f64>),
    radius: f64,
    upto: f64,
) -> Option<f64> {
    let f = |t: f64| {
        let x = a + (b - a) * t;
        (closest_on_cube(&x, cube) - x).norm() - radius
    };
    if f(0.0) <= 0.0 {
        return Some(0.0);
    }
    let inside = any_contact(&f, upto)?;
    let (mut inside, mut outside) = (inside, 0.0);
    for _ in 0..CONTACT_STEPS {
        let m = 0.5 * (inside + outside);
        if f(m) <= 0.0 { inside = m } else { outside = m }
    }
    Some(inside)
}

/// Some `t ∈ [0, upto]` with `f(t) ≤ 0` for a convex `f`, by golden-section search.
fn any_contact(f: &impl Fn(f64) -> f64, upto: f64) -> Option<f64> {
    if f(upto) <= 0.0 {
        return Some(upto);
    }
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, upto);
    for _ in 0..2 * CONTACT_STEPS {
        let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (f1, f2) = (f(m1), f(m2));
        if f1 <= 0.0 {
            return Some(m1);
        }
        if f2 <= 0.0 {
            return Some(m2);
        }
        if f1 < f2 { hi = m2 } else { lo = m1 }
    }
    None
}
