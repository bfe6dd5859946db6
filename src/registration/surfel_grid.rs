//! A light multi-resolution surfel structure for one scan (or one target cloud): per level a
//! hash of cell key → [`SurfelStats`], on the same cell sizes as the map. No dense grid is
//! allocated: only the cells the points fall into exist.

use nalgebra::Vector3;

use super::SurfelMap;
use crate::math::grid::{CellKey, CellMap, cell_centre, cell_key};
use crate::surfel::{Surfel, SurfelStats};

/// The first point of every voxel of edge `voxel_m` (its index), in input order.
pub fn voxel_representatives(points: &[Vector3<f64>], voxel_m: f64) -> Vec<usize> {
    let mut seen: CellMap<()> = CellMap::default();
    seen.reserve(points.len() / 4);
    (0..points.len())
        .filter(|&i| seen.insert(cell_key(&points[i], voxel_m), ()).is_none())
        .collect()
}

/// The smallest eigenvalue spread (as a fraction of the cell edge) that makes a valid surfel:
/// a single scan line through a cell (spread ~ sensor noise) is rejected.
pub const MIN_SPREAD_CELL_FRACTION: f64 = 0.05;

/// One surfel of a scan, in the scan's sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanSurfel {
    /// Level of the cell it summarises (0 finest).
    pub level: usize,
    /// `true` when no finer level covers its cell: the level its points really belong to.
    pub finest: bool,
    /// The Gaussian of its points.
    pub surfel: Surfel,
}

/// Per-level hashes of surfel statistics around an origin (the sensor).
#[derive(Clone, Debug)]
pub struct SurfelGrid {
    cell_sizes: Vec<f64>,
    radii: Vec<f64>,
    stats: Vec<CellMap<SurfelStats>>,
    surfels: Vec<CellMap<Surfel>>,
    /// Per level, the range from which a point can fall into a finest cell (see
    /// [`SurfelGrid::finest_only`]); all zero when every level takes every point in its radius.
    from_range: Vec<f64>,
}

impl SurfelGrid {
    /// An empty grid; a point at range `r` enters every level `l` with `r < radii[l]`
    /// (use `f64::INFINITY` for an unbounded level).
    pub fn new(cell_sizes: Vec<f64>, radii: Vec<f64>) -> Self {
        assert_eq!(cell_sizes.len(), radii.len(), "one radius per level");
        let levels = cell_sizes.len();
        Self {
            cell_sizes,
            radii,
            stats: vec![CellMap::default(); levels],
            surfels: vec![CellMap::default(); levels],
            from_range: vec![0.0; levels],
        }
    }

    /// The grid keeps only what [`ScanSurfel::finest`] surfels need: a level takes a point only
    /// when it may lie in a cell whose centre is beyond the finer level's radius (the point's
    /// range at least that radius minus half the cell's diagonal). Those cells get all their
    /// points, so their surfels are the same; the rest are never formed (registration without
    /// the coarse-to-fine stage uses only the finest surfels).
    pub fn finest_only(mut self) -> Self {
        for level in 1..self.cell_sizes.len() {
            let half_diagonal = 0.5 * 3f64.sqrt() * self.cell_sizes[level];
            self.from_range[level] = (self.radii[level - 1] - half_diagonal).max(0.0);
        }
        self
    }

    /// Adds a point (in the grid's frame) to every level that covers it.
    pub fn insert(&mut self, p: &Vector3<f64>) {
        let range = p.norm();
        for level in 0..self.cell_sizes.len() {
            if range >= self.radii[level] || range < self.from_range[level] {
                continue;
            }
            let size = self.cell_sizes[level];
            let key = cell_key(p, size);
            let local = p - cell_centre(key, size);
            self.stats[level].entry(key).or_default().add(&local);
        }
    }

    /// Computes the valid surfels (at least `min_points` points, spread in two directions).
    pub fn finish(&mut self, min_points: u32) {
        for level in 0..self.cell_sizes.len() {
            let size = self.cell_sizes[level];
            let min_eig = (MIN_SPREAD_CELL_FRACTION * size).powi(2);
            self.surfels[level] = self.stats[level]
                .iter()
                .filter_map(|(&key, stats)| {
                    let s = stats.surfel(&cell_centre(key, size), min_points, min_eig)?;
                    Some((key, s))
                })
                .collect();
        }
    }

    /// All valid surfels, sorted by level then key (deterministic order).
    pub fn scan_surfels(&self) -> Vec<ScanSurfel> {
        let mut out = Vec::new();
        for (level, map) in self.surfels.iter().enumerate() {
            let mut keys: Vec<_> = map.keys().copied().collect();
            keys.sort_unstable();
            let size = self.cell_sizes[level];
            let finer_radius = if level == 0 {
                0.0
            } else {
                self.radii[level - 1]
            };
            out.extend(keys.iter().map(|&k| ScanSurfel {
                level,
                finest: cell_centre(k, size).norm() >= finer_radius,
                surfel: map[&k],
            }));
        }
        out
    }

    /// Number of valid surfels over all levels.
    pub fn len(&self) -> usize {
        self.surfels.iter().map(CellMap::len).sum()
    }

    /// `true` when there is no valid surfel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl SurfelMap for SurfelGrid {
    fn num_levels(&self) -> usize {
        self.cell_sizes.len()
    }
    fn cell_size(&self, level: usize) -> f64 {
        self.cell_sizes[level]
    }
    fn neighbourhood_inside(&self, level: usize, key: CellKey) -> bool {
        let size = self.cell_sizes[level];
        let reach = cell_centre(key, size).norm() + 1.5 * size * 3f64.sqrt();
        reach < self.radii[level]
    }
    fn surfel(&self, level: usize, key: CellKey) -> Option<&Surfel> {
        self.surfels[level].get(&key)
    }
    fn is_empty(&self) -> bool {
        SurfelGrid::is_empty(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_representatives_are_the_first_point_of_each_voxel() {
        let points: Vec<_> = (0..100)
            .map(|i| Vector3::new(i as f64 * 0.01, 0.0, 0.0))
            .collect();
        let kept = voxel_representatives(&points, 0.1);
        assert_eq!(kept.len(), 10);
        assert_eq!(kept[0], 0);
        assert_eq!(kept[1], 10);
    }

    #[test]
    fn keys_floor_negative_coordinates() {
        assert_eq!(cell_key(&Vector3::new(-0.1, 0.0, 0.99), 0.5), [-1, 0, 1]);
        let c = cell_centre([-1, 0, 1], 0.5);
        assert_eq!(cell_key(&c, 0.5), [-1, 0, 1]);
    }

    #[test]
    fn plane_gives_one_surfel_per_covered_cell_and_level() {
        let mut grid = SurfelGrid::new(vec![0.5, 1.0], vec![3.0, f64::INFINITY]);
        for i in 0..100 {
            for j in 0..100 {
                grid.insert(&Vector3::new(i as f64 * 0.01, j as f64 * 0.01, 0.25));
            }
        }
        grid.finish(10);
        let surfels = grid.scan_surfels();
        assert_eq!(surfels.iter().filter(|s| s.level == 0).count(), 4);
        assert_eq!(surfels.iter().filter(|s| s.level == 1).count(), 1);
        assert!(surfels.iter().all(|s| s.surfel.normal.z.abs() > 0.999));
        let total: u32 = surfels
            .iter()
            .filter(|s| s.level == 0)
            .map(|s| s.surfel.count)
            .sum();
        assert_eq!(total, 10_000);
    }

    #[test]
    fn finest_only_keeps_the_finest_surfels_unchanged() {
        let (sizes, radii) = (vec![0.25, 0.5, 1.0], vec![2.0, 4.0, f64::INFINITY]);
        let mut all = SurfelGrid::new(sizes.clone(), radii.clone());
        let mut finest = SurfelGrid::new(sizes, radii).finest_only();
        // Two walls and a floor, 0.5 to 9 m from the origin.
        for i in 0..300 {
            for j in 0..60 {
                let (u, v) = (0.5 + f64::from(i) * 0.03, -1.5 + f64::from(j) * 0.05);
                for p in [
                    Vector3::new(u, 1.3, v),
                    Vector3::new(-u, v, -0.9),
                    Vector3::new(v, -u, 2.1),
                ] {
                    all.insert(&p);
                    finest.insert(&p);
                }
            }
        }
        all.finish(10);
        finest.finish(10);
        let wanted: Vec<ScanSurfel> = all
            .scan_surfels()
            .into_iter()
            .filter(|s| s.finest)
            .collect();
        let got: Vec<ScanSurfel> = finest
            .scan_surfels()
            .into_iter()
            .filter(|s| s.finest)
            .collect();
        assert!(wanted.len() > 100, "{}", wanted.len());
        assert_eq!(got, wanted);
        assert!(finest.len() < all.len());
    }

    #[test]
    fn radius_limits_levels() {
        let mut grid = SurfelGrid::new(vec![0.5, 1.0], vec![1.0, 10.0]);
        grid.insert(&Vector3::new(5.0, 0.0, 0.0));
        assert!(grid.stats[0].is_empty());
        assert_eq!(grid.stats[1].len(), 1);
        assert!(grid.neighbourhood_inside(1, [0, 0, 0]));
        assert!(!grid.neighbourhood_inside(1, [9, 0, 0]));
    }
}
