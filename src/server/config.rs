//! The `[server]` section of the configuration: key space, queue, limits, rates.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::wire::ScanLimits;

/// Settings of the Zenoh map server (`egomap serve`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Robot id: names this server in the key space and in its status.
    pub robot: String,
    /// Key-space prefix; absent: `egomap/<robot>`.
    pub prefix: Option<String>,
    /// Scans the input queue holds; when full the oldest is dropped (and counted).
    pub queue_capacity: usize,
    /// Snapshot and control requests waiting for the mapping thread; when full, a new one is
    /// refused with a `BUSY` error (and counted).
    pub job_capacity: usize,
    /// Whether `control/*` is served when the session listens beyond loopback without TLS and
    /// access control (on loopback, unix sockets, or TLS with access control it always is).
    pub allow_control: bool,
    /// Odometry samples buffered between two scans (the mapper takes them all); beyond, the
    /// oldest are dropped.
    pub odom_capacity: usize,
    /// IMU samples buffered between two scans (the mapper takes them all); beyond, the oldest
    /// are dropped (and counted in `imu_dropped`).
    pub imu_capacity: usize,
    /// Largest scan accepted (points); larger scans are rejected as malformed.
    pub max_points_per_scan: usize,
    /// Period of the `status` publication (s).
    pub status_period_secs: f64,
    /// Whether a `map/delta` is published after each scan.
    pub publish_deltas: bool,
    /// Nice value of the mapping thread (0 to 19; Linux, elsewhere ignored): above the network
    /// threads' 0, so that when the cores are busy, query answers go before registration work.
    pub mapping_nice: i32,
    /// Time slice the mapping thread asks of Linux's EEVDF scheduler (ms, 0.1 to 100; 0 keeps
    /// the kernel's default, about 3 ms; Linux 6.12 and later, elsewhere ignored). A slice
    /// longer than the network threads' lets a thread that wakes to answer a query take the
    /// core from the mapping thread at once, instead of waiting for the scheduler's next tick.
    pub mapping_slice_ms: f64,
    /// Time slice `egomap serve` asks for its network threads, the ones that answer queries
    /// (ms, 0.1 to 100; 0 keeps the kernel's default; Linux 6.12 and later): shorter than the
    /// mapping thread's, an answer takes the core from registration work at once.
    pub network_slice_ms: f64,
    /// Limits that keep one request from stalling the server.
    pub limits: QueryLimits,
}

/// Limits on one request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QueryLimits {
    /// Most points (or rays) in one batch request.
    pub max_batch_points: usize,
    /// Most waypoints in one path request.
    pub max_path_waypoints: usize,
    /// Search radius of `query/nearest` when the request gives none, and its upper bound (m).
    pub max_nearest_radius_m: f64,
    /// Upper bound of a ray's range (m).
    pub max_ray_range_m: f64,
    /// Longest edge of a box in `query/box`, `map/snapshot` and `control/clear` (m).
    pub max_box_edge_m: f64,
    /// Most cells one `query/box` reply lists (the reply says when it was cut).
    pub max_box_results: usize,
    /// Largest encoded snapshot (bytes); larger requests get an error asking for a level or a box.
    pub max_snapshot_bytes: usize,
    /// Longest path one `query/path` checks (m, the sum of its segments).
    pub max_path_length_m: f64,
    /// Farthest a path's waypoint may be from the origin on any axis (m).
    pub max_waypoint_m: f64,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            robot: "robot".into(),
            prefix: None,
            queue_capacity: 4,
            job_capacity: 64,
            allow_control: false,
            odom_capacity: 1000,
            imu_capacity: 2000,
            max_points_per_scan: 300_000,
            status_period_secs: 1.0,
            publish_deltas: true,
            mapping_nice: 5,
            mapping_slice_ms: 20.0,
            network_slice_ms: 0.5,
            limits: QueryLimits::default(),
        }
    }
}

impl Default for QueryLimits {
    fn default() -> Self {
        Self {
            max_batch_points: 100_000,
            max_path_waypoints: 10_000,
            max_nearest_radius_m: 10.0,
            max_ray_range_m: 200.0,
            max_box_edge_m: 1_000.0,
            max_box_results: 100_000,
            max_snapshot_bytes: 256 << 20,
            max_path_length_m: 100_000.0,
            max_waypoint_m: 100_000.0,
        }
    }
}

impl ServerConfig {
    /// The key-space prefix: `prefix`, or `egomap/<robot>`.
    pub fn key_prefix(&self) -> String {
        match &self.prefix {
            Some(prefix) => prefix.clone(),
            None => format!("egomap/{}", self.robot),
        }
    }

    /// The limits a received scan must respect.
    pub fn scan_limits(&self) -> ScanLimits {
        ScanLimits {
            max_points: self.max_points_per_scan,
        }
    }

    /// Rejects values the server cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.robot.is_empty() || !self.robot.chars().all(is_key_chunk_char) {
            return Err(ConfigError::invalid(
                "server.robot",
                "must be non-empty, of letters, digits, '-', '_' and '.' (one key chunk)",
            ));
        }
        if let Some(prefix) = &self.prefix {
            let chunks_ok = prefix
                .split('/')
                .all(|c| !c.is_empty() && c.chars().all(is_key_chunk_char));
            if !chunks_ok {
                return Err(ConfigError::invalid(
                    "server.prefix",
                    "must be chunks of letters, digits, '-', '_', '.' separated by '/' (no wildcards)",
                ));
            }
        }
        positive("server.queue_capacity", self.queue_capacity)?;
        positive("server.job_capacity", self.job_capacity)?;
        positive("server.odom_capacity", self.odom_capacity)?;
        positive("server.imu_capacity", self.imu_capacity)?;
        positive("server.max_points_per_scan", self.max_points_per_scan)?;
        if !(0..=19).contains(&self.mapping_nice) {
            return Err(ConfigError::invalid(
                "server.mapping_nice",
                "must be 0 (same priority as the network threads) to 19 (lowest)",
            ));
        }
        for (key, slice) in [
            ("server.mapping_slice_ms", self.mapping_slice_ms),
            ("server.network_slice_ms", self.network_slice_ms),
        ] {
            if !(slice == 0.0 || (0.1..=100.0).contains(&slice)) {
                return Err(ConfigError::invalid(
                    key,
                    "must be 0 (the kernel's default) or 0.1 to 100",
                ));
            }
        }
        if !(self.status_period_secs.is_finite() && self.status_period_secs > 0.0) {
            return Err(ConfigError::invalid(
                "server.status_period_secs",
                "must be > 0",
            ));
        }
        self.limits.validate()
    }
}

impl QueryLimits {
    /// Rejects values the server cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("server.limits.max_batch_points", self.max_batch_points)?;
        positive("server.limits.max_path_waypoints", self.max_path_waypoints)?;
        positive("server.limits.max_box_results", self.max_box_results)?;
        positive("server.limits.max_snapshot_bytes", self.max_snapshot_bytes)?;
        for (key, value) in [
            (
                "server.limits.max_nearest_radius_m",
                self.max_nearest_radius_m,
            ),
            ("server.limits.max_ray_range_m", self.max_ray_range_m),
            ("server.limits.max_box_edge_m", self.max_box_edge_m),
            ("server.limits.max_path_length_m", self.max_path_length_m),
            ("server.limits.max_waypoint_m", self.max_waypoint_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::invalid(key, "must be a finite number > 0"));
            }
        }
        Ok(())
    }
}

fn positive(key: &str, value: usize) -> Result<(), ConfigError> {
    if value == 0 {
        return Err(ConfigError::invalid(key, "must be >= 1"));
    }
    Ok(())
}

fn is_key_chunk_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_prefix_follows_robot() {
        let config = ServerConfig::default();
        config.validate().unwrap();
        assert_eq!(config.key_prefix(), "egomap/robot");
    }

    #[test]
    fn wildcards_and_zero_sizes_are_rejected() {
        let bad_robot = ServerConfig {
            robot: "a/*".into(),
            ..ServerConfig::default()
        };
        assert!(bad_robot.validate().is_err());
        let bad_prefix = ServerConfig {
            prefix: Some("egomap/**".into()),
            ..ServerConfig::default()
        };
        assert!(bad_prefix.validate().is_err());
        let zero_queue = ServerConfig {
            queue_capacity: 0,
            ..ServerConfig::default()
        };
        assert!(zero_queue.validate().is_err());
    }
}
