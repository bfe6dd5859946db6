//! Scan-to-map registration on the multi-resolution surfel geometry (DESIGN.md §3).
//!
//! The scan is summarised as surfels on the map's cell sizes ([`SurfelGrid`]); each scan surfel
//! is associated at the finest map level whose 3×3×3 neighbourhood around it lies inside that
//! level, softly (a Gaussian mixture with an outlier term), and the pose is found with
//! Levenberg–Marquardt on SE(3) with the left update of [`crate::math::se3`]. The second method,
//! point-to-plane ICP of (subsampled) scan points against the same map surfels, shares the
//! association, the optimiser and the result; so does the third, topological GICP
//! ([`topology`], `gicp`: plane-to-plane GICP with covariances from the scan's line/beam mesh).

pub mod align;
mod config;
mod degeneracy;
pub mod features;
mod gicp;
pub mod global;
mod gmm;
mod kdtree;
mod linear_system;
mod lm;
mod point_to_plane;
mod register;
mod surfel_grid;
pub mod topology;
pub mod verify;

pub use crate::math::grid::{CellKey, CellMap, FxHasher, cell_centre, cell_key};
pub use align::{
    Alignment, align, align_pair_global, align_robust, align_with_topology, target_surfels,
};
pub use config::{GicpConfig, GlobalConfig, Method, RegistrationConfig};
pub use degeneracy::{Information, information_of};
pub use gicp::{CovariantPoints, GicpCloudObjective, GicpFactor, GicpMapObjective};
pub use global::{GlobalAlignment, align_global};
pub use gmm::{GmmObjective, plane_variance};
pub use kdtree::KdTree;
pub use linear_system::LinearSystem;
pub use lm::{LmOutcome, LmSettings, Objective, Remap, optimize};
pub use point_to_plane::{PointPlaneFactor, PointToPlaneObjective, error_all, linearize_all};
pub use register::{PreparedScan, Registration, RegistrationResult, ScanGeometry, Termination};
pub use surfel_grid::{ScanSurfel, SurfelGrid};
pub use topology::{LineBeam, Neighbourhoods, PointCovariances, point_covariances};
pub use verify::{Verification, verify};

use crate::map::MultiResMap;
use crate::surfel::Surfel;

impl SurfelMap for MultiResMap {
    fn num_levels(&self) -> usize {
        MultiResMap::num_levels(self)
    }
    fn cell_size(&self, level: usize) -> f64 {
        MultiResMap::cell_size(self, level)
    }
    fn cell_key(&self, level: usize, p: &nalgebra::Vector3<f64>) -> CellKey {
        MultiResMap::cell_key(self, level, p)
    }
    fn neighbourhood_inside(&self, level: usize, key: CellKey) -> bool {
        MultiResMap::neighbourhood_inside(self, level, key)
    }
    fn surfel(&self, level: usize, key: CellKey) -> Option<&Surfel> {
        MultiResMap::surfel(self, level, key)
    }
    fn is_empty(&self) -> bool {
        MultiResMap::is_empty(self)
    }
}

/// The map as registration sees it: levels of cubic cells holding valid surfels.
///
/// Cell keys are `floor(p / cell_size(level))` of world coordinates.
pub trait SurfelMap {
    /// Number of levels (0 finest).
    fn num_levels(&self) -> usize;
    /// Cell edge of `level` (m).
    fn cell_size(&self, level: usize) -> f64;
    /// The key of the cell of `level` holding `p` (world frame).
    fn cell_key(&self, level: usize, p: &nalgebra::Vector3<f64>) -> CellKey {
        cell_key(p, self.cell_size(level))
    }
    /// `true` when the 3×3×3 neighbourhood of `key` lies inside `level`.
    fn neighbourhood_inside(&self, level: usize, key: CellKey) -> bool;
    /// The valid surfel of a cell, if any.
    fn surfel(&self, level: usize, key: CellKey) -> Option<&Surfel>;
    /// `true` when the map holds no point.
    fn is_empty(&self) -> bool;
}

/// Visits the valid surfels of the 3×3×3 neighbourhood of `key` on `level`.
pub fn for_each_neighbour<M: SurfelMap + ?Sized>(
    map: &M,
    level: usize,
    key: CellKey,
    mut visit: impl FnMut(&Surfel),
) {
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                let k = [key[0] + dx, key[1] + dy, key[2] + dz];
                if let Some(s) = map.surfel(level, k) {
                    visit(s);
                }
            }
        }
    }
}

/// The finest level `≥ from_level` whose neighbourhood around `p` lies inside the map, with
/// the key of `p` on it.
pub fn association_level<M: SurfelMap + ?Sized>(
    map: &M,
    from_level: usize,
    p: &nalgebra::Vector3<f64>,
) -> Option<(usize, CellKey)> {
    (from_level..map.num_levels()).find_map(|level| {
        let key = map.cell_key(level, p);
        map.neighbourhood_inside(level, key).then_some((level, key))
    })
}
