//! KITTI odometry drift (Geiger et al. 2012, the devkit's `evaluate_odometry`): relative errors
//! over path segments of 100, 200, …, 800 m starting every 10th frame, divided by the segment
//! length and averaged over all segments.

use super::rpe::{path_lengths, relative_error};
use crate::math::Pose;
use serde::{Deserialize, Serialize};

/// The devkit's segment lengths (m).
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// The devkit's step between segment starts (frames; 1 s at KITTI's 10 Hz).
const STEP_FRAMES: usize = 10;

/// Drift per distance travelled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drift {
    /// Mean translational error per segment length (%).
    pub trans_percent: f64,
    /// Mean rotational error per segment length (deg / 100 m).
    pub rot_deg_per_100m: f64,
    /// Number of segments evaluated.
    pub segments: usize,
}

/// KITTI drift of associated poses; `None` when the path is shorter than 100 m.
pub fn kitti_drift(est: &[Pose], gt: &[Pose]) -> Option<Drift> {
    assert_eq!(est.len(), gt.len(), "associate the trajectories first");
    let dist = path_lengths(gt);
    let (mut trans, mut rot, mut segments) = (0.0, 0.0, 0usize);
    for first in (0..gt.len()).step_by(STEP_FRAMES) {
        for len in SEGMENT_LENGTHS_M {
            // The devkit's lastFrameFromSegmentLength: the first frame beyond `len`.
            let last = dist.partition_point(|&d| d <= dist[first] + len);
            if last == gt.len() {
                continue;
            }
            let error = relative_error(&est[first], &est[last], &gt[first], &gt[last]);
            trans += error.translation.vector.norm() / len;
            rot += error.rotation.angle() / len;
            segments += 1;
        }
    }
    (segments > 0).then(|| Drift {
        trans_percent: 100.0 * trans / segments as f64,
        rot_deg_per_100m: 100.0 * (rot / segments as f64).to_degrees(),
        segments,
    })
}
