//! The `map/delta` published after each scan: the occupied cells that changed since the previous
//! delta, and those that left the occupied set, each saying whether it is now free (`freed`) or
//! unknown (`removed`).

use std::collections::HashMap;

use crate::map::{CellKey, MultiResMap, OccupancyState, OccupiedCell};
use crate::server::state::StateId;
use crate::wire::proto;

/// What a delta compares: per (level, key), the log-odds and point count of an occupied cell.
pub type OccupiedIndex = HashMap<(usize, CellKey), (u32, usize)>;

/// The occupied cells of every level, indexed, with their wire form.
pub fn occupied_index(map: &MultiResMap) -> (OccupiedIndex, Vec<(usize, OccupiedCell)>) {
    let mut index = OccupiedIndex::new();
    let mut cells = Vec::new();
    for level in 0..map.num_levels() {
        for cell in map.occupied_cells(level) {
            let bits = cell.log_odds.map_or(u32::MAX, f32::to_bits);
            index.insert((level, cell.key), (bits, cell.points));
            cells.push((level, cell));
        }
    }
    (index, cells)
}

/// The `map/delta` from the occupied cells before (`previous`) to now (`map`); returns the
/// delta and the new index.
pub fn delta(
    map: &MultiResMap,
    previous: &OccupiedIndex,
    before: StateId,
    after: StateId,
) -> (proto::MapDelta, OccupiedIndex) {
    let (now, cells) = occupied_index(map);
    let mut levels: Vec<proto::LevelDelta> = (0..map.num_levels())
        .map(|l| proto::LevelDelta {
            level: l as u32,
            cell_size_m: map.cell_size(l),
            origin: Some((&map.level_bounds(l).0).into()),
            ..Default::default()
        })
        .collect();
    for (level, cell) in &cells {
        if previous.get(&(*level, cell.key)) != now.get(&(*level, cell.key)) {
            let state = match cell.state {
                OccupancyState::Occupied => proto::CellState::Occupied,
                _ => proto::CellState::Unknown,
            };
            levels[*level].changed.push(proto::CellChange {
                index: Some(cell.key.into()),
                state: state as i32,
                log_odds: cell.log_odds.unwrap_or(0.0),
                point_count: cell.points as u32,
                surfel: cell.surfel.as_ref().map(proto::Surfel::from),
            });
        }
    }
    let mut removed: Vec<_> = previous
        .keys()
        .filter(|k| !now.contains_key(k))
        .copied()
        .collect();
    removed.sort_unstable();
    let free_below = map.config().occupancy.free_below;
    for (level, key) in removed {
        let free = map.log_odds(level, key).is_some_and(|v| v < free_below);
        let list = if free {
            &mut levels[level].freed
        } else {
            &mut levels[level].removed
        };
        list.push(key.into());
    }
    levels.retain(|l| !l.changed.is_empty() || !l.removed.is_empty() || !l.freed.is_empty());
    let delta = proto::MapDelta {
        state: Some(after.into()),
        previous: Some(before.into()),
        levels,
    };
    (delta, now)
}
