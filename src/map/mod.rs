//! The egocentric multi-resolution grid map (DESIGN.md section 2).
//!
//! L levels, each a window of N³ cells whose edge doubles per level, centred on the robot and
//! translated (never rotated) by whole cells with ring addressing. A cell keeps a bounded ring
//! buffer of its most recent points, their sufficient statistics (f64, relative to the cell
//! centre, updated on insert and eviction) and a cached surfel; occupancy is a dense per-level
//! log-odds array updated by 3D DDA ray casting. Queries run on an immutable [`MapView`].
//!
//! Keys: a point `p` lies in the cell `floor(p · (1 / cell_size))` of a level (global integer
//! coordinates, [`CellKey`]); the key at level `j` is the level-0 key shifted right by `j`.
//! Level `i`'s window is `[min_key, min_key + N)` per axis. Every finer window is aligned to
//! the next coarser grid (its centre moves in steps of two of its cells) and nested inside it,
//! so a coarse cell is wholly inside or outside the finer window, and at any point the finest
//! level whose window holds it is authoritative.
//!
//! Points per cell (`points_per_cell`, default 64, the original keeps up to 1000): the buffer
//! feeds the surfel statistics, whose plane normal error falls like 1/√n and is already a
//! fraction of a degree at 64 points for centimetre noise in a 0.5 m cell; a short buffer lets
//! moved objects age out within a few scans and bounds memory to about 2 KB a cell
//! (`levels · N³` cells at most).
//!
//! Occupancy: log-odds with clamping, NaN for never observed. Per scan and level each cell is
//! updated once (hit wins over miss); one ray per distinct end cell (see [`CastMode`]).

mod cell;
mod check;
mod config;
mod integrate;
mod keyset;
mod level;
mod multires;
mod occupancy;
mod query;
mod ray_query;
mod raycast;
mod report;
mod snapshot;
mod view;
mod window;

pub use cell::PointRecord;
pub use config::{MapConfig, OccupancyConfig};
pub use multires::{MapMemory, MultiResMap, ScanUpdate};
pub use occupancy::{CastMode, LevelCastReport};
pub use query::{Nearest, Obstacle};
pub use ray_query::{PathCheck, RayHit};
pub use report::{IntegrateReport, ScanRejection};
pub use snapshot::OccupiedCell;
pub use view::{MapView, Occupancy, OccupancyState, Unknown};

pub use crate::math::grid::CellKey;
