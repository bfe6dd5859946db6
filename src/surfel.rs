//! Surfels: incremental sufficient statistics of a set of points and the Gaussian they describe.
//!
//! Statistics are kept in `f64` relative to a fixed origin (a cell centre), so that adding and
//! removing points far from the world origin does not cancel catastrophically.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Count, sum and sum of outer products of points relative to an origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfelStats {
    /// Number of points.
    pub count: u32,
    /// Σ p (relative to the origin).
    pub sum: Vector3<f64>,
    /// Σ p pᵀ (relative to the origin).
    pub sum_sq: Matrix3<f64>,
}

/// A surface element: the Gaussian of a cell's points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surfel {
    /// Mean in the frame the statistics' origin lives in (origin added back).
    pub mean: Vector3<f64>,
    /// Sample covariance (m²).
    pub covariance: Matrix3<f64>,
    /// Unit eigenvector of the smallest eigenvalue.
    pub normal: Vector3<f64>,
    /// Eigenvalues, ascending (m²).
    pub eigenvalues: Vector3<f64>,
    /// Number of points it summarises.
    pub count: u32,
    /// How consistently the surface was seen from the side `normal` points to: `normal` times
    /// the mean unit direction from the points to the sensor that saw them, 0..=1 (a map
    /// surfel's normal is turned to that side). 0 when unknown (a scan's surfels) or seen from
    /// both sides alike.
    pub facing: f32,
}

/// A map surfel whose [`Surfel::facing`] is at least this is a surface seen from one side:
/// from behind it (the other face of a thin wall, the outside of a building seen from
/// inside) it is not what a sensor sees. A wall seen at incidences up to 70° faces ≥ 0.34.
pub const ONE_SIDED_FACING: f32 = 0.25;

impl Surfel {
    /// `false` when this surfel is one-sided ([`ONE_SIDED_FACING`]) and `viewpoint` lies behind
    /// its plane: a sensor there cannot see this face, so nothing it measures belongs to it.
    #[inline]
    pub fn visible_from(&self, viewpoint: &Vector3<f64>) -> bool {
        self.facing < ONE_SIDED_FACING || self.normal.dot(&(viewpoint - self.mean)) > 0.0
    }
}

impl Default for SurfelStats {
    fn default() -> Self {
        Self {
            count: 0,
            sum: Vector3::zeros(),
            sum_sq: Matrix3::zeros(),
        }
    }
}

impl SurfelStats {
    /// Adds a point given relative to the origin.
    pub fn add(&mut self, p: &Vector3<f64>) {
        self.count += 1;
        self.sum += p;
        self.sum_sq += p * p.transpose();
    }

    /// Removes a point previously added (relative to the same origin).
    pub fn remove(&mut self, p: &Vector3<f64>) {
        debug_assert!(self.count > 0, "removing from empty statistics");
        self.count = self.count.saturating_sub(1);
        if self.count == 0 {
            *self = Self::default();
            return;
        }
        self.sum -= p;
        self.sum_sq -= p * p.transpose();
    }

    /// Adds all points of `other` (same origin).
    pub fn merge(&mut self, other: &SurfelStats) {
        self.count += other.count;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
    }

    /// Mean and covariance relative to the origin; `None` for fewer than two points.
    pub fn mean_and_covariance(&self) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        if self.count < 2 {
            return None;
        }
        let n = f64::from(self.count);
        let mean = self.sum / n;
        let cov = (self.sum_sq - n * mean * mean.transpose()) / (n - 1.0);
        Some((mean, 0.5 * (cov + cov.transpose())))
    }

    /// The surfel of these statistics, with `origin` added to the mean, if it is valid:
    /// at least `min_points` points and a covariance that is not degenerate in two directions
    /// (the second-smallest eigenvalue above `min_eigenvalue`, m²).
    pub fn surfel(
        &self,
        origin: &Vector3<f64>,
        min_points: u32,
        min_eigenvalue: f64,
    ) -> Option<Surfel> {
        if self.count < min_points.max(3) {
            return None;
        }
        let (mean, covariance) = self.mean_and_covariance()?;
        let eig = SymmetricEigen::new(covariance);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let eigenvalues = Vector3::new(
            eig.eigenvalues[order[0]].max(0.0),
            eig.eigenvalues[order[1]],
            eig.eigenvalues[order[2]],
        );
        let finite = eigenvalues.iter().all(|v| v.is_finite());
        if !finite || eigenvalues[1] <= min_eigenvalue {
            return None;
        }
        let normal = eig.eigenvectors.column(order[0]).normalize();
        Some(Surfel {
            mean: mean + origin,
            covariance,
            normal,
            eigenvalues,
            count: self.count,
            facing: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_then_remove_restores_statistics() {
        let mut s = SurfelStats::default();
        let pts: Vec<_> = (0..50)
            .map(|i| Vector3::new(i as f64 * 0.01, (i % 7) as f64 * 0.02, 0.001 * i as f64))
            .collect();
        pts.iter().for_each(|p| s.add(p));
        let full = s;
        let extra = Vector3::new(0.3, 0.2, 0.1);
        s.add(&extra);
        s.remove(&extra);
        assert_eq!(s.count, full.count);
        assert!((s.sum - full.sum).norm() < 1e-12);
        assert!((s.sum_sq - full.sum_sq).norm() < 1e-12);
    }

    #[test]
    fn plane_gives_normal_along_thin_axis() {
        let mut s = SurfelStats::default();
        for i in 0..10 {
            for j in 0..10 {
                s.add(&Vector3::new(i as f64 * 0.05, j as f64 * 0.05, 0.0));
            }
        }
        let origin = Vector3::new(10.0, 20.0, 30.0);
        let surfel = s.surfel(&origin, 10, 1e-6).expect("valid plane");
        assert!(surfel.normal.z.abs() > 0.999);
        assert!((surfel.mean - Vector3::new(10.225, 20.225, 30.0)).norm() < 1e-12);
        assert!(surfel.eigenvalues[0].abs() < 1e-12);
    }

    #[test]
    fn a_line_is_not_a_valid_surfel() {
        let mut s = SurfelStats::default();
        (0..20).for_each(|i| s.add(&Vector3::new(i as f64 * 0.05, 0.0, 0.0)));
        assert!(s.surfel(&Vector3::zeros(), 10, 1e-6).is_none());
    }
}
