//! egomap: an egocentric multi-resolution local map for lidar robots, with multi-resolution
//! surfel registration for 6D motion estimation, occupancy by ray casting, and obstacle queries.
//!
//! # Layout
//!
//! Floors as folders; a module imports only from its own floor's lower neighbours or from floors
//! below it, never upwards, and there is no import circle between top-level modules or between
//! the files of a folder (`python3 ../shared/tools/import_cycles.py src` lists them).
//!
//! | floor | modules | what |
//! |---|---|---|
//! | vocabulary | [`math`], [`config`], [`scan`], [`trajectory`], [`surfel`], [`frames`] | SE(3), grid geometry and statistics, configuration errors, scans, stamped poses, surfel statistics, frame names and the sensor's extrinsic |
//! | core | [`map`] → [`registration`] → [`pipeline`]; [`assembler`] | the multi-resolution map; surfel registration and pairwise alignment; [`pipeline::LocalMapper`] with deskew and the motion model; scans assembled from a rotating 2D laser's lines |
//! | edges | [`wire`], [`io`], [`eval`], [`plot`], [`sim`] | protobuf and Foxglove conversions; PCD, KITTI, pose files, MCAP, PointCloud2; ATE/RPE; pictures; the simulator |
//! | service | [`server`] | the Zenoh map server, its client, the ROS 2 input, the live view and the monitor of many robots |
//! | applications | [`app`] | the whole [`Config`], offline runs and their outputs, recording, sim datasets, demo, soak |
//! | binary | `src/bin/egomap/` | parses arguments, sets up logging, calls [`app`] |
//!
//! The core knows nothing of transports; Zenoh and MCAP live behind the `zenoh` and `mcap`
//! features and convert wire types at the edge.

pub mod app;
pub mod assembler;
pub mod config;
pub mod eval;
pub mod frames;
pub mod io;
pub mod map;
pub mod math;
pub mod pipeline;
pub mod plot;
pub mod registration;
pub mod scan;
pub mod server;
pub mod sim;
pub mod slam;
pub mod surfel;
pub mod trajectory;
pub mod wire;

pub use app::config::Config;
pub use config::ConfigError;
pub use scan::{ImuSample, NoReturn, OdomSample, Scan, ScanPoint};
