//! Ground truth inside a recording: `foxglove.PoseInFrame` on [`TOPIC_GT_POSE`] (so Foxglove
//! draws it next to the estimate), read back as a trajectory for evaluation through the same
//! hardened stream as every other read path ([`super::read`]).

use std::io::Read;
use std::path::Path;

use ::foxglove::messages::PoseInFrame;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use prost::Message;

use super::foxglove::entry;
use super::read::{McapReadError, message_reader, open, record_limit, stopped};
use super::record::Entry;
use crate::math::Pose;
use crate::trajectory::StampedPose;
use crate::wire::foxglove::{WORLD_FRAME, pose_in_frame};

/// Topic of the true sensor poses of simulated recordings.
pub const TOPIC_GT_POSE: &str = "/egomap/gt/pose";

/// The recorder entry of one true pose.
pub fn gt_entry(stamp_secs: f64, world_from_sensor: &Pose) -> Entry {
    entry(
        TOPIC_GT_POSE,
        stamp_secs,
        &pose_in_frame(stamp_secs, world_from_sensor, WORLD_FRAME),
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

/// The ground truth a recording holds.
#[derive(Debug, Default)]
pub struct RecordedTruth {
    /// The poses on [`TOPIC_GT_POSE`], in file order (empty when it has none).
    pub poses: Vec<StampedPose>,
    /// Poses that failed to decode or are no rigid motion (skipped).
    pub malformed: usize,
    /// Why reading stopped before the end of a damaged file (everything before is kept).
    pub warning: Option<McapReadError>,
}

/// The ground truth of the recording at `path`; an unreadable file or one that is no MCAP is an
/// error, damage after the start a [`RecordedTruth::warning`].
pub fn read_ground_truth(path: &Path) -> Result<RecordedTruth, McapReadError> {
    let (file, len) = open(path)?;
    Ok(ground_truth_from(file, path, len))
}

/// The ground truth of a recording of `len` bytes read from `source` (`name` names it in the
/// warning), with the limits of [`super::read::RecordingReader::with_source_len`].
pub fn ground_truth_from<R: Read>(source: R, name: &Path, len: u64) -> RecordedTruth {
    let mut messages = message_reader(source, record_limit(Some(len)));
    let mut truth = RecordedTruth::default();
    let mut read = 0;
    while let Some(message) = messages.next_message() {
        let message = match message {
            Ok(message) => message,
            Err(error) => {
                truth.warning = Some(stopped(name, Some(len), read, error));
                break;
            }
        };
        read += 1;
        if message.channel.topic != TOPIC_GT_POSE {
            continue;
        }
        match PoseInFrame::decode(message.data)
            .ok()
            .as_ref()
            .and_then(decode_pose)
        {
            Some(p) => truth.poses.push(p),
            None => truth.malformed += 1,
        }
    }
    truth
}
