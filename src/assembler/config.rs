//! Settings of the assembler (`[assembler]` in the config file).

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::filters::{BodyPart, ShadowFilter};
use crate::config::ConfigError;
use crate::math::Pose;

/// When a 3D scan is closed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Closing {
    /// Every half rotation (the rotator's angle crosses a multiple of π): a full sphere each,
    /// 2 Hz at 1 rotation per second (the seed's `half_rotation`).
    #[default]
    HalfRotation,
    /// Every full rotation (a multiple of 2π): every direction twice.
    FullRotation,
}

/// Which echoes of a multi-echo beam become points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EchoSelection {
    /// The first (nearest) return of each beam.
    #[default]
    First,
    /// The last (farthest) return of each beam: through vegetation and thin wires.
    Last,
    /// Every return (the seed's choice for vegetation and thin structures).
    All,
}

/// A fixed transform `a_from_b` of the calibration chain.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mount {
    /// Translation (m), in frame a.
    pub translation_m: [f64; 3],
    /// Rotation as roll, pitch, yaw (degrees; `R = Rz(yaw) · Ry(pitch) · Rx(roll)`).
    pub rpy_deg: [f64; 3],
}

impl Mount {
    /// The transform.
    pub fn pose(&self) -> Pose {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        let [x, ty, z] = self.translation_m;
        Pose::from_parts(
            Translation3::new(x, ty, z),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }

    fn validate(&self, key: &str) -> Result<(), ConfigError> {
        let t = Vector3::from(self.translation_m);
        if !t.iter().chain(&self.rpy_deg).all(|v| v.is_finite()) || t.norm() > 10.0 {
            return Err(ConfigError::invalid(
                key,
                "translation_m and rpy_deg must be finite, the translation within 10 m",
            ));
        }
        Ok(())
    }
}

/// How lines and angles become 3D scans.
///
/// The calibration chain is `base ← rotator(angle) ← laser`: a laser point `p` is
/// `base_from_rotator · Rx(angle) · rotator_from_laser · p`, the rotator turning about its own
/// x axis. The base is the frame the scans (and their poses) are in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssemblerConfig {
    /// When a scan is closed.
    pub closing: Closing,
    /// Which echoes become points.
    pub echoes: EchoSelection,
    /// The rotator on the base (the seed's MAV: pitched by 45°).
    pub base_from_rotator: Mount,
    /// The laser on the rotator (its small twist about the rotation axis, its offset).
    pub rotator_from_laser: Mount,
    /// Readings further apart than this (s) are a gap: the beams between them are dropped and
    /// the gap reported, not interpolated over.
    pub max_angle_gap_secs: f64,
    /// Beams up to this long after the newest reading (s) take its angle continued at its rate
    /// (counted); later ones wait for readings, or are dropped as in a gap.
    pub max_extrapolation_secs: f64,
    /// A line waits at most this long (s of sensor time, counted from its last beam to the
    /// newest line) for the readings that cover it.
    pub max_angle_wait_secs: f64,
    /// A scan is closed at the latest after this long (s), even if the rotator stalls.
    pub max_scan_secs: f64,
    /// A line or reading stamped more than this after the previous one (s) is refused, unless
    /// the next one confirms the jump.
    pub stamp_window_secs: f64,
    /// Most beams a line may have.
    pub max_beams_per_line: usize,
    /// Most echoes a line may have.
    pub max_echoes: usize,
    /// The robot's own body (base frame): returns inside are dropped (counted).
    pub self_filter: Vec<BodyPart>,
    /// Mixed pixels at jump edges.
    pub shadow_filter: ShadowFilter,
}

impl Default for AssemblerConfig {
    fn default() -> Self {
        Self {
            closing: Closing::HalfRotation,
            echoes: EchoSelection::First,
            base_from_rotator: Mount::default(),
            rotator_from_laser: Mount::default(),
            max_angle_gap_secs: 0.025,
            max_extrapolation_secs: 0.01,
            max_angle_wait_secs: 0.2,
            max_scan_secs: 1.5,
            stamp_window_secs: 2.0,
            max_beams_per_line: 4096,
            max_echoes: 8,
            self_filter: Vec::new(),
            shadow_filter: ShadowFilter::default(),
        }
    }
}

impl AssemblerConfig {
    /// Rejects values the assembler cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.base_from_rotator
            .validate("assembler.base_from_rotator")?;
        self.rotator_from_laser
            .validate("assembler.rotator_from_laser")?;
        let positive = [
            ("assembler.max_angle_gap_secs", self.max_angle_gap_secs),
            ("assembler.max_angle_wait_secs", self.max_angle_wait_secs),
            ("assembler.max_scan_secs", self.max_scan_secs),
            ("assembler.stamp_window_secs", self.stamp_window_secs),
        ];
        for (key, v) in positive {
            if !(v > 0.0 && v <= 3600.0) {
                return Err(ConfigError::invalid(key, "must be in (0, 3600] s"));
            }
        }
        if !(self.max_extrapolation_secs >= 0.0 && self.max_extrapolation_secs <= 1.0) {
            return Err(ConfigError::invalid(
                "assembler.max_extrapolation_secs",
                "must be in [0, 1] s",
            ));
        }
        if !(1..=65_536).contains(&self.max_beams_per_line) {
            return Err(ConfigError::invalid(
                "assembler.max_beams_per_line",
                "must be in 1..=65536",
            ));
        }
        for (i, part) in self.self_filter.iter().enumerate() {
            part.validate(&format!("assembler.self_filter[{i}]"))?;
        }
        self.shadow_filter.validate()?;
        if !(1..=64).contains(&self.max_echoes) {
            return Err(ConfigError::invalid(
                "assembler.max_echoes",
                "must be in 1..=64",
            ));
        }
        Ok(())
    }
}
