//! One robot's channels in a Foxglove view, under its [`Names`]: the map per level, `/tf`, the
//! pose, the pose with its covariance, the path, the scan, the status and, with the allocentric
//! layer, its global map and optimised trajectory. The live view of
//! `egomap serve` draws one robot with [`Names::single`]; the monitor (`egomap view`) one per
//! robot with [`Names::robot`]. Both draw through these functions, so a channel means the same
//! in either.

use std::collections::VecDeque;

use ::foxglove::FoxgloveError;
use ::foxglove::messages::{
    FrameTransform, Odometry, PointCloud, PoseInFrame, PosesInFrame, VoxelGrid,
};
use nalgebra::Matrix6;

use super::channels::Channels;
use crate::map::CellKey;
use crate::math::Pose;
use crate::wire::foxglove::{self as fox, Names};
use crate::wire::proto;

/// Topic of the server's status in a view (`egomap.v1.Status`), below the robot's prefix.
pub const TOPIC_STATUS: &str = "/egomap/status";

/// The path so far, bounded.
struct Path {
    poses: VecDeque<Pose>,
    capacity: usize,
    /// `scans_integrated` of the last pose: a smaller one means the map was reset.
    last_integrated: u64,
}

impl Path {
    fn new(capacity: usize) -> Self {
        Self {
            poses: VecDeque::new(),
            capacity: capacity.max(1),
            last_integrated: 0,
        }
    }

    fn push(&mut self, scans_integrated: u64, pose: Pose) {
        if scans_integrated <= self.last_integrated {
            self.poses.clear();
        }
        self.last_integrated = scans_integrated;
        if self.poses.len() == self.capacity {
            self.poses.pop_front();
        }
        self.poses.push_back(pose);
    }
}

/// One robot's channels and its path.
pub(crate) struct RobotView {
    names: Names,
    path: Path,
}

impl RobotView {
    /// The channels of a robot named by `names`, with a path of at most `path_capacity` poses.
    pub(crate) fn new(names: Names, path_capacity: usize) -> Self {
        Self {
            names,
            path: Path::new(path_capacity),
        }
    }

    /// Declares the map channels of `levels` levels (idempotent: more levels later add theirs).
    pub(crate) fn declare_levels(
        &self,
        channels: &Channels,
        levels: usize,
    ) -> Result<(), FoxgloveError> {
        for level in 0..levels {
            channels.declare::<VoxelGrid>(&self.names.map_topic(level))?;
        }
        Ok(())
    }

    /// Declares the pose channels (`/tf`, pose, odometry, path) and the status.
    pub(crate) fn declare_pose_and_status(&self, channels: &Channels) -> Result<(), FoxgloveError> {
        let names = &self.names;
        channels.declare::<FrameTransform>(&names.topic(fox::TOPIC_TF))?;
        channels.declare::<PoseInFrame>(&names.topic(fox::TOPIC_FOXGLOVE_POSE))?;
        channels.declare::<Odometry>(&names.topic(fox::TOPIC_ODOMETRY))?;
        channels.declare::<PosesInFrame>(&names.topic(fox::TOPIC_PATH))?;
        channels.declare_egomap(&names.topic(TOPIC_STATUS), "egomap.v1.Status")
    }

    /// Declares the allocentric layer's channels: the global map and the optimised trajectory.
    pub(crate) fn declare_global(&self, channels: &Channels) -> Result<(), FoxgloveError> {
        channels.declare::<PointCloud>(&self.names.topic(fox::TOPIC_GLOBAL_MAP_FOXGLOVE))?;
        channels.declare::<PosesInFrame>(&self.names.topic(fox::TOPIC_GLOBAL_TRAJECTORY_FOXGLOVE))
    }

    /// Draws the global map (voxel centroids in the world frame).
    pub(crate) fn draw_global_map(
        &self,
        channels: &Channels,
        points: &[nalgebra::Vector3<f64>],
        stamp_secs: f64,
    ) {
        let cloud = fox::global_map_cloud(points, stamp_secs, self.names.world());
        channels.log(&self.names.topic(fox::TOPIC_GLOBAL_MAP_FOXGLOVE), &cloud);
    }

    /// Draws the optimised keyframe poses (in the world frame), oldest first.
    pub(crate) fn draw_global_trajectory(
        &self,
        channels: &Channels,
        world_from_keyframes: &[Pose],
        stamp_secs: f64,
    ) {
        let path = fox::path(stamp_secs, world_from_keyframes, self.names.world());
        channels.log(
            &self.names.topic(fox::TOPIC_GLOBAL_TRAJECTORY_FOXGLOVE),
            &path,
        );
    }

    /// Declares the scan channel.
    pub(crate) fn declare_scan(&self, channels: &Channels) -> Result<(), FoxgloveError> {
        channels.declare::<PointCloud>(&self.names.topic(fox::TOPIC_SCAN))
    }

    /// Draws the occupied cells of `level` (`(key, log-odds)`, any order).
    pub(crate) fn draw_level(
        &self,
        channels: &Channels,
        level: usize,
        cells: &[(CellKey, f32)],
        cell_size: f64,
        stamp_secs: f64,
    ) {
        let grid = fox::voxel_grid(cells, cell_size, stamp_secs, self.names.world());
        channels.log(&self.names.map_topic(level), &grid);
    }

    /// Draws the pose (`/tf`, pose, odometry) and the path with it; `scans_integrated` tells a
    /// reset (the path starts again).
    pub(crate) fn draw_pose(
        &mut self,
        channels: &Channels,
        stamp_secs: f64,
        scans_integrated: u64,
        world_from_sensor: &Pose,
        covariance: &Matrix6<f64>,
    ) {
        let names = &self.names;
        let (world, sensor) = (names.world(), names.sensor());
        self.path.push(scans_integrated, *world_from_sensor);
        let transform = fox::frame_transform(stamp_secs, world_from_sensor, world, sensor);
        channels.log(&names.topic(fox::TOPIC_TF), &transform);
        let pose = fox::pose_in_frame(stamp_secs, world_from_sensor, world);
        channels.log(&names.topic(fox::TOPIC_FOXGLOVE_POSE), &pose);
        let odometry = fox::odometry(stamp_secs, world_from_sensor, covariance, world, sensor);
        channels.log(&names.topic(fox::TOPIC_ODOMETRY), &odometry);
        let poses: Vec<Pose> = self.path.poses.iter().copied().collect();
        let path = fox::path(stamp_secs, &poses, world);
        channels.log(&names.topic(fox::TOPIC_PATH), &path);
    }

    /// Forgets the path (the robot's map was reset or it restarted).
    pub(crate) fn clear_path(&mut self) {
        self.path.poses.clear();
    }

    /// Draws the scan's points (in the sensor frame).
    pub(crate) fn draw_scan(
        &self,
        channels: &Channels,
        points: &[nalgebra::Vector3<f32>],
        stamp_secs: f64,
    ) {
        let cloud = fox::scan_cloud(points, stamp_secs, self.names.sensor());
        channels.log(&self.names.topic(fox::TOPIC_SCAN), &cloud);
    }

    /// Logs the server's status.
    pub(crate) fn draw_status(&self, channels: &Channels, status: &proto::Status) {
        channels.log(&self.names.topic(TOPIC_STATUS), status);
    }
}
