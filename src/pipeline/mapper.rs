//! [`LocalMapper`]: the map, the registration and the motion model, one scan at a time.

use std::time::Instant;

use nalgebra::{Matrix6, Vector3};

use super::preprocess::{crop, is_collapsed};
use super::{
    MapperConfig, MotionHistory, PipelineConfig, PoseEstimate, ProcessError, StageTimings,
};
use crate::map::{IntegrateReport, MultiResMap, ScanUpdate};
use crate::math::Pose;
use crate::pipeline::deskew::ScanMotion;
use crate::registration::{Registration, RegistrationResult, ScanGeometry, Termination};
use crate::scan::{OdomSample, Scan};

/// Egocentric odometry and mapping: registers each scan to the map and inserts it.
#[derive(Clone, Debug)]
pub struct LocalMapper {
    map: MultiResMap,
    registration: Registration,
    config: PipelineConfig,
    max_range_m: f64,
    history: MotionHistory,
    scans_accepted: u32,
}

/// A preprocessed, deskewed scan on its way through the pipeline.
struct Prepared {
    points: Vec<Vector3<f64>>,
    motion: ScanMotion,
    guess: Pose,
    /// `guess` comes from the odometry prior.
    from_odometry: bool,
    dropped_non_finite: usize,
    dropped_range: usize,
}

impl LocalMapper {
    /// A mapper with an empty map; the first accepted scan defines the world frame.
    pub fn new(config: impl Into<MapperConfig>) -> Self {
        let config: MapperConfig = config.into();
        let geometry = ScanGeometry::of_map(&config.map);
        Self {
            map: MultiResMap::new(config.map.clone()),
            registration: Registration::new(config.registration.clone(), geometry),
            config: config.pipeline.clone(),
            max_range_m: config.map.max_range_m,
            history: MotionHistory::default(),
            scans_accepted: 0,
        }
    }

    /// The map (read-only).
    pub fn map(&self) -> &MultiResMap {
        &self.map
    }

    /// Empties the map's cells inside the box `[min, max]` (world frame) on every level (the
    /// server's `control/clear`); the trajectory goes on.
    pub fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        self.map.clear_box(min, max);
    }

    /// Processes one scan with the odometry samples received since the last call (may be empty).
    pub fn process(
        &mut self,
        scan: &Scan,
        odom: &[OdomSample],
    ) -> Result<PoseEstimate, ProcessError> {
        let start = Instant::now();
        let mut timings = StageTimings::default();
        self.check_input(scan, odom)?;
        self.history.add_odometry(odom);
        let prepared = self.prepare(scan, &mut timings)?;
        let t = Instant::now();
        let (mut result, registration_points) = self.register(&prepared);
        timings.register_secs = t.elapsed().as_secs_f64();
        if prepared.from_odometry {
            self.gate(&mut result, &prepared.guess);
        }
        let first = self.map.is_empty();
        if !first && !result.termination.is_usable() {
            return Err(ProcessError::Registration {
                seq: scan.seq,
                result: Box::new(result),
            });
        }
        let pose = result.world_from_sensor;
        let map_update = self.update_map(scan, &prepared, &pose, &mut timings)?;
        self.history.accept(scan.stamp_secs, pose);
        self.scans_accepted += 1;
        timings.total_secs = start.elapsed().as_secs_f64();
        Ok(PoseEstimate {
            seq: scan.seq,
            stamp_secs: scan.stamp_secs,
            world_from_sensor: pose,
            predicted: prepared.guess,
            covariance: if first {
                Matrix6::from_diagonal_element(f64::INFINITY)
            } else {
                result.covariance
            },
            registration: result,
            timings,
            input_points: scan.points.len(),
            dropped_non_finite: prepared.dropped_non_finite,
            dropped_range: prepared.dropped_range,
            registration_points,
            map_update,
        })
    }

    fn check_input(&self, scan: &Scan, odom: &[OdomSample]) -> Result<(), ProcessError> {
        let seq = scan.seq;
        if !scan.stamp_secs.is_finite() {
            return Err(ProcessError::NonFiniteStamp { seq });
        }
        if let Some(&(last, _)) = self.history.last()
            && scan.stamp_secs <= last
        {
            return Err(ProcessError::OutOfOrder {
                seq,
                stamp: scan.stamp_secs,
                last,
            });
        }
        let finite = |s: &OdomSample| {
            s.stamp_secs.is_finite()
                && s.odom_from_sensor
                    .translation
                    .vector
                    .iter()
                    .all(|v| v.is_finite())
                && s.odom_from_sensor
                    .rotation
                    .coords
                    .iter()
                    .all(|v| v.is_finite())
        };
        if !odom.iter().all(finite) {
            return Err(ProcessError::BadPrior { seq });
        }
        Ok(())
    }

    /// Preprocess → predict → deskew.
    fn prepare(&self, scan: &Scan, timings: &mut StageTimings) -> Result<Prepared, ProcessError> {
        let t = Instant::now();
        let cropped = crop(scan, self.config.min_range_m, self.max_range_m);
        timings.preprocess_secs = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let prediction = self.history.predict(scan.stamp_secs);
        let duration = cropped
            .points
            .iter()
            .map(|p| f64::from(p.time_offset_secs))
            .fold(0.0, f64::max);
        let motion = if self.config.deskew {
            self.history.scan_motion(scan.stamp_secs, duration)
        } else {
            ScanMotion::identity()
        };
        let points = motion.deskew(&cropped.points);
        timings.deskew_secs = t.elapsed().as_secs_f64();
        let too_few =
            points.len() < self.config.min_points || is_collapsed(&points, self.map.cell_size(0));
        if too_few {
            return Err(ProcessError::TooFewPoints {
                seq: scan.seq,
                usable: points.len(),
                required: self.config.min_points,
            });
        }
        Ok(Prepared {
            points,
            motion,
            guess: prediction.pose,
            from_odometry: prediction.from_odometry,
            dropped_non_finite: cropped.dropped_non_finite,
            dropped_range: cropped.dropped_range,
        })
    }

    /// The odometry gate (see [`PipelineConfig::odometry_gate_m`]): a usable result that left
    /// the odometry prediction by more than the gate becomes the prediction, its covariance the
    /// gate's size.
    fn gate(&self, result: &mut RegistrationResult, predicted: &Pose) {
        let (gate_m, gate_rad) = (
            self.config.odometry_gate_m,
            self.config.odometry_gate_deg.to_radians(),
        );
        if !result.termination.is_usable() {
            return;
        }
        let (dt, dr) =
            crate::math::se3::magnitude(&(predicted.inverse() * result.world_from_sensor));
        if (gate_m > 0.0 && dt > gate_m) || (gate_rad > 0.0 && dr > gate_rad) {
            result.world_from_sensor = *predicted;
            result.termination = Termination::OdometryGate;
            let diagonal =
                nalgebra::Vector6::new(gate_m, gate_m, gate_m, gate_rad, gate_rad, gate_rad);
            result.covariance = Matrix6::from_diagonal(&diagonal.component_mul(&diagonal));
        }
    }

    /// Registration against the map (the first scan keeps the prediction: `EmptyMap`).
    fn register(&self, prepared: &Prepared) -> (RegistrationResult, usize) {
        let points = &prepared.points;
        let result = self
            .registration
            .register(&self.map, points, &prepared.guess);
        (result, points.len())
    }

    /// Insert with occupancy, then recentre on the new pose.
    fn update_map(
        &mut self,
        scan: &Scan,
        prepared: &Prepared,
        pose: &Pose,
        timings: &mut StageTimings,
    ) -> Result<IntegrateReport, ProcessError> {
        let t = Instant::now();
        let points: Vec<Vector3<f32>> = prepared
            .points
            .iter()
            .map(|p| (pose * nalgebra::Point3::from(*p)).coords.cast())
            .collect();
        let no_return_dirs: Vec<Vector3<f32>> = scan
            .no_returns
            .iter()
            .map(|b| {
                let r = pose.rotation * prepared.motion.at(f64::from(b.time_offset_secs)).rotation;
                (r * b.direction.cast::<f64>()).cast()
            })
            .collect();
        let report = self.map.integrate(&ScanUpdate {
            origin: pose.translation.vector,
            points: &points,
            no_return_dirs: &no_return_dirs,
            scan_id: self.scans_accepted,
            stamp_secs: scan.stamp_secs,
            ray_cast: self.config.ray_cast,
        });
        timings.update_map_secs = t.elapsed().as_secs_f64();
        if let Some(reason) = report.rejected {
            return Err(ProcessError::MapRejected {
                seq: scan.seq,
                reason,
            });
        }
        let t = Instant::now();
        self.map.recenter(&pose.translation.vector);
        timings.recenter_secs = t.elapsed().as_secs_f64();
        Ok(report)
    }
}
