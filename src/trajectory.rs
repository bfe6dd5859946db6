//! Trajectories: poses of the sensor over time, as estimated, read from a file or simulated.

use crate::math::Pose;

/// A sensor pose with its time, when it has one (KITTI files have none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    /// Seconds (the source's epoch), or `None`.
    pub stamp_secs: Option<f64>,
    /// The pose: `world_from_sensor * p_sensor = p_world`.
    pub world_from_sensor: Pose,
}
