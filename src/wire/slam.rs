//! The allocentric layer on the wire: keyframes, the optimised trajectory, the global map
//! (`proto/egomap/v1/slam.proto`).

use nalgebra::Vector3;

use super::{WireError, proto};
use crate::math::Pose;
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

/// The optimised keyframe poses of a `global/trajectory` message, oldest first; a keyframe
/// without a pose or with an invalid one makes the whole message malformed.
pub fn optimised_poses(trajectory: &proto::GlobalTrajectory) -> Result<Vec<Pose>, WireError> {
    (trajectory.keyframes.iter())
        .map(|k| {
            let pose = (k.world_from_keyframe_optimised.as_ref())
                .ok_or(WireError::Missing("world_from_keyframe_optimised"))?;
            Pose::try_from(pose)
        })
        .collect()
}

/// The points of a `global/map` answer (world frame); packed values that are not whole points
/// or not finite make it malformed.
pub fn global_map_points(map: &proto::GlobalMap) -> Result<Vec<Vector3<f64>>, WireError> {
    let xyz = &map.points_xyz;
    if !xyz.len().is_multiple_of(3) {
        return Err(WireError::Length {
            field: "points_xyz",
            len: xyz.len(),
            expected: "a multiple of 3".into(),
        });
    }
    if let Some(index) = xyz.iter().position(|v| !v.is_finite()) {
        return Err(WireError::NonFinite {
            field: "points_xyz",
            index,
        });
    }
    Ok((xyz.chunks_exact(3))
        .map(|p| Vector3::new(p[0], p[1], p[2]).cast::<f64>())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_global_map_of_broken_points_is_malformed() {
        let map = |points_xyz: Vec<f32>| proto::GlobalMap {
            points_xyz,
            ..Default::default()
        };
        let points = global_map_points(&map(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])).unwrap();
        assert_eq!(
            points,
            [Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0)]
        );
        assert!(matches!(
            global_map_points(&map(vec![1.0, 2.0])),
            Err(WireError::Length { .. })
        ));
        assert!(matches!(
            global_map_points(&map(vec![1.0, f32::NAN, 3.0])),
            Err(WireError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn a_trajectory_with_a_keyframe_without_pose_is_malformed() {
        let keyframe = |pose: Option<proto::Pose>| proto::GlobalKeyframe {
            world_from_keyframe_optimised: pose,
            ..Default::default()
        };
        let good = keyframe(Some((&Pose::translation(1.0, 2.0, 3.0)).into()));
        let mut trajectory = proto::GlobalTrajectory {
            keyframes: vec![good],
            ..Default::default()
        };
        let poses = optimised_poses(&trajectory).unwrap();
        assert_eq!(poses, [Pose::translation(1.0, 2.0, 3.0)]);
        trajectory.keyframes.push(keyframe(None));
        assert!(matches!(
            optimised_poses(&trajectory),
            Err(WireError::Missing(_))
        ));
    }
}
