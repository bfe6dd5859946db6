//! Foxglove messages as recorder entries: the map grids, the pose transforms and poses, and
//! snapshot grids (the messages themselves are made in [`crate::wire::foxglove`]).

use ::foxglove::Encode;
use prost::Message;

use super::record::{EncodedMessage, Entry, nanos};
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::wire::foxglove::{
    TOPIC_FOXGLOVE_POSE, TOPIC_GLOBAL_MAP_FOXGLOVE, TOPIC_GLOBAL_TRAJECTORY_FOXGLOVE, TOPIC_TF,
    WORLD_FRAME, frame_transform, global_map_cloud, level_grid, map_topic, pose_in_frame,
    voxel_grid,
};

/// A recorder entry for a Foxglove message on `topic` at `stamp_secs`.
pub fn entry<M: Encode + Message>(topic: &str, stamp_secs: f64, message: &M) -> Entry {
    let schema = M::get_schema().expect("every foxglove schema type has a schema");
    Entry::Encoded(Box::new(EncodedMessage {
        topic: topic.into(),
        schema_name: schema.name,
        schema_encoding: schema.encoding,
        schema_data: schema.data,
        message_encoding: M::get_message_encoding(),
        log_time_ns: nanos(stamp_secs),
        data: message.encode_to_vec(),
    }))
}

/// The Foxglove entries of one pose: its transform and its pose in the world frame.
pub fn pose_entries(stamp_secs: f64, world_from_sensor: &Pose, sensor_frame: &str) -> [Entry; 2] {
    [
        entry(
            TOPIC_TF,
            stamp_secs,
            &frame_transform(stamp_secs, world_from_sensor, WORLD_FRAME, sensor_frame),
        ),
        entry(
            TOPIC_FOXGLOVE_POSE,
            stamp_secs,
            &pose_in_frame(stamp_secs, world_from_sensor, WORLD_FRAME),
        ),
    ]
}

/// The Foxglove entries of the map: one `VoxelGrid` per level.
pub fn map_entries(map: &MultiResMap, stamp_secs: f64) -> Vec<Entry> {
    (0..map.num_levels())
        .map(|level| {
            entry(
                &map_topic(level),
                stamp_secs,
                &level_grid(map, level, stamp_secs),
            )
        })
        .collect()
}

/// The Foxglove grids of a snapshot's occupied cells, one per level it holds.
pub fn snapshot_entries(snapshot: &crate::wire::proto::MapSnapshot) -> Vec<Entry> {
    let stamp = snapshot.state.as_ref().map_or(0.0, |s| s.stamp_secs);
    snapshot
        .levels
        .iter()
        .map(|level| {
            let cells: Vec<_> = level
                .occupied
                .iter()
                .filter_map(|c| Some((key_of(c.index.as_ref()?)?, c.log_odds)))
                .collect();
            let topic = map_topic(level.level as usize);
            entry(
                &topic,
                stamp,
                &voxel_grid(&cells, level.cell_size_m, stamp, WORLD_FRAME),
            )
        })
        .collect()
}

/// The key of a wire cell index (`None` beyond the `i32` keys of the map).
fn key_of(index: &crate::wire::proto::CellIndex) -> Option<crate::map::CellKey> {
    Some([
        i32::try_from(index.x).ok()?,
        i32::try_from(index.y).ok()?,
        i32::try_from(index.z).ok()?,
    ])
}

/// The scan's points in the sensor frame as a Foxglove `PointCloud`.
pub fn scan_entry(scan: &crate::Scan, sensor_frame: &str) -> Entry {
    let points: Vec<_> = scan.points.iter().map(|p| p.position).collect();
    let cloud = crate::wire::foxglove::scan_cloud(&points, scan.stamp_secs, sensor_frame);
    entry(crate::wire::foxglove::TOPIC_SCAN, scan.stamp_secs, &cloud)
}

/// The pose with its covariance as a Foxglove `Odometry`.
pub fn odometry_entry(
    stamp_secs: f64,
    world_from_sensor: &Pose,
    covariance: &nalgebra::Matrix6<f64>,
    sensor_frame: &str,
) -> Entry {
    let odometry = crate::wire::foxglove::odometry(
        stamp_secs,
        world_from_sensor,
        covariance,
        WORLD_FRAME,
        sensor_frame,
    );
    entry(crate::wire::foxglove::TOPIC_ODOMETRY, stamp_secs, &odometry)
}

/// The path so far as a Foxglove `PosesInFrame`.
pub fn path_entry(stamp_secs: f64, poses: &[Pose]) -> Entry {
    let path = crate::wire::foxglove::path(stamp_secs, poses, WORLD_FRAME);
    entry(crate::wire::foxglove::TOPIC_PATH, stamp_secs, &path)
}

/// The optimised trajectory: ours, and its keyframe poses as a Foxglove `PosesInFrame` on
/// `/foxglove/global/trajectory` (in the world frame: the graph keeps its first keyframe where
/// the odometry put it). Keyframes whose pose does not convert are left out of the Foxglove one.
pub fn global_trajectory_entries(trajectory: &crate::wire::proto::GlobalTrajectory) -> [Entry; 2] {
    let poses: Vec<Pose> = (trajectory.keyframes.iter())
        .filter_map(|k| Pose::try_from(k.world_from_keyframe_optimised.as_ref()?).ok())
        .collect();
    let stamp = trajectory.stamp_secs;
    let path = crate::wire::foxglove::path(stamp, &poses, WORLD_FRAME);
    [
        entry(TOPIC_GLOBAL_TRAJECTORY_FOXGLOVE, stamp, &path),
        Entry::GlobalTrajectory(Box::new(trajectory.clone())),
    ]
}

/// The global map (voxel centroids in the world frame, as `global/map` answers them) as a
/// Foxglove `PointCloud` on `/foxglove/global/map`, coloured by height.
pub fn global_map_entry(points: &[nalgebra::Vector3<f64>], stamp_secs: f64) -> Entry {
    let cloud = global_map_cloud(points, stamp_secs, WORLD_FRAME);
    entry(TOPIC_GLOBAL_MAP_FOXGLOVE, stamp_secs, &cloud)
}
