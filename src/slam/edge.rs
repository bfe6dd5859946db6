//! A pose-graph edge: its error, its Jacobians and the covariance algebra it needs, in the
//! convention of [`crate::math::se3`] (twist `(ρ, φ)`, translation first; nodes updated on the
//! left, `T ← exp(δ) · T`).
//!
//! An edge from node `a` to node `b` measures `a_from_b = Z`. Its error is the right-hand twist
//! `e = log(Z⁻¹ · T_a⁻¹ · T_b)`, zero when the estimate agrees. With left updates of both nodes,
//! `T_a⁻¹ T_b ← T_a⁻¹ T_b · exp(Ad(T_b⁻¹)(δ_b − δ_a))` to first order, so
//! `∂e/∂δ_b = J_r⁻¹(e) · Ad(T_b⁻¹)` and `∂e/∂δ_a = −∂e/∂δ_b`.

use nalgebra::{Matrix3, Matrix6, Vector3};

use crate::math::se3::{self, skew, so3_left_jacobian_inv};
use crate::math::{Pose, Twist};

/// Where an edge came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Consecutive keyframes, from the egocentric odometry (never robustified).
    Odometry,
    /// A verified loop closure (Cauchy kernel; can be switched off by the graph).
    Loop,
}

/// One relative-pose measurement between two nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// The node the measurement is expressed in.
    pub from: usize,
    /// The measured node.
    pub to: usize,
    /// The measurement `from_from_to` (`p_from = Z · p_to`).
    pub from_from_to: Pose,
    /// Information (inverse covariance) of the right-hand error twist.
    pub information: Matrix6<f64>,
    /// Odometry or loop.
    pub kind: EdgeKind,
    /// `false` once the graph switched it off as inconsistent.
    pub active: bool,
}

impl Edge {
    /// The error twist at the estimate `world_from_from`, `world_from_to`.
    pub fn error(&self, world_from_from: &Pose, world_from_to: &Pose) -> Twist {
        se3::log(&(self.from_from_to.inverse() * world_from_from.inverse() * world_from_to))
    }

    /// The error and its Jacobians with respect to the left twists of `from` and `to`.
    pub fn linearize(
        &self,
        world_from_from: &Pose,
        world_from_to: &Pose,
    ) -> (Twist, Matrix6<f64>, Matrix6<f64>) {
        let e = self.error(world_from_from, world_from_to);
        let j_to = right_jacobian_inv(&e) * adjoint(&world_from_to.inverse());
        (e, -j_to, j_to)
    }

    /// `eᵀ Ω e` at the estimate.
    pub fn chi2(&self, world_from_from: &Pose, world_from_to: &Pose) -> f64 {
        let e = self.error(world_from_from, world_from_to);
        e.dot(&(self.information * e))
    }
}

/// The adjoint of a pose for translation-first twists: `T · exp(ξ) · T⁻¹ = exp(Ad(T) ξ)`,
/// `Ad(T) = [[R, [t]× R], [0, R]]`.
pub fn adjoint(pose: &Pose) -> Matrix6<f64> {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&t) * r));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// Barfoot's `Q(ρ, φ)`, the upper-right block of the SE(3) left Jacobian.
fn q_block(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let (p, r) = (skew(phi), skew(rho));
    let (c1, c2, c3) = if theta < 1e-4 {
        (1.0 / 6.0, 1.0 / 24.0, -1.0 / 60.0)
    } else {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        (
            (theta - s) / (t2 * theta),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t2 * theta),
        )
    };
    0.5 * r
        + c1 * (p * r + r * p + p * r * p)
        + c2 * (p * p * r + r * p * p - 3.0 * p * r * p)
        + c3 * (p * r * p * p + p * p * r * p)
}

/// The inverse of the SE(3) left Jacobian for translation-first twists.
pub fn left_jacobian_inv(xi: &Twist) -> Matrix6<f64> {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let j_inv = so3_left_jacobian_inv(&phi);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&j_inv);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-j_inv * q_block(&rho, &phi) * j_inv));
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&j_inv);
    out
}

/// `J_r⁻¹(ξ) = J_l⁻¹(−ξ)`: `log(exp(ξ) · exp(ε)) ≈ ξ + J_r⁻¹(ξ) ε`.
pub fn right_jacobian_inv(xi: &Twist) -> Matrix6<f64> {
    left_jacobian_inv(&(-xi))
}

/// The covariance of the right-hand error of a measurement `Z` whose covariance `left` is over
/// its left twist (`Z ← exp(δ) Z`, as registration reports it): `Ad(Z⁻¹) Σ Ad(Z⁻¹)ᵀ`.
pub fn right_covariance(z: &Pose, left: &Matrix6<f64>) -> Matrix6<f64> {
    let ad = adjoint(&z.inverse());
    ad * left * ad.transpose()
}

/// The diagonal covariance of translation σ `sigma_m` and rotation σ `sigma_rad`.
pub fn isotropic_covariance(sigma_m: f64, sigma_rad: f64) -> Matrix6<f64> {
    let (t, r) = (sigma_m * sigma_m, sigma_rad * sigma_rad);
    Matrix6::from_diagonal(&nalgebra::Vector6::new(t, t, t, r, r, r))
}

/// The information of a covariance: `None` unless it is finite, symmetric and positive
/// definite.
pub fn information_of(covariance: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    if !covariance.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sym = 0.5 * (covariance + covariance.transpose());
    if (sym - covariance).abs().max() > 1e-9 * covariance.abs().max().max(1e-300) {
        return None;
    }
    let info = sym.cholesky()?.inverse();
    info.iter().all(|v| v.is_finite()).then_some(info)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(xi: [f64; 6]) -> Pose {
        se3::exp(&Twist::from_row_slice(&xi))
    }

    #[test]
    fn adjoint_moves_a_twist_across_a_pose() {
        let t = pose([0.5, -1.2, 2.0, 0.3, -0.6, 0.9]);
        let xi = Twist::new(0.1, 0.2, -0.3, 0.05, -0.02, 0.04);
        let lhs = t * se3::exp(&xi) * t.inverse();
        let rhs = se3::exp(&(adjoint(&t) * xi));
        assert!(se3::log(&(lhs * rhs.inverse())).norm() < 1e-12);
    }

    #[test]
    fn right_jacobian_inverse_matches_finite_differences() {
        for xi in [
            [0.4, -1.0, 0.2, 0.3, -0.5, 0.9],
            [1.0, 2.0, -0.5, 1e-6, 0.0, -1e-6],
            [-0.2, 0.1, 0.3, 2.5, 0.1, -0.3],
        ] {
            let xi = Twist::from_row_slice(&xi);
            let analytic = right_jacobian_inv(&xi);
            let h = 1e-6;
            for k in 0..6 {
                let mut d = Twist::zeros();
                d[k] = h;
                let plus = se3::log(&(se3::exp(&xi) * se3::exp(&d)));
                let minus = se3::log(&(se3::exp(&xi) * se3::exp(&(-d))));
                let numeric = (plus - minus) / (2.0 * h);
                assert!(
                    (numeric - analytic.column(k)).norm() < 1e-6,
                    "xi {xi}, column {k}: {numeric} vs {}",
                    analytic.column(k)
                );
            }
        }
    }

    #[test]
    fn edge_jacobians_match_finite_differences() {
        let a = pose([1.0, 2.0, 0.5, 0.1, -0.2, 0.7]);
        let b = pose([3.0, 1.5, 0.2, -0.3, 0.2, 1.9]);
        // A measurement off the estimate, so the error (and J_r⁻¹) is far from zero.
        let z = a.inverse() * b * pose([0.3, -0.2, 0.1, 0.2, -0.1, 0.3]);
        let edge = Edge {
            from: 0,
            to: 1,
            from_from_to: z,
            information: Matrix6::identity(),
            kind: EdgeKind::Loop,
            active: true,
        };
        let (e, j_a, j_b) = edge.linearize(&a, &b);
        assert!(e.norm() > 0.3);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let num_a = (edge.error(&se3::left_update(&d, &a), &b)
                - edge.error(&se3::left_update(&(-d), &a), &b))
                / (2.0 * h);
            let num_b = (edge.error(&a, &se3::left_update(&d, &b))
                - edge.error(&a, &se3::left_update(&(-d), &b)))
                / (2.0 * h);
            assert!((num_a - j_a.column(k)).norm() < 1e-6, "from, column {k}");
            assert!((num_b - j_b.column(k)).norm() < 1e-6, "to, column {k}");
        }
    }

    #[test]
    fn information_refuses_nan_and_indefinite_covariances() {
        assert!(information_of(&Matrix6::identity()).is_some());
        let mut nan = Matrix6::identity();
        nan[(2, 3)] = f64::NAN;
        assert!(information_of(&nan).is_none());
        assert!(information_of(&(-Matrix6::identity())).is_none());
        assert!(information_of(&Matrix6::from_element(f64::INFINITY)).is_none());
    }

    #[test]
    fn right_covariance_matches_sampled_perturbations() {
        // A left perturbation δ of Z is the right perturbation Ad(Z⁻¹) δ.
        let z = pose([1.0, -2.0, 0.5, 0.4, 0.1, -0.7]);
        let delta = Twist::new(1e-4, -2e-4, 3e-4, 1e-4, 2e-4, -1e-4);
        let right = se3::log(&(z.inverse() * se3::exp(&delta) * z));
        assert!((right - adjoint(&z.inverse()) * delta).norm() < 1e-10);
        let cov = right_covariance(&z, &Matrix6::identity());
        assert!((cov - cov.transpose()).norm() < 1e-12);
    }
}
