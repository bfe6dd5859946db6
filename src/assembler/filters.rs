//! The seed's filters on a line: the self filter (points on the robot's own body and
//! propellers, configured as boxes and cylinders in the base frame) and the shadow (veiling)
//! filter for mixed pixels at jump edges (as ROS's laser shadow filter and the seed's
//! `mod_laser_filters`): of two neighbouring returns whose connecting segment lies within
//! `min_angle_deg` of the line of sight, the farther is dropped.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// One part of the robot's body, in the base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case")]
pub enum BodyPart {
    /// An axis-aligned box.
    Box {
        /// Lower corner (m).
        min_m: [f64; 3],
        /// Upper corner (m).
        max_m: [f64; 3],
    },
    /// A cylinder (a propeller disc, an arm).
    Cylinder {
        /// Centre (m).
        centre_m: [f64; 3],
        /// Direction of the axis (normalised here).
        axis: [f64; 3],
        /// Radius (m).
        radius_m: f64,
        /// Length along the axis (m), centred on `centre_m`.
        length_m: f64,
    },
}

impl BodyPart {
    /// `true` when `p` (base frame) is inside the part (its surface included).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        match self {
            Self::Box { min_m, max_m } => (0..3).all(|i| p[i] >= min_m[i] && p[i] <= max_m[i]),
            Self::Cylinder {
                centre_m,
                axis,
                radius_m,
                length_m,
            } => {
                let axis = Vector3::from(*axis).normalize();
                let d = p - Vector3::from(*centre_m);
                let along = d.dot(&axis);
                along.abs() <= length_m / 2.0 && (d - axis * along).norm() <= *radius_m
            }
        }
    }

    /// Rejects empty, inverted or non-finite parts.
    pub fn validate(&self, key: &str) -> Result<(), ConfigError> {
        let ok = match self {
            Self::Box { min_m, max_m } => {
                (0..3).all(|i| min_m[i].is_finite() && max_m[i].is_finite() && min_m[i] <= max_m[i])
            }
            Self::Cylinder {
                centre_m,
                axis,
                radius_m,
                length_m,
            } => {
                let axis = Vector3::from(*axis);
                centre_m.iter().all(|v| v.is_finite())
                    && axis.iter().all(|v| v.is_finite())
                    && axis.norm() > 1e-9
                    && *radius_m > 0.0
                    && radius_m.is_finite()
                    && *length_m > 0.0
                    && length_m.is_finite()
            }
        };
        if ok {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                key,
                "a box needs finite min_m <= max_m; a cylinder a finite centre, a non-zero axis, \
                 radius_m > 0 and length_m > 0",
            ))
        }
    }
}

/// The shadow filter's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowFilter {
    /// Whether the filter runs.
    pub enabled: bool,
    /// A pair of neighbouring returns whose segment is closer than this to the line of sight
    /// (degrees) is a jump edge: the farther of the two is dropped.
    pub min_angle_deg: f64,
    /// Neighbours on each side compared with a return.
    pub window: usize,
}

impl Default for ShadowFilter {
    fn default() -> Self {
        Self {
            enabled: true,
            min_angle_deg: 10.0,
            window: 1,
        }
    }
}

impl ShadowFilter {
    /// Rejects angles outside (0, 90) degrees and windows outside 1..=16.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.min_angle_deg > 0.0 && self.min_angle_deg < 90.0) {
            return Err(ConfigError::invalid(
                "assembler.shadow_filter.min_angle_deg",
                "must be in (0, 90) degrees",
            ));
        }
        if !(1..=16).contains(&self.window) {
            return Err(ConfigError::invalid(
                "assembler.shadow_filter.window",
                "must be in 1..=16",
            ));
        }
        Ok(())
    }

    /// Marks in `shadowed` the beams of `ranges` (returns: finite, in `[min, max]`) that are
    /// the farther end of a jump edge; `increment_rad` is the angle between beams.
    pub(super) fn mark(
        &self,
        ranges: &[f32],
        (min, max): (f32, f32),
        increment_rad: f64,
        shadowed: &mut Vec<bool>,
    ) {
        shadowed.clear();
        shadowed.resize(ranges.len(), false);
        if !self.enabled {
            return;
        }
        let tan_min = self.min_angle_deg.to_radians().tan();
        let valid = |r: f32| r.is_finite() && r >= min && r <= max;
        for i in 0..ranges.len() {
            let r1 = f64::from(ranges[i]);
            if !valid(ranges[i]) {
                continue;
            }
            for k in 1..=self.window {
                let Some(&r2) = ranges.get(i + k) else {
                    break;
                };
                if !valid(r2) {
                    continue;
                }
                let r2 = f64::from(r2);
                // The segment's angle to the line of sight of the nearer return: from its
                // tangent, |opposite| / |adjacent| with the farther return seen at `gamma`.
                let gamma = k as f64 * increment_rad.abs();
                let (near, far) = if r1 <= r2 { (r1, r2) } else { (r2, r1) };
                let across = far * gamma.sin();
                let along = far * gamma.cos() - near;
                if along > 0.0 && across < tan_min * along {
                    shadowed[if r1 > r2 { i } else { i + k }] = true;
                }
            }
        }
    }
}
