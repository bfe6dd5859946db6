//! Settings of the odometry pipeline (`[pipeline]` in the config file).

use serde::{Deserialize, Serialize};

use super::ImuConfig;
use crate::config::ConfigError;
use crate::map::MapConfig;
use crate::registration::RegistrationConfig;

/// What a [`LocalMapper`](super::LocalMapper) is built from: the map, registration and pipeline
/// sections (the whole file's `Config` converts into it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MapperConfig {
    /// The multi-resolution map.
    pub map: MapConfig,
    /// Scan registration.
    pub registration: RegistrationConfig,
    /// The steps around registration.
    pub pipeline: PipelineConfig,
}

impl MapperConfig {
    /// Checks every section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.map.validate()?;
        self.registration.validate()?;
        self.pipeline.validate()
    }
}

/// Pipeline settings: what happens around registration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Returns closer than this are dropped (the robot's own body) (m).
    pub min_range_m: f64,
    /// Deskew every point by its time with the motion over the scan.
    pub deskew: bool,
    /// Update occupancy by ray casting when inserting a scan.
    pub ray_cast: bool,
    /// Points a scan needs after preprocessing.
    pub min_points: usize,
    /// When the prediction comes from odometry and registration moves the pose further from it
    /// than this (m), the scan takes the odometry pose (pose source `odometry-gate`): one step
    /// of a 2 % odometry is centimetres, a jump of decimetres is a wrong registration minimum
    /// (sparse outdoor scans on a young map). `"off"` (`None`): no gate on translation (the
    /// deprecated `0` loads as `"off"` with a warning).
    #[serde(with = "gate_m")]
    pub odometry_gate_m: Option<f64>,
    /// The same gate on rotation (degrees); `"off"` (`None`): none.
    #[serde(with = "gate_deg")]
    pub odometry_gate_deg: Option<f64>,
    /// The plausibility window for stamps (s): a scan stamped further than this after the last
    /// accepted one, a first scan this far from its odometry, or an odometry sample this far from
    /// its scan is refused (`ImplausibleStamp`, or counted in `odometry_rejected`). Default 2 s:
    /// 4 periods of a 2 Hz rotating scanner, 40 of a 20 Hz lidar, so dropped scans pass; a step
    /// up to 1.5× the previous one passes too (sparse keyframes). A real jump of the clock costs
    /// one scan: the next, later scan confirms it. `"off"` (`None`): no window.
    #[serde(with = "number_or_off")]
    pub stamp_window_secs: Option<f64>,
    /// Verification: a registration is accepted only when at least this fraction of the scan's
    /// points lie on the map's surfels at its pose (see [`crate::registration::verify`]); below,
    /// the scan is refused (`ProcessError::Unverified`) and not inserted.
    pub min_inlier_fraction: f64,
    /// Verification, second part: a registration (or the odometry prediction) is refused when
    /// more than this fraction of the scan's points would have been seen through the map's
    /// occupied cells from its pose (no surfel near them, an occupied cell on their ray more
    /// than two cells before them; [`super::robust::seen_through`]). A scan from elsewhere
    /// whose ground matches the floor passes `min_inlier_fraction` on its ground alone, but sees
    /// through the walls. 1 disables.
    pub max_seen_through_fraction: f64,
    /// A first registration verified below this fraction, out of iterations, or whose
    /// refinement left the mixture's pose by more than `retry_disagreement_m` / `_deg`, is
    /// doubtful: more attempts follow (coarse to fine, zero motion, yaw samples), unless the
    /// prediction is odometry's and the odometry gate is on.
    pub retry_inlier_fraction: f64,
    /// Retry doubtful registrations at all (off: the first attempt is only verified).
    pub retry: bool,
    /// See `retry_inlier_fraction` (m).
    pub retry_disagreement_m: f64,
    /// See `retry_inlier_fraction` (degrees).
    pub retry_disagreement_deg: f64,
    /// Doubtful registrations are retried coarse to fine over the map's levels.
    pub retry_coarse_to_fine: bool,
    /// Yaw offsets about the world's z axis tried around the prediction when the first attempt
    /// is doubtful (degrees).
    pub retry_yaw_deg: Vec<f64>,
    /// Re-localisation: when a scan fails registration or verification right after a refused
    /// scan, it is registered globally against the map (features, RANSAC, refinement:
    /// [`crate::registration::align_global`]) and accepted when that verifies above
    /// `retry_inlier_fraction` (pose source `relocalised`; the velocity is forgotten). After a
    /// blind step (more than 1 s without odometry or IMU since the last accepted scan) the
    /// global registration runs beside the local search and the better verified one wins.
    pub relocalise: bool,
    /// The IMU prior (`[pipeline.imu]`): extrinsic and limits.
    pub imu: ImuConfig,
}

/// `pipeline.odometry_gate_m`: a number or `"off"` (the deprecated `0`: off, with a warning).
mod gate_m {
    pub use super::number_or_off::serialize;

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        super::number_or_off::deserialize_zero_deprecated(d, Some("pipeline.odometry_gate_m"))
    }
}

/// `pipeline.odometry_gate_deg`, as [`gate_m`].
mod gate_deg {
    pub use super::number_or_off::serialize;

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        super::number_or_off::deserialize_zero_deprecated(d, Some("pipeline.odometry_gate_deg"))
    }
}

/// Serde of an optional number for TOML, which has no null: a number, or `"off"` for `None`.
mod number_or_off {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(value: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match value {
            Some(v) => s.serialize_f64(*v),
            None => s.serialize_str("off"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        deserialize_zero_deprecated(d, None)
    }

    /// A number or `"off"`; with `key`, a `0` (once "off") loads as `None` with a warning.
    pub fn deserialize_zero_deprecated<'de, D: Deserializer<'de>>(
        d: D,
        key: Option<&str>,
    ) -> Result<Option<f64>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum NumberOrOff {
            Number(f64),
            Word(String),
        }
        match NumberOrOff::deserialize(d)? {
            NumberOrOff::Number(v) if v == 0.0 && key.is_some() => {
                tracing::warn!(
                    "{} = 0 is deprecated: write {0} = \"off\" (0 will be refused)",
                    key.unwrap_or_default()
                );
                Ok(None)
            }
            NumberOrOff::Number(v) => Ok(Some(v)),
            NumberOrOff::Word(w) if w == "off" => Ok(None),
            NumberOrOff::Word(w) => Err(D::Error::custom(format!(
                "expected a number or \"off\", found \"{w}\""
            ))),
        }
    }
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            deskew: true,
            ray_cast: true,
            min_points: 100,
            odometry_gate_m: Some(0.3),
            odometry_gate_deg: Some(3.0),
            stamp_window_secs: Some(2.0),
            min_inlier_fraction: 0.5,
            max_seen_through_fraction: 0.2,
            retry_inlier_fraction: 0.7,
            retry: true,
            retry_disagreement_m: 0.1,
            retry_disagreement_deg: 1.0,
            retry_coarse_to_fine: true,
            retry_yaw_deg: vec![-30.0, 30.0],
            relocalise: true,
            imu: ImuConfig::default(),
        }
    }
}

impl PipelineConfig {
    /// Rejects values the pipeline cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (key, v) in [
            ("pipeline.odometry_gate_m", self.odometry_gate_m),
            ("pipeline.odometry_gate_deg", self.odometry_gate_deg),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(ConfigError::invalid(
                    key,
                    "must be finite and > 0 (\"off\": no gate)",
                ));
            }
        }
        for (key, v) in [
            ("pipeline.min_inlier_fraction", self.min_inlier_fraction),
            (
                "pipeline.max_seen_through_fraction",
                self.max_seen_through_fraction,
            ),
            ("pipeline.retry_inlier_fraction", self.retry_inlier_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(ConfigError::invalid(key, "must be in [0, 1]"));
            }
        }
        if self.retry_inlier_fraction < self.min_inlier_fraction {
            return Err(ConfigError::invalid(
                "pipeline.retry_inlier_fraction",
                "must be ≥ pipeline.min_inlier_fraction",
            ));
        }
        for (key, v) in [
            ("pipeline.retry_disagreement_m", self.retry_disagreement_m),
            (
                "pipeline.retry_disagreement_deg",
                self.retry_disagreement_deg,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::invalid(key, "must be finite and ≥ 0"));
            }
        }
        if !self.retry_yaw_deg.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::invalid(
                "pipeline.retry_yaw_deg",
                "must be finite",
            ));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(ConfigError::invalid(
                "pipeline.min_range_m",
                "must be finite and ≥ 0",
            ));
        }
        if let Some(w) = self.stamp_window_secs
            && !(w.is_finite() && w > 0.0)
        {
            return Err(ConfigError::invalid(
                "pipeline.stamp_window_secs",
                "must be finite and > 0 (\"off\": no window)",
            ));
        }
        if self.min_points == 0 {
            return Err(ConfigError::invalid("pipeline.min_points", "must be ≥ 1"));
        }
        self.imu.validate()
    }
}
