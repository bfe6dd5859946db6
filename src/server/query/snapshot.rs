//! `map/snapshot[?level=;content=;min_x=..]` or a `MapSnapshotRequest`: a level or all, points,
//! surfels and occupied cells, optionally inside a box. Built on the mapping thread, between two
//! scans: a consistent state.

use prost::Message;

use super::error::RequestError;
use super::fields::{Aabb, BOX_PARAMS, check_level, level, param_box, proto_box};
use super::request::{Encoded, Parsed, Request};
use crate::map::{MultiResMap, OccupancyState};
use crate::math::Pose;
use crate::server::config::QueryLimits;
use crate::server::state::StateId;
use crate::wire::proto;

const POINTS: u32 = proto::SnapshotContent::Points as u32;
const SURFELS: u32 = proto::SnapshotContent::Surfels as u32;
const OCCUPIED: u32 = proto::SnapshotContent::OccupiedCells as u32;

/// Everything, as the `SnapshotContent` bit set.
pub const ALL_CONTENT: u32 = 7;

/// A snapshot of a level or all, optionally restricted to a box.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotQuery {
    /// A single level; `None`: all.
    pub level: Option<usize>,
    /// Only the part inside this box.
    pub aabb: Option<Aabb>,
    /// Bit set of `SnapshotContent` (never 0: 0 on the wire means everything).
    pub content: u32,
}

/// Parses either form.
pub fn parse(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<SnapshotQuery>, RequestError> {
    let mut known = BOX_PARAMS.to_vec();
    known.push("content");
    let query = match request.params_only(&known)? {
        Some(p) => SnapshotQuery {
            level: level(p.opt_u32("level")?),
            aabb: param_box(&p, limits)?,
            content: content(p.opt_u32("content")?.unwrap_or(0))?,
        },
        None => {
            let msg: proto::MapSnapshotRequest = request.decode()?;
            let aabb = match &msg.r#box {
                Some(b) => Some(proto_box(Some(b), limits)?),
                None => None,
            };
            SnapshotQuery {
                level: level(msg.level),
                aabb,
                content: content(msg.content)?,
            }
        }
    };
    Ok(Parsed::single(query))
}

fn content(bits: u32) -> Result<u32, RequestError> {
    match bits {
        0 => Ok(ALL_CONTENT),
        b if b & !ALL_CONTENT == 0 => Ok(b),
        b => Err(RequestError::invalid(format!(
            "`content` = {b}: a bit set of 1 (points), 2 (surfels), 4 (occupied cells)"
        ))),
    }
}

fn level_snapshot(map: &MultiResMap, level: usize, q: &SnapshotQuery) -> proto::MapLevel {
    let inside = |p: &nalgebra::Vector3<f64>| q.aabb.as_ref().is_none_or(|b| b.contains(p));
    let mut out = proto::MapLevel {
        level: level as u32,
        cell_size_m: map.cell_size(level),
        cells_per_axis: map.config().cells_per_axis as u32,
        origin: Some((&map.level_bounds(level).0).into()),
        ..Default::default()
    };
    if q.content & POINTS != 0 {
        for record in map.points_unsorted(level) {
            if inside(&record.position()) {
                out.points_xyz.extend_from_slice(&record.point);
            }
        }
    }
    if q.content & (SURFELS | OCCUPIED) != 0 {
        for cell in map
            .occupied_cells(level)
            .iter()
            .filter(|c| inside(&c.centre))
        {
            if q.content & SURFELS != 0
                && let Some(s) = &cell.surfel
            {
                out.surfels.push(s.into());
            }
            if q.content & OCCUPIED != 0 && cell.state == OccupancyState::Occupied {
                out.occupied.push(cell.into());
            }
        }
    }
    out
}

/// Builds and encodes the snapshot; an error when it exceeds the configured size.
pub fn answer(
    map: &MultiResMap,
    id: StateId,
    world_from_sensor: &Pose,
    limits: &QueryLimits,
    q: &SnapshotQuery,
) -> Result<Encoded, RequestError> {
    let levels = map.num_levels();
    check_level(q.level, levels)?;
    let range = match q.level {
        Some(l) => l..l + 1,
        None => 0..levels,
    };
    let snapshot = proto::MapSnapshot {
        state: Some(id.into()),
        r#box: q.aabb.as_ref().map(Into::into),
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
