//! The map and the trajectory in Foxglove's own schemas, so Foxglove shows a recording with no
//! setup: a `foxglove.PointCloud` per map level (occupied cells, coloured by height), a
//! `foxglove.FrameTransform` world → sensor and a `foxglove.PoseInFrame` per pose. The
//! recorder entries made of them are in `io::mcap::foxglove`.

use ::foxglove::schemas::{
    FrameTransform, PackedElementField, PointCloud, PoseInFrame, Quaternion, Timestamp, Vector3,
    packed_element_field::NumericType,
};

use crate::map::MultiResMap;
use crate::math::Pose;

/// Topic of the sensor transforms (`foxglove.FrameTransform`, world → sensor).
pub const TOPIC_TF: &str = "/tf";
/// Topic of the estimated sensor poses (`foxglove.PoseInFrame`, in the world frame).
pub const TOPIC_FOXGLOVE_POSE: &str = "/foxglove/pose";
/// Name of the world frame in the Foxglove channels.
pub const WORLD_FRAME: &str = "world";

/// Topic of the map cloud of `level` (`foxglove.PointCloud`).
pub fn map_topic(level: usize) -> String {
    format!("/foxglove/map/level{level}")
}

/// A Foxglove timestamp of `secs` (clamped to the representable range).
pub fn timestamp(secs: f64) -> Timestamp {
    Timestamp::saturating_from_epoch_secs_f64(secs)
}

/// A pose in Foxglove's form.
pub fn pose(p: &Pose) -> ::foxglove::schemas::Pose {
    ::foxglove::schemas::Pose {
        position: Some(translation(p)),
        orientation: Some(rotation(p)),
    }
}

fn translation(p: &Pose) -> Vector3 {
    let t = &p.translation.vector;
    Vector3 {
        x: t.x,
        y: t.y,
        z: t.z,
    }
}

fn rotation(p: &Pose) -> Quaternion {
    let q = p.rotation.quaternion();
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The transform `world_from_sensor` at `stamp_secs`: parent `world`, child `sensor_frame`.
pub fn frame_transform(
    stamp_secs: f64,
    world_from_sensor: &Pose,
    sensor_frame: &str,
) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(stamp_secs)),
        parent_frame_id: WORLD_FRAME.into(),
        child_frame_id: sensor_frame.into(),
        translation: Some(translation(world_from_sensor)),
        rotation: Some(rotation(world_from_sensor)),
    }
}

/// The sensor pose in the world frame at `stamp_secs`.
pub fn pose_in_frame(stamp_secs: f64, world_from_sensor: &Pose) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: WORLD_FRAME.into(),
        pose: Some(pose(world_from_sensor)),
    }
}

/// Bytes per point of [`level_cloud`]: x y z float32, red green blue alpha uint8.
const POINT_STRIDE: u32 = 16;

fn field(name: &str, offset: u32, kind: NumericType) -> PackedElementField {
    PackedElementField {
        name: name.into(),
        offset,
        r#type: kind as i32,
    }
}

/// The occupied cells of `level` as a point cloud in the world frame, one point per cell centre,
/// coloured by height (turbo over the 2nd..98th height percentile).
pub fn level_cloud(map: &MultiResMap, level: usize, stamp_secs: f64) -> PointCloud {
    let centers: Vec<_> = map.occupied_cells(level).iter().map(|c| c.centre).collect();
    centers_cloud(&centers, stamp_secs)
}

/// Cell centres (world frame) as a point cloud coloured by height.
pub fn centers_cloud(centers: &[nalgebra::Vector3<f64>], stamp_secs: f64) -> PointCloud {
    let heights: Vec<f64> = centers.iter().map(|c| c.z).collect();
    let lo = crate::eval::percentile(&heights, 2.0).unwrap_or(0.0);
    let hi = crate::eval::percentile(&heights, 98.0).unwrap_or(1.0);
    let mut data = Vec::with_capacity(centers.len() * POINT_STRIDE as usize);
    for center in centers {
        for v in center.iter() {
            data.extend_from_slice(&(*v as f32).to_le_bytes());
        }
        let colour = crate::plot::turbo(center.z, lo, hi.max(lo + 1e-6));
        data.extend_from_slice(&[colour.0, colour.1, colour.2, 255]);
    }
    PointCloud {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: WORLD_FRAME.into(),
        pose: Some(pose(&Pose::identity())),
        point_stride: POINT_STRIDE,
        fields: vec![
            field("x", 0, NumericType::Float32),
            field("y", 4, NumericType::Float32),
            field("z", 8, NumericType::Float32),
            field("red", 12, NumericType::Uint8),
            field("green", 13, NumericType::Uint8),
            field("blue", 14, NumericType::Uint8),
            field("alpha", 15, NumericType::Uint8),
        ],
        data: data.into(),
    }
}
