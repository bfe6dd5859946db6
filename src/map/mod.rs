//! The egocentric multi-resolution grid map (DESIGN.md section 2).
//!
//! L levels, each a window of N³ cells whose edge doubles per level, centred on the robot and
//! translated (never rotated) by whole cells with ring addressing. A cell keeps a bounded ring
//! buffer of its most recent points, their sufficient statistics (f64, relative to the cell
//! centre, updated on insert and eviction) and a cached surfel; occupancy is a dense per-level
//! log-odds array updated by 3D DDA ray casting. Queries run on an immutable [`MapView`].
//!
//! Keys: a point `p` lies in the cell `floor(p · (1 / cell_size))` of a level (global integer
//! coordinates, [`CellKey`]). Level `i`'s window is `[min_key, min_key + N)` per axis; every
//! finer window is aligned to the next coarser grid and nested inside it.

mod cell;
mod check;
mod config;
mod level;
mod multires;
mod occupancy;
mod query;
mod ray_query;
mod raycast;
mod report;
mod snapshot;
mod view;

pub use cell::PointRecord;
pub use config::{MapConfig, OccupancyConfig};
pub use multires::{MultiResMap, ScanUpdate};
pub use occupancy::{CastMode, LevelCastReport};
pub use query::{Nearest, Obstacle};
pub use ray_query::{PathCheck, RayHit};
pub use report::{IntegrateReport, ScanRejection};
pub use snapshot::OccupiedCell;
pub use view::{MapView, Occupancy, OccupancyState};

/// Global integer cell coordinates at a level: `floor(p_world / cell_size)` per axis.
pub type CellKey = [i32; 3];
