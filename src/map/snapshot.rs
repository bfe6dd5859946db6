//! Cell listings for snapshots and pictures.

use nalgebra::Vector3;

use super::level::EMPTY;
use super::{CellKey, MultiResMap, OccupancyState};
use crate::surfel::Surfel;

/// A cell of [`MultiResMap::occupied_cells`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OccupiedCell {
    /// The cell's key at its level.
    pub key: CellKey,
    /// Centre (world frame).
    pub centre: Vector3<f64>,
    /// Edge (m).
    pub size: f64,
    /// Log-odds (`None`: never ray cast).
    pub log_odds: Option<f32>,
    /// [`OccupancyState::Occupied`] or, for cells with points never ray cast,
    /// [`OccupancyState::Unknown`].
    pub state: OccupancyState,
    /// Buffered points.
    pub points: usize,
    /// The valid surfel, if any.
    pub surfel: Option<Surfel>,
}

impl MultiResMap {
    /// The cells of `level` that are occupied, or that hold points and were never ray cast,
    /// sorted by key (empty for a level out of range).
    pub fn occupied_cells(&self, level: usize) -> Vec<OccupiedCell> {
        let Some(l) = self.levels.get(level) else {
            return Vec::new();
        };
        let above = self.config.occupancy.occupied_above;
        let mut out = Vec::new();
        for (slot, &lo) in l.log_odds.iter().enumerate() {
            let cell = match l.index[slot] {
                EMPTY => None,
                i => Some(&l.cells[i as usize]),
            };
            let points = cell.map_or(0, |c| c.ring.len());
            let state = if lo > above {
                OccupancyState::Occupied
            } else if lo.is_nan() && points > 0 {
                OccupancyState::Unknown
            } else {
                continue;
            };
            let key = cell.map_or_else(|| key_of_slot(l.min_key, l.n, slot), |c| c.key);
            out.push(OccupiedCell {
                key,
                centre: l.centre(key),
                size: l.cell_size,
                log_odds: (!lo.is_nan()).then_some(lo),
                state,
                points,
                surfel: cell.and_then(|c| c.surfel.map(|s| s.surfel)),
            });
        }
        out.sort_unstable_by_key(|c| c.key);
        out
    }
}

/// The key in the window at `min` whose ring slot is `slot`.
fn key_of_slot(min: CellKey, n: usize, slot: usize) -> CellKey {
    let bits = n.trailing_zeros();
    let m = n - 1;
    let s = [(slot >> (2 * bits)) & m, (slot >> bits) & m, slot & m];
    std::array::from_fn(|a| min[a] + ((s[a] as i32 - min[a]) & m as i32))
}
