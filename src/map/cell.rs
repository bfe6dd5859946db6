//! One allocated cell: a ring buffer of recent points, their sufficient statistics and a cached
//! surfel.

use nalgebra::{Matrix3, Vector3};

use super::CellKey;
use crate::surfel::{Surfel, SurfelStats};

/// One buffered return.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointRecord {
    /// Position in the world frame (m).
    pub point: [f32; 3],
    /// `ScanUpdate::scan_id` of the scan it came from.
    pub scan_id: u32,
    /// `ScanUpdate::stamp_secs` of the scan it came from (s).
    pub stamp_secs: f64,
}

impl PointRecord {
    /// The point in f64 (world frame).
    #[inline]
    pub fn position(&self) -> Vector3<f64> {
        Vector3::new(
            f64::from(self.point[0]),
            f64::from(self.point[1]),
            f64::from(self.point[2]),
        )
    }

    /// The point relative to `origin`, in f64.
    #[inline]
    pub fn relative_to(&self, origin: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            f64::from(self.point[0]) - origin.x,
            f64::from(self.point[1]) - origin.y,
            f64::from(self.point[2]) - origin.z,
        )
    }
}

/// A valid surfel and what ray casting needs of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CachedSurfel {
    /// The surfel (world frame).
    pub surfel: Surfel,
    /// Inverse of the covariance regularised by (1 cm)² · I, for Mahalanobis tests.
    pub information: Matrix3<f64>,
}

/// Variance added to a surfel covariance before inverting it (m²): a flat surfel becomes a
/// 1 cm thick disk, so the Mahalanobis test stays finite.
const CLEARING_REGULARISATION_M2: f64 = 1e-4;

/// Evictions after which the statistics are recomputed exactly from the buffer, bounding the
/// rounding drift of incremental add/remove (amortised O(1) per insert).
fn recompute_period(capacity: usize) -> u32 {
    (16 * capacity).max(256) as u32
}

/// A cell with points.
#[derive(Clone, Debug)]
pub struct Cell {
    /// Global key of the cell at its level.
    pub key: CellKey,
    /// Centre of the cell in the world frame: the origin of `stats`.
    pub centre: Vector3<f64>,
    /// Buffered points; once full, `head` is the oldest (next to be overwritten).
    pub ring: Vec<PointRecord>,
    /// Index of the oldest point when the buffer is full.
    pub head: usize,
    /// Statistics of `ring`, relative to `centre`.
    pub stats: SurfelStats,
    /// Evictions since the last exact recomputation.
    pub evictions: u32,
    /// Whether `surfel` is stale.
    pub dirty: bool,
    /// Whether `stats` lag the ring: set while a scan replaces much of a full ring (summing
    /// the ring once at the refresh is cheaper than two outer products per eviction); the
    /// refresh recomputes them.
    pub stats_stale: bool,
    /// The surfel of `stats` if valid (only meaningful when not dirty).
    pub surfel: Option<CachedSurfel>,
    /// The side the points were seen from: the sum of the unit directions from each point to
    /// its sensor, and the sum of their weights; both decay by `1 − 1/capacity` at every insert,
    /// so they follow the ring's newest points (the surfel's normal is turned to this side).
    pub view: Vector3<f32>,
    /// See `view`.
    pub view_weight: f32,
}

impl Cell {
    /// An empty cell.
    pub fn new(key: CellKey, centre: Vector3<f64>) -> Self {
        Self {
            key,
            centre,
            ring: Vec::new(),
            head: 0,
            stats: SurfelStats::default(),
            evictions: 0,
            dirty: false,
            stats_stale: false,
            surfel: None,
            view: Vector3::zeros(),
            view_weight: 0.0,
        }
    }

    /// Makes this (recycled) cell an empty cell at `key`, keeping the buffer's allocation.
    pub fn reset(&mut self, key: CellKey, centre: Vector3<f64>) {
        self.key = key;
        self.centre = centre;
        self.ring.clear();
        self.head = 0;
        self.stats = SurfelStats::default();
        self.evictions = 0;
        self.dirty = false;
        self.stats_stale = false;
        self.surfel = None;
        self.view = Vector3::zeros();
        self.view_weight = 0.0;
    }

    /// Inserts a point, evicting the oldest when `capacity` is reached; `coming` is how many more
    /// points the caller will insert now (the ring then grows once, not by doubling); `view` is
    /// the unit direction from the point to the sensor that saw it (shorter when uncertain, zero
    /// when unknown). Returns `true` when the cell just became dirty (so the caller can queue it
    /// once).
    #[inline]
    pub fn insert(
        &mut self,
        record: PointRecord,
        view: &Vector3<f32>,
        capacity: usize,
        coming: usize,
    ) -> bool {
        let keep = 1.0 - 1.0 / capacity.max(1) as f32;
        self.view = self.view * keep + view;
        self.view_weight = self.view_weight * keep + 1.0;
        let rel = record.relative_to(&self.centre);
        if self.ring.len() < capacity {
            if self.ring.capacity() == self.ring.len() {
                let want = (self.ring.len() * 2)
                    .max(self.ring.len() + coming)
                    .clamp(4, capacity);
                self.ring.reserve_exact(want - self.ring.len());
            }
            self.ring.push(record);
            if !self.stats_stale {
                self.stats.add(&rel);
            }
        } else {
            let old = std::mem::replace(&mut self.ring[self.head], record);
            self.head += 1;
            if self.head == capacity {
                self.head = 0;
            }
            self.evictions += 1;
            if self.stats_stale || coming >= capacity / 4 {
                // Many more evictions follow in this scan: the refresh sums the ring once.
                self.stats_stale = true;
            } else if self.evictions >= recompute_period(capacity) {
                self.stats = self.recomputed_stats();
                self.evictions = 0;
            } else {
                let old = old.relative_to(&self.centre);
                self.stats.sum += rel - old;
                self.stats.sum_sq += rel * rel.transpose() - old * old.transpose();
            }
        }
        !std::mem::replace(&mut self.dirty, true)
    }

    /// Statistics recomputed from the buffered points.
    pub fn recomputed_stats(&self) -> SurfelStats {
        let mut s = SurfelStats::default();
        self.ring
            .iter()
            .for_each(|r| s.add(&r.relative_to(&self.centre)));
        s
    }

    /// Recomputes the cached surfel from the statistics and clears the dirty flag.
    pub fn refresh_surfel(&mut self, min_points: u32, min_eigenvalue: f64) {
        if self.stats_stale {
            self.stats = self.recomputed_stats();
            self.stats_stale = false;
            self.evictions = 0;
        }
        let view = self.mean_view();
        self.surfel = compute_surfel(&self.stats, &self.centre, &view, min_points, min_eigenvalue);
        self.dirty = false;
    }

    /// The mean unit direction from the cell's (recent) points to their sensors: its length is
    /// below 1 when they were seen from different sides; zero when unknown.
    pub fn mean_view(&self) -> Vector3<f32> {
        if self.view_weight > 0.0 {
            self.view / self.view_weight
        } else {
            Vector3::zeros()
        }
    }

    /// Points from oldest to newest.
    pub fn points_oldest_first(&self) -> impl Iterator<Item = &PointRecord> {
        let (newer, older) = self.ring.split_at(self.head.min(self.ring.len()));
        older.iter().chain(newer.iter())
    }
}

/// The cached surfel of `stats` (relative to `centre`), if valid, its normal turned to the side
/// `mean_view` ([`Cell::mean_view`]) says its points were seen from.
pub fn compute_surfel(
    stats: &SurfelStats,
    centre: &Vector3<f64>,
    mean_view: &Vector3<f32>,
    min_points: u32,
    min_eigenvalue: f64,
) -> Option<CachedSurfel> {
    let mut surfel = stats.surfel(centre, min_points, min_eigenvalue)?;
    let facing = surfel.normal.dot(&mean_view.cast::<f64>());
    if facing < 0.0 {
        surfel.normal = -surfel.normal;
    }
    surfel.facing = facing.abs() as f32;
    let regularised = surfel.covariance + Matrix3::identity() * CLEARING_REGULARISATION_M2;
    let information = regularised.try_inverse()?;
    Some(CachedSurfel {
        surfel,
        information,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(x: f32, y: f32, z: f32, id: u32) -> PointRecord {
        PointRecord {
            point: [x, y, z],
            scan_id: id,
            stamp_secs: f64::from(id),
        }
    }

    #[test]
    fn ring_keeps_the_newest_points_in_order() {
        let mut c = Cell::new([0, 0, 0], Vector3::new(0.25, 0.25, 0.25));
        for i in 0..10 {
            c.insert(rec(0.01 * i as f32, 0.1, 0.2, i), &Vector3::zeros(), 4, 0);
        }
        let ids: Vec<u32> = c.points_oldest_first().map(|r| r.scan_id).collect();
        assert_eq!(ids, vec![6, 7, 8, 9]);
        assert_eq!(c.stats.count, 4);
    }

    #[test]
    fn statistics_track_the_buffer_through_many_evictions() {
        let mut c = Cell::new([3, -2, 7], Vector3::new(1.75, -0.75, 3.75));
        for i in 0..10_000u32 {
            let t = i as f32 * 0.37;
            c.insert(
                rec(
                    1.5 + 0.5 * t.sin().abs(),
                    -1.0 + 0.5 * t.cos().abs(),
                    3.6,
                    i,
                ),
                &Vector3::zeros(),
                30,
                0,
            );
            let exact = c.recomputed_stats();
            assert_eq!(exact.count, c.stats.count);
            assert!((exact.sum - c.stats.sum).norm() < 1e-9);
            assert!((exact.sum_sq - c.stats.sum_sq).norm() < 1e-9);
        }
    }
}
