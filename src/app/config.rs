//! The configuration file: one TOML document with a section per component.
//!
//! Every component owns its section's type and its validation; this module only assembles them,
//! reads files and reports errors. Nonsense is rejected with a [`ConfigError`], never repaired.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::RecordingConfig;
use crate::assembler::AssemblerConfig;
use crate::config::ConfigError;
use crate::frames::FramesConfig;
use crate::map::MapConfig;
use crate::pipeline::{MapperConfig, PipelineConfig};
use crate::registration::RegistrationConfig;
use crate::server::ServerConfig;
use crate::server::ros2::Ros2Config;
use crate::slam::SlamConfig;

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
    /// The server's own MCAP recording.
    pub recording: RecordingConfig,
    /// ROS 2 point clouds as input (over rmw_zenoh).
    pub ros2: Ros2Config,
    /// Frame names and the sensor's mounting on the base.
    pub frames: FramesConfig,
    /// Scans assembled from a rotating 2D laser's lines and the rotator's angle.
    pub assembler: AssemblerConfig,
    /// The allocentric layer: keyframes, pose graph, loop closure (`egomap run --slam`).
    pub slam: SlamConfig,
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
        self.recording.validate()?;
        self.ros2.validate()?;
        self.frames.validate()?;
        self.assembler.validate()?;
        self.slam.validate()?;
        self.server.validate()
    }
}

impl From<&Config> for MapperConfig {
    fn from(config: &Config) -> Self {
        Self {
            map: config.map.clone(),
            registration: config.registration.clone(),
            pipeline: config.pipeline.clone(),
        }
    }
}
