//! Foxglove messages as recorder entries: the map clouds, the pose transforms and poses, and
//! snapshot clouds (the messages themselves are made in [`crate::wire::foxglove`]).

use ::foxglove::Encode;
use prost::Message;

use super::record::{EncodedMessage, Entry, nanos};
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::wire::foxglove::{
    TOPIC_FOXGLOVE_POSE, TOPIC_TF, centers_cloud, frame_transform, level_cloud, map_topic,
    pose_in_frame,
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
            &frame_transform(stamp_secs, world_from_sensor, sensor_frame),
        ),
        entry(
            TOPIC_FOXGLOVE_POSE,
            stamp_secs,
            &pose_in_frame(stamp_secs, world_from_sensor),
        ),
    ]
}

/// The Foxglove entries of the map: one cloud per level.
pub fn map_entries(map: &MultiResMap, stamp_secs: f64) -> Vec<Entry> {
    (0..map.num_levels())
        .map(|level| {
            entry(
                &map_topic(level),
                stamp_secs,
                &level_cloud(map, level, stamp_secs),
            )
        })
        .collect()
}

/// The Foxglove clouds of a snapshot's occupied cells, one per level it holds.
pub fn snapshot_entries(snapshot: &crate::wire::proto::MapSnapshot) -> Vec<Entry> {
    let stamp = snapshot.state.as_ref().map_or(0.0, |s| s.stamp_secs);
    snapshot
        .levels
        .iter()
        .map(|level| {
            let centers: Vec<_> = level
                .occupied
                .iter()
                .filter_map(|c| c.center.as_ref())
                .map(|c| nalgebra::Vector3::new(c.x, c.y, c.z))
                .collect();
            let topic = map_topic(level.level as usize);
            entry(&topic, stamp, &centers_cloud(&centers, stamp))
        })
        .collect()
}
