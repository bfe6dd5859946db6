//! The odometry pipeline: one [`LocalMapper::process`] per scan, reading like DESIGN.md's
//! picture: preprocess → predict → deskew → register → update the map → recentre.

mod config;
mod estimate;
mod mapper;
mod motion;
pub mod preprocess;

pub use config::PipelineConfig;
pub use estimate::{PoseEstimate, ProcessError, StageTimings};
pub use mapper::LocalMapper;
pub use motion::MotionHistory;
