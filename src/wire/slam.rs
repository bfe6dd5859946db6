//! The allocentric layer on the wire: keyframes, the optimised trajectory, the global map
//! (`proto/egomap/v1/slam.proto`).

use super::proto;
use crate::slam::{EdgeKind, Slam};

/// Keyframe `id` of `slam` at the graph's current estimate (`None` past the last).
pub fn global_keyframe(slam: &Slam, id: usize) -> Option<proto::GlobalKeyframe> {
    let keyframe = slam.keyframes().get(id)?;
    let optimised = slam.keyframe_poses().get(id)?;
    Some(proto::GlobalKeyframe {
        id: id as u32,
        stamp_secs: keyframe.stamp_secs,
        world_from_keyframe_optimised: Some(optimised.into()),
        world_from_keyframe_odometry: Some((&keyframe.world_from_keyframe).into()),
        points: keyframe.points_in_keyframe.len() as u32,
    })
}

/// Every keyframe at the current estimate and the loop edges (`global/trajectory`).
pub fn trajectory_to_proto(
    slam: &Slam,
    epoch: u64,
    optimisation_ms: f64,
) -> proto::GlobalTrajectory {
    let keyframes: Vec<_> = (0..slam.keyframes().len())
        .filter_map(|id| global_keyframe(slam, id))
        .collect();
    let loops = (slam.graph().edges().iter())
        .filter(|e| e.kind == EdgeKind::Loop)
        .map(|e| proto::GraphEdge {
            from: e.from as u32,
            to: e.to as u32,
            kind: proto::GraphEdgeKind::Loop as i32,
            active: e.active,
        })
        .collect();
    proto::GlobalTrajectory {
        epoch,
        optimisations: slam.stats().optimisations as u64,
        stamp_secs: keyframes.last().map_or(0.0, |k| k.stamp_secs),
        keyframes,
        loops,
        optimisation_ms,
    }
}

/// The newest keyframe as it joined the graph (`global/keyframes`; `None` without one).
pub fn keyframe_added(slam: &Slam, epoch: u64) -> Option<proto::KeyframeAdded> {
    let newest = slam.keyframes().len().checked_sub(1)?;
    Some(proto::KeyframeAdded {
        epoch,
        keyframe: Some(global_keyframe(slam, newest)?),
        keyframes: slam.keyframes().len() as u32,
        edges: slam.graph().edges().len() as u32,
    })
}
