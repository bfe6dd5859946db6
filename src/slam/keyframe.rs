//! Keyframes: the local map's recent points at its finer levels, in the sensor frame of the
//! keyframe's pose, voxel-subsampled and stored as f32 (12 bytes a point).
//!
//! Capturing is a copy (cheap, on the mapping thread); everything done with a keyframe
//! afterwards (surfels, registration) happens wherever the [`super::Slam`] runs.

use nalgebra::{Matrix6, Point3, Vector3};

use super::SlamConfig;
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::registration::features::voxel_centroids;

/// Why a keyframe was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum KeyframeError {
    /// The pose or the stamp holds NaN or infinity.
    #[error("keyframe pose or stamp is not finite")]
    NonFinitePose,
    /// The covariance holds a NaN (an infinite covariance, "unknown", is accepted).
    #[error("keyframe covariance holds a NaN")]
    NanCovariance,
    /// Too few points survived the window and the subsampling.
    #[error("keyframe has {points} points, {required} required")]
    TooFewPoints {
        /// Points kept.
        points: usize,
        /// The configured minimum.
        required: usize,
    },
}

/// One keyframe: a pose of the egocentric trajectory and the map around it.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    /// Stamp of the scan it was taken at (s).
    pub stamp_secs: f64,
    /// The egocentric estimate `world_from_sensor` at that scan.
    pub world_from_keyframe: Pose,
    /// Its covariance over the left twist (infinite entries: unknown).
    pub covariance: Matrix6<f64>,
    /// Points in the keyframe's sensor frame (empty once dropped for memory).
    pub points_in_keyframe: Vec<Vector3<f32>>,
}

impl Keyframe {
    /// A keyframe from points already in its frame, checked like [`Keyframe::capture`].
    pub fn from_points(
        stamp_secs: f64,
        world_from_keyframe: Pose,
        covariance: Matrix6<f64>,
        points_in_keyframe: Vec<Vector3<f32>>,
        min_points: usize,
    ) -> Result<Self, KeyframeError> {
        let finite = world_from_keyframe
            .to_homogeneous()
            .iter()
            .all(|v| v.is_finite());
        if !finite || !stamp_secs.is_finite() {
            return Err(KeyframeError::NonFinitePose);
        }
        if covariance.iter().any(|v| v.is_nan()) {
            return Err(KeyframeError::NanCovariance);
        }
        let points_in_keyframe: Vec<Vector3<f32>> = points_in_keyframe
            .into_iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .collect();
        if points_in_keyframe.len() < min_points {
            return Err(KeyframeError::TooFewPoints {
                points: points_in_keyframe.len(),
                required: min_points,
            });
        }
        Ok(Self {
            stamp_secs,
            world_from_keyframe,
            covariance,
            points_in_keyframe,
        })
    }

    /// The points of `map`'s finest `config.keyframe_levels` levels inserted within
    /// `config.keyframe_window_secs` before `stamp_secs`, moved into the frame of
    /// `world_from_sensor` and subsampled to the centroid of each `config.keyframe_voxel_m` voxel
    /// ([`KeyframeCopy::of`], then [`KeyframeCopy::into_keyframe`]).
    pub fn capture(
        map: &MultiResMap,
        stamp_secs: f64,
        world_from_sensor: &Pose,
        covariance: &Matrix6<f64>,
        config: &SlamConfig,
    ) -> Result<Self, KeyframeError> {
        KeyframeCopy::of(map, stamp_secs, world_from_sensor, covariance, config)
            .into_keyframe(config)
    }

    /// The points in f64 (keyframe frame).
    pub fn points_f64(&self) -> Vec<Vector3<f64>> {
        self.points_in_keyframe
            .iter()
            .map(|p| p.cast::<f64>())
            .collect()
    }

    /// Bytes held by the points.
    pub fn memory_bytes(&self) -> usize {
        self.points_in_keyframe.capacity() * std::mem::size_of::<Vector3<f32>>()
    }

    /// Keeps every second point (memory bound); drops all when fewer than `min_points` remain.
    pub fn thin(&mut self, min_points: usize) {
        let kept: Vec<Vector3<f32>> = self.points_in_keyframe.iter().step_by(2).copied().collect();
        self.points_in_keyframe = if kept.len() >= min_points {
            kept
        } else {
            Vec::new()
        };
    }
}

/// A keyframe's material as copied off the map, before it is moved into its frame and
/// subsampled: the cheap half of [`Keyframe::capture`], for the thread that owns the map (the
/// server's mapping thread), while [`KeyframeCopy::into_keyframe`] runs where the
/// [`super::Slam`] does.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyframeCopy {
    /// Stamp of the scan (s).
    pub stamp_secs: f64,
    /// The egocentric estimate `world_from_sensor` at that scan.
    pub world_from_sensor: Pose,
    /// Its covariance.
    pub covariance: Matrix6<f64>,
    /// The map's recent points at the finer levels (world frame).
    pub points_in_world: Vec<[f32; 3]>,
}

impl KeyframeCopy {
    /// The points of `map`'s finest `config.keyframe_levels` levels inserted within
    /// `config.keyframe_window_secs` before `stamp_secs`, as they are (world frame).
    pub fn of(
        map: &MultiResMap,
        stamp_secs: f64,
        world_from_sensor: &Pose,
        covariance: &Matrix6<f64>,
        config: &SlamConfig,
    ) -> Self {
        let oldest = stamp_secs - config.keyframe_window_secs;
        let levels = config.keyframe_levels.min(map.num_levels());
        let points_in_world = (0..levels)
            .flat_map(|level| map.points_unsorted(level))
            .filter(|r| r.stamp_secs >= oldest)
            .map(|r| r.point)
            .collect();
        Self {
            stamp_secs,
            world_from_sensor: *world_from_sensor,
            covariance: *covariance,
            points_in_world,
        }
    }

    /// The keyframe: the points moved into the keyframe's frame, subsampled to the centroid of
    /// each `config.keyframe_voxel_m` voxel, checked by [`Keyframe::from_points`].
    pub fn into_keyframe(self, config: &SlamConfig) -> Result<Keyframe, KeyframeError> {
        let sensor_from_world = self.world_from_sensor.inverse();
        let points: Vec<Vector3<f64>> = (self.points_in_world.iter())
            .map(|p| {
                let p = Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                (sensor_from_world * p).coords
            })
            .collect();
        let kept = voxel_centroids(&points, config.keyframe_voxel_m);
        Keyframe::from_points(
            self.stamp_secs,
            self.world_from_sensor,
            self.covariance,
            kept.iter().map(|p| p.cast::<f32>()).collect(),
            config.min_keyframe_points,
        )
    }
}
