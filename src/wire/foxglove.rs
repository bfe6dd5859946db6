//! The map, the scan and the trajectory in Foxglove's own schemas (`foxglove::messages`), so
//! Foxglove's 3D panel shows a recording or a live view with no setup: a `foxglove.VoxelGrid` per
//! map level (the occupied cells the level answers for, coloured by height), the scan as a
//! `foxglove.PointCloud` in the sensor frame, a `foxglove.FrameTransform` world → sensor, the
//! pose as `foxglove.PoseInFrame` and as `foxglove.Odometry` with its covariance, and the path as
//! `foxglove.PosesInFrame`. The recorder entries made of them are in `io::mcap::foxglove`; the
//! live view is `server::foxglove`.

use ::foxglove::messages::{
    FrameTransform, Odometry, PackedElementField, PointCloud, PoseInFrame, PosesInFrame,
    Quaternion, Timestamp, Vector3, VoxelGrid, packed_element_field::NumericType,
};
use nalgebra::Matrix6;

use crate::map::{CellKey, MultiResMap};
use crate::math::Pose;

/// Topic of the sensor transforms (`foxglove.FrameTransform`, world → sensor).
pub const TOPIC_TF: &str = "/tf";
/// Topic of the estimated sensor poses (`foxglove.PoseInFrame`, in the world frame).
pub const TOPIC_FOXGLOVE_POSE: &str = "/foxglove/pose";
/// Topic of the pose with its covariance (`foxglove.Odometry`).
pub const TOPIC_ODOMETRY: &str = "/foxglove/odometry";
/// Topic of the path so far (`foxglove.PosesInFrame`).
pub const TOPIC_PATH: &str = "/foxglove/path";
/// Topic of the allocentric layer's optimised keyframe poses (`foxglove.PosesInFrame`).
pub const TOPIC_GLOBAL_TRAJECTORY_FOXGLOVE: &str = "/foxglove/global/trajectory";
/// Topic of the allocentric layer's global map (`foxglove.PointCloud`, world frame).
pub const TOPIC_GLOBAL_MAP_FOXGLOVE: &str = "/foxglove/global/map";
/// Topic of the deskewed scan (`foxglove.PointCloud`, sensor frame).
pub const TOPIC_SCAN: &str = "/foxglove/scan";
/// Name of the world frame in the Foxglove channels.
pub const WORLD_FRAME: &str = "world";
/// Name of the sensor frame (the child of `/tf`).
pub const SENSOR_FRAME: &str = "sensor";

/// Topic of the map of `level` (`foxglove.VoxelGrid`).
pub fn map_topic(level: usize) -> String {
    format!("/foxglove/map/level{level}")
}

/// The topic and frame names of one robot in a Foxglove view: alone (the live view of
/// `egomap serve`, recordings) the topics above and the frames `world` and `sensor`; among
/// others (the monitor, `egomap view`) each topic under `/<robot>` and the frames `<robot>/world`
/// and `<robot>/sensor`, so that robots neither share a channel nor a frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Names {
    topic_prefix: String,
    world: String,
    sensor: String,
}

impl Names {
    /// One robot alone: `/foxglove/pose`, frames `world` and `sensor`.
    pub fn single() -> Self {
        Self {
            topic_prefix: String::new(),
            world: WORLD_FRAME.into(),
            sensor: SENSOR_FRAME.into(),
        }
    }

    /// Robot `robot` among others: `/<robot>/foxglove/pose`, frames `<robot>/world` and
    /// `<robot>/sensor`.
    pub fn robot(robot: &str) -> Self {
        Self {
            topic_prefix: format!("/{robot}"),
            world: format!("{robot}/{WORLD_FRAME}"),
            sensor: format!("{robot}/{SENSOR_FRAME}"),
        }
    }

    /// `topic` (one of the `TOPIC_…` constants) under this robot's prefix.
    pub fn topic(&self, topic: &str) -> String {
        format!("{}{topic}", self.topic_prefix)
    }

    /// The map topic of `level` under this robot's prefix.
    pub fn map_topic(&self, level: usize) -> String {
        self.topic(&map_topic(level))
    }

    /// The world frame.
    pub fn world(&self) -> &str {
        &self.world
    }

    /// The sensor frame.
    pub fn sensor(&self) -> &str {
        &self.sensor
    }
}

/// A Foxglove timestamp of `secs` (clamped to the representable range).
pub fn timestamp(secs: f64) -> Timestamp {
    Timestamp::saturating_from_epoch_secs_f64(secs)
}

/// A pose in Foxglove's form.
pub fn pose(p: &Pose) -> ::foxglove::messages::Pose {
    ::foxglove::messages::Pose {
        position: Some(vector(&p.translation.vector)),
        orientation: Some(rotation(p)),
    }
}

fn vector(t: &nalgebra::Vector3<f64>) -> Vector3 {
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

/// The transform `world_from_sensor` at `stamp_secs`: parent `world_frame`, child
/// `sensor_frame`.
pub fn frame_transform(
    stamp_secs: f64,
    world_from_sensor: &Pose,
    world_frame: &str,
    sensor_frame: &str,
) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(stamp_secs)),
        parent_frame_id: world_frame.into(),
        child_frame_id: sensor_frame.into(),
        translation: Some(vector(&world_from_sensor.translation.vector)),
        rotation: Some(rotation(world_from_sensor)),
    }
}

/// The sensor pose in `world_frame` at `stamp_secs`.
pub fn pose_in_frame(stamp_secs: f64, world_from_sensor: &Pose, world_frame: &str) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: world_frame.into(),
        pose: Some(pose(world_from_sensor)),
    }
}

/// The path so far: every pose in `world_frame`, oldest first.
pub fn path(stamp_secs: f64, poses: &[Pose], world_frame: &str) -> PosesInFrame {
    PosesInFrame {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: world_frame.into(),
        poses: poses.iter().map(pose).collect(),
    }
}

/// The pose with its covariance as `foxglove.Odometry` (no velocities). egomap's covariance is
/// over the left twist (ρ, φ): `exp(δ)·T` moves the position by `ρ + φ × t`, so it is mapped to
/// Foxglove's (position, rotation about the world axes) by `A = [[I, −[t]×], [0, I]]`.
pub fn odometry(
    stamp_secs: f64,
    world_from_sensor: &Pose,
    covariance: &Matrix6<f64>,
    world_frame: &str,
    sensor_frame: &str,
) -> Odometry {
    let t = world_from_sensor.translation.vector;
    let mut a = Matrix6::<f64>::identity();
    a.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-t.cross_matrix()));
    let position_rotation = a * covariance * a.transpose();
    let finite = position_rotation.iter().all(|v| v.is_finite());
    Odometry {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: world_frame.into(),
        body_frame_id: sensor_frame.into(),
        pose: Some(pose(world_from_sensor)),
        linear_velocity: None,
        angular_velocity: None,
        // Row-major; the matrix is symmetric, so nalgebra's column order is the same.
        pose_covariance: if finite {
            position_rotation.iter().copied().collect()
        } else {
            vec![0.0; 36]
        },
        velocity_covariance: vec![0.0; 36],
        metadata: Vec::new(),
    }
}

fn field(name: &str, offset: u32, kind: NumericType) -> PackedElementField {
    PackedElementField {
        name: name.into(),
        offset,
        r#type: kind as i32,
    }
}

/// The height colours of a map message: turbo, blue low to red high, over the 2nd..98th
/// percentile of its heights (m).
struct HeightScale {
    low: f64,
    high: f64,
}

impl HeightScale {
    fn of(heights: &[f64]) -> Self {
        let low = crate::eval::percentile(heights, 2.0).unwrap_or(0.0);
        let high = crate::eval::percentile(heights, 98.0).unwrap_or(1.0);
        Self {
            low,
            high: high.max(low + 1e-6),
        }
    }

    /// The opaque colour of height `z`: red, green, blue, alpha.
    fn rgba(&self, z: f64) -> [u8; 4] {
        let colour = crate::plot::turbo(z, self.low, self.high);
        [colour.0, colour.1, colour.2, 255]
    }
}

/// Bytes per cell of [`voxel_grid`]: red green blue alpha uint8, log-odds float32.
const CELL_STRIDE: u32 = 8;

/// The occupied cells of one level (`(key, log-odds)`, any order) as a `foxglove.VoxelGrid` in
/// `world_frame` over the cells' bounding box of keys: an occupied cell is opaque and
/// coloured by the height of its centre (turbo, blue low to red high, over the 2nd..98th
/// percentile of the level's occupied heights), every other cell fully transparent with NaN
/// log-odds. No cells: an empty grid at the origin.
pub fn voxel_grid(
    cells: &[(CellKey, f32)],
    cell_size: f64,
    stamp_secs: f64,
    world_frame: &str,
) -> VoxelGrid {
    let (lo, hi) = key_bounds(cells);
    let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1).max(0) as usize);
    let heights: Vec<f64> = cells
        .iter()
        .map(|(k, _)| (f64::from(k[2]) + 0.5) * cell_size)
        .collect();
    let scale = HeightScale::of(&heights);
    let mut data = Vec::with_capacity(dims.iter().product::<usize>() * CELL_STRIDE as usize);
    for _ in 0..dims.iter().product::<usize>() {
        data.extend_from_slice(&[0, 0, 0, 0]);
        data.extend_from_slice(&f32::NAN.to_le_bytes());
    }
    for ((key, log_odds), z) in cells.iter().zip(&heights) {
        let [x, y, zk] = [0, 1, 2].map(|a| (key[a] - lo[a]) as usize);
        let at = ((zk * dims[1] + y) * dims[0] + x) * CELL_STRIDE as usize;
        data[at..at + 4].copy_from_slice(&scale.rgba(*z));
        data[at + 4..at + 8].copy_from_slice(&log_odds.to_le_bytes());
    }
    let corner = nalgebra::Vector3::new(f64::from(lo[0]), f64::from(lo[1]), f64::from(lo[2]));
    let row_stride = dims[0] as u32 * CELL_STRIDE;
    VoxelGrid {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: world_frame.into(),
        pose: Some(pose(&Pose::from_parts(
            (corner * cell_size).into(),
            nalgebra::UnitQuaternion::identity(),
        ))),
        row_count: dims[1] as u32,
        column_count: dims[0] as u32,
        cell_size: Some(vector(&nalgebra::Vector3::repeat(cell_size))),
        slice_stride: row_stride * dims[1] as u32,
        row_stride,
        cell_stride: CELL_STRIDE,
        fields: vec![
            field("red", 0, NumericType::Uint8),
            field("green", 1, NumericType::Uint8),
            field("blue", 2, NumericType::Uint8),
            field("alpha", 3, NumericType::Uint8),
            field("log_odds", 4, NumericType::Float32),
        ],
        data: data.into(),
    }
}

/// The smallest and largest key per axis (`lo > hi` when there are no cells).
fn key_bounds(cells: &[(CellKey, f32)]) -> (CellKey, CellKey) {
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for (key, _) in cells {
        for a in 0..3 {
            lo[a] = lo[a].min(key[a]);
            hi[a] = hi[a].max(key[a]);
        }
    }
    if cells.is_empty() {
        return ([0; 3], [-1; 3]);
    }
    (lo, hi)
}

/// The occupied cells `level` answers for (as queries do) as a [`voxel_grid`] in the world frame.
pub fn level_grid(map: &MultiResMap, level: usize, stamp_secs: f64) -> VoxelGrid {
    let view = map.view();
    voxel_grid(
        &view.occupied_on_level(level),
        map.cell_size(level),
        stamp_secs,
        WORLD_FRAME,
    )
}

/// Bytes per point of [`scan_cloud`]: x y z float32.
const POINT_STRIDE: u32 = 12;

/// Points (in `frame`) as a `foxglove.PointCloud`.
pub fn scan_cloud(points: &[nalgebra::Vector3<f32>], stamp_secs: f64, frame: &str) -> PointCloud {
    let mut data = Vec::with_capacity(points.len() * POINT_STRIDE as usize);
    for p in points {
        for v in p.iter() {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    point_cloud(stamp_secs, frame, POINT_STRIDE, Vec::new(), data)
}

/// Points packed `stride` bytes apart in `frame`: x y z float32 first, then `more` fields.
fn point_cloud(
    stamp_secs: f64,
    frame: &str,
    stride: u32,
    more: Vec<PackedElementField>,
    data: Vec<u8>,
) -> PointCloud {
    let mut fields = vec![
        field("x", 0, NumericType::Float32),
        field("y", 4, NumericType::Float32),
        field("z", 8, NumericType::Float32),
    ];
    fields.extend(more);
    PointCloud {
        timestamp: Some(timestamp(stamp_secs)),
        frame_id: frame.into(),
        pose: Some(pose(&Pose::identity())),
        point_stride: stride,
        fields,
        data: data.into(),
    }
}

/// Bytes per point of [`global_map_cloud`]: x y z float32, red green blue alpha uint8.
const COLOURED_POINT_STRIDE: u32 = 16;

/// The global map's points (voxel centroids in `world_frame`) as a `foxglove.PointCloud`, each
/// opaque and coloured by its height as the map grids are (turbo, over the 2nd..98th percentile
/// of the points' heights), with its `z` as a field for Foxglove's own colour maps.
pub fn global_map_cloud(
    points: &[nalgebra::Vector3<f64>],
    stamp_secs: f64,
    world_frame: &str,
) -> PointCloud {
    let heights: Vec<f64> = points.iter().map(|p| p.z).collect();
    let scale = HeightScale::of(&heights);
    let mut data = Vec::with_capacity(points.len() * COLOURED_POINT_STRIDE as usize);
    for p in points {
        for v in p.iter() {
            data.extend_from_slice(&(*v as f32).to_le_bytes());
        }
        data.extend_from_slice(&scale.rgba(p.z));
    }
    let colour = ["red", "green", "blue", "alpha"]
        .iter()
        .zip(12..)
        .map(|(name, offset)| field(name, offset, NumericType::Uint8))
        .collect();
    point_cloud(stamp_secs, world_frame, COLOURED_POINT_STRIDE, colour, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_grid_places_each_cell_at_its_offset() {
        let cells = [([-2, 3, 1], 1.5f32), ([0, 4, 1], 2.0), ([-1, 3, 2], 0.9)];
        let grid = voxel_grid(&cells, 0.5, 1.0, WORLD_FRAME);
        assert_eq!((grid.column_count, grid.row_count), (3, 2));
        let slices = grid.data.len() as u32 / grid.slice_stride;
        assert_eq!(slices, 2);
        let corner = grid.pose.unwrap().position.unwrap();
        assert_eq!((corner.x, corner.y, corner.z), (-1.0, 1.5, 0.5));
        let mut opaque = Vec::new();
        for i in (0..grid.data.len()).step_by(grid.cell_stride as usize) {
            if grid.data[i + 3] == 255 {
                let log_odds = f32::from_le_bytes(grid.data[i + 4..i + 8].try_into().unwrap());
                let z = i as u32 / grid.slice_stride;
                let y = (i as u32 % grid.slice_stride) / grid.row_stride;
                let x = (i as u32 % grid.row_stride) / grid.cell_stride;
                opaque.push(([x as i32 - 2, y as i32 + 3, z as i32 + 1], log_odds));
            }
        }
        opaque.sort_by_key(|c| c.0);
        let mut expected = cells.to_vec();
        expected.sort_by_key(|c| c.0);
        assert_eq!(opaque, expected);
    }

    #[test]
    fn global_map_cloud_holds_each_point_low_blue_high_red() {
        let points: Vec<_> = (0..50)
            .map(|i| nalgebra::Vector3::new(f64::from(i), -1.5, f64::from(i) * 0.1))
            .collect();
        let cloud = global_map_cloud(&points, 3.0, WORLD_FRAME);
        let stride = cloud.point_stride as usize;
        assert_eq!(cloud.data.len(), points.len() * stride);
        for (p, bytes) in points.iter().zip(cloud.data.chunks(stride)) {
            let xyz: Vec<f32> = (0..3)
                .map(|a| f32::from_le_bytes(bytes[4 * a..4 * a + 4].try_into().unwrap()))
                .collect();
            assert_eq!(xyz, [p.x as f32, p.y as f32, p.z as f32]);
            assert_eq!(bytes[15], 255);
        }
        let (low, high) = (
            &cloud.data[12..15],
            &cloud.data[49 * stride + 12..49 * stride + 15],
        );
        assert!(
            low[2] > low[0] && high[0] > high[2],
            "low {low:?}, high {high:?}"
        );
    }

    #[test]
    fn empty_level_is_an_empty_grid() {
        let grid = voxel_grid(&[], 1.0, 0.0, WORLD_FRAME);
        assert!(grid.data.is_empty());
        assert_eq!((grid.column_count, grid.row_count), (0, 0));
    }
}
