//! SE(3) exponential and logarithm, the convention used everywhere in egomap.
//!
//! # Convention (written once, here)
//! - A twist is `ξ = (ρ, φ) ∈ ℝ⁶`: **translation part first**, rotation part second
//!   (`ξ[0..3] = ρ`, `ξ[3..6] = φ`, φ a rotation vector in radians).
//! - `hat(ξ) = [[φ]×, ρ; 0, 0]`, `exp(ξ) = (exp([φ]×), V(φ) ρ)`.
//! - Perturbations are applied on the **left**, in the world (target) frame:
//!   `T ← exp(δ) · T`. The derivative of a transformed point is therefore
//!   `∂(exp(δ)·T·p)/∂δ |₀ = [ I₃ , −[T·p]× ]` (see [`point_jacobian`]).
//! - The pose covariance reported by registration is over this left twist.

use nalgebra::{Isometry3, Matrix3, Matrix3x6, Translation3, UnitQuaternion, Vector3, Vector6};

/// A rigid transform `a_from_b`: `p_a = a_from_b * p_b`.
pub type Pose = Isometry3<f64>;
/// A twist `(ρ, φ)`: translation first, rotation vector second.
pub type Twist = Vector6<f64>;

/// Below this rotation angle (rad) the series expansions are used.
const SMALL_ANGLE: f64 = 1e-6;

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The left Jacobian of SO(3), `V(φ)`, mapping ρ to the translation of `exp(ξ)`.
pub fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < SMALL_ANGLE {
        return Matrix3::identity() + 0.5 * k + k * k / 6.0;
    }
    let t2 = theta * theta;
    Matrix3::identity()
        + (1.0 - theta.cos()) / t2 * k
        + (theta - theta.sin()) / (t2 * theta) * k * k
}

/// The inverse of [`so3_left_jacobian`].
pub fn so3_left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < SMALL_ANGLE {
        return Matrix3::identity() - 0.5 * k + k * k / 12.0;
    }
    let half = 0.5 * theta;
    let coef = (1.0 - half * half.cos() / half.sin()) / (theta * theta);
    Matrix3::identity() - 0.5 * k + coef * k * k
}

/// `exp(ξ)`: the pose of a twist.
pub fn exp(xi: &Twist) -> Pose {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    let translation = so3_left_jacobian(&phi) * rho;
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// `log(T)`: the twist of a pose, with the rotation angle in `[0, π]`.
pub fn log(pose: &Pose) -> Twist {
    let phi = pose.rotation.scaled_axis();
    let rho = so3_left_jacobian_inv(&phi) * pose.translation.vector;
    Twist::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The left update `exp(δ) · T`.
pub fn left_update(delta: &Twist, pose: &Pose) -> Pose {
    exp(delta) * pose
}

/// `∂(exp(δ)·q)/∂δ` at `δ = 0` for a point `q = T·p` already transformed: `[I₃, −[q]×]`.
pub fn point_jacobian(q: &Vector3<f64>) -> Matrix3x6<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(q)));
    j
}

/// Geodesic interpolation `exp(s · log(b · a⁻¹)) · a`; `s = 0` gives `a`, `s = 1` gives `b`.
/// Extrapolates for `s` outside `[0, 1]` (constant velocity).
pub fn interpolate(a: &Pose, b: &Pose, s: f64) -> Pose {
    let delta = log(&(b * a.inverse()));
    exp(&(delta * s)) * a
}

/// Translation (m) and rotation angle (rad) of a pose.
pub fn magnitude(pose: &Pose) -> (f64, f64) {
    (pose.translation.vector.norm(), pose.rotation.angle())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn twist() -> impl Strategy<Value = Twist> {
        (
            prop::array::uniform3(-5.0..5.0f64),
            prop::array::uniform3(-1.5..1.5f64),
        )
            .prop_map(|(r, p)| Twist::new(r[0], r[1], r[2], p[0], p[1], p[2]))
    }

    proptest! {
        #[test]
        fn log_inverts_exp(xi in twist()) {
            let back = log(&exp(&xi));
            prop_assert!((back - xi).norm() < 1e-9, "{xi} -> {back}");
        }

        #[test]
        fn jacobian_inverse_is_inverse(xi in twist()) {
            let phi = Vector3::new(xi[3], xi[4], xi[5]);
            let prod = so3_left_jacobian(&phi) * so3_left_jacobian_inv(&phi);
            prop_assert!((prod - Matrix3::identity()).norm() < 1e-9);
        }

        #[test]
        fn interpolation_ends_are_exact(a in twist(), b in twist()) {
            let (pa, pb) = (exp(&a), exp(&b));
            prop_assert!(log(&(interpolate(&pa, &pb, 0.0) * pa.inverse())).norm() < 1e-9);
            prop_assert!(log(&(interpolate(&pa, &pb, 1.0) * pb.inverse())).norm() < 1e-9);
        }
    }

    #[test]
    fn small_angles_match_series() {
        let xi = Twist::new(0.3, -0.2, 0.1, 1e-8, -2e-8, 3e-9);
        let p = exp(&xi);
        assert!((p.translation.vector - Vector3::new(0.3, -0.2, 0.1)).norm() < 1e-7);
        assert!((log(&p) - xi).norm() < 1e-12);
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        let pose = exp(&Twist::new(0.4, -1.0, 0.2, 0.3, -0.5, 0.9));
        let p = Vector3::new(1.5, -0.7, 2.2);
        let q = pose * nalgebra::Point3::from(p);
        let analytic = point_jacobian(&q.coords);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let plus = left_update(&d, &pose) * nalgebra::Point3::from(p);
            let minus = left_update(&(-d), &pose) * nalgebra::Point3::from(p);
            let numeric = (plus.coords - minus.coords) / (2.0 * h);
            assert!((numeric - analytic.column(k)).norm() < 1e-7, "column {k}");
        }
    }
}
