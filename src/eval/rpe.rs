//! Relative pose error (Sturm et al. 2012): for pose pairs `(i, j)` a fixed step apart,
//! `E = (gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`; its translation (m) and rotation angle (deg).

use super::associate::Matched;
use super::stats::ErrorStats;
use crate::math::Pose;
use serde::{Deserialize, Serialize};

/// How far apart the two poses of a relative error are.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum RpeDelta {
    /// `j = i + n` (n ≥ 1); `Frames(1)` is the per-step error.
    Frames(usize),
    /// The first `j` at least this many seconds after `i` (needs stamps: [`rpe_stamped`]).
    Seconds(f64),
    /// The first `j` at least this far along the ground-truth path from `i`.
    Meters(f64),
}

/// Relative pose error statistics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rpe {
    /// Translation error (m).
    pub trans_m: ErrorStats,
    /// Rotation error (deg).
    pub rot_deg: ErrorStats,
    /// Number of pose pairs evaluated.
    pub pairs: usize,
}

/// RPE over associated poses; `None` when no pair fits (too short, or `Seconds` without stamps:
/// use [`rpe_stamped`]).
pub fn rpe(est: &[Pose], gt: &[Pose], delta: RpeDelta) -> Option<Rpe> {
    rpe_with_stamps(est, gt, None, delta)
}

/// RPE over matched poses, using their stamps for [`RpeDelta::Seconds`].
pub fn rpe_stamped(matched: &[Matched], delta: RpeDelta) -> Option<Rpe> {
    let est: Vec<Pose> = matched.iter().map(|m| m.est).collect();
    let gt: Vec<Pose> = matched.iter().map(|m| m.gt).collect();
    let stamps: Option<Vec<f64>> = matched.iter().map(|m| m.stamp_secs).collect();
    rpe_with_stamps(&est, &gt, stamps.as_deref(), delta)
}

fn rpe_with_stamps(
    est: &[Pose],
    gt: &[Pose],
    stamps: Option<&[f64]>,
    delta: RpeDelta,
) -> Option<Rpe> {
    assert_eq!(est.len(), gt.len(), "associate the trajectories first");
    let pairs = pair_indices(gt, stamps, delta)?;
    let (trans, rot): (Vec<f64>, Vec<f64>) = pairs
        .iter()
        .map(|&(i, j)| {
            let error = relative_error(&est[i], &est[j], &gt[i], &gt[j]);
            (
                error.translation.vector.norm(),
                error.rotation.angle().to_degrees(),
            )
        })
        .unzip();
    Some(Rpe {
        trans_m: ErrorStats::of(&trans)?,
        rot_deg: ErrorStats::of(&rot)?,
        pairs: pairs.len(),
    })
}

/// `(gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`: identity when the estimate moved exactly as the truth.
pub fn relative_error(est_i: &Pose, est_j: &Pose, gt_i: &Pose, gt_j: &Pose) -> Pose {
    (gt_i.inverse() * gt_j).inverse() * (est_i.inverse() * est_j)
}

/// Cumulative path length of a trajectory (m), starting at 0.
pub fn path_lengths(poses: &[Pose]) -> Vec<f64> {
    let mut total = 0.0;
    let mut out = Vec::with_capacity(poses.len());
    for (k, p) in poses.iter().enumerate() {
        if k > 0 {
            total += (p.translation.vector - poses[k - 1].translation.vector).norm();
        }
        out.push(total);
    }
    out
}

/// The pairs `(i, j)` of a delta: for each `i`, the first `j > i` whose key (index, time or
/// distance) is at least `delta` beyond `i`'s.
fn pair_indices(
    gt: &[Pose],
    stamps: Option<&[f64]>,
    delta: RpeDelta,
) -> Option<Vec<(usize, usize)>> {
    let (keys, step): (Vec<f64>, f64) = match delta {
        RpeDelta::Frames(n) => ((0..gt.len()).map(|i| i as f64).collect(), n.max(1) as f64),
        RpeDelta::Seconds(s) => (stamps?.to_vec(), s),
        RpeDelta::Meters(d) => (path_lengths(gt), d),
    };
    if step.is_nan() || step <= 0.0 {
        return None;
    }
    let mut pairs = Vec::new();
    let mut j = 0;
    for i in 0..keys.len() {
        j = j.max(i + 1);
        while j < keys.len() && keys[j] < keys[i] + step - 1e-9 {
            j += 1;
        }
        if j == keys.len() {
            break;
        }
        pairs.push((i, j));
    }
    (!pairs.is_empty()).then_some(pairs)
}
