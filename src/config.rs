//! Configuration errors: every component owns its section's type and validation and reports
//! nonsense as a [`ConfigError`], never repairing it. The whole file is
//! [`Config`](crate::app::config::Config).

use std::path::PathBuf;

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
