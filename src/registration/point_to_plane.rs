//! The baseline: point-to-plane ICP of scan points against the map surfels.
//!
//! Each point `q = T p` is associated, at the finest level whose neighbourhood lies inside the
//! map, with the surfel of its own cell, or when that has none with the surfel of the 3×3×3
//! neighbourhood whose plane it is closest to (means within one cell); the residual is
//! `r = nᵀ(q − μ)` with a Geman–McClure weight.

use nalgebra::Vector3;

use super::{CellKey, LinearSystem, Objective, SurfelMap, association_level, for_each_neighbour};
use crate::math::{Pose, se3};
use crate::surfel::Surfel;

/// One frozen point-plane pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointPlaneFactor {
    /// Point in the sensor frame.
    pub point: Vector3<f64>,
    /// A point of the plane (the surfel mean), world frame.
    pub plane_point: Vector3<f64>,
    /// Unit plane normal, world frame.
    pub normal: Vector3<f64>,
    /// Robust weight.
    pub weight: f64,
}

impl PointPlaneFactor {
    /// The signed distance `nᵀ(T p − μ)`.
    pub fn residual(&self, pose: &Pose) -> f64 {
        let q = pose * nalgebra::Point3::from(self.point);
        self.normal.dot(&(q.coords - self.plane_point))
    }

    /// Weighted squared distance.
    pub fn error(&self, pose: &Pose) -> f64 {
        self.weight * self.residual(pose).powi(2)
    }

    /// Normal equations with `J = nᵀ [I, −[q]×]` (left update).
    pub fn linearize(&self, pose: &Pose) -> LinearSystem {
        let q = pose * nalgebra::Point3::from(self.point);
        let r = self.normal.dot(&(q.coords - self.plane_point));
        let j = (self.normal.transpose() * se3::point_jacobian(&q.coords)).transpose();
        LinearSystem {
            h: self.weight * j * j.transpose(),
            b: self.weight * r * j,
            error: self.weight * r * r,
            inliers: 1,
        }
    }
}

/// The normal equations of all `factors` at `pose`: the sum of [`PointPlaneFactor::linearize`],
/// with the rotation formed once and `H` accumulated on its upper triangle (the hot loop of both
/// methods: a GMM pair with `Ω = n nᵀ / s` is a plane factor of weight `w / s`).
pub fn linearize_all(factors: &[PointPlaneFactor], pose: &Pose) -> LinearSystem {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut upper = [[0.0f64; 6]; 6];
    let mut b = [0.0f64; 6];
    let mut error = 0.0;
    for f in factors {
        let q = r * f.point + t;
        let residual = f.normal.dot(&(q - f.plane_point));
        let rot = q.cross(&f.normal);
        let j = [f.normal.x, f.normal.y, f.normal.z, rot.x, rot.y, rot.z];
        let wr = f.weight * residual;
        error += wr * residual;
        for a in 0..6 {
            let wa = f.weight * j[a];
            b[a] += wr * j[a];
            for c in a..6 {
                upper[a][c] += wa * j[c];
            }
        }
    }
    let h = nalgebra::Matrix6::from_fn(|a, c| upper[a.min(c)][a.max(c)]);
    LinearSystem {
        h,
        b: nalgebra::Vector6::from_column_slice(&b),
        error,
        inliers: factors.len(),
    }
}

/// The sum of [`PointPlaneFactor::error`] over `factors` at `pose` (the rotation formed once).
pub fn error_all(factors: &[PointPlaneFactor], pose: &Pose) -> f64 {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    factors
        .iter()
        .map(|f| {
            let residual = f.normal.dot(&(r * f.point + t - f.plane_point));
            f.weight * residual * residual
        })
        .sum()
}

/// The point-to-plane objective of scan points against one map.
pub struct PointToPlaneObjective<'a, M: SurfelMap + ?Sized> {
    map: &'a M,
    points: &'a [Vector3<f64>],
    kernel_cell_fraction: f64,
    pairs: Vec<PointPlaneFactor>,
    cache: Vec<Option<CachedPlane>>,
}

impl<'a, M: SurfelMap + ?Sized> PointToPlaneObjective<'a, M> {
    /// The objective of `points` (sensor frame) against `map`; the robust kernel width is
    /// `kernel_cell_fraction` of the association level's cell edge.
    pub fn new(map: &'a M, points: &'a [Vector3<f64>], kernel_cell_fraction: f64) -> Self {
        Self {
            map,
            points,
            kernel_cell_fraction,
            pairs: Vec::new(),
            cache: vec![None; points.len()],
        }
    }

    /// Number of associated points at the last linearisation.
    pub fn matched(&self) -> usize {
        self.pairs.len()
    }

    /// The factor of point `i` at `pose`, re-searching the map only when its cell changed.
    fn associate(&mut self, i: usize, pose: &Pose) -> Option<PointPlaneFactor> {
        let p = self.points[i];
        let q = (pose * nalgebra::Point3::from(p)).coords;
        let (level, key) = association_level(self.map, 0, &q)?;
        let size = self.map.cell_size(level);
        let plane = match self.cache[i] {
            Some(c) if c.level == level && c.key == key => c.plane,
            _ => {
                let plane = nearest_plane(self.map, level, key, &q, &pose.translation.vector);
                self.cache[i] = Some(CachedPlane { level, key, plane });
                plane
            }
        };
        let (mean, normal) = plane?;
        let distance = normal.dot(&(q - mean));
        let k = self.kernel_cell_fraction * size;
        let weight = (k * k / (k * k + distance * distance)).powi(2);
        Some(PointPlaneFactor {
            point: p,
            plane_point: mean,
            normal,
            weight,
        })
    }
}

/// The plane point-to-plane and GICP associate `q` (world frame), seen from `viewpoint`, with
/// at `level`, `key`: the surfel of its own cell, else the neighbour whose plane is closest;
/// means within one cell, and only surfels visible from the viewpoint
/// ([`Surfel::visible_from`]: not the far face of a thin wall).
pub(super) fn nearest_plane<M: SurfelMap + ?Sized>(
    map: &M,
    level: usize,
    key: CellKey,
    q: &Vector3<f64>,
    viewpoint: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let size_sq = map.cell_size(level).powi(2);
    let plane_of = |s: &Surfel| {
        let d = q - s.mean;
        (d.norm_squared() < size_sq && s.visible_from(viewpoint))
            .then(|| (s.normal.dot(&d).abs(), s.mean, s.normal))
    };
    if let Some((_, mean, normal)) = map.surfel(level, key).and_then(plane_of) {
        return Some((mean, normal));
    }
    let mut best: Option<(f64, Vector3<f64>, Vector3<f64>)> = None;
    for_each_neighbour(map, level, key, |s| {
        if let Some(c) = plane_of(s)
            && best.is_none_or(|b| c.0 < b.0)
        {
            best = Some(c);
        }
    });
    best.map(|(_, mean, normal)| (mean, normal))
}

/// The plane a point was associated with, valid while it stays in the same cell.
#[derive(Clone, Copy, Debug)]
pub(super) struct CachedPlane {
    pub(super) level: usize,
    pub(super) key: CellKey,
    pub(super) plane: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl<M: SurfelMap + ?Sized> Objective for PointToPlaneObjective<'_, M> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        self.pairs.clear();
        for i in 0..self.points.len() {
            if let Some(f) = self.associate(i, pose) {
                self.pairs.push(f);
            }
        }
        linearize_all(&self.pairs, pose)
    }

    fn error(&self, pose: &Pose) -> f64 {
        error_all(&self.pairs, pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Twist;

    fn factor() -> PointPlaneFactor {
        PointPlaneFactor {
            point: Vector3::new(2.0, -1.0, 0.5),
            plane_point: Vector3::new(0.3, 0.2, -0.4),
            normal: Vector3::new(0.3, -0.5, 0.8).normalize(),
            weight: 0.7,
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let f = factor();
        let pose = se3::exp(&Twist::new(0.1, 0.4, -0.3, -0.3, 0.2, 0.5));
        let sys = f.linearize(&pose);
        let j = sys.b / (f.weight * f.residual(&pose));
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let numeric = (f.residual(&se3::left_update(&d, &pose))
                - f.residual(&se3::left_update(&(-d), &pose)))
                / (2.0 * h);
            assert!((numeric - j[k]).abs() < 1e-7, "column {k}");
        }
        assert!((sys.h - f.weight * j * j.transpose()).norm() < 1e-9);
    }

    #[test]
    fn batch_equals_the_sum_of_the_factors() {
        let pose = se3::exp(&Twist::new(0.1, 0.4, -0.3, -0.3, 0.2, 0.5));
        let factors: Vec<PointPlaneFactor> = (0..50)
            .map(|i| {
                let x = f64::from(i);
                PointPlaneFactor {
                    point: Vector3::new(x.sin() * 3.0, x.cos() * 2.0, 0.1 * x),
                    plane_point: Vector3::new(0.2 * x, -0.1, x.cos()),
                    normal: Vector3::new(x.cos(), 0.5, x.sin()).normalize(),
                    weight: 0.5 + 0.01 * x,
                }
            })
            .collect();
        let each = factors
            .iter()
            .fold(LinearSystem::default(), |acc, f| acc + f.linearize(&pose));
        let batch = linearize_all(&factors, &pose);
        assert!((batch.h - each.h).norm() < 1e-9 * each.h.norm());
        assert!((batch.b - each.b).norm() < 1e-9 * (1.0 + each.b.norm()));
        assert!((batch.error - each.error).abs() < 1e-9 * (1.0 + each.error));
        assert_eq!(batch.inliers, factors.len());
        let summed: f64 = factors.iter().map(|f| f.error(&pose)).sum();
        assert!((error_all(&factors, &pose) - summed).abs() < 1e-9 * (1.0 + summed));
    }
}
