//! The registration pipeline ([`LocalMapper`]) as the server's [`Mapper`], and the wire form of
//! its pose estimates.

use nalgebra::Vector3;

use super::mapper::Mapper;
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{LocalMapper, MapperConfig, PoseEstimate, PoseSource};
use crate::registration::Termination;
use crate::scan::{OdomSample, Scan};
use crate::wire::{self, proto};

/// [`LocalMapper`] behind the server; `reset` starts a new one from the same configuration.
#[derive(Debug)]
pub struct PipelineMapper {
    mapper: LocalMapper,
    config: MapperConfig,
    world_from_sensor: Pose,
}

impl PipelineMapper {
    /// A pipeline with an empty map (`config` validated).
    pub fn new(config: impl Into<MapperConfig>) -> Result<Self, crate::ConfigError> {
        let config: MapperConfig = config.into();
        config.validate()?;
        Ok(Self {
            mapper: LocalMapper::new(config.clone()),
            config,
            world_from_sensor: Pose::identity(),
        })
    }
}

fn termination(t: Termination) -> proto::Termination {
    match t {
        Termination::Converged => proto::Termination::Converged,
        Termination::MaxIterations => proto::Termination::MaxIterations,
        Termination::Degenerate | Termination::TooFewPoints => proto::Termination::Degenerate,
        Termination::EmptyMap => proto::Termination::EmptyMap,
        Termination::NoOverlap => proto::Termination::Failed,
    }
}

/// The wire form of a pose estimate (an infinite covariance, the first scan's, is sent empty:
/// unknown).
pub fn pose_to_proto(estimate: &PoseEstimate) -> proto::PoseEstimate {
    let t = &estimate.timings;
    let finite = estimate.covariance.iter().all(|v| v.is_finite());
    proto::PoseEstimate {
        scan_seq: estimate.seq,
        stamp_secs: estimate.stamp_secs,
        world_from_sensor: Some((&estimate.world_from_sensor).into()),
        covariance: if finite {
            wire::covariance_to_proto(&estimate.covariance)
        } else {
            Vec::new()
        },
        timings: Some(proto::StageTimings {
            preprocess_ms: t.preprocess_secs * 1e3,
            deskew_ms: t.deskew_secs * 1e3,
            registration_ms: t.register_secs * 1e3,
            map_update_ms: t.update_map_secs * 1e3,
            recentre_ms: t.recenter_secs * 1e3,
            total_ms: t.total_secs * 1e3,
            queue_wait_ms: 0.0,
        }),
        registration: estimate.registration.map(|r| proto::RegistrationSummary {
            scan_seq: estimate.seq,
            iterations: r.iterations as u32,
            termination: match estimate.source {
                PoseSource::OdometryGate => proto::Termination::OdometryGate,
                _ => termination(r.termination),
            } as i32,
            inliers: r.inliers as u32,
            residual: r.residual,
            candidates: r.features as u32,
        }),
        frame_id: "world".into(),
        child_frame_id: "sensor".into(),
    }
}

impl Mapper for PipelineMapper {
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<proto::PoseEstimate, String> {
        let estimate = self.mapper.process(scan, odom).map_err(|e| e.to_string())?;
        self.world_from_sensor = estimate.world_from_sensor;
        Ok(pose_to_proto(&estimate))
    }

    fn map(&self) -> &MultiResMap {
        self.mapper.map()
    }

    fn world_from_sensor(&self) -> Pose {
        self.world_from_sensor
    }

    fn reset(&mut self) {
        self.mapper = LocalMapper::new(self.config.clone());
        self.world_from_sensor = Pose::identity();
    }

    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        self.mapper.clear_box(min, max);
    }
}
