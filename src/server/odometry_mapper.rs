//! A [`Mapper`] without registration: each scan is inserted at the pose of the odometry sample
//! closest to its stamp (identity without odometry). For robots with an external localisation,
//! and to test the server independently of the registration pipeline.

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::Vector3;

use super::mapper::Mapper;
use crate::map::{MapConfig, MultiResMap, ScanUpdate};
use crate::math::Pose;
use crate::scan::{OdomSample, Scan};
use crate::wire::proto;

/// Maps at the odometry's poses.
#[derive(Debug)]
pub struct OdometryMapper {
    map: MultiResMap,
    config: MapConfig,
    world_from_sensor: Pose,
    odom: VecDeque<OdomSample>,
}

/// Odometry samples kept to find the one closest to a scan.
const ODOM_KEPT: usize = 1000;

impl OdometryMapper {
    /// An empty map of `config` (validated by the caller, see [`MultiResMap::try_new`]).
    pub fn new(config: MapConfig) -> Result<Self, crate::ConfigError> {
        Ok(Self {
            map: MultiResMap::try_new(config.clone())?,
            config,
            world_from_sensor: Pose::identity(),
            odom: VecDeque::new(),
        })
    }
}

/// The sample closest in time to `stamp_secs`.
fn closest<'a>(
    odom: impl Iterator<Item = &'a OdomSample>,
    stamp_secs: f64,
) -> Option<&'a OdomSample> {
    odom.min_by(|a, b| {
        (a.stamp_secs - stamp_secs)
            .abs()
            .total_cmp(&(b.stamp_secs - stamp_secs).abs())
    })
}

impl Mapper for OdometryMapper {
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<proto::PoseEstimate, String> {
        let started = Instant::now();
        self.odom.extend(odom);
        while self.odom.len() > ODOM_KEPT {
            self.odom.pop_front();
        }
        let pose = closest(self.odom.iter(), scan.stamp_secs)
            .map_or_else(Pose::identity, |s| s.odom_from_sensor);
        let points: Vec<_> = scan
            .points
            .iter()
            .map(|p| (pose * p.position.cast::<f64>()).cast::<f32>())
            .collect();
        let no_return_dirs: Vec<_> = scan
            .no_returns
            .iter()
            .map(|b| (pose.rotation * b.direction.cast::<f64>()).cast::<f32>())
            .collect();
        let origin = pose.translation.vector;
        self.map.recentre(&origin);
        let report = self.map.integrate(&ScanUpdate {
            origin,
            points: &points,
            no_return_dirs: &no_return_dirs,
            scan_id: scan.seq as u32,
            stamp_secs: scan.stamp_secs,
            ray_cast: true,
        });
        if let Some(rejected) = report.rejected {
            return Err(rejected.to_string());
        }
        self.world_from_sensor = pose;
        let total_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(proto::PoseEstimate {
            scan_seq: scan.seq,
            stamp_secs: scan.stamp_secs,
            world_from_sensor: Some(proto::Pose::from(&pose)),
            timings: Some(proto::StageTimings {
                map_update_ms: total_ms,
                total_ms,
                ..Default::default()
            }),
            frame_id: "world".into(),
            ..Default::default()
        })
    }

    fn map(&self) -> &MultiResMap {
        &self.map
    }

    fn world_from_sensor(&self) -> Pose {
        self.world_from_sensor
    }

    fn reset(&mut self) {
        self.map = MultiResMap::new(self.config.clone());
        self.world_from_sensor = Pose::identity();
        self.odom.clear();
    }

    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        self.map.clear_box(min, max);
    }
}
