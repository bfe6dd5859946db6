//! Map consistency without ground truth: mean map entropy and mean plane variance (Droeschel
//! and Behnke's measures, as their `pointcloud_evaluation_tool` computes them). For each
//! evaluated point the covariance `Σ` of the map's points within [`QUALITY_RADIUS_M`] gives the
//! entropy `½ ln det(2πe Σ)` and the plane variance (the smallest eigenvalue); both are
//! averaged over the points with enough neighbours. A map whose copies of one wall disagree
//! (drift) has thicker walls: higher entropy, higher plane variance.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::Serialize;

use crate::math::grid::{CellMap, cell_key};

/// The neighbourhood radius (m): the evaluation tool's default.
pub const QUALITY_RADIUS_M: f64 = 0.3;
/// A point with fewer neighbours within the radius is not evaluated.
pub const MIN_NEIGHBOURS: usize = 10;

/// The two measures of one map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MapQuality {
    /// Mean of `½ ln det(2πe Σ)` over the evaluated points (nats; lower is crisper).
    pub mean_map_entropy: f64,
    /// Mean smallest eigenvalue of `Σ` (m²).
    pub mean_plane_variance_m2: f64,
    /// Points in the map.
    pub points: usize,
    /// Points evaluated (an even stride over the map, those with enough neighbours).
    pub evaluated: usize,
}

/// The measures of `points` (one frame), evaluated at up to `max_evaluated` of them; `None`
/// when no point has enough neighbours.
pub fn map_quality(points: &[Vector3<f64>], max_evaluated: usize) -> Option<MapQuality> {
    let r = QUALITY_RADIUS_M;
    let mut grid: CellMap<Vec<u32>> = CellMap::default();
    for (i, p) in points.iter().enumerate() {
        grid.entry(cell_key(p, r)).or_default().push(i as u32);
    }
    let stride = points.len().div_ceil(max_evaluated.max(1)).max(1);
    let (mut entropy, mut plane, mut evaluated) = (0.0, 0.0, 0usize);
    for q in points.iter().step_by(stride) {
        let Some(cov) = neighbourhood_covariance(points, &grid, q) else {
            continue;
        };
        let det = cov.determinant();
        if det <= 0.0 || !det.is_finite() {
            continue;
        }
        let two_pi_e = 2.0 * std::f64::consts::PI * std::f64::consts::E;
        entropy += 0.5 * (two_pi_e.powi(3) * det).ln();
        plane += SymmetricEigen::new(cov).eigenvalues.min().max(0.0);
        evaluated += 1;
    }
    (evaluated > 0).then(|| MapQuality {
        mean_map_entropy: entropy / evaluated as f64,
        mean_plane_variance_m2: plane / evaluated as f64,
        points: points.len(),
        evaluated,
    })
}

fn neighbourhood_covariance(
    points: &[Vector3<f64>],
    grid: &CellMap<Vec<u32>>,
    q: &Vector3<f64>,
) -> Option<Matrix3<f64>> {
    let r2 = QUALITY_RADIUS_M * QUALITY_RADIUS_M;
    let key = cell_key(q, QUALITY_RADIUS_M);
    let (mut n, mut sum, mut sum_sq) = (0usize, Vector3::zeros(), Matrix3::zeros());
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                let Some(ids) = grid.get(&[key[0] + dx, key[1] + dy, key[2] + dz]) else {
                    continue;
                };
                for &i in ids {
                    let d = points[i as usize] - q;
                    if d.norm_squared() <= r2 {
                        n += 1;
                        sum += d;
                        sum_sq += d * d.transpose();
                    }
                }
            }
        }
    }
    if n < MIN_NEIGHBOURS {
        return None;
    }
    let mean = sum / n as f64;
    Some(sum_sq / n as f64 - mean * mean.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall (x = 0) sampled every 2 cm, and a copy shifted along its normal by `offset_m`.
    fn wall(offset_m: f64) -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        for shift in [0.0, offset_m] {
            for i in 0..100 {
                for j in 0..100 {
                    points.push(Vector3::new(shift, i as f64 * 0.02, j as f64 * 0.02));
                }
            }
        }
        points
    }

    #[test]
    fn a_doubled_wall_has_higher_entropy_and_plane_variance() {
        let crisp = map_quality(&wall(0.005), 2000).unwrap();
        let blurred = map_quality(&wall(0.1), 2000).unwrap();
        assert!(crisp.evaluated > 1000);
        assert!(
            blurred.mean_map_entropy > crisp.mean_map_entropy + 1.0,
            "{crisp:?} {blurred:?}"
        );
        // Two sheets 0.1 m apart: variance (0.05 m)² along the normal.
        assert!(
            (blurred.mean_plane_variance_m2 - 0.0025).abs() < 5e-4,
            "{blurred:?}"
        );
        assert!(crisp.mean_plane_variance_m2 < 1e-4, "{crisp:?}");
    }

    #[test]
    fn a_sparse_map_has_no_measure() {
        let points = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(5.0, 0.0, 0.0)];
        assert_eq!(map_quality(&points, 100), None);
    }
}
