//! The odometry pipeline: one [`LocalMapper::process`] per scan, reading like DESIGN.md's
//! picture: preprocess → predict → deskew → register → update the map → recentre.

mod config;
pub mod deskew;
mod estimate;
pub mod imu;
mod inertial;
mod mapper;
mod motion;
pub mod preprocess;
pub mod robust;
mod stamps;

pub use config::{MapperConfig, PipelineConfig};
pub use estimate::{PoseEstimate, PoseSource, ProcessError, StageTimings};
pub use imu::{ImuConfig, ImuMount, ImuReport};
pub use mapper::LocalMapper;
pub use motion::{ImuGate, MotionHistory, Prediction};
