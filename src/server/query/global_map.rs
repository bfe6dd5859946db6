//! `global/map[?voxel=;min_x=..]` or a `GlobalMapRequest`: every keyframe's points at its
//! optimised pose, fused into one centroid per voxel, optionally inside a box. Built on the SLAM
//! thread, between two keyframes: a consistent graph.

use prost::Message;

use super::error::{ErrorKind, RequestError};
use super::fields::{Aabb, number, param_box, proto_box};
use super::request::{Encoded, Request};
use crate::server::config::QueryLimits;
use crate::slam::Slam;
use crate::wire::proto;

/// The voxel edge when the request names none (m).
pub const DEFAULT_VOXEL_M: f64 = 0.2;
/// The finest voxel a request may ask for (m): finer costs memory on the SLAM thread for no
/// detail the keyframes hold (they are subsampled at `slam.keyframe_voxel_m`, 0.1 m by default).
pub const MIN_VOXEL_M: f64 = 0.05;
/// The coarsest voxel (m).
pub const MAX_VOXEL_M: f64 = 100.0;

const PARAMS: [&str; 7] = [
    "voxel", "min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
];

/// A global map request, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalMapQuery {
    /// Voxel edge (m), in `[MIN_VOXEL_M, MAX_VOXEL_M]`.
    pub voxel_m: f64,
    /// Only the points inside this box.
    pub aabb: Option<Aabb>,
}

/// Parses either form.
pub fn parse(request: &Request, limits: &QueryLimits) -> Result<GlobalMapQuery, RequestError> {
    match request.params_only(&PARAMS)? {
        Some(p) => Ok(GlobalMapQuery {
            voxel_m: voxel(p.opt_f64("voxel")?.unwrap_or(0.0), "voxel")?,
            aabb: param_box(&p, limits)?,
        }),
        None => {
            let msg: proto::GlobalMapRequest = request.decode()?;
            let aabb = match &msg.r#box {
                Some(b) => Some(proto_box(Some(b), limits)?),
                None => None,
            };
            Ok(GlobalMapQuery {
                voxel_m: voxel(msg.voxel_m, "voxel_m")?,
                aabb,
            })
        }
    }
}

fn voxel(value: f64, name: &str) -> Result<f64, RequestError> {
    if value == 0.0 {
        return Ok(DEFAULT_VOXEL_M);
    }
    if value.is_finite() && (MIN_VOXEL_M..=MAX_VOXEL_M).contains(&value) {
        return Ok(value);
    }
    Err(RequestError::invalid(format!(
        "`{name}` = {} m: the voxel edge must be {MIN_VOXEL_M} to {MAX_VOXEL_M} m (0 or absent: \
         {DEFAULT_VOXEL_M} m)",
        number(value)
    )))
}

/// The layer's state a global map is answered from.
#[derive(Clone, Copy, Debug)]
pub struct GraphState<'s> {
    /// The layer, `None` when it does not run.
    pub slam: Option<&'s Slam>,
    /// Resets of the map since the start.
    pub epoch: u64,
}

/// Builds and encodes the global map; an error when SLAM is off or the answer exceeds
/// `limits.max_snapshot_bytes`.
pub fn answer(
    state: GraphState<'_>,
    limits: &QueryLimits,
    q: &GlobalMapQuery,
) -> Result<Encoded, RequestError> {
    let Some(slam) = state.slam else {
        return Err(RequestError::new(
            ErrorKind::NotReady,
            "global/map: the allocentric layer is off; start `egomap serve --slam` or set \
             [slam] enabled = true",
        ));
    };
    let inside = |p: &nalgebra::Vector3<f64>| q.aabb.as_ref().is_none_or(|b| b.contains(p));
    let points: Vec<_> = slam
        .global_map(q.voxel_m)
        .into_iter()
        .filter(inside)
        .collect();
    // 4 bytes a coordinate: refused before the message is built.
    let bytes = points.len() * 12;
    if bytes > limits.max_snapshot_bytes {
        return Err(RequestError::too_large(format!(
            "the global map holds {} points ({bytes} bytes) at a {} m voxel, over \
             server.limits.max_snapshot_bytes = {}: ask for a coarser `voxel` or a box",
            points.len(),
            number(q.voxel_m),
            limits.max_snapshot_bytes
        )));
    }
    let map = proto::GlobalMap {
        epoch: state.epoch,
        optimisations: slam.stats().optimisations as u64,
        keyframes: slam.keyframes().len() as u32,
        stamp_secs: slam.keyframes().last().map_or(0.0, |k| k.stamp_secs),
        voxel_m: q.voxel_m,
        r#box: q.aabb.as_ref().map(Into::into),
        points_xyz: points
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
    };
    Ok(Encoded {
        bytes: map.encode_to_vec(),
        type_name: <proto::GlobalMap as prost::Name>::full_name(),
    })
}
