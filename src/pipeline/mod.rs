//! The odometry pipeline: one [`LocalMapper::process`] per scan, reading like DESIGN.md's
//! picture: preprocess → predict → deskew → register → update the map → recentre.

mod align;
mod config;
mod estimate;
mod mapper;
mod motion;
pub mod offline;
pub mod preprocess;

pub use align::{Alignment, align, target_surfels};
pub use config::PipelineConfig;
pub use estimate::{PoseEstimate, ProcessError, StageTimings};
pub use mapper::LocalMapper;
pub use motion::{MotionHistory, Prediction};
