//! The configuration file: one TOML document with a section per component.
//!
//! Every component owns its section's type and its validation; this module only assembles them,
//! reads files and reports errors. Nonsense is rejected with a [`ConfigError`], never repaired.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::map::MapConfig;
use crate::pipeline::PipelineConfig;
use crate::registration::RegistrationConfig;
use crate::server::ServerConfig;

/// The whole configuration of egomap.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The multi-resolution map.
    pub map: MapConfig,
    /// The Zenoh map server.
    pub server: ServerConfig,
    /// Scan registration.
    pub registration: RegistrationConfig,
    /// The odometry pipeline around registration.
    pub pipeline: PipelineConfig,
}

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not valid TOML for this schema (unknown key, wrong type, ...).
    #[error("invalid config: {0}")]
    Parse(#[from] toml::de::Error),
    /// A value is out of its allowed range or inconsistent with another.
    #[error("invalid config value `{key}`: {reason}")]
    Invalid {
        /// Dotted key, e.g. `map.levels`.
        key: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
}

impl ConfigError {
    /// An [`ConfigError::Invalid`] for `key`.
    pub fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl Config {
    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.map.validate()?;
        self.registration.validate()?;
        self.pipeline.validate()?;
        self.server.validate()
    }
}
