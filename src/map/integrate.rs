//! `integrate`: one scan into every level (points, statistics, occupancy).

use nalgebra::Vector3;

use super::cell::PointRecord;
use super::occupancy::{CastInput, CastMode, PreparedEnd, coarser, update_level};
use super::report::{IntegrateReport, ScanRejection};
use super::{LevelCastReport, MultiResMap, ScanUpdate};
use crate::math::grid::key_of;

impl MultiResMap {
    /// Inserts a scan: drops bad points (counted), casts rays for occupancy at every level
    /// (when `update.ray_cast`; with the map as it was before this scan), inserts the points
    /// into every level whose window holds them, refreshes the surfels of changed cells and
    /// applies the time decay.
    pub fn integrate(&mut self, update: &ScanUpdate) -> IntegrateReport {
        self.integrate_with(update, CastMode::PerEndCell)
    }

    /// [`MultiResMap::integrate`] with an explicit ray selection (for tests and benchmarks).
    pub fn integrate_with(&mut self, update: &ScanUpdate, mode: CastMode) -> IntegrateReport {
        if let Some(rejected) = self.check_scan(update) {
            return IntegrateReport {
                rejected: Some(rejected),
                ..IntegrateReport::default()
            };
        }
        let mut report = self.filter(update);
        self.decay(update.stamp_secs);
        if update.ray_cast {
            report.cast_per_level = self.cast(&update.origin, mode);
        }
        self.insert_points(update, &mut report);
        self.refresh_surfels();
        self.last_stamp = Some(update.stamp_secs);
        report
    }

    fn check_scan(&self, u: &ScanUpdate) -> Option<ScanRejection> {
        if !u.stamp_secs.is_finite() {
            return Some(ScanRejection::NonFiniteStamp);
        }
        if let Some(last) = self.last_stamp.filter(|&l| u.stamp_secs < l) {
            return Some(ScanRejection::StaleStamp {
                stamp: u.stamp_secs,
                last,
            });
        }
        if !u.origin.iter().all(|v| v.is_finite()) {
            return Some(ScanRejection::NonFiniteOrigin);
        }
        (u.points.is_empty() && u.no_return_dirs.is_empty()).then_some(ScanRejection::Empty)
    }

    /// The end's level-0 key and the finest level whose window holds it (L when none does).
    fn prepare(&self, p: Vector3<f64>) -> PreparedEnd {
        let key0 = key_of(&p, self.levels[0].inv_cell);
        let level = (0..self.levels.len())
            .find(|&j| self.levels[j].contains(coarser(key0, j)))
            .unwrap_or(self.levels.len());
        PreparedEnd {
            p,
            key0,
            level: level as u8,
        }
    }

    /// Fills `points` and `free_ends` with the usable input, counting what is dropped.
    fn filter(&mut self, u: &ScanUpdate) -> IntegrateReport {
        let mut report = IntegrateReport::default();
        let max_sq = self.config.max_range_m * self.config.max_range_m;
        let mut points = std::mem::take(&mut self.points);
        points.clear();
        for p in u.points {
            let q = p.cast::<f64>();
            if !q.iter().all(|v| v.is_finite()) {
                report.dropped_non_finite += 1;
            } else if (q - u.origin).norm_squared() > max_sq {
                report.dropped_beyond_range += 1;
            } else {
                points.push(self.prepare(q));
            }
        }
        self.points = points;
        let mut ends = std::mem::take(&mut self.free_ends);
        ends.clear();
        let reach = self.config.occupancy.no_return_clear_m;
        for d in u.no_return_dirs {
            let d = d.cast::<f64>();
            let norm = d.norm();
            if norm.is_finite() && norm > 1e-6 && reach > 0.0 {
                ends.push(self.prepare(u.origin + d * (reach / norm)));
            } else {
                report.dropped_no_returns += 1;
            }
        }
        self.free_ends = ends;
        report
    }

    fn cast(&mut self, origin: &Vector3<f64>, mode: CastMode) -> Vec<LevelCastReport> {
        let sizes: Vec<f64> = self.levels.iter().map(|l| l.cell_size).collect();
        let input = CastInput {
            origin: *origin,
            points: &self.points,
            free_ends: &self.free_ends,
            cell_sizes: &sizes,
        };
        let occ = &self.config.occupancy;
        let s = &mut self.scratch;
        self.levels
            .iter_mut()
            .enumerate()
            .map(|(i, l)| update_level(l, i, s, &input, occ, mode))
            .collect()
    }

    /// Inserts the points into every level whose window holds them. A cell keeps only its
    /// newest `points_per_cell` points, and one scan inserts at most `scan_points_per_cell` of
    /// its points there, evenly chosen over their order of arrival (a first pass counts the
    /// arrivals per cell). With no cap (`scan_points_per_cell ≥ points_per_cell`) only the
    /// scan's last `points_per_cell` are inserted: the ring and its statistics end as if all had
    /// been inserted in order, without the evictions.
    fn insert_points(&mut self, u: &ScanUpdate, report: &mut IntegrateReport) {
        let cap = self.config.points_per_cell;
        let per_scan = self.config.scan_points_per_cell.min(cap);
        let levels = self.levels.len();
        self.arrivals.resize_with(levels, Vec::new);
        for (l, arrivals) in self.levels.iter().zip(&mut self.arrivals) {
            arrivals.resize(l.index.len(), [0, 0]);
        }
        for e in &self.points {
            for j in (e.level as usize)..levels {
                let (l, k) = (&self.levels[j], coarser(e.key0, j));
                if l.contains(k) {
                    let a = &mut self.arrivals[j][l.slot(k)];
                    a[0] += 1;
                    a[1] += 1;
                }
            }
        }
        let mut per_level = vec![0usize; levels];
        for e in &self.points {
            let first = e.level as usize;
            if first >= levels {
                report.dropped_outside_map += 1;
                continue;
            }
            let record = PointRecord {
                point: [e.p.x as f32, e.p.y as f32, e.p.z as f32],
                scan_id: u.scan_id,
                stamp_secs: u.stamp_secs,
            };
            let view = (u.origin - e.p)
                .try_normalize(1e-9)
                .unwrap_or_else(Vector3::zeros)
                .cast::<f32>();
            for (j, count) in per_level.iter_mut().enumerate().skip(first) {
                let (l, k) = (&mut self.levels[j], coarser(e.key0, j));
                if l.contains(k) {
                    let a = &mut self.arrivals[j][l.slot(k)];
                    a[1] -= 1;
                    let (total, coming) = (a[0] as usize, a[1] as usize);
                    if coming == 0 {
                        a[0] = 0;
                    }
                    if let Some(coming) = chosen(total, coming, per_scan, cap) {
                        l.insert(k, record, &view, cap, coming);
                    }
                    *count += 1;
                }
            }
            report.inserted += 1;
        }
        report.inserted_per_level = per_level;
    }

    fn decay(&mut self, stamp: f64) {
        let (Some(half_life), Some(last)) =
            (self.config.occupancy.decay_half_life_secs, self.last_stamp)
        else {
            return;
        };
        let factor = 0.5f64.powf((stamp - last) / half_life) as f32;
        if factor < 1.0 {
            for l in &mut self.levels {
                l.log_odds.iter_mut().for_each(|v| *v *= factor);
            }
        }
    }
}

/// Whether a scan's point in a cell is inserted, the cell receiving `total` of its points and
/// `coming` more after this one: `Some(chosen points still to come)` when it is. Of more than
/// `per_scan` arrivals, `per_scan` evenly spaced ones (the last always); with `per_scan` at the
/// ring's `cap`, the newest `cap`.
fn chosen(total: usize, coming: usize, per_scan: usize, cap: usize) -> Option<usize> {
    if per_scan >= cap || total <= per_scan {
        return (coming < cap).then_some(coming);
    }
    let i = (total - 1 - coming) as u64;
    let (n, s) = (total as u64, per_scan as u64);
    let (rank, next) = (i * s / n, (i + 1) * s / n);
    (next > rank).then_some((s - next) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapConfig;

    /// A scan of more points in one cell than the ring holds leaves the ring and statistics of
    /// inserting them all one by one: the newest `points_per_cell`, oldest first.
    #[test]
    fn a_crowded_cell_keeps_the_scans_newest_points() {
        let config = MapConfig {
            scan_points_per_cell: 64,
            ..MapConfig::default()
        };
        let cap = config.points_per_cell;
        let size = config.finest_cell_m as f32;
        let mut map = MultiResMap::new(config);
        let points: Vec<Vector3<f32>> = (0..3 * cap)
            .map(|i| {
                let t = i as f32 / (3 * cap) as f32;
                Vector3::new(
                    2.1 * size + 0.6 * size * t,
                    0.3 * size,
                    0.4 * size * (1.0 - t),
                )
            })
            .collect();
        let scan = |points, scan_id| ScanUpdate {
            origin: Vector3::zeros(),
            points,
            no_return_dirs: &[],
            scan_id,
            stamp_secs: f64::from(scan_id),
            ray_cast: false,
        };
        map.integrate(&scan(&points[..cap / 2], 1));
        let report = map.integrate(&scan(&points, 2));
        assert_eq!(report.inserted, points.len());
        let key = key_of(&points[0].cast::<f64>(), map.levels[0].inv_cell);
        let cell = map.cell(0, key).expect("the cell");
        let kept: Vec<[f32; 3]> = cell.points_oldest_first().map(|r| r.point).collect();
        let newest: Vec<[f32; 3]> = points[points.len() - cap..]
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect();
        assert_eq!(kept, newest);
        let exact = cell.recomputed_stats();
        assert_eq!(exact.count, cell.stats.count);
        assert!((exact.sum - cell.stats.sum).norm() < 1e-9);
        assert!((exact.sum_sq - cell.stats.sum_sq).norm() < 1e-9);
        assert!(map.arrivals.iter().all(|a| a.iter().all(|&c| c == [0, 0])));
    }

    /// Of more arrivals than the cap, the chosen ones are evenly spaced, as many as the cap, the
    /// last among them, and each knows how many chosen ones follow.
    #[test]
    fn a_scan_inserts_evenly_chosen_points_up_to_its_cap() {
        for (total, per_scan) in [(17, 16), (100, 16), (1000, 16), (64, 7), (5, 16)] {
            let picks: Vec<(usize, usize)> = (0..total)
                .filter_map(|i| chosen(total, total - 1 - i, per_scan, 64).map(|c| (i, c)))
                .collect();
            assert_eq!(picks.len(), total.min(per_scan), "{total} {per_scan}");
            assert_eq!(picks.last().map(|p| p.0), Some(total - 1));
            for (r, (_, c)) in picks.iter().enumerate() {
                assert_eq!(*c, picks.len() - 1 - r);
            }
            let gaps: Vec<usize> = picks.windows(2).map(|w| w[1].0 - w[0].0).collect();
            let (lo, hi) = (gaps.iter().min(), gaps.iter().max());
            assert!(lo.zip(hi).is_none_or(|(a, b)| b - a <= 1), "{gaps:?}");
        }
        assert_eq!(chosen(100, 70, 64, 64), None);
        assert_eq!(chosen(100, 63, 64, 64), Some(63));
    }
}
