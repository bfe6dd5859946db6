//! egomap: an egocentric multi-resolution local map for lidar robots, with multi-resolution
//! surfel registration for 6D motion estimation, occupancy by ray casting, and obstacle queries.
//!
//! The core (map, registration, pipeline) knows nothing of transports; Zenoh and MCAP live
//! behind the `zenoh` and `mcap` features and convert wire types at the edge.

pub mod config;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub mod demo;
pub mod eval;
pub mod io;
pub mod map;
pub mod math;
pub mod pipeline;
pub mod plot;
pub mod record;
pub mod registration;
pub mod ros2_bridge;
pub mod scan;
pub mod server;
pub mod sim;
#[cfg(feature = "zenoh")]
pub mod soak;
pub mod surfel;
pub mod wire;

pub use config::{Config, ConfigError};
pub use scan::{NoReturn, OdomSample, Scan, ScanPoint};
