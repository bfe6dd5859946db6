//! Pairing an estimate with ground truth: by time (TUM style) or by index (KITTI style).

use crate::math::Pose;
use crate::trajectory::StampedPose;

/// The largest stamp difference (s) at which a ground-truth pose still counts as the same
/// instant as an estimate: the one tolerance of `metrics.json`, the summary and the pictures.
pub const MAX_DT_SECS: f64 = 0.02;

/// One estimated pose and the ground truth of the same instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Matched {
    /// The time of the estimate, when known.
    pub stamp_secs: Option<f64>,
    /// The estimated pose.
    pub est: Pose,
    /// The ground-truth pose.
    pub gt: Pose,
}

/// For each stamped estimate, the ground-truth pose nearest in time if within `max_dt_secs`.
/// Each ground-truth pose is used at most once (the nearer estimate wins); the result is in
/// the estimate's order. Poses without a stamp are skipped.
pub fn associate(est: &[StampedPose], gt: &[StampedPose], max_dt_secs: f64) -> Vec<Matched> {
    let mut gt_sorted: Vec<(f64, Pose)> = gt
        .iter()
        .filter_map(|g| Some((g.stamp_secs?, g.world_from_sensor)))
        .collect();
    gt_sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Vec<Option<(f64, usize)>> = vec![None; gt_sorted.len()];
    for (i, e) in est.iter().enumerate() {
        let Some(t) = e.stamp_secs else { continue };
        let Some(j) = nearest(&gt_sorted, t) else {
            continue;
        };
        let dt = (gt_sorted[j].0 - t).abs();
        if dt <= max_dt_secs && best[j].is_none_or(|(d, _)| dt < d) {
            best[j] = Some((dt, i));
        }
    }
    let mut pairs: Vec<(usize, usize)> = best
        .iter()
        .enumerate()
        .filter_map(|(j, b)| b.map(|(_, i)| (i, j)))
        .collect();
    pairs.sort_unstable();
    pairs
        .into_iter()
        .map(|(i, j)| Matched {
            stamp_secs: est[i].stamp_secs,
            est: est[i].world_from_sensor,
            gt: gt_sorted[j].1,
        })
        .collect()
}

/// [`associate`], as pose pairs `(est, gt)`.
pub fn associate_by_time(
    est: &[StampedPose],
    gt: &[StampedPose],
    max_dt_secs: f64,
) -> Vec<(Pose, Pose)> {
    associate(est, gt, max_dt_secs)
        .into_iter()
        .map(|m| (m.est, m.gt))
        .collect()
}

/// Pairs by index (KITTI: line i is frame i), `None` when the lengths differ.
pub fn associate_by_index(est: &[StampedPose], gt: &[StampedPose]) -> Option<Vec<Matched>> {
    (est.len() == gt.len()).then(|| {
        est.iter()
            .zip(gt)
            .map(|(e, g)| Matched {
                stamp_secs: e.stamp_secs.or(g.stamp_secs),
                est: e.world_from_sensor,
                gt: g.world_from_sensor,
            })
            .collect()
    })
}

/// Index of the stamp nearest `t` in a sorted list.
fn nearest(sorted: &[(f64, Pose)], t: f64) -> Option<usize> {
    let k = sorted.partition_point(|(s, _)| *s < t);
    [k.checked_sub(1), (k < sorted.len()).then_some(k)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| (sorted[a].0 - t).abs().total_cmp(&(sorted[b].0 - t).abs()))
}

/// Why two trajectories cannot be paired.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssociationError {
    /// Both have times, but none are within the tolerance of each other.
    #[error(
        "no estimate within {max_dt_secs} s of a ground-truth time (estimate {est:?} s, ground truth {gt:?} s)"
    )]
    NoOverlap {
        /// The tolerance (s).
        max_dt_secs: f64,
        /// First and last estimate time.
        est: (f64, f64),
        /// First and last ground-truth time.
        gt: (f64, f64),
    },
    /// At least one side has no times and the lengths differ.
    #[error(
        "cannot pair {est} estimated with {gt} ground-truth poses: without times on both sides the counts must be equal (give the ground truth times)"
    )]
    LengthMismatch {
        /// Estimated poses.
        est: usize,
        /// Ground-truth poses.
        gt: usize,
    },
}

/// Pairs an estimate with ground truth: by time when every pose of both has a time, else by
/// index (which needs equal lengths).
pub fn match_poses(
    est: &[StampedPose],
    gt: &[StampedPose],
    max_dt_secs: f64,
) -> Result<Vec<Matched>, AssociationError> {
    let stamps = |p: &[StampedPose]| p.iter().map(|q| q.stamp_secs).collect::<Option<Vec<f64>>>();
    match (stamps(est), stamps(gt)) {
        (Some(te), Some(tg)) if !te.is_empty() && !tg.is_empty() => {
            let matched = associate(est, gt, max_dt_secs);
            if matched.is_empty() {
                let span = |t: &[f64]| (t[0], t[t.len() - 1]);
                return Err(AssociationError::NoOverlap {
                    max_dt_secs,
                    est: span(&te),
                    gt: span(&tg),
                });
            }
            Ok(matched)
        }
        _ => associate_by_index(est, gt).ok_or(AssociationError::LengthMismatch {
            est: est.len(),
            gt: gt.len(),
        }),
    }
}
