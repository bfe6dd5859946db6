//! ROS 2 point clouds into the server without a ROS installation: subscribes to a
//! `sensor_msgs/msg/PointCloud2` topic as rmw_zenoh publishes it (key
//! `<domain>/<topic>/sensor_msgs::msg::dds_::PointCloud2_/<type hash>`, CDR with its 4-byte
//! encapsulation header), decodes each cloud with [`scan_from_cdr`] and puts it on the server's
//! `scan` key, so it enters the same bounded, counted scan queue as every other scan.
//!
//! Configured by the `[ros2]` section ([`Ros2Config`]); `egomap serve` starts it on its own
//! session next to the server.

#[cfg(feature = "zenoh")]
mod bridge;
#[cfg(feature = "zenoh")]
pub use bridge::{Ros2Bridge, start};

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The `[ros2]` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// The PointCloud2 topic to map (e.g. `/ouster/points`); absent: no ROS 2 input.
    pub pointcloud_topic: Option<String>,
    /// The ROS domain id (`ROS_DOMAIN_ID`).
    pub domain: u32,
    /// Name of the sensor frame the scans are given.
    pub frame_id: String,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            pointcloud_topic: None,
            domain: 0,
            frame_id: "sensor".into(),
        }
    }
}

impl Ros2Config {
    /// Rejects topic names that are no ROS 2 names.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let Some(topic) = &self.pointcloud_topic else {
            return Ok(());
        };
        let ok = topic.starts_with('/')
            && topic.len() > 1
            && topic[1..].split('/').all(|c| {
                !c.is_empty() && c.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
            });
        if !ok {
            return Err(ConfigError::invalid(
                "ros2.pointcloud_topic",
                "must be an absolute ROS 2 topic name like /ouster/points",
            ));
        }
        Ok(())
    }

    /// The key expression rmw_zenoh publishes the topic on (any type hash).
    pub fn key(&self) -> Option<String> {
        let topic = self.pointcloud_topic.as_deref()?;
        Some(format!(
            "{}/{}/sensor_msgs::msg::dds_::PointCloud2_/*",
            self.domain,
            topic.trim_start_matches('/')
        ))
    }
}
