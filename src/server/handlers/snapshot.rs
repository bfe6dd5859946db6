//! `map/snapshot` (built on the mapping thread, between two scans: a consistent state) and the
//! `map/delta` after each scan (the occupied cells that changed or disappeared).

use std::collections::HashMap;

use prost::Message;

use super::Encoded;
use super::parse::{Aabb, SnapshotQuery};
use crate::map::{CellKey, MultiResMap, OccupancyState, OccupiedCell};
use crate::math::Pose;
use crate::server::config::QueryLimits;
use crate::server::params::RequestError;
use crate::server::state::StateId;
use crate::wire::proto;

const POINTS: u32 = proto::SnapshotContent::Points as u32;
const SURFELS: u32 = proto::SnapshotContent::Surfels as u32;
const OCCUPIED: u32 = proto::SnapshotContent::OccupiedCells as u32;

fn inside(aabb: Option<&Aabb>, p: &nalgebra::Vector3<f64>) -> bool {
    aabb.is_none_or(|b| (0..3).all(|i| b.min[i] <= p[i] && p[i] <= b.max[i]))
}

fn occupied_to_proto(c: &OccupiedCell) -> proto::OccupiedCell {
    proto::OccupiedCell {
        index: Some(c.key.into()),
        center: Some((&c.centre).into()),
        log_odds: c.log_odds.unwrap_or(0.0),
    }
}

fn level_snapshot(map: &MultiResMap, level: usize, q: &SnapshotQuery) -> proto::MapLevel {
    let aabb = q.aabb.as_ref();
    let mut out = proto::MapLevel {
        level: level as u32,
        cell_size_m: map.cell_size(level),
        cells_per_axis: map.config().cells_per_axis as u32,
        origin: Some((&map.level_bounds(level).0).into()),
        ..Default::default()
    };
    if q.content & POINTS != 0 {
        for record in map.points_unsorted(level) {
            if inside(aabb, &record.position()) {
                out.points_xyz.extend_from_slice(&record.point);
            }
        }
    }
    if q.content & (SURFELS | OCCUPIED) != 0 {
        for cell in map
            .occupied_cells(level)
            .iter()
            .filter(|c| inside(aabb, &c.centre))
        {
            if q.content & SURFELS != 0
                && let Some(s) = &cell.surfel
            {
                out.surfels.push(s.into());
            }
            if q.content & OCCUPIED != 0 && cell.state == OccupancyState::Occupied {
                out.occupied.push(occupied_to_proto(cell));
            }
        }
    }
    out
}

/// Builds and encodes the snapshot; an error when it exceeds the configured size.
pub fn answer_snapshot(
    map: &MultiResMap,
    id: StateId,
    world_from_sensor: &Pose,
    limits: &QueryLimits,
    q: &SnapshotQuery,
) -> Result<Encoded, RequestError> {
    let levels = map.num_levels();
    let range = match q.level {
        Some(l) if l >= levels => {
            return Err(RequestError::invalid(format!(
                "level {l} does not exist: the map has levels 0..{levels}"
            )));
        }
        Some(l) => l..l + 1,
        None => 0..levels,
    };
    let snapshot = proto::MapSnapshot {
        state: Some(id.into()),
        r#box: q.aabb.map(|b| proto::Box3 {
            min: Some((&b.min).into()),
            max: Some((&b.max).into()),
        }),
        levels: range.map(|l| level_snapshot(map, l, q)).collect(),
        world_from_sensor: Some(world_from_sensor.into()),
    };
    let bytes = snapshot.encode_to_vec();
    if bytes.len() > limits.max_snapshot_bytes {
        return Err(RequestError::too_large(format!(
            "the snapshot is {} bytes, over server.limits.max_snapshot_bytes = {}: ask for one \
             level, a box, or less content",
            bytes.len(),
            limits.max_snapshot_bytes
        )));
    }
    Ok(Encoded {
        bytes,
        type_name: <proto::MapSnapshot as prost::Name>::full_name(),
    })
}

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
    for (level, key) in removed {
        levels[level].removed.push(key.into());
    }
    levels.retain(|l| !l.changed.is_empty() || !l.removed.is_empty());
    let delta = proto::MapDelta {
        state: Some(after.into()),
        previous: Some(before.into()),
        levels,
    };
    (delta, now)
}
