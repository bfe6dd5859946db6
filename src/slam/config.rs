//! Settings of the allocentric layer (`[slam]` in the config file).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::math::{Pose, se3};

/// Keyframes, pose-graph edges, loop closure and optimisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlamConfig {
    /// Run the allocentric layer (`egomap run --slam` and `egomap serve --slam` turn it on too).
    pub enabled: bool,
    /// A keyframe is taken when the robot moved this far since the last one (m)...
    pub keyframe_distance_m: f64,
    /// ...or turned this much (degrees).
    pub keyframe_angle_deg: f64,
    /// The keyframe keeps the points of the local map's finest `keyframe_levels` levels.
    pub keyframe_levels: usize,
    /// ...inserted at most this long before the keyframe's stamp (s): older points were placed
    /// with older (more drifted) poses.
    pub keyframe_window_secs: f64,
    /// ...voxel-subsampled to one point per voxel of this edge (m), stored as f32.
    pub keyframe_voxel_m: f64,
    /// A keyframe with fewer points is refused (and counted).
    pub min_keyframe_points: usize,
    /// Memory bound: points kept over all keyframes. Beyond it the keyframe holding the most
    /// points is thinned to every second point (its pose stays in the graph); one thinned below
    /// `min_keyframe_points` loses its points and is no longer a loop candidate.
    pub max_points_total: usize,
    /// Odometry edge: translation σ per metre travelled between the keyframes.
    pub odometry_sigma_fraction: f64,
    /// Odometry edge: translation σ floor (m).
    pub odometry_sigma_floor_m: f64,
    /// Odometry edge: rotation σ per metre travelled (degrees).
    pub odometry_sigma_deg_per_m: f64,
    /// Odometry edge: rotation σ floor (degrees).
    pub odometry_sigma_floor_deg: f64,
    /// Odometry edge: when the egocentric poses carry no registration covariance (mapping at
    /// an odometry prior), register each new keyframe against the previous one from the
    /// egocentric relative pose and use the match (when it verifies within 3σ of the drift
    /// model above, with the loop edges' covariance floor) instead of the egocentric one.
    pub odometry_registration: bool,
    /// Loop candidates: keyframes within this distance of the newest in the current estimate
    /// (m)...
    pub loop_search_radius_m: f64,
    /// ...plus this fraction of the path travelled since the last accepted closure.
    pub loop_radius_growth: f64,
    /// A candidate must lie at least this far back along the path (m).
    pub loop_min_path_m: f64,
    /// At most this many candidates (nearest first) are registered per keyframe.
    pub loop_max_candidates: usize,
    /// Verification: fraction of the newest keyframe's points on the candidate's surfels.
    pub loop_min_inlier_fraction: f64,
    /// A registration that turns the estimate by more than this is refused (degrees).
    pub loop_max_correction_deg: f64,
    /// Loop edge: translation σ added to the registration's covariance (m).
    pub loop_sigma_floor_m: f64,
    /// Loop edge: rotation σ added to the registration's covariance (degrees).
    pub loop_sigma_floor_deg: f64,
    /// Cauchy kernel scale of loop edges (in units of their σ).
    pub loop_kernel_scale: f64,
    /// After optimisation, a loop edge with χ² above this is switched off and the graph
    /// optimised again without it.
    pub loop_reject_chi2: f64,
    /// Loop candidates: when the newer keyframe's pose is an odometry prior's (no registration
    /// covariance), the local registration of a candidate fails or is refused and the
    /// drift model's 3σ turn over the path since the last closure exceeds
    /// `loop_max_correction_deg` (drift beyond the local registration's reach), the nearest
    /// such candidate of a keyframe is registered globally (FPFH + RANSAC) and accepted when it
    /// verifies and its correction lies within 3σ of the drift model over that path.
    pub loop_global_registration: bool,
    /// Levenberg–Marquardt iterations per optimisation.
    pub max_iterations: usize,
    /// The global map drawn in the Foxglove live view and written to recordings
    /// (`/foxglove/global/map`): one centroid per voxel of this edge (m), as `global/map`
    /// answers at that voxel.
    pub view_voxel_m: f64,
    /// ...rebuilt at most this often (s), when keyframes were added or the graph optimised.
    pub view_period_secs: f64,
    /// After an optimisation, rounds of re-registering the edges whose keyframes it moved
    /// relative to each other by more than the loop σ floor (from the new estimate, with the
    /// same checks) and optimising again; fewer when no edge changed by more than that floor.
    /// 0: each edge is registered once, when added.
    pub refine_rounds: usize,
}

impl Default for SlamConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            keyframe_distance_m: 1.0,
            keyframe_angle_deg: 20.0,
            keyframe_levels: 2,
            keyframe_window_secs: 2.0,
            keyframe_voxel_m: 0.1,
            min_keyframe_points: 1000,
            max_points_total: 4_000_000,
            odometry_sigma_fraction: 0.02,
            odometry_sigma_floor_m: 0.01,
            odometry_sigma_deg_per_m: 0.2,
            odometry_sigma_floor_deg: 0.1,
            odometry_registration: true,
            loop_search_radius_m: 3.0,
            loop_radius_growth: 0.05,
            loop_min_path_m: 10.0,
            loop_max_candidates: 2,
            loop_min_inlier_fraction: 0.5,
            loop_max_correction_deg: 15.0,
            loop_sigma_floor_m: 0.02,
            loop_sigma_floor_deg: 0.2,
            loop_kernel_scale: 3.0,
            loop_reject_chi2: 100.0,
            loop_global_registration: true,
            max_iterations: 50,
            view_voxel_m: 0.2,
            view_period_secs: 2.0,
            refine_rounds: 2,
        }
    }
}

impl SlamConfig {
    /// `true` when the robot at `world_from_sensor` moved at least `keyframe_distance_m` or
    /// turned at least `keyframe_angle_deg` since the keyframe at `last`, or there is none.
    pub fn keyframe_due(&self, last: Option<&Pose>, world_from_sensor: &Pose) -> bool {
        let Some(last) = last else { return true };
        let (dist, angle) = se3::magnitude(&(last.inverse() * world_from_sensor));
        dist >= self.keyframe_distance_m || angle.to_degrees() >= self.keyframe_angle_deg
    }

    /// 3σ of the drift model over `distance_m` of path: (metres, degrees).
    pub fn drift_bounds(&self, distance_m: f64) -> (f64, f64) {
        let sigma_m = self.odometry_sigma_floor_m + self.odometry_sigma_fraction * distance_m;
        let sigma_deg = self.odometry_sigma_floor_deg + self.odometry_sigma_deg_per_m * distance_m;
        (3.0 * sigma_m, 3.0 * sigma_deg)
    }

    /// Rejects values the layer cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    format!("slam.{key}"),
                    "must be finite and > 0",
                ))
            }
        };
        let non_negative = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    format!("slam.{key}"),
                    "must be finite and ≥ 0",
                ))
            }
        };
        positive("keyframe_distance_m", self.keyframe_distance_m)?;
        positive("keyframe_angle_deg", self.keyframe_angle_deg)?;
        positive("keyframe_window_secs", self.keyframe_window_secs)?;
        positive("keyframe_voxel_m", self.keyframe_voxel_m)?;
        non_negative("odometry_sigma_fraction", self.odometry_sigma_fraction)?;
        positive("odometry_sigma_floor_m", self.odometry_sigma_floor_m)?;
        non_negative("odometry_sigma_deg_per_m", self.odometry_sigma_deg_per_m)?;
        positive("odometry_sigma_floor_deg", self.odometry_sigma_floor_deg)?;
        positive("loop_search_radius_m", self.loop_search_radius_m)?;
        non_negative("loop_radius_growth", self.loop_radius_growth)?;
        non_negative("loop_min_path_m", self.loop_min_path_m)?;
        positive("loop_max_correction_deg", self.loop_max_correction_deg)?;
        positive("loop_sigma_floor_m", self.loop_sigma_floor_m)?;
        positive("loop_sigma_floor_deg", self.loop_sigma_floor_deg)?;
        positive("loop_kernel_scale", self.loop_kernel_scale)?;
        positive("loop_reject_chi2", self.loop_reject_chi2)?;
        // The bounds of a `global/map` request's voxel, which the recordings ask at this one.
        if !(self.view_voxel_m >= 0.05 && self.view_voxel_m <= 100.0) {
            return Err(ConfigError::invalid(
                "slam.view_voxel_m",
                "must be in [0.05, 100] (as a `global/map` voxel)",
            ));
        }
        if !(self.view_period_secs >= 0.0 && self.view_period_secs <= 3600.0) {
            return Err(ConfigError::invalid(
                "slam.view_period_secs",
                "must be in [0, 3600]",
            ));
        }
        let count = |key: &str, v: usize| {
            if v >= 1 {
                Ok(())
            } else {
                Err(ConfigError::invalid(format!("slam.{key}"), "must be ≥ 1"))
            }
        };
        count("keyframe_levels", self.keyframe_levels)?;
        count("min_keyframe_points", self.min_keyframe_points)?;
        count("loop_max_candidates", self.loop_max_candidates)?;
        count("max_iterations", self.max_iterations)?;
        if !(self.loop_min_inlier_fraction > 0.0 && self.loop_min_inlier_fraction <= 1.0) {
            return Err(ConfigError::invalid(
                "slam.loop_min_inlier_fraction",
                "must be in (0, 1]",
            ));
        }
        if self.max_points_total < self.min_keyframe_points {
            return Err(ConfigError::invalid(
                "slam.max_points_total",
                "must be ≥ slam.min_keyframe_points (room for one keyframe)",
            ));
        }
        Ok(())
    }
}
