//! Observability of the pose from the information matrix (the Hessian over the left twist).
//!
//! Rotation is scaled by a lever arm (the RMS range of the scan candidates), so that a rotation of
//! `φ` rad counts like a displacement of `φ·lever` m; then the eigenvalues of the scaled matrix
//! are comparable. A tiny smallest/largest ratio means a direction the scan does not constrain
//! (a corridor's axis, a plane's in-plane motions); the covariance shows it as a huge variance.

use nalgebra::{Matrix6, SymmetricEigen, Vector6};

/// An information matrix with its eigen-analysis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Information {
    /// The information (Hessian) over the left twist `(ρ, φ)`.
    pub matrix: Matrix6<f64>,
    /// Smallest / largest eigenvalue of the lever-scaled matrix (0 when singular).
    pub condition: f64,
    /// Unit twist (unscaled) of the least constrained direction.
    pub weakest_direction: Vector6<f64>,
    /// The covariance: the inverse, with unobservable directions given a huge variance.
    pub covariance: Matrix6<f64>,
}

/// Relative floor for eigenvalues when inverting: a direction below it gets variance
/// `1 / (floor · λ_max)`, which is how the covariance shows an unobservable direction.
const EIGEN_FLOOR: f64 = 1e-12;

/// The lever scaling `S = diag(1, 1, 1, 1/l, 1/l, 1/l)` (`l = lever_m`, 1 when not a positive
/// number) and the eigen-decomposition of `S h S`, the information over the scaled twist
/// `y = S⁻¹ δ`.
pub(super) fn scaled_eigen(
    h: &Matrix6<f64>,
    lever_m: f64,
) -> (Vector6<f64>, SymmetricEigen<f64, nalgebra::U6>) {
    let lever = if lever_m.is_finite() && lever_m > 0.0 {
        lever_m
    } else {
        1.0
    };
    let scale = Vector6::new(1.0, 1.0, 1.0, 1.0 / lever, 1.0 / lever, 1.0 / lever);
    let s = Matrix6::from_diagonal(&scale);
    let scaled = s * h * s;
    (
        scale,
        SymmetricEigen::new(0.5 * (scaled + scaled.transpose())),
    )
}

/// Analyses `h` with rotations scaled by `lever_m`.
pub fn information_of(h: &Matrix6<f64>, lever_m: f64) -> Information {
    let (scale, eig) = scaled_eigen(h, lever_m);
    let s = Matrix6::from_diagonal(&scale);
    let (mut min_k, mut max_v) = (0, 0.0f64);
    for k in 0..6 {
        max_v = max_v.max(eig.eigenvalues[k]);
        if eig.eigenvalues[k] < eig.eigenvalues[min_k] {
            min_k = k;
        }
    }
    let condition = if max_v > 0.0 && max_v.is_finite() {
        (eig.eigenvalues[min_k] / max_v).max(0.0)
    } else {
        0.0
    };
    let floor = (max_v * EIGEN_FLOOR).max(f64::MIN_POSITIVE);
    let inv = Vector6::from_fn(|k, _| 1.0 / eig.eigenvalues[k].max(floor));
    let scaled_cov = eig.eigenvectors * Matrix6::from_diagonal(&inv) * eig.eigenvectors.transpose();
    let weakest = s * eig.eigenvectors.column(min_k);
    Information {
        matrix: *h,
        condition,
        weakest_direction: weakest.normalize(),
        covariance: s * scaled_cov * s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn well_posed_information_inverts_exactly() {
        let a = Matrix6::from_fn(|i, j| {
            ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 2.0 } else { 0.0 }
        });
        let h = a * a.transpose();
        let info = information_of(&h, 5.0);
        assert!((info.covariance * h - Matrix6::identity()).norm() < 1e-9);
        assert!(info.condition > 1e-3);
    }

    #[test]
    fn missing_direction_is_found_and_has_huge_variance() {
        let mut h = Matrix6::identity() * 100.0;
        h[(0, 0)] = 0.0;
        let info = information_of(&h, 5.0);
        assert!(info.condition < 1e-12);
        assert!(info.weakest_direction[0].abs() > 0.999);
        assert!(info.covariance[(0, 0)] > 1e6 * info.covariance[(1, 1)]);
    }
}
