//! Settings of scan registration (`[registration]` in the config file).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Which registration method to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Multi-resolution surfel-to-surfel Gaussian mixture (mrs_laser_map), the default.
    #[default]
    SurfelGmm,
    /// Point-to-plane ICP of subsampled scan points against the map surfels (the baseline).
    PointToPlane,
    /// Plane-to-plane GICP (Segal et al.) with per-point covariances from the scan's topology
    /// (Holz & Behnke), k-nearest neighbours when the scan has none (`[registration.gicp]`).
    TopologicalGicp,
}

/// Registration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegistrationConfig {
    /// The method.
    pub method: Method,
    /// Levenberg–Marquardt iterations (linearisations), over all coarse-to-fine stages.
    pub max_iterations: usize,
    /// Converged when a step moves less than this (m)...
    pub converged_translation_m: f64,
    /// ...and rotates less than this (rad).
    pub converged_rotation_rad: f64,
    /// GMM: the isotropic association noise σ as a fraction of the cell edge.
    pub sigma_cell_fraction: f64,
    /// GMM: prior probability that a scan surfel has no counterpart in the map.
    pub outlier_prior: f64,
    /// Points a scan cell needs to form a surfel.
    pub min_surfel_points: u32,
    /// Fewer scan surfels (GMM) or points (point-to-plane) than this: `TooFewPoints`.
    #[serde(alias = "min_scan_features")]
    pub min_scan_candidates: usize,
    /// Fewer than this fraction of the scan candidates associated: `NoOverlap`.
    pub min_overlap_fraction: f64,
    /// Register the coarsest level first, then all levels (wider basin of convergence).
    pub coarse_to_fine: bool,
    /// GMM: refine the mixture's estimate with point-to-plane ICP of the scan points against
    /// the same map surfels (the mixture's scan surfels from one sparse scan are biased by cm).
    pub refine_with_points: bool,
    /// Voxel edge for subsampling the points point-to-plane sees (m); absent: all points.
    pub point_voxel_m: Option<f64>,
    /// Most points point-to-plane sees: beyond, the voxel subset is thinned to an even stride
    /// (a dense 85k-point frame keeps ~25k voxels; the plane fit gains little past ~15k).
    pub max_refine_points: usize,
    /// Hold directions the scan does not constrain (eigenvalue ratio below `degeneracy_ratio`)
    /// at the prediction: each step is projected onto the constrained directions (solution
    /// remapping). Off: the optimiser may slide along a corridor's axis or a wide open plane.
    pub hold_unconstrained: bool,
    /// `Degenerate` when the smallest/largest eigenvalue ratio of the (rotation-scaled)
    /// information is below this.
    pub degeneracy_ratio: f64,
    /// Global registration without a guess (`[registration.global]`): `align --global` and
    /// re-localisation.
    pub global: GlobalConfig,
    /// Topological GICP (`[registration.gicp]`).
    pub gicp: GicpConfig,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        Self {
            method: Method::SurfelGmm,
            max_iterations: 30,
            converged_translation_m: 1e-4,
            converged_rotation_rad: 1e-4,
            sigma_cell_fraction: 0.1,
            outlier_prior: 0.25,
            min_surfel_points: 10,
            min_scan_candidates: 20,
            min_overlap_fraction: 0.2,
            coarse_to_fine: false,
            refine_with_points: true,
            point_voxel_m: Some(0.1),
            max_refine_points: 15_000,
            hold_unconstrained: false,
            degeneracy_ratio: 5e-3,
            global: GlobalConfig::default(),
            gicp: GicpConfig::default(),
        }
    }
}

impl RegistrationConfig {
    /// Rejects values registration cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(key, "must be finite and > 0"))
            }
        };
        let fraction = |key: &str, v: f64| {
            if (0.0..1.0).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::invalid(key, "must be in [0, 1)"))
            }
        };
        if self.max_iterations == 0 {
            return Err(ConfigError::invalid(
                "registration.max_iterations",
                "must be ≥ 1",
            ));
        }
        positive(
            "registration.converged_translation_m",
            self.converged_translation_m,
        )?;
        positive(
            "registration.converged_rotation_rad",
            self.converged_rotation_rad,
        )?;
        positive("registration.sigma_cell_fraction", self.sigma_cell_fraction)?;
        fraction("registration.outlier_prior", self.outlier_prior)?;
        fraction(
            "registration.min_overlap_fraction",
            self.min_overlap_fraction,
        )?;
        fraction("registration.degeneracy_ratio", self.degeneracy_ratio)?;
        if let Some(v) = self.point_voxel_m {
            positive("registration.point_voxel_m", v)?;
        }
        if self.min_surfel_points < 3 {
            return Err(ConfigError::invalid(
                "registration.min_surfel_points",
                "must be ≥ 3",
            ));
        }
        if self.max_refine_points < self.min_scan_candidates {
            return Err(ConfigError::invalid(
                "registration.max_refine_points",
                "must be ≥ registration.min_scan_candidates",
            ));
        }
        if self.min_scan_candidates == 0 {
            return Err(ConfigError::invalid(
                "registration.min_scan_candidates",
                "must be ≥ 1",
            ));
        }
        self.global.validate()?;
        self.gicp.validate()
    }
}

/// Settings of topological GICP (`[registration.gicp]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GicpConfig {
    /// The plane prior `diag(ε, 1, 1)` in the normal frame: ε (m², relative to the in-plane 1).
    pub epsilon: f64,
    /// Beams on each side along a line that form a point's along-line mesh neighbours.
    pub line_step_beams: u16,
    /// Two points are connected in the mesh only when the larger range over the smaller is at
    /// most this (the jump-edge test).
    pub jump_range_ratio: f64,
    /// Neighbours of the k-NN fallback for scans without topology.
    pub knn: usize,
    /// Pair-wise (`egomap align`): the largest distance of a correspondence (m).
    pub max_correspondence_m: f64,
}

impl Default for GicpConfig {
    fn default() -> Self {
        Self {
            epsilon: 1e-3,
            line_step_beams: 8,
            jump_range_ratio: 1.3,
            knn: 10,
            max_correspondence_m: 1.0,
        }
    }
}

impl GicpConfig {
    /// Rejects values GICP cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0 && self.epsilon < 1.0) {
            return Err(ConfigError::invalid(
                "registration.gicp.epsilon",
                "must be in (0, 1)",
            ));
        }
        if self.line_step_beams == 0 {
            return Err(ConfigError::invalid(
                "registration.gicp.line_step_beams",
                "must be ≥ 1",
            ));
        }
        if !(self.jump_range_ratio.is_finite() && self.jump_range_ratio >= 1.0) {
            return Err(ConfigError::invalid(
                "registration.gicp.jump_range_ratio",
                "must be finite and ≥ 1",
            ));
        }
        if self.knn < 3 {
            return Err(ConfigError::invalid("registration.gicp.knn", "must be ≥ 3"));
        }
        if !(self.max_correspondence_m.is_finite() && self.max_correspondence_m > 0.0) {
            return Err(ConfigError::invalid(
                "registration.gicp.max_correspondence_m",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Settings of global registration (`[registration.global]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GlobalConfig {
    /// At most this many source keypoints: the voxel grows from `min_voxel_m` until the
    /// source's voxel centroids are this few (matching costs source × target keypoints).
    pub max_keypoints: usize,
    /// The smallest voxel of the keypoints (m).
    pub min_voxel_m: f64,
    /// Normal radius in voxels.
    pub normal_voxels: f64,
    /// Feature radius in voxels.
    pub feature_voxels: f64,
    /// A correspondence is a RANSAC inlier within this many voxels.
    pub inlier_voxels: f64,
    /// RANSAC triples drawn at most.
    pub max_iterations: usize,
    /// RANSAC stops once a better hypothesis is this unlikely to be missed.
    pub confidence: f64,
    /// Distinct RANSAC hypotheses refined and verified.
    pub hypotheses: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for GlobalConfig {
    fn default() -> Self {
        Self {
            max_keypoints: 3000,
            min_voxel_m: 0.25,
            normal_voxels: 2.5,
            feature_voxels: 5.0,
            inlier_voxels: 1.5,
            max_iterations: 200_000,
            confidence: 0.9999,
            hypotheses: 4,
            seed: 0,
        }
    }
}

impl GlobalConfig {
    /// Rejects values global registration cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(key, "must be finite and > 0"))
            }
        };
        positive("registration.global.min_voxel_m", self.min_voxel_m)?;
        positive("registration.global.normal_voxels", self.normal_voxels)?;
        positive("registration.global.feature_voxels", self.feature_voxels)?;
        positive("registration.global.inlier_voxels", self.inlier_voxels)?;
        if !(0.0..1.0).contains(&self.confidence) {
            return Err(ConfigError::invalid(
                "registration.global.confidence",
                "must be in [0, 1)",
            ));
        }
        for (key, v) in [
            ("registration.global.max_keypoints", self.max_keypoints),
            ("registration.global.max_iterations", self.max_iterations),
            ("registration.global.hypotheses", self.hypotheses),
        ] {
            if v == 0 {
                return Err(ConfigError::invalid(key, "must be ≥ 1"));
            }
        }
        Ok(())
    }
}
