//! ROS 2 in both directions over rmw_zenoh, without a ROS installation.
//!
//! - in: `sensor_msgs/msg/PointCloud2` (`pointcloud_topic`), decoded with [`scan_from_cdr`]
//!   and put on the server's `scan` key, so it enters the same bounded, counted scan queue as
//!   every other scan; `nav_msgs/msg/Odometry` (`odometry_topic`, the base frame's pose in the
//!   robot's odom frame) converted to the sensor frame with `[frames]` and put on `odom` as the
//!   prior; `sensor_msgs/msg/Imu` (`imu_topic`) put on `imu` as the IMU prior (its mount is
//!   `[pipeline.imu]`'s; the message's own orientation is not used);
//!   a rotating 2D laser's `sensor_msgs/msg/LaserScan` or `MultiEchoLaserScan` lines
//!   (`laser_topic`, `multi_echo_laser_topic`) and the rotator's joint of
//!   `sensor_msgs/msg/JointState` (`joint_states_topic`, `rotator_joint`), decoded with
//!   [`crate::io::laser_scan`] and put on the server's `line` and `rotator` keys, where the
//!   server's assembler takes them as it takes egomap's own lines;
//! - out, after every pose: `nav_msgs/msg/Odometry` (`world_frame → base_frame`, pose and twist
//!   with covariance), `tf2_msgs/msg/TFMessage` on `/tf` (`world_frame → base_frame → sensor`),
//!   and a `sensor_msgs/msg/PointCloud2` of the occupied cells' centres per level;
//! - liveliness tokens for the node and every publisher and subscription, so `ros2 node list`
//!   and `ros2 topic list` see egomap.
//!
//! Keys, type hashes and tokens are rmw_zenoh's ([`names`]); every message carries rmw_zenoh's
//! attachment ([`attachment`]); messages are CDR ([`msgs`], written by the `cdr` crate). A
//! message with another type hash, bad CDR, NaN or an unknown frame is refused, counted
//! ([`Ros2Counters`](crate::server::telemetry::Ros2Counters), `status.ros2_*`) and logged.
//!
//! [`scan_from_cdr`]: crate::io::pointcloud2::scan_from_cdr

pub mod attachment;
pub mod convert;
pub mod msgs;
pub mod names;

#[cfg(feature = "zenoh")]
mod bridge;
#[cfg(feature = "zenoh")]
mod outputs;
#[cfg(feature = "zenoh")]
pub use bridge::{Ros2Bridge, Ros2Setup, start};

use serde::{Deserialize, Serialize};

pub use names::Distro;

use crate::config::ConfigError;

/// The `[ros2]` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// The PointCloud2 topic to map (e.g. `/ouster/points`); absent: no ROS 2 cloud input.
    pub pointcloud_topic: Option<String>,
    /// The ROS domain id (`ROS_DOMAIN_ID`).
    pub domain: u32,
    /// Name of the sensor frame the scans are given (in egomap's own `Scan` messages).
    pub frame_id: String,
    /// Run the ROS 2 node (outputs and tokens) even without an input topic.
    pub enabled: bool,
    /// Whose type hashes the keys carry.
    pub distro: Distro,
    /// The node's name (`ros2 node list` shows `/<name>`).
    pub node_name: String,
    /// A `nav_msgs/msg/Odometry` topic taken as the odometry prior (its `child_frame_id` the
    /// base or the sensor frame of `[frames]`); absent: none.
    pub odometry_topic: Option<String>,
    /// A `sensor_msgs/msg/Imu` topic taken as the IMU prior (mounted as `[pipeline.imu]` says);
    /// absent: none.
    pub imu_topic: Option<String>,
    /// Where the Odometry of every pose goes.
    pub odometry_out_topic: String,
    /// Publish `/tf` (`world_frame → base_frame → sensor_frame`).
    pub publish_tf: bool,
    /// Publish the occupied cells per level on `<map_topic>/level_<i>`; absent: no map clouds.
    pub map_topic: Option<String>,
    /// A `sensor_msgs/msg/LaserScan` topic of a rotating 2D laser's lines, assembled with the
    /// rotator's angle from `joint_states_topic`; absent: none.
    pub laser_topic: Option<String>,
    /// The same as a `sensor_msgs/msg/MultiEchoLaserScan`; absent: none.
    pub multi_echo_laser_topic: Option<String>,
    /// The `sensor_msgs/msg/JointState` topic with the rotator's angle.
    pub joint_states_topic: String,
    /// The rotator's joint name in it.
    pub rotator_joint: String,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            pointcloud_topic: None,
            domain: 0,
            frame_id: "sensor".into(),
            enabled: false,
            distro: Distro::Jazzy,
            node_name: "egomap".into(),
            odometry_topic: None,
            imu_topic: None,
            odometry_out_topic: "/odom".into(),
            publish_tf: true,
            map_topic: Some("/egomap/occupied".into()),
            laser_topic: None,
            multi_echo_laser_topic: None,
            joint_states_topic: "/joint_states".into(),
            rotator_joint: "rotator".into(),
        }
    }
}

fn is_topic(topic: &str) -> bool {
    topic.starts_with('/')
        && topic.len() > 1
        && topic[1..].split('/').all(|c| {
            !c.is_empty()
                && !c.starts_with(|ch: char| ch.is_ascii_digit())
                && c.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        })
}

impl Ros2Config {
    /// Whether the ROS 2 node runs: enabled, or an input topic is configured.
    pub fn is_active(&self) -> bool {
        self.enabled
            || self.pointcloud_topic.is_some()
            || self.odometry_topic.is_some()
            || self.imu_topic.is_some()
            || self.has_laser()
    }

    /// Whether a 2D laser's lines come in over ROS 2 (then the rotator's joint states too).
    pub fn has_laser(&self) -> bool {
        self.laser_topic.is_some() || self.multi_echo_laser_topic.is_some()
    }

    /// Rejects topic and node names that are no ROS 2 names.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let topics = [
            ("ros2.pointcloud_topic", self.pointcloud_topic.as_deref()),
            ("ros2.odometry_topic", self.odometry_topic.as_deref()),
            ("ros2.imu_topic", self.imu_topic.as_deref()),
            (
                "ros2.odometry_out_topic",
                Some(self.odometry_out_topic.as_str()),
            ),
            ("ros2.map_topic", self.map_topic.as_deref()),
            ("ros2.laser_topic", self.laser_topic.as_deref()),
            (
                "ros2.multi_echo_laser_topic",
                self.multi_echo_laser_topic.as_deref(),
            ),
            (
                "ros2.joint_states_topic",
                Some(self.joint_states_topic.as_str()),
            ),
        ];
        for (key, topic) in topics {
            if topic.is_some_and(|t| !is_topic(t)) {
                return Err(ConfigError::invalid(
                    key,
                    "must be an absolute ROS 2 topic name like /ouster/points",
                ));
            }
        }
        if self.laser_topic.is_some() && self.multi_echo_laser_topic.is_some() {
            return Err(ConfigError::invalid(
                "ros2.multi_echo_laser_topic",
                "one laser only: set laser_topic or multi_echo_laser_topic",
            ));
        }
        if self.rotator_joint.is_empty() {
            return Err(ConfigError::invalid(
                "ros2.rotator_joint",
                "must name the rotator's joint",
            ));
        }
        if !is_topic(&format!("/{}", self.node_name)) || self.node_name.contains('/') {
            return Err(ConfigError::invalid(
                "ros2.node_name",
                "must be a ROS 2 node name (letters, digits, _)",
            ));
        }
        Ok(())
    }

    /// The key expression the PointCloud2 input subscribes (any type hash).
    pub fn key(&self) -> Option<String> {
        let topic = self.pointcloud_topic.as_deref()?;
        Some(names::POINT_CLOUD2.any_hash_key(self.domain, topic))
    }
}
