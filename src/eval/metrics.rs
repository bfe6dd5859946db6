//! `metrics.json`: the run summary every tool reads (DESIGN.md section 4), with the
//! ground-truth keys `null` when there is no ground truth.

use super::associate::Matched;
use super::drift::kitti_drift;
use super::rpe::{RpeDelta, rpe_stamped};
use super::stats::percentile;
use crate::math::Pose;
use serde::{Deserialize, Serialize};

/// Processing time per scan (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeStats {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// The accuracy of a trajectory against ground truth (the ground-truth keys of
/// `metrics.json`, and what `egomap eval` writes). RPE is per step (consecutive poses).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// Pose pairs matched between estimate and ground truth.
    pub matched_poses: usize,
    /// ATE RMSE after SE(3) alignment (m).
    pub ate_rmse_m: Option<f64>,
    /// Median per-step RPE translation (m).
    pub rpe_trans_median_m: Option<f64>,
    /// Median per-step RPE rotation (deg).
    pub rpe_rot_median_deg: Option<f64>,
    /// RMSE of the per-step RPE translation (m).
    pub rpe_trans_rmse_m: Option<f64>,
    /// RMSE of the per-step RPE rotation (deg).
    pub rpe_rot_rmse_deg: Option<f64>,
    /// Largest per-step RPE translation (m).
    pub rpe_trans_max_m: Option<f64>,
    /// KITTI translational drift (%), `None` for paths under 100 m.
    pub drift_percent: Option<f64>,
    /// KITTI rotational drift (deg / 100 m), `None` for paths under 100 m.
    pub drift_rot_deg_per_100m: Option<f64>,
}

impl Accuracy {
    /// The accuracy of matched poses (all `None` when nothing matched).
    pub fn of(matched: &[Matched]) -> Self {
        let est: Vec<Pose> = matched.iter().map(|m| m.est).collect();
        let gt: Vec<Pose> = matched.iter().map(|m| m.gt).collect();
        let rpe = rpe_stamped(matched, RpeDelta::Frames(1));
        let drift = kitti_drift(&est, &gt);
        Self {
            matched_poses: matched.len(),
            ate_rmse_m: (!matched.is_empty()).then(|| super::ate_rmse(&est, &gt)),
            rpe_trans_median_m: rpe.map(|r| r.trans_m.median),
            rpe_rot_median_deg: rpe.map(|r| r.rot_deg.median),
            rpe_trans_rmse_m: rpe.map(|r| r.trans_m.rmse),
            rpe_rot_rmse_deg: rpe.map(|r| r.rot_deg.rmse),
            rpe_trans_max_m: rpe.map(|r| r.trans_m.max),
            drift_percent: drift.map(|d| d.trans_percent),
            drift_rot_deg_per_100m: drift.map(|d| d.rot_deg_per_100m),
        }
    }
}

/// The `metrics.json` of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Scans read.
    pub scans: usize,
    /// Scans whose processing failed (no pose produced).
    pub failed_scans: usize,
    /// Median number of points per scan read.
    pub points_per_scan_median: f64,
    /// Processing time per scan (ms).
    pub time_per_scan_ms: TimeStats,
    /// See [`Accuracy::ate_rmse_m`].
    pub ate_rmse_m: Option<f64>,
    /// See [`Accuracy::rpe_trans_median_m`].
    pub rpe_trans_median_m: Option<f64>,
    /// See [`Accuracy::rpe_rot_median_deg`].
    pub rpe_rot_median_deg: Option<f64>,
    /// See [`Accuracy::rpe_trans_rmse_m`].
    pub rpe_trans_rmse_m: Option<f64>,
    /// See [`Accuracy::drift_percent`].
    pub drift_percent: Option<f64>,
    /// See [`Accuracy::rpe_rot_rmse_deg`].
    pub rpe_rot_rmse_deg: Option<f64>,
    /// See [`Accuracy::drift_rot_deg_per_100m`].
    pub drift_rot_deg_per_100m: Option<f64>,
    /// See [`Accuracy::matched_poses`] (`None` without ground truth).
    pub gt_matched_poses: Option<usize>,
    /// Why ground truth was given but not every estimated pose was evaluated against it (none
    /// matched, only some matched, malformed or unreadable ground truth); `None` when every pose
    /// was matched or there is no ground truth.
    #[serde(default)]
    pub gt_reason: Option<String>,
    /// Registration plus map update per accepted scan (ms).
    #[serde(default)]
    pub register_and_update_ms: TimeStats,
}

impl TimeStats {
    /// Median, 95th percentile and maximum of `values_ms` (all 0 for none).
    pub fn of(values_ms: &[f64]) -> Self {
        let p = |q| percentile(values_ms, q).unwrap_or(0.0);
        Self {
            median: p(50.0),
            p95: p(95.0),
            max: p(100.0),
        }
    }
}

impl Metrics {
    /// The run part: `scans` read, `failed_scans`, the point count of each scan read and the
    /// processing time of each processed scan (ms). Ground-truth keys are `None`.
    pub fn from_run(
        scans: usize,
        failed_scans: usize,
        points_per_scan: &[usize],
        time_per_scan_ms: &[f64],
    ) -> Self {
        let points: Vec<f64> = points_per_scan.iter().map(|&n| n as f64).collect();
        Self {
            scans,
            failed_scans,
            points_per_scan_median: percentile(&points, 50.0).unwrap_or(0.0),
            time_per_scan_ms: TimeStats::of(time_per_scan_ms),
            ..Self::default()
        }
    }

    /// These metrics with the ground-truth keys computed from `matched` poses.
    pub fn with_ground_truth(self, matched: &[Matched]) -> Self {
        self.with_accuracy(&Accuracy::of(matched))
    }

    /// These metrics with the ground-truth keys of `accuracy`.
    pub fn with_accuracy(self, a: &Accuracy) -> Self {
        Self {
            ate_rmse_m: a.ate_rmse_m,
            rpe_trans_median_m: a.rpe_trans_median_m,
            rpe_rot_median_deg: a.rpe_rot_median_deg,
            rpe_trans_rmse_m: a.rpe_trans_rmse_m,
            drift_percent: a.drift_percent,
            rpe_rot_rmse_deg: a.rpe_rot_rmse_deg,
            drift_rot_deg_per_100m: a.drift_rot_deg_per_100m,
            gt_matched_poses: Some(a.matched_poses),
            ..self
        }
    }
}
