//! Trajectory errors for the tests: ATE after SE(3) alignment (Horn/Umeyama without scale) and
//! consecutive-frame RPE.

use egomap::math::Pose;
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The rigid transform `a_from_b` minimising Σ |a_i − T b_i|² (Umeyama without scale).
pub fn align(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Pose {
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let cross: Matrix3<f64> = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - ca) * (y - cb).transpose())
        .sum();
    let svd = cross.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(u * d * v_t);
    let t = ca - r * cb;
    Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// ATE RMSE (m) of `estimate` against `truth` after the best rigid alignment.
pub fn ate_rmse(truth: &[Pose], estimate: &[Pose]) -> f64 {
    let a: Vec<_> = truth.iter().map(|p| p.translation.vector).collect();
    let b: Vec<_> = estimate.iter().map(|p| p.translation.vector).collect();
    let t = align(&a, &b);
    let sq: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - (t * nalgebra::Point3::from(*y)).coords).norm_squared())
        .sum();
    (sq / a.len() as f64).sqrt()
}

/// Consecutive relative pose errors: (translation m, rotation rad) per step.
pub fn rpe(truth: &[Pose], estimate: &[Pose]) -> Vec<(f64, f64)> {
    truth
        .windows(2)
        .zip(estimate.windows(2))
        .map(|(g, e)| {
            let err = (g[0].inverse() * g[1]).inverse() * (e[0].inverse() * e[1]);
            (err.translation.vector.norm(), err.rotation.angle())
        })
        .collect()
}

/// The median of `values` (NaN for none).
pub fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}
