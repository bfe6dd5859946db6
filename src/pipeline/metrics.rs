//! Trajectory metrics of an offline run (DESIGN.md `metrics.json` keys): ATE after a rigid
//! (Umeyama, no scale) alignment and consecutive-frame RPE.

use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::math::Pose;

/// Per-scan time statistics (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TimeStats {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// The `metrics.json` document.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Scans read.
    pub scans: usize,
    /// Scans that failed (not inserted).
    pub failed_scans: usize,
    /// Median input points per scan.
    pub points_per_scan_median: f64,
    /// Time per scan (whole `process` call).
    pub time_per_scan_ms: TimeStats,
    /// Register + map update per scan.
    pub register_and_update_ms: TimeStats,
    /// ATE RMSE after rigid alignment (m), with ground truth.
    pub ate_rmse_m: Option<f64>,
    /// Median consecutive translation error (m).
    pub rpe_trans_median_m: Option<f64>,
    /// Median consecutive rotation error (°).
    pub rpe_rot_median_deg: Option<f64>,
    /// RMSE of consecutive translation errors (m).
    pub rpe_trans_rmse_m: Option<f64>,
    /// KITTI-style drift (%); `None`: not computed (paths here are shorter than 100 m).
    pub drift_percent: Option<f64>,
}

/// `q`-quantile (nearest rank) of `values`; 0 for none.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Median, p95 and max.
pub fn time_stats(values_ms: &[f64]) -> TimeStats {
    TimeStats {
        median: quantile(values_ms, 0.5),
        p95: quantile(values_ms, 0.95),
        max: values_ms.iter().copied().fold(0.0, f64::max),
    }
}

/// The rigid transform `a_from_b` minimising Σ |aᵢ − T bᵢ|² (Umeyama without scale).
pub fn align_points(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Pose {
    let n = a.len().max(1) as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let cross: Matrix3<f64> = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - ca) * (y - cb).transpose())
        .sum();
    let svd = cross.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Pose::identity();
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(u * d * v_t);
    Pose::from_parts(
        Translation3::from(ca - r * cb),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// ATE RMSE (m) after aligning `estimate` to `truth` (same length, corresponding).
pub fn ate_rmse(truth: &[Pose], estimate: &[Pose]) -> f64 {
    let a: Vec<_> = truth.iter().map(|p| p.translation.vector).collect();
    let b: Vec<_> = estimate.iter().map(|p| p.translation.vector).collect();
    let t = align_points(&a, &b);
    let sq: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - (t * Point3::from(*y)).coords).norm_squared())
        .sum();
    (sq / a.len().max(1) as f64).sqrt()
}

/// Consecutive relative pose errors `(m, rad)`.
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

/// Fills the ground-truth keys from corresponding pose lists.
pub fn with_ground_truth(mut m: RunMetrics, truth: &[Pose], estimate: &[Pose]) -> RunMetrics {
    if truth.len() < 2 {
        return m;
    }
    let errors = rpe(truth, estimate);
    let trans: Vec<f64> = errors.iter().map(|e| e.0).collect();
    let rot: Vec<f64> = errors.iter().map(|e| e.1.to_degrees()).collect();
    m.ate_rmse_m = Some(ate_rmse(truth, estimate));
    m.rpe_trans_median_m = Some(quantile(&trans, 0.5));
    m.rpe_rot_median_deg = Some(quantile(&rot, 0.5));
    m.rpe_trans_rmse_m =
        Some((trans.iter().map(|t| t * t).sum::<f64>() / trans.len() as f64).sqrt());
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Twist, se3};

    #[test]
    fn a_rigidly_moved_trajectory_has_zero_ate_and_rpe() {
        let truth: Vec<Pose> = (0..20)
            .map(|k| {
                se3::exp(&Twist::new(
                    k as f64 * 0.3,
                    (k as f64 * 0.4).sin(),
                    0.1 * k as f64,
                    0.0,
                    0.0,
                    0.05 * k as f64,
                ))
            })
            .collect();
        let offset = se3::exp(&Twist::new(5.0, -2.0, 1.0, 0.3, -0.2, 1.0));
        let moved: Vec<Pose> = truth.iter().map(|p| offset * p).collect();
        assert!(ate_rmse(&truth, &moved) < 1e-9);
        assert!(rpe(&truth, &moved).iter().all(|e| e.0 < 1e-9 && e.1 < 1e-9));
        let mut bent = moved.clone();
        bent[10] = se3::exp(&Twist::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0)) * bent[10];
        assert!(ate_rmse(&truth, &bent) > 0.01);
    }
}
