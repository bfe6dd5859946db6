//! Ground truth inside a recording: `foxglove.PoseInFrame` on [`TOPIC_GT_POSE`] (so Foxglove
//! draws it next to the estimate), read back as a trajectory for evaluation.

use std::path::Path;

use ::foxglove::schemas::PoseInFrame;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use prost::Message;

use crate::io::mcap::read::McapReadError;
use crate::io::mcap::record::Entry;
use crate::math::Pose;
use crate::trajectory::StampedPose;

/// Topic of the true sensor poses of simulated recordings.
pub const TOPIC_GT_POSE: &str = "/egomap/gt/pose";

/// The recorder entry of one true pose.
pub fn gt_entry(stamp_secs: f64, world_from_sensor: &Pose) -> Entry {
    crate::wire::foxglove::entry(
        TOPIC_GT_POSE,
        stamp_secs,
        &crate::wire::foxglove::pose_in_frame(stamp_secs, world_from_sensor),
    )
}

/// The pose of a `PoseInFrame`, `None` when a part is missing, non-finite or not a rotation.
fn decode_pose(message: &PoseInFrame) -> Option<StampedPose> {
    let p = message.pose.as_ref()?;
    let (t, q) = (p.position.as_ref()?, p.orientation.as_ref()?);
    let quaternion = Quaternion::new(q.w, q.x, q.y, q.z);
    let norm = quaternion.norm();
    let finite = [t.x, t.y, t.z, norm].iter().all(|v| v.is_finite());
    if !finite || (norm - 1.0).abs() > 1e-3 {
        return None;
    }
    let stamp = message.timestamp.as_ref()?;
    Some(StampedPose {
        stamp_secs: Some(stamp.total_nanos() as f64 * 1e-9),
        world_from_sensor: Pose::from_parts(
            Translation3::new(t.x, t.y, t.z),
            UnitQuaternion::from_quaternion(quaternion),
        ),
    })
}

/// The ground truth of a recording (empty when it has none); stops quietly at damage, like the
/// scan reader. Malformed poses are skipped and counted in the second value.
pub fn read_ground_truth(path: &Path) -> Result<(Vec<StampedPose>, usize), McapReadError> {
    let file = std::fs::File::open(path).map_err(|source| McapReadError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut poses = Vec::new();
    let mut bad = 0;
    let reader = mcap::io::MessageReader::new(std::io::BufReader::new(file));
    for message in reader {
        let Ok(message) = message else { break };
        if message.channel.topic != TOPIC_GT_POSE {
            continue;
        }
        match PoseInFrame::decode(&message.data[..])
            .ok()
            .as_ref()
            .and_then(decode_pose)
        {
            Some(p) => poses.push(p),
            None => bad += 1,
        }
    }
    Ok((poses, bad))
}
