//! The registration pipeline ([`LocalMapper`]) as the server's [`Mapper`].

use nalgebra::Vector3;

use super::mapper::Mapper;
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{ImuReport, LocalMapper, MapperConfig, PoseEstimate, ProcessError};
use crate::scan::{ImuSample, OdomSample, Scan};

/// [`LocalMapper`] behind the server; `reset` starts a new one from the same configuration.
#[derive(Debug)]
pub struct PipelineMapper {
    mapper: LocalMapper,
    config: MapperConfig,
    registering: bool,
    world_from_sensor: Pose,
}

impl PipelineMapper {
    /// A pipeline with an empty map (`config` validated).
    pub fn new(config: impl Into<MapperConfig>) -> Result<Self, crate::ConfigError> {
        Self::with(config.into(), true)
    }

    /// The pipeline without registration (`egomap serve --no-registration`): scans inserted at
    /// the odometry's poses ([`LocalMapper::odometry_only`]).
    pub fn odometry_only(config: impl Into<MapperConfig>) -> Result<Self, crate::ConfigError> {
        Self::with(config.into(), false)
    }

    fn with(config: MapperConfig, registering: bool) -> Result<Self, crate::ConfigError> {
        config.validate()?;
        Ok(Self {
            mapper: Self::local_mapper(&config, registering),
            config,
            registering,
            world_from_sensor: Pose::identity(),
        })
    }

    fn local_mapper(config: &MapperConfig, registering: bool) -> LocalMapper {
        if registering {
            LocalMapper::new(config.clone())
        } else {
            LocalMapper::odometry_only(config.clone())
        }
    }
}

impl Mapper for PipelineMapper {
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<PoseEstimate, ProcessError> {
        let estimate = self.mapper.process(scan, odom)?;
        self.world_from_sensor = estimate.world_from_sensor;
        Ok(estimate)
    }

    fn add_imu(&mut self, samples: &[ImuSample]) -> ImuReport {
        let before = self.mapper.imu_report();
        self.mapper.add_imu(samples);
        self.mapper.imu_report().since(&before)
    }

    fn map(&self) -> &MultiResMap {
        self.mapper.map()
    }

    fn world_from_sensor(&self) -> Pose {
        self.world_from_sensor
    }

    fn reset(&mut self) {
        self.mapper = Self::local_mapper(&self.config, self.registering);
        self.world_from_sensor = Pose::identity();
    }

    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        self.mapper.clear_box(min, max);
    }
}
