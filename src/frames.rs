//! Frames and the sensor's mounting: the `[frames]` section.
//!
//! The pipeline estimates `world_from_sensor` and knows nothing else. The robot's frame
//! (`base_frame`, REP-105's `base_link`) and the sensor's mounting on it (`base_from_sensor`) are
//! applied at the edges only: poses go out as `world_from_base = world_from_sensor ·
//! sensor_from_base` beside `world_from_sensor`, and an odometry prior given in the base frame
//! comes in as `odom_from_sensor = odom_from_base · base_from_sensor`.

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::math::Pose;

/// The `[frames]` section: frame names and the sensor's extrinsic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FramesConfig {
    /// The fixed frame the poses are given in (REP-105's `odom`: continuous, drifting).
    pub world_frame: String,
    /// The robot's body frame (REP-105's `base_link`).
    pub base_frame: String,
    /// The lidar's frame (the frame of the scans' points).
    pub sensor_frame: String,
    /// Where the sensor sits on the base: `p_base = base_from_sensor · p_sensor`.
    pub base_from_sensor: Extrinsic,
}

impl Default for FramesConfig {
    fn default() -> Self {
        Self {
            world_frame: "odom".into(),
            base_frame: "base_link".into(),
            sensor_frame: "sensor".into(),
            base_from_sensor: Extrinsic::default(),
        }
    }
}

/// A rigid transform in TOML: a translation (m) and a unit quaternion `[x, y, z, w]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Extrinsic {
    /// Translation in metres.
    pub translation: [f64; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]` (ROS order).
    pub rotation_xyzw: [f64; 4],
}

impl Default for Extrinsic {
    fn default() -> Self {
        Self {
            translation: [0.0; 3],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// How far a configured quaternion's norm may be from 1 (it is never silently normalised).
const UNIT_TOLERANCE: f64 = 1e-6;

impl Extrinsic {
    /// The transform (validated: finite, unit quaternion).
    pub fn pose(&self) -> Pose {
        let [x, y, z, w] = self.rotation_xyzw;
        let [tx, ty, tz] = self.translation;
        Pose::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)),
        )
    }

    fn validate(&self, key: &'static str) -> Result<(), ConfigError> {
        let all = self.translation.iter().chain(&self.rotation_xyzw);
        if !all.clone().all(|v| v.is_finite()) {
            return Err(ConfigError::invalid(key, "every number must be finite"));
        }
        let norm = self.rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(ConfigError::invalid(
                key,
                "rotation_xyzw must be a unit quaternion [x, y, z, w]",
            ));
        }
        Ok(())
    }
}

impl FramesConfig {
    /// Rejects empty or equal frame names and a non-unit or non-finite extrinsic.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let names = [
            ("frames.world_frame", &self.world_frame),
            ("frames.base_frame", &self.base_frame),
            ("frames.sensor_frame", &self.sensor_frame),
        ];
        for (key, name) in names {
            if name.is_empty() || name.contains(char::is_whitespace) {
                return Err(ConfigError::invalid(key, "must be a non-empty frame name"));
            }
        }
        if self.world_frame == self.base_frame || self.world_frame == self.sensor_frame {
            return Err(ConfigError::invalid(
                "frames.world_frame",
                "must differ from the base and sensor frames",
            ));
        }
        self.base_from_sensor.validate("frames.base_from_sensor")
    }

    /// `base_from_sensor` as a pose.
    pub fn base_from_sensor(&self) -> Pose {
        self.base_from_sensor.pose()
    }

    /// `world_from_base` of a `world_from_sensor`.
    pub fn world_from_base(&self, world_from_sensor: &Pose) -> Pose {
        world_from_sensor * self.base_from_sensor().inverse()
    }

    /// `odom_from_sensor` of an odometry pose given in the base frame.
    pub fn odom_from_sensor(&self, odom_from_base: &Pose) -> Pose {
        odom_from_base * self.base_from_sensor()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn mounted() -> FramesConfig {
        // A lidar 0.3 m above and 0.1 m ahead of the base, turned 90° about z.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        FramesConfig {
            base_from_sensor: Extrinsic {
                translation: [0.1, 0.0, 0.3],
                rotation_xyzw: [0.0, 0.0, h, h],
            },
            ..FramesConfig::default()
        }
    }

    #[test]
    fn base_and_sensor_poses_convert_both_ways() {
        let frames = mounted();
        frames.validate().unwrap();
        let world_from_sensor = Pose::from_parts(
            Translation3::new(1.0, 2.0, 0.5),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        let world_from_base = frames.world_from_base(&world_from_sensor);
        // The sensor origin seen from the base is the configured translation.
        let origin = nalgebra::Point3::from(world_from_sensor.translation.vector);
        let sensor_origin = world_from_base.inverse() * origin;
        assert!((sensor_origin.coords - Vector3::new(0.1, 0.0, 0.3)).norm() < 1e-12);
        let back = frames.odom_from_sensor(&world_from_base);
        assert!((back.translation.vector - world_from_sensor.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&world_from_sensor.rotation) < 1e-12);
    }

    #[test]
    fn a_non_unit_quaternion_or_equal_names_are_refused() {
        let mut frames = mounted();
        frames.base_from_sensor.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let e = frames.validate().unwrap_err().to_string();
        assert!(e.contains("frames.base_from_sensor"), "{e}");
        let frames = FramesConfig {
            base_frame: "odom".into(),
            ..FramesConfig::default()
        };
        assert!(frames.validate().is_err());
    }
}
