//! The `[recording]` section: `egomap serve` records its own key space into MCAP when a path is
//! given (on its own Zenoh subscribers, never stalling the mapping thread).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
#[cfg(feature = "mcap")]
use crate::pipeline::ImuMount;

/// Settings of the server's own recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingConfig {
    /// The MCAP file (overwritten); absent: no recording.
    pub path: Option<String>,
    /// Period of the `map/snapshot` recorded (occupied cells, s); absent: no snapshots.
    pub snapshot_period_secs: Option<f64>,
    /// Messages waiting for the writer thread before new ones are dropped (and counted).
    pub queue_len: usize,
    /// The open chunk is closed and flushed at least this often (s): what a crash can lose.
    pub chunk_interval_secs: f64,
    /// A chunk is closed when its uncompressed size exceeds this (bytes).
    pub chunk_bytes: u64,
    /// zstd level (1..=19).
    pub zstd_level: u32,
}

impl Default for RecordingConfig {
    fn default() -> Self {
        Self {
            path: None,
            snapshot_period_secs: Some(5.0),
            queue_len: 256,
            chunk_interval_secs: 1.0,
            chunk_bytes: 8 << 20,
            zstd_level: 3,
        }
    }
}

impl RecordingConfig {
    /// Rejects values the recorder cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.path.as_deref() == Some("") {
            return Err(ConfigError::invalid(
                "recording.path",
                "must not be empty (leave it out for no recording)",
            ));
        }
        if let Some(p) = self.snapshot_period_secs
            && !(p > 0.0 && p <= 86_400.0)
        {
            return Err(ConfigError::invalid(
                "recording.snapshot_period_secs",
                "must be in (0, 86400]",
            ));
        }
        #[cfg(feature = "mcap")]
        self.recorder().validate()?;
        Ok(())
    }

    /// The recorder settings.
    #[cfg(feature = "mcap")]
    pub fn recorder(&self) -> crate::io::mcap::record::RecorderConfig {
        crate::io::mcap::record::RecorderConfig {
            queue_len: self.queue_len,
            chunk_interval_secs: self.chunk_interval_secs,
            chunk_bytes: self.chunk_bytes,
            zstd_level: self.zstd_level,
            ..Default::default()
        }
    }
}

#[cfg(feature = "mcap")]
use crate::io::mcap::read::MetadataRecord;

/// Name of the metadata record that gives the mount of a recording's IMU.
pub const IMU_METADATA: &str = "egomap.imu";

/// The MCAP metadata records every recording of egomap starts with: `egomap` with the version
/// and the whole configuration (TOML, every default filled in), and [`IMU_METADATA`] with the
/// configured IMU mount (what the IMU samples recorded were integrated with).
#[cfg(feature = "mcap")]
pub fn recording_metadata(config: &crate::Config) -> Vec<MetadataRecord> {
    let mut record = std::collections::BTreeMap::new();
    record.insert("version".to_owned(), env!("CARGO_PKG_VERSION").to_owned());
    let toml = toml::to_string_pretty(config).unwrap_or_else(|e| format!("unprintable: {e}"));
    record.insert("config".to_owned(), toml);
    vec![
        ("egomap".to_owned(), record),
        imu_metadata(&config.pipeline.imu.mount()),
    ]
}

/// The [`IMU_METADATA`] record of `mount`: `sensor_from_imu_xyz_m` and
/// `sensor_from_imu_rpy_deg`, each a JSON array of three numbers.
#[cfg(feature = "mcap")]
pub fn imu_metadata(mount: &ImuMount) -> MetadataRecord {
    let text = |v: &[f64; 3]| serde_json::to_string(v).unwrap_or_default();
    let record = [
        ("sensor_from_imu_xyz_m", text(&mount.sensor_from_imu_xyz_m)),
        (
            "sensor_from_imu_rpy_deg",
            text(&mount.sensor_from_imu_rpy_deg),
        ),
    ];
    let record = record.into_iter().map(|(k, v)| (k.to_owned(), v)).collect();
    (IMU_METADATA.to_owned(), record)
}

/// The mount an [`IMU_METADATA`] record gives; `None` when `records` hold none, an error when
/// it cannot be read.
#[cfg(feature = "mcap")]
pub fn imu_mount_of(records: &[MetadataRecord]) -> Result<Option<ImuMount>, String> {
    let Some((_, record)) = records.iter().find(|(name, _)| name == IMU_METADATA) else {
        return Ok(None);
    };
    let field = |key: &str| -> Result<[f64; 3], String> {
        let text = record.get(key).ok_or(format!("`{key}` missing"))?;
        let v: [f64; 3] = serde_json::from_str(text).map_err(|e| format!("`{key}`: {e}"))?;
        match v.iter().all(|x| x.is_finite()) {
            true => Ok(v),
            false => Err(format!("`{key}`: not finite")),
        }
    };
    Ok(Some(ImuMount {
        sensor_from_imu_xyz_m: field("sensor_from_imu_xyz_m")?,
        sensor_from_imu_rpy_deg: field("sensor_from_imu_rpy_deg")?,
    }))
}
