//! The multi-resolution surfel Gaussian mixture (mrs_laser_map, Droeschel & Behnke).
//!
//! For scan surfel `i` at `q = T μᵢ` and a candidate map surfel `j`:
//! `Σ = Σⱼ + R Σᵢ Rᵀ + σ² I`, `d = μⱼ − q`, and the soft assignment
//! `wᵢⱼ ∝ Nⱼ · exp(−½ dᵀ Σ⁻¹ d) / sqrt(|Σ|)` normalised with an outlier term, then scaled by the
//! scan surfel's point count. The error `Σ wᵢⱼ dᵀ Ωᵢⱼ d` is minimised with the weights and Ω
//! frozen per linearisation (EM), where `Ω = n nᵀ / (nᵀ Σ n)` keeps only the information along
//! the map surfel's normal (see [`plane_variance`]). With that rank-one `Ω` a pair is a plane
//! factor: `w dᵀ Ω d = (w / nᵀ Σ n) (nᵀ d)²`, so both methods share [`PointPlaneFactor`] and its
//! batch evaluation.

use nalgebra::{Matrix3, Vector3};

use super::point_to_plane::{error_all, linearize_all};
use super::{
    LinearSystem, Objective, PointPlaneFactor, ScanSurfel, SurfelMap, association_level,
    for_each_neighbour,
};
use crate::math::Pose;
use crate::surfel::Surfel;

/// Candidate map surfels of one scan surfel, cached while its cell does not change.
#[derive(Clone, Debug, Default)]
struct Candidates {
    cell: Option<(usize, [i32; 3])>,
    surfels: Vec<Surfel>,
}

/// The mixture objective of one scan against one map.
pub struct GmmObjective<'a, M: SurfelMap + ?Sized> {
    map: &'a M,
    scan: &'a [ScanSurfel],
    sigma_cell_fraction: f64,
    outlier_prior: f64,
    candidates: Vec<Candidates>,
    pairs: Vec<PointPlaneFactor>,
    /// One scan surfel's candidates being weighed: density, map mean, normal, `nᵀΣn`.
    weighed: Vec<(f64, Vector3<f64>, Vector3<f64>, f64)>,
    /// Scan surfels whose total assignment weight is ≥ ½ at the last linearisation.
    pub matched: usize,
}

/// Assignment weights below this are dropped (they change nothing but the cost).
const MIN_WEIGHT: f64 = 1e-3;

/// Candidates whose squared distance exceeds this many times the trace of the pair's covariance
/// are not weighed: `exp(−18)` times at most `σ⁻³` is below 1e-4 of the outlier density.
const MAX_MAHALANOBIS: f64 = 36.0;

impl<'a, M: SurfelMap + ?Sized> GmmObjective<'a, M> {
    /// The objective of `scan` (surfels in the sensor frame) against `map`.
    pub fn new(
        map: &'a M,
        scan: &'a [ScanSurfel],
        sigma_cell_fraction: f64,
        outlier_prior: f64,
    ) -> Self {
        Self {
            map,
            scan,
            sigma_cell_fraction,
            outlier_prior,
            candidates: vec![Candidates::default(); scan.len()],
            pairs: Vec::new(),
            weighed: Vec::new(),
            matched: 0,
        }
    }

    /// The frozen pairs of the last linearisation.
    pub fn pairs(&self) -> &[PointPlaneFactor] {
        &self.pairs
    }

    /// Appends the pairs of scan surfel `i` at `pose` (`rotation` its matrix); returns its total
    /// assignment weight.
    fn associate(&mut self, i: usize, pose: &Pose, rotation: &Matrix3<f64>) -> f64 {
        let s = &self.scan[i];
        let q = pose * nalgebra::Point3::from(s.surfel.mean);
        let Some((level, key)) = association_level(self.map, s.level, &q.coords) else {
            return 0.0;
        };
        let cache = &mut self.candidates[i];
        if cache.cell != Some((level, key)) {
            cache.cell = Some((level, key));
            cache.surfels.clear();
            for_each_neighbour(self.map, level, key, |m| cache.surfels.push(*m));
        }
        let size = self.map.cell_size(level);
        let sigma_sq = (self.sigma_cell_fraction * size).powi(2);
        let scan_cov = rotation * s.surfel.covariance * rotation.transpose();
        let total_count: f64 = cache.surfels.iter().map(|m| f64::from(m.count)).sum();
        // Outlier density: uniform over the neighbourhood volume, (2π)^{3/2} folded in.
        let volume = (3.0 * size).powi(3);
        let outlier = self.outlier_prior / (1.0 - self.outlier_prior) / volume
            * (2.0 * std::f64::consts::PI).powf(1.5);
        let mut normaliser = outlier;
        self.weighed.clear();
        let scan_trace = s.surfel.covariance.trace() + 3.0 * sigma_sq;
        let viewpoint = pose.translation.vector;
        for m in &cache.surfels {
            // The far face of a thin wall lies within a cell of the near one, with the same
            // normal up to its sign: only faces the sensor can see are candidates.
            if !m.visible_from(&viewpoint) {
                continue;
            }
            let d = m.mean - q.coords;
            // dᵀΣ⁻¹d ≥ |d|² / trace Σ: beyond the bound the density is below 1e-4 of the
            // outlier term at the default σ of 0.1 cell (|Σ| ≥ σ⁶), so the pair would be
            // dropped; skip its factorisation.
            if d.norm_squared() > MAX_MAHALANOBIS * (m.covariance.trace() + scan_trace) {
                continue;
            }
            let cov = m.covariance + scan_cov + Matrix3::from_diagonal_element(sigma_sq);
            let Some((mahalanobis, det)) = mahalanobis_and_det(&cov, &d) else {
                continue;
            };
            let density =
                f64::from(m.count) / total_count * (-0.5 * mahalanobis).exp() / det.sqrt();
            normaliser += density;
            let variance = plane_variance(&m.normal, &cov);
            self.weighed.push((density, m.mean, m.normal, variance));
        }
        let count = f64::from(s.surfel.count);
        let mut assigned = 0.0;
        for &(density, mean, normal, variance) in &self.weighed {
            let weight = density / normaliser;
            assigned += weight;
            if weight >= MIN_WEIGHT {
                self.pairs.push(PointPlaneFactor {
                    point: s.surfel.mean,
                    plane_point: mean,
                    normal,
                    weight: weight * count / variance,
                });
            }
        }
        assigned
    }
}

/// `dᵀ Σ⁻¹ d` and `|Σ|` of a symmetric 3×3 `Σ` by its `L D Lᵀ` factorisation (no square
/// roots, no loops: this is the innermost step of the mixture); `None` unless positive definite.
#[inline]
pub fn mahalanobis_and_det(cov: &Matrix3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
    let d0 = cov[(0, 0)];
    if d0 <= 0.0 {
        return None;
    }
    let (l10, l20) = (cov[(1, 0)] / d0, cov[(2, 0)] / d0);
    let d1 = cov[(1, 1)] - l10 * l10 * d0;
    if d1 <= 0.0 {
        return None;
    }
    let l21 = (cov[(2, 1)] - l20 * l10 * d0) / d1;
    let d2 = cov[(2, 2)] - l20 * l20 * d0 - l21 * l21 * d1;
    if d2 <= 0.0 {
        return None;
    }
    let y0 = d.x;
    let y1 = d.y - l10 * y0;
    let y2 = d.z - l20 * y0 - l21 * y1;
    Some((y0 * y0 / d0 + y1 * y1 / d1 + y2 * y2 / d2, d0 * d1 * d2))
}

/// The pair's variance along the map normal, `nᵀ Σ n`: its information is `n nᵀ / (nᵀ Σ n)`.
/// The full `Σ⁻¹` also penalises the in-plane offset of the two means, which is an artefact of
/// where the cells cut the surface (it biased the synthetic room by 0.2–0.5°), not information.
pub fn plane_variance(normal: &Vector3<f64>, cov: &Matrix3<f64>) -> f64 {
    normal.dot(&(cov * normal))
}

impl<M: SurfelMap + ?Sized> Objective for GmmObjective<'_, M> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        self.pairs.clear();
        self.matched = 0;
        let rotation = pose.rotation.to_rotation_matrix().into_inner();
        for i in 0..self.scan.len() {
            if self.associate(i, pose, &rotation) >= 0.5 {
                self.matched += 1;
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
    use crate::math::{Twist, se3};

    #[test]
    fn ldlt_terms_match_the_cholesky() {
        let a = Matrix3::new(2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8);
        let cov = a * a.transpose() + Matrix3::identity() * 1e-3;
        let d = Vector3::new(0.4, -1.1, 0.7);
        let (m, det) = mahalanobis_and_det(&cov, &d).expect("positive definite");
        let chol = cov.cholesky().expect("positive definite");
        assert!((m - d.dot(&chol.solve(&d))).abs() < 1e-10 * m);
        assert!((det - cov.determinant()).abs() < 1e-10 * det);
        let singular = Matrix3::new(1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(mahalanobis_and_det(&singular, &d).is_none());
    }

    /// The plane factor of weight `w / nᵀΣn` has the normal equations of the pair's full form,
    /// `J = −[I, −[q]×]`, `H = w Jᵀ Ω J`, `b = w Jᵀ Ω d`, `Ω = n nᵀ / nᵀΣn`.
    #[test]
    fn plane_factor_equals_the_rank_one_information_form() {
        let a = Matrix3::new(2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8);
        let cov = a * a.transpose();
        let normal = Vector3::new(0.3, -0.5, 0.8).normalize();
        let (scan_mean, map_mean, w) = (
            Vector3::new(1.2, -0.4, 2.5),
            Vector3::new(0.7, 0.9, -1.1),
            3.5,
        );
        let pose = se3::exp(&Twist::new(0.3, -0.2, 0.5, 0.2, -0.4, 0.7));
        let omega = normal * normal.transpose() / plane_variance(&normal, &cov);
        let q = pose * nalgebra::Point3::from(scan_mean);
        let d = map_mean - q.coords;
        let j = -se3::point_jacobian(&q.coords);
        let h = w * j.transpose() * omega * j;
        let b = w * j.transpose() * omega * d;
        let factor = PointPlaneFactor {
            point: scan_mean,
            plane_point: map_mean,
            normal,
            weight: w / plane_variance(&normal, &cov),
        };
        let sys = factor.linearize(&pose);
        assert!((sys.h - h).norm() < 1e-9 * h.norm());
        assert!((sys.b - b).norm() < 1e-9 * (1.0 + b.norm()));
        assert!((sys.error - w * d.dot(&(omega * d))).abs() < 1e-9);
    }
}
