//! The simulator: analytic worlds, scanners with per-point time, smooth ground-truth
//! trajectories and a drifting odometry prior, deterministic by seed.
//!
//! - [`World`]: planes, boxes (axis-aligned and oriented), cylinders and spheres behind a
//!   uniform grid, exact ray intersection, optional [`MovingObstacle`]s. Built-in worlds:
//!   `indoor`, `outdoor`, `mixed`, `identical_rooms` (see `worlds.rs` for their layout).
//! - [`ScannerModel`]: the rotating Hokuyo-like 2D laser of the MAV papers (20 lines of 1080
//!   beams per half turn, 2 Hz), VLP-16-like and OS1-64-like spinning lidars (10 Hz).
//! - [`Trajectory`]: closed-loop MAV flights and a car drive, ground truth at any time.
//! - [`OdometryModel`]: the true motion with scale drift, yaw drift and noise.
//! - [`Simulation`]: scans in which every beam is cast from the pose at its own time and its
//!   point is given in the sensor frame of that instant, so motion skew is real; deskewing a
//!   point with `gt(stamp)⁻¹ · gt(stamp + t)` undoes it.
//! - [`write_dataset`]: the `egomap sim` folder (PCD frames, `gt.tum`, `odom.tum`).
//!
//! ```no_run
//! use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
//! let sim = Simulation::new(
//!     World::indoor(),
//!     ScannerModel::new(ScannerKind::Rotating2d),
//!     Trajectory::mav_flight("indoor", 7).unwrap(),
//!     OdometryModel::default(),
//!     7,
//! );
//! for frame in sim.frames(10.0) {
//!     println!("{} points at {:.1} s", frame.scan.points.len(), frame.scan.stamp_secs);
//! }
//! ```

mod dataset;
mod flight;
mod grid;
mod imu;
mod lines;
mod odometry;
mod paths;
mod sampler;
mod scanner;
mod shape;
mod simulation;
mod spline;
mod trajectory;
mod world;
mod worlds;

use std::path::{Path, PathBuf};

pub use dataset::{
    DatasetFormat, DatasetOptions, DatasetSummary, Platform, dataset_imu, write_dataset,
};
pub use imu::{GRAVITY, ImuModel};
pub use lines::{LaserOptions, assembler_config};
pub use odometry::OdometryModel;
pub use scanner::{BeamPattern, Rotating2dPattern, ScannerKind, ScannerModel, SpinningPattern};
pub use shape::{Cylinder, OrientedBox, Plane, Shape, Sphere};
pub use simulation::{SimFrame, Simulation};
pub use trajectory::Trajectory;
pub use world::{DEFAULT_REFLECTIVITY, Hit, MovingObstacle, World};
pub use worlds::IDENTICAL_ROOM_WIDTH_M;

/// Why a simulation or dataset could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// No built-in world of that name.
    #[error("unknown world `{0}` (known: indoor, outdoor, mixed)")]
    UnknownWorld(String),
    /// No built-in scanner of that name.
    #[error("unknown scanner `{0}` (known: rotating2d, vlp16, os1-64)")]
    UnknownScanner(String),
    /// No platform of that name.
    #[error("unknown platform `{0}` (known: mav, car)")]
    UnknownPlatform(String),
    /// An output format `egomap sim` cannot write (yet).
    #[error("unsupported dataset format `{0}`: only `pcd` is implemented")]
    UnsupportedFormat(String),
    /// An option out of range or inconsistent with another.
    #[error("invalid option `{option}`: {reason}")]
    InvalidOption {
        /// The option.
        option: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Writing the dataset failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

impl SimError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_owned(),
            source,
        }
    }
}
