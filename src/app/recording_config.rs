//! The `[recording]` section: `egomap serve` records its own key space into MCAP when a path is
//! given (on its own Zenoh subscribers, never stalling the mapping thread).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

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

/// The MCAP metadata record every recording of egomap starts with: `egomap` with the version
/// and the whole configuration (TOML, every default filled in).
#[cfg(feature = "mcap")]
pub fn recording_metadata(
    config: &crate::Config,
) -> Vec<(String, std::collections::BTreeMap<String, String>)> {
    let mut record = std::collections::BTreeMap::new();
    record.insert("version".to_owned(), env!("CARGO_PKG_VERSION").to_owned());
    let toml = toml::to_string_pretty(config).unwrap_or_else(|e| format!("unprintable: {e}"));
    record.insert("config".to_owned(), toml);
    vec![("egomap".to_owned(), record)]
}
