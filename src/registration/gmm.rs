//! The multi-resolution surfel Gaussian mixture (mrs_laser_map, Droeschel & Behnke).
//!
//! For scan surfel `i` at `q = T μᵢ` and a candidate map surfel `j`:
//! `Σ = Σⱼ + R Σᵢ Rᵀ + σ² I`, `d = μⱼ − q`, and the soft assignment
//! `wᵢⱼ ∝ Nⱼ · exp(−½ dᵀ Σ⁻¹ d) / sqrt(|Σ|)` normalised with an outlier term, then scaled by the
//! scan surfel's point count. The error `Σ wᵢⱼ dᵀ Ωᵢⱼ d` is minimised with the weights and Ω
//! frozen per linearisation (EM), where `Ω = n nᵀ / (nᵀ Σ n)` keeps only the information along
//! the map surfel's normal (see [`plane_information`]).

use nalgebra::{Matrix3, Vector3};

use super::{
    LinearSystem, Objective, ScanSurfel, SurfelMap, association_level, for_each_neighbour,
};
use crate::math::{Pose, se3};
use crate::surfel::Surfel;

/// One frozen surfel pair: the map mean, the information `Ω` and the weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfelPairFactor {
    /// Scan surfel mean in the sensor frame.
    pub scan_mean: Vector3<f64>,
    /// Map surfel mean in the world frame.
    pub map_mean: Vector3<f64>,
    /// `Ω` of the pair (see [`plane_information`]).
    pub information: Matrix3<f64>,
    /// Assignment weight times the scan surfel's point count.
    pub weight: f64,
}

impl SurfelPairFactor {
    /// The residual `d = μⱼ − T μᵢ`.
    pub fn residual(&self, pose: &Pose) -> Vector3<f64> {
        self.map_mean - pose.transform_vector(&self.scan_mean) - pose.translation.vector
    }

    /// Weighted error `w dᵀ Ω d` at `pose`.
    pub fn error(&self, pose: &Pose) -> f64 {
        let d = self.residual(pose);
        self.weight * d.dot(&(self.information * d))
    }

    /// The normal equations of this pair: `J = ∂d/∂δ = −[I, −[q]×]` (left update).
    pub fn linearize(&self, pose: &Pose) -> LinearSystem {
        let q = pose.transform_vector(&self.scan_mean) + pose.translation.vector;
        let d = self.map_mean - q;
        let j = -se3::point_jacobian(&q);
        let jt_omega = j.transpose() * self.information;
        LinearSystem {
            h: self.weight * jt_omega * j,
            b: self.weight * jt_omega * d,
            error: self.weight * d.dot(&(self.information * d)),
            inliers: 1,
        }
    }
}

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
    pairs: Vec<SurfelPairFactor>,
    /// Scan surfels whose total assignment weight is ≥ ½ at the last linearisation.
    pub matched: usize,
}

/// Assignment weights below this are dropped (they change nothing but the cost).
const MIN_WEIGHT: f64 = 1e-3;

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
            matched: 0,
        }
    }

    /// The frozen pairs of the last linearisation.
    pub fn pairs(&self) -> &[SurfelPairFactor] {
        &self.pairs
    }

    /// Appends the pairs of scan surfel `i` at `pose`; returns its total assignment weight.
    fn associate(&mut self, i: usize, pose: &Pose) -> f64 {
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
        let rotation = pose.rotation.to_rotation_matrix();
        let scan_cov = rotation.matrix() * s.surfel.covariance * rotation.matrix().transpose();
        let total_count: f64 = cache.surfels.iter().map(|m| f64::from(m.count)).sum();
        // Outlier density: uniform over the neighbourhood volume, (2π)^{3/2} folded in.
        let volume = (3.0 * size).powi(3);
        let outlier = self.outlier_prior / (1.0 - self.outlier_prior) / volume
            * (2.0 * std::f64::consts::PI).powf(1.5);
        let start = self.pairs.len();
        let mut normaliser = outlier;
        for m in &cache.surfels {
            let cov = m.covariance + scan_cov + Matrix3::from_diagonal_element(sigma_sq);
            let Some(chol) = cov.cholesky() else { continue };
            let d = m.mean - q.coords;
            let mahalanobis = d.dot(&chol.solve(&d));
            let density = f64::from(m.count) / total_count * (-0.5 * mahalanobis).exp()
                / cov.determinant().sqrt();
            normaliser += density;
            self.pairs.push(SurfelPairFactor {
                scan_mean: s.surfel.mean,
                map_mean: m.mean,
                information: plane_information(&m.normal, &cov),
                weight: density,
            });
        }
        let count = f64::from(s.surfel.count);
        let mut assigned = 0.0;
        for pair in &mut self.pairs[start..] {
            pair.weight /= normaliser;
            assigned += pair.weight;
            pair.weight *= count;
        }
        let kept = start + retain_heavy(&mut self.pairs[start..], count * MIN_WEIGHT);
        self.pairs.truncate(kept);
        assigned
    }
}

/// The residual's information along the map normal only, `n nᵀ / (nᵀ Σ n)`: the full
/// `Σ⁻¹` also penalises the in-plane offset of the two means, which is an artefact of where the
/// cells cut the surface (it biased the synthetic room by 0.2–0.5°), not information.
pub fn plane_information(normal: &Vector3<f64>, cov: &Matrix3<f64>) -> Matrix3<f64> {
    normal * normal.transpose() / normal.dot(&(cov * normal))
}

/// Moves the pairs with weight ≥ `min` to the front; returns how many there are.
fn retain_heavy(pairs: &mut [SurfelPairFactor], min: f64) -> usize {
    let mut kept = 0;
    for k in 0..pairs.len() {
        if pairs[k].weight >= min {
            pairs.swap(kept, k);
            kept += 1;
        }
    }
    kept
}

impl<M: SurfelMap + ?Sized> Objective for GmmObjective<'_, M> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        self.pairs.clear();
        self.matched = 0;
        for i in 0..self.scan.len() {
            if self.associate(i, pose) >= 0.5 {
                self.matched += 1;
            }
        }
        self.pairs
            .iter()
            .fold(LinearSystem::default(), |acc, p| acc + p.linearize(pose))
    }

    fn error(&self, pose: &Pose) -> f64 {
        self.pairs.iter().map(|p| p.error(pose)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Twist;
    use nalgebra::Matrix3;

    fn factor() -> SurfelPairFactor {
        let a = Matrix3::new(2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8);
        SurfelPairFactor {
            scan_mean: Vector3::new(1.2, -0.4, 2.5),
            map_mean: Vector3::new(0.7, 0.9, -1.1),
            information: a * a.transpose(),
            weight: 3.5,
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let f = factor();
        let pose = se3::exp(&Twist::new(0.3, -0.2, 0.5, 0.2, -0.4, 0.7));
        let h = 1e-6;
        let q = pose * nalgebra::Point3::from(f.scan_mean);
        let j = -se3::point_jacobian(&q.coords);
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let plus = f.residual(&se3::left_update(&d, &pose));
            let minus = f.residual(&se3::left_update(&(-d), &pose));
            let numeric = (plus - minus) / (2.0 * h);
            assert!((numeric - j.column(k)).norm() < 1e-7, "column {k}");
        }
    }

    #[test]
    fn gradient_matches_finite_differences_of_the_error() {
        let f = factor();
        let pose = se3::exp(&Twist::new(0.3, -0.2, 0.5, 0.2, -0.4, 0.7));
        let sys = f.linearize(&pose);
        assert!((sys.error - f.error(&pose)).abs() < 1e-12);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let numeric = (f.error(&se3::left_update(&d, &pose))
                - f.error(&se3::left_update(&(-d), &pose)))
                / (2.0 * h);
            // error = w dᵀΩd → ∂/∂δ = 2 Jᵀ Ω d w = 2 b.
            assert!(
                (numeric - 2.0 * sys.b[k]).abs() < 1e-5 * (1.0 + numeric.abs()),
                "k {k}"
            );
        }
    }

    #[test]
    fn gauss_newton_step_of_one_pair_zeroes_its_translation_residual() {
        let mut f = factor();
        f.information = Matrix3::identity();
        let pose = Pose::identity();
        let mut sys = f.linearize(&pose);
        // Regularise the rotation so only translation moves.
        for k in 3..6 {
            sys.h[(k, k)] += 1e9;
        }
        let step = sys.solve_damped(0.0).unwrap();
        let after = f.residual(&se3::left_update(&step, &pose));
        assert!(after.norm() < 1e-6, "{after}");
    }
}
