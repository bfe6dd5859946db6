//! Trajectory evaluation: absolute trajectory error after SE(3) alignment, relative pose error
//! per step, time or distance, KITTI-style drift, time association, and `metrics.json`.
//!
//! Every function takes the estimate and the ground truth as equally long, already associated
//! slices (`est[i]` and `gt[i]` are the same instant); [`associate_by_time`] makes them.
//! Lengths that differ are a caller bug and panic.

mod align;
mod associate;
mod drift;
mod metrics;
mod rpe;
mod stats;

pub use align::{align_umeyama, aligned, ate_rmse, position_errors};
pub use associate::{
    AssociationError, MAX_DT_SECS, Matched, associate, associate_by_index, associate_by_time,
    match_poses,
};
pub use drift::{Drift, SEGMENT_LENGTHS_M, kitti_drift};
pub use metrics::{Accuracy, Metrics, TimeStats};
pub use rpe::{Rpe, RpeDelta, rpe, rpe_stamped};
pub use stats::{ErrorStats, percentile};
