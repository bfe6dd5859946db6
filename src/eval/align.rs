//! Absolute trajectory error after a rigid alignment of the positions (Umeyama 1991 without
//! scale, equivalently Horn 1987 / Kabsch).

use crate::math::Pose;
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// `gt_from_est`: the rigid transform minimising `Σ |gt_i − T·est_i|²` over the positions.
/// With fewer than three non-collinear positions the rotation about the degenerate axes is
/// arbitrary but the residual is still minimal. Identity for empty input.
pub fn align_umeyama(est: &[Pose], gt: &[Pose]) -> Pose {
    assert_eq!(est.len(), gt.len(), "associate the trajectories first");
    if est.is_empty() {
        return Pose::identity();
    }
    let positions =
        |p: &[Pose]| -> Vec<Vector3<f64>> { p.iter().map(|q| q.translation.vector).collect() };
    let (e, g) = (positions(est), positions(gt));
    let centroid = |v: &[Vector3<f64>]| v.iter().sum::<Vector3<f64>>() / v.len() as f64;
    let (ce, cg) = (centroid(&e), centroid(&g));
    // Σ = Σ_i (g_i − ḡ)(e_i − ē)ᵀ;  R = U S Vᵀ with S fixing a reflection (Umeyama eq. 39–43).
    let sigma: Matrix3<f64> = e
        .iter()
        .zip(&g)
        .map(|(e, g)| (g - cg) * (e - ce).transpose())
        .sum();
    let svd = sigma.svd(true, true);
    let (u, v_t) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    let mut s = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * v_t;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cg - rotation * ce;
    Pose::from_parts(Translation3::from(t), rotation)
}

/// The estimate mapped into the ground-truth frame by [`align_umeyama`].
pub fn aligned(est: &[Pose], gt: &[Pose]) -> Vec<Pose> {
    let gt_from_est = align_umeyama(est, gt);
    est.iter().map(|p| gt_from_est * p).collect()
}

/// Position error (m) of each aligned pose.
pub fn position_errors(est: &[Pose], gt: &[Pose]) -> Vec<f64> {
    aligned(est, gt)
        .iter()
        .zip(gt)
        .map(|(e, g)| (e.translation.vector - g.translation.vector).norm())
        .collect()
}

/// ATE: RMSE of the position errors after alignment (m); NaN for empty input.
pub fn ate_rmse(est: &[Pose], gt: &[Pose]) -> f64 {
    let errors = position_errors(est, gt);
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}
