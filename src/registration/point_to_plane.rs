//! The baseline: point-to-plane ICP of scan points against the map surfels.
//!
//! Each point `q = T p` is associated with the surfel of the 3×3×3 neighbourhood (at the finest
//! level whose neighbourhood lies inside the map) whose plane it is closest to, among surfels
//! whose mean is within one cell; the residual is `r = nᵀ(q − μ)` with a Geman–McClure weight.

use nalgebra::Vector3;

use super::{LinearSystem, Objective, SurfelMap, association_level, for_each_neighbour};
use crate::math::{Pose, se3};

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

/// The point-to-plane objective of scan points against one map.
pub struct PointToPlaneObjective<'a, M: SurfelMap + ?Sized> {
    map: &'a M,
    points: &'a [Vector3<f64>],
    kernel_cell_fraction: f64,
    pairs: Vec<PointPlaneFactor>,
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
        }
    }

    /// Number of associated points at the last linearisation.
    pub fn matched(&self) -> usize {
        self.pairs.len()
    }

    fn associate(&self, p: &Vector3<f64>, pose: &Pose) -> Option<PointPlaneFactor> {
        let q = (pose * nalgebra::Point3::from(*p)).coords;
        let (level, key) = association_level(self.map, 0, &q)?;
        let size = self.map.cell_size(level);
        let mut best: Option<(f64, Vector3<f64>, Vector3<f64>)> = None;
        for_each_neighbour(self.map, level, key, |s| {
            let d = q - s.mean;
            let plane = s.normal.dot(&d).abs();
            if d.norm_squared() < size * size && best.is_none_or(|b| plane < b.0) {
                best = Some((plane, s.mean, s.normal));
            }
        });
        let (plane, mean, normal) = best?;
        let k = self.kernel_cell_fraction * size;
        let weight = (k * k / (k * k + plane * plane)).powi(2);
        Some(PointPlaneFactor {
            point: *p,
            plane_point: mean,
            normal,
            weight,
        })
    }
}

impl<M: SurfelMap + ?Sized> Objective for PointToPlaneObjective<'_, M> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        let pairs: Vec<_> = self
            .points
            .iter()
            .filter_map(|p| self.associate(p, pose))
            .collect();
        self.pairs = pairs;
        self.pairs
            .iter()
            .fold(LinearSystem::default(), |acc, f| acc + f.linearize(pose))
    }

    fn error(&self, pose: &Pose) -> f64 {
        self.pairs.iter().map(|f| f.error(pose)).sum()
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
}
