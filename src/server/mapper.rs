//! What the server needs from the mapping pipeline: a trait in domain types, so the server can
//! be tested with any mapper and the pipeline knows nothing of the server or the wire.

use nalgebra::Vector3;

use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{ImuReport, PoseEstimate, ProcessError};
use crate::scan::{ImuSample, OdomSample, Scan};

/// A mapping pipeline the server drives from its mapping thread.
pub trait Mapper: Send + 'static {
    /// Registers `scan` (with the buffered odometry samples, oldest first) and integrates it.
    /// On an error the scan counts as failed and the map is unchanged.
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<PoseEstimate, ProcessError>;

    /// Hands over IMU samples (oldest first) before the scan they cover; returns what became of
    /// these samples (integrated, or skipped and why).
    fn add_imu(&mut self, samples: &[ImuSample]) -> ImuReport;

    /// The map.
    fn map(&self) -> &MultiResMap;

    /// The sensor pose after the last processed scan (identity before the first).
    fn world_from_sensor(&self) -> Pose;

    /// Empties the map and restarts the trajectory at the next scan.
    fn reset(&mut self);

    /// Empties the cells inside the box `[min, max]` (world frame) on every level.
    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>);
}
