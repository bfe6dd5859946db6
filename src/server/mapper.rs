//! What the server needs from the mapping pipeline: a trait, so the server can be tested with
//! any mapper and the pipeline knows nothing of the server.

use nalgebra::Vector3;

use crate::map::MultiResMap;
use crate::math::Pose;
use crate::scan::{OdomSample, Scan};
use crate::wire::proto;

/// A mapping pipeline the server drives from its mapping thread.
pub trait Mapper: Send + 'static {
    /// Registers `scan` (with the buffered odometry samples, oldest first) and integrates it.
    /// The error is a message for a person; the scan then counts as failed.
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<proto::PoseEstimate, String>;

    /// The map.
    fn map(&self) -> &MultiResMap;

    /// The sensor pose after the last processed scan (identity before the first).
    fn world_from_sensor(&self) -> Pose;

    /// Empties the map and restarts the trajectory at the next scan.
    fn reset(&mut self);

    /// Empties the cells inside the box `[min, max]` (world frame) on every level.
    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>);
}
