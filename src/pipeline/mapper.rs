//! [`LocalMapper`]: the map, the registration and the motion model, one scan at a time.

use nalgebra::{Matrix6, Vector3, Vector6};

use super::deskew::{ScanMotion, transform_points};
use super::estimate::StageClock;
use super::imu::{AttitudeTrack, ImuReport};
use super::motion::MAX_BLIND_STEP_SECS;
use super::preprocess::{Preprocessed, crop, is_collapsed};
use super::robust::{self, Verified};
use super::stamps::{StampWindow, Verdict};
use super::{
    MapperConfig, MotionHistory, PipelineConfig, PoseEstimate, PoseSource, Prediction, ProcessError,
};
use crate::map::{IntegrateReport, MultiResMap, ScanUpdate};
use crate::math::{Pose, se3};
use crate::registration::{
    GlobalAlignment, LineBeam, Registration, RegistrationResult, ScanGeometry, align_global,
};
use crate::scan::{ImuSample, OdomSample, Scan};

/// Verification refuses scans only once the map holds this many: against one or two sparse
/// outdoor scans a right pose verifies at 0.34–0.46 (simulated MAV, 5 seeds).
const MIN_SCANS_VERIFIED: u32 = 3;

/// Egocentric odometry and mapping: registers each scan to the map and inserts it.
#[derive(Clone, Debug)]
pub struct LocalMapper {
    map: MultiResMap,
    registration: Registration,
    config: PipelineConfig,
    max_range_m: f64,
    history: MotionHistory,
    scans_accepted: u32,
    /// `false`: scans are inserted at the odometry's poses ([`LocalMapper::odometry_only`]).
    registering: bool,
    stamps: StampWindow,
    odometry_rejected: u64,
    /// Scans refused by registration or verification since the last accepted one.
    refused_in_row: usize,
    /// Global registrations run for re-localisation, and those that were accepted.
    relocalisation: (u64, u64),
    /// The first scan, while it is the only one in the map and was deskewed without knowing
    /// the motion over it (no odometry): the second scan settles it ([`LocalMapper::settle`]).
    first: Option<Scan>,
}

/// [`LocalMapper::settle`] re-registers the second scan at most this many times.
const SETTLE_ROUNDS: usize = 4;
/// ... and stops when the pose moved less than this (m, rad).
const SETTLED: (f64, f64) = (0.002, 0.0005);
/// A round that moves the pose further than this is a wrong minimum (m, rad): the deskew moves
/// a point by at most the distance travelled over a scan.
const SETTLE_MAX_MOVE: (f64, f64) = (0.5, 0.1);

/// The pose a scan is inserted at, and why.
struct Accepted {
    pose: Pose,
    covariance: Matrix6<f64>,
    source: PoseSource,
}

/// The pose a verified global registration gives.
fn relocalised(found: &GlobalAlignment) -> Accepted {
    Accepted {
        pose: found.target_from_source,
        covariance: found.result.covariance,
        source: PoseSource::Relocalised,
    }
}

impl LocalMapper {
    /// A mapper with an empty map; the first accepted scan defines the world frame.
    pub fn new(config: impl Into<MapperConfig>) -> Self {
        let config: MapperConfig = config.into();
        let geometry = ScanGeometry::of_map(&config.map);
        let mut history = MotionHistory::default();
        history.imu = AttitudeTrack::new(&config.pipeline.imu);
        Self {
            map: MultiResMap::new(config.map.clone()),
            registration: Registration::new(config.registration.clone(), geometry),
            config: config.pipeline.clone(),
            max_range_m: config.map.max_range_m,
            history,
            scans_accepted: 0,
            registering: true,
            stamps: StampWindow::new(config.pipeline.stamp_window_secs),
            odometry_rejected: 0,
            refused_in_row: 0,
            relocalisation: (0, 0),
            first: None,
        }
    }

    /// A mapper without registration (`egomap serve --no-registration`): every scan is inserted
    /// at the odometry's pose at its stamp (the world is the odometry frame; the last pose, or
    /// the identity, while no odometry is known), through the same steps otherwise.
    pub fn odometry_only(config: impl Into<MapperConfig>) -> Self {
        Self {
            registering: false,
            ..Self::new(config)
        }
    }

    /// The map (read-only).
    pub fn map(&self) -> &MultiResMap {
        &self.map
    }

    /// Odometry samples refused so far for an implausible stamp (a sample too far from its
    /// scan's stamp; see [`PipelineConfig::stamp_window_secs`]).
    pub fn odometry_rejected(&self) -> u64 {
        self.odometry_rejected
    }

    /// Global registrations run for re-localisation so far, and how many of them were accepted
    /// (see [`PipelineConfig::relocalise`]).
    pub fn relocalisations(&self) -> (u64, u64) {
        self.relocalisation
    }

    /// Adds IMU samples (the IMU prior: gyro rotation for the prediction and the deskew, and
    /// without odometry the accelerometer's translation, `src/pipeline/inertial.rs`); hand
    /// them over before the scans they cover. Bad samples are skipped and counted
    /// ([`LocalMapper::imu_report`]).
    pub fn add_imu(&mut self, samples: &[ImuSample]) {
        samples.iter().for_each(|s| self.history.imu.add(s));
    }

    /// What became of the IMU samples so far.
    pub fn imu_report(&self) -> ImuReport {
        self.history.imu.report()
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
        let mut clock = StageClock::start();
        self.check(scan, odom)?;
        let odometry_rejected = self.check_stamp(scan, odom)?;
        let cropped = clock.time(|t| &mut t.preprocess_secs, || self.preprocess(scan));
        let mut prediction = clock.time(|t| &mut t.predict_secs, || self.predict(scan.stamp_secs));
        if self.first.is_some() {
            // The scan that settles the first one registers against its smear.
            prediction.imu_gate = None;
        }
        let (mut points, mut motion) =
            clock.time(|t| &mut t.deskew_secs, || self.deskew(scan, &cropped));
        self.check_points(scan.seq, &points)?;
        let (verified, global) = clock.time(
            |t| &mut t.register_secs,
            || {
                let lines = line_beams(&cropped.points);
                let mut verified = self.register(&points, &lines, &prediction);
                let global = match verified.as_mut() {
                    Some(v) if prediction.blind => self.blind_search(&points, v),
                    _ => false,
                };
                (verified, global)
            },
        );
        let mut registration = verified.map(|v| v.best.result);
        let mut accepted = match self.accept(scan.seq, &prediction, verified.as_ref()) {
            Ok(accepted) if global => {
                self.history.forget_velocity();
                Accepted {
                    source: PoseSource::Relocalised,
                    ..accepted
                }
            }
            Ok(accepted) => accepted,
            Err(error) => {
                let found = clock.time(
                    |t| &mut t.register_secs,
                    || self.relocalise(&points, &error),
                );
                let Some((accepted, result)) = found else {
                    if error.termination().is_some() {
                        self.refused_in_row += 1;
                    }
                    return Err(error);
                };
                registration = Some(result);
                self.history.forget_velocity();
                accepted
            }
        };
        self.refused_in_row = 0;
        if accepted.source == PoseSource::Registration
            && let Some(first) = self.first.take()
        {
            clock.time(
                |t| &mut t.register_secs,
                || {
                    self.settle(
                        &first,
                        scan,
                        &cropped,
                        &mut accepted,
                        &mut points,
                        &mut motion,
                    )
                },
            );
        }
        let map_update = clock.time(
            |t| &mut t.update_map_secs,
            || self.update_map(scan, &points, &motion, &accepted.pose),
        )?;
        let centre = accepted.pose.translation.vector;
        clock.time(|t| &mut t.recentre_secs, || self.map.recentre(&centre));
        if self.scans_accepted == 0
            && self.registering
            && self.config.deskew
            && !self
                .history
                .odometry_covers_scan(scan.stamp_secs, duration(&cropped))
        {
            self.first = Some(scan.clone());
        } else {
            self.first = None;
        }
        self.history
            .record_imu_agreement(&prediction, &accepted.pose, accepted.source);
        self.history.accept(scan.stamp_secs, accepted.pose);
        self.scans_accepted += 1;
        Ok(PoseEstimate {
            seq: scan.seq,
            stamp_secs: scan.stamp_secs,
            world_from_sensor: accepted.pose,
            predicted: prediction.pose,
            covariance: accepted.covariance,
            source: accepted.source,
            registration_points: if registration.is_some() {
                points.len()
            } else {
                0
            },
            registration,
            odometry_rejected,
            timings: clock.finish(),
            input_points: scan.points.len(),
            dropped_non_finite: cropped.dropped_non_finite,
            dropped_range: cropped.dropped_range,
            map_update,
        })
    }

    /// Check: a finite stamp after the last accepted one, a finite odometry prior.
    fn check(&self, scan: &Scan, odom: &[OdomSample]) -> Result<(), ProcessError> {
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
        if !odom.iter().all(OdomSample::is_finite) {
            return Err(ProcessError::BadPrior { seq });
        }
        Ok(())
    }

    /// The plausibility window: judges the scan stamp, then keeps the odometry samples near the
    /// stamp (near the last accepted one when the scan is refused) and counts the others.
    fn check_stamp(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<usize, ProcessError> {
        let last = self
            .history
            .last()
            .map(|&(stamp, _)| (stamp, self.history.last_step_secs()));
        let verdict = self.stamps.scan(scan.seq, scan.stamp_secs, last, odom);
        let reference = match verdict {
            Ok(_) => Some(scan.stamp_secs),
            Err(_) => last.map(|(stamp, _)| stamp),
        };
        let mut rejected = 0;
        if let Some(reference) = reference {
            let (kept, refused): (Vec<OdomSample>, Vec<OdomSample>) = odom
                .iter()
                .partition(|s| self.stamps.odometry(reference, s.stamp_secs));
            self.history.add_odometry(&kept);
            rejected = refused.len();
            self.odometry_rejected += rejected as u64;
        }
        if verdict? == Verdict::Jumped {
            self.history.forget_velocity();
        }
        Ok(rejected)
    }

    /// Preprocess: the finite points inside the range band.
    fn preprocess(&self, scan: &Scan) -> Preprocessed {
        crop(scan, self.config.min_range_m, self.max_range_m)
    }

    /// Predict: the pose at the stamp (registration's start), or the odometry's own pose when
    /// the mapper does not register.
    fn predict(&self, stamp_secs: f64) -> Prediction {
        if self.registering {
            return self.history.predict(stamp_secs);
        }
        let last = self.history.last().map_or_else(Pose::identity, |l| l.1);
        match self.history.odometry_pose(stamp_secs) {
            Some(pose) => Prediction {
                pose,
                from_odometry: true,
                ..Prediction::other(pose)
            },
            None => Prediction::other(last),
        }
    }

    /// Deskew: every point into the sensor frame at the stamp, with the motion over the scan.
    fn deskew(&self, scan: &Scan, cropped: &Preprocessed) -> (Vec<Vector3<f64>>, ScanMotion) {
        let motion = if self.config.deskew {
            self.history.scan_motion(scan.stamp_secs, duration(cropped))
        } else {
            ScanMotion::identity()
        };
        (motion.deskew(&cropped.points), motion)
    }

    /// Registration needs enough points spread over more than a cell (a mapper without
    /// registration inserts whatever is left).
    fn check_points(&self, seq: u64, points: &[Vector3<f64>]) -> Result<(), ProcessError> {
        let too_few =
            points.len() < self.config.min_points || is_collapsed(points, self.map.cell_size(0));
        if self.registering && too_few {
            return Err(ProcessError::TooFewPoints {
                seq,
                usable: points.len(),
                required: self.config.min_points,
            });
        }
        Ok(())
    }

    /// Register against the map from the prediction (on the empty map: `EmptyMap`, at once),
    /// verified, with more attempts when the first is doubtful ([`robust`]).
    fn register(
        &self,
        points: &[Vector3<f64>],
        lines: &[LineBeam],
        prediction: &Prediction,
    ) -> Option<Verified> {
        self.registering.then(|| {
            let last = self.history.last().map(|l| &l.1);
            robust::register(
                &self.registration,
                &self.map,
                points,
                Some(lines),
                prediction,
                last,
                &self.config,
            )
        })
    }

    /// Accept: the first scan keeps the prediction, a failed or unverified registration is
    /// refused (an odometry prediction that verifies is taken instead), the odometry gate
    /// overrules a registration that jumped away from an odometry prediction.
    fn accept(
        &self,
        seq: u64,
        prediction: &Prediction,
        verified: Option<&Verified>,
    ) -> Result<Accepted, ProcessError> {
        let unknown = Matrix6::from_diagonal_element(f64::INFINITY);
        let Some(verified) = verified else {
            return Ok(Accepted {
                pose: prediction.pose,
                covariance: unknown,
                source: PoseSource::Odometry,
            });
        };
        if self.map.is_empty() {
            return Ok(Accepted {
                pose: prediction.pose,
                covariance: unknown,
                source: PoseSource::FirstScan,
            });
        }
        let result = &verified.best.result;
        if !result.termination.is_usable() {
            return Err(ProcessError::Registration {
                seq,
                result: Box::new(*result),
            });
        }
        // Outside the IMU's gate at every attempt: the prediction, where it verifies.
        if verified.best.outside_imu_gate
            && let Some(gate) = prediction.imu_gate
            && verified
                .at_prediction
                .is_some_and(|at| robust::verification_passes(&at, &self.config))
        {
            let (m, r) = (gate.translation_m, gate.rotation_rad);
            let diagonal = Vector6::new(m, m, m, r, r, r);
            return Ok(Accepted {
                pose: prediction.pose,
                covariance: Matrix6::from_diagonal(&diagonal.component_mul(&diagonal)),
                source: PoseSource::ImuGate,
            });
        }
        if !verified.best.passes(&self.config) && self.scans_accepted >= MIN_SCANS_VERIFIED {
            let min = self.config.min_inlier_fraction;
            if let Some(at) = verified.at_prediction
                && robust::verification_passes(&at, &self.config)
            {
                let gate = self.gate(&prediction.pose, &result.world_from_sensor);
                return Ok(Accepted {
                    pose: prediction.pose,
                    covariance: gate.unwrap_or(unknown),
                    source: PoseSource::OdometryGate,
                });
            }
            return Err(ProcessError::Unverified {
                seq,
                result: Box::new(*result),
                verification: verified.best.verification,
                required: min,
                attempts: verified.attempts,
            });
        }
        if prediction.from_odometry
            && let Some(covariance) = self.gate(&prediction.pose, &result.world_from_sensor)
        {
            return Ok(Accepted {
                pose: prediction.pose,
                covariance,
                source: PoseSource::OdometryGate,
            });
        }
        Ok(Accepted {
            pose: result.world_from_sensor,
            covariance: result.covariance,
            source: PoseSource::Registration,
        })
    }

    /// Re-localisation ([`PipelineConfig::relocalise`]): after a refused scan, a scan that
    /// `error` refused too is registered globally against the map's finest points.
    fn relocalise(
        &mut self,
        points: &[Vector3<f64>],
        error: &ProcessError,
    ) -> Option<(Accepted, RegistrationResult)> {
        if self.refused_in_row == 0 || error.termination().is_none() {
            return None;
        }
        let found = self.search_globally(points)?;
        Some((relocalised(&found), found.result))
    }

    /// After a blind step ([`Prediction::blind`]) the local search from the last pose may lock
    /// onto a wrong but plausible pose (a turn of 160° in a room that looks alike both ways): the
    /// global registration runs too, and the better verified of the two wins.
    fn blind_search(&mut self, points: &[Vector3<f64>], verified: &mut Verified) -> bool {
        let Some(found) = self.search_globally(points) else {
            return false;
        };
        let local = &verified.best;
        let better = !local.passes(&self.config)
            || found.verification.inlier_fraction() > local.verification.inlier_fraction();
        if better {
            verified.best = robust::Attempt {
                result: found.result,
                verification: found.verification,
                disagreement: (0.0, 0.0),
                outside_imu_gate: false,
            };
        }
        better
    }

    /// Global registration of `points` against the map's finest points, kept when it verifies
    /// above [`PipelineConfig::retry_inlier_fraction`]; counted in
    /// [`LocalMapper::relocalisations`].
    fn search_globally(&mut self, points: &[Vector3<f64>]) -> Option<GlobalAlignment> {
        if !self.config.relocalise || self.map.is_empty() {
            return None;
        }
        let map_points: Vec<Vector3<f64>> = self
            .map
            .points_unsorted(0)
            .iter()
            .map(|r| r.position())
            .collect();
        let viewpoint = self
            .history
            .last()
            .map_or_else(|| self.map.centre(), |l| l.1.translation.vector);
        self.relocalisation.0 += 1;
        let global = &self.registration.config().global;
        let found = align_global(
            &self.registration,
            &self.map,
            &map_points,
            &viewpoint,
            points,
            global,
        );
        let inliers = found.map_or(0.0, |f| f.verification.inlier_fraction());
        let Some(found) = found.filter(|f| {
            f.result.termination.is_usable() && inliers >= self.config.retry_inlier_fraction
        }) else {
            tracing::info!(
                inliers,
                refused = self.refused_in_row,
                "re-localisation against the map did not verify"
            );
            return None;
        };
        self.relocalisation.1 += 1;
        tracing::info!(
            inliers,
            refused = self.refused_in_row,
            ms = found.secs * 1e3,
            "re-localised against the map"
        );
        Some(found)
    }

    /// The odometry gate (see [`PipelineConfig::odometry_gate_m`]): when `registered` left the
    /// odometry prediction by more than the gate, the covariance of the gate's size.
    fn gate(&self, predicted: &Pose, registered: &Pose) -> Option<Matrix6<f64>> {
        let gate_m = self.config.odometry_gate_m;
        let gate_rad = self.config.odometry_gate_deg.map(f64::to_radians);
        let (dt, dr) = se3::magnitude(&(predicted.inverse() * registered));
        let outside = gate_m.is_some_and(|g| dt > g) || gate_rad.is_some_and(|g| dr > g);
        let (m, r) = (gate_m.unwrap_or(0.0), gate_rad.unwrap_or(0.0));
        let diagonal = Vector6::new(m, m, m, r, r, r);
        outside.then(|| Matrix6::from_diagonal(&diagonal.component_mul(&diagonal)))
    }

    /// The second scan settles the first one: without odometry nothing was known of the motion
    /// over the first scan when it was inserted (zero velocity: smeared by the distance the
    /// robot moved over it), and the second scan was registered against that smear. Now that
    /// the two poses bound the first scan, it is deskewed again between them (the IMU's path
    /// when there is one, else constant velocity), the map rebuilt from it, and the second scan
    /// deskewed again with the velocity now known and registered again from its pose, until
    /// the pose settles ([`SETTLE_ROUNDS`], [`SETTLED`]). A round whose registration ends
    /// unusable (verification is not asked of a map of one scan, as [`MIN_SCANS_VERIFIED`]
    /// says), or moves the pose further than [`SETTLE_MAX_MOVE`], ends it with the last pose
    /// and map that were right.
    fn settle(
        &mut self,
        first: &Scan,
        scan: &Scan,
        cropped: &Preprocessed,
        accepted: &mut Accepted,
        points: &mut Vec<Vector3<f64>>,
        motion: &mut ScanMotion,
    ) {
        let Some(&(first_stamp, first_pose)) = self.history.last() else {
            return;
        };
        if scan.stamp_secs - first_stamp > MAX_BLIND_STEP_SECS {
            return;
        }
        let first_cropped = self.preprocess(first);
        let lines = line_beams(&cropped.points);
        // One attempt from the pose a round starts from: the retries' other hypotheses would
        // search a map of one scan for minima far from a pose that is already right within the
        // smear.
        let single = PipelineConfig {
            retry: false,
            ..self.config.clone()
        };
        for round in 0..SETTLE_ROUNDS {
            let mut history = self.history.clone();
            history.accept(scan.stamp_secs, accepted.pose);
            let first_motion =
                history.motion_between_last_two(first_stamp, duration(&first_cropped));
            let first_points = first_motion.deskew(&first_cropped.points);
            let mut map = MultiResMap::new(self.map.config().clone());
            std::mem::swap(&mut self.map, &mut map);
            self.map.recentre(&first_pose.translation.vector);
            let scans_accepted = std::mem::replace(&mut self.scans_accepted, 0);
            let rebuilt = self.update_map(first, &first_points, &first_motion, &first_pose);
            self.scans_accepted = scans_accepted;
            self.map.recentre(&accepted.pose.translation.vector);
            let second_motion = history.scan_motion(scan.stamp_secs, duration(cropped));
            let second_points = second_motion.deskew(&cropped.points);
            let prediction = Prediction::other(accepted.pose);
            let registered = rebuilt
                .ok()
                .map(|_| {
                    robust::register(
                        &self.registration,
                        &self.map,
                        &second_points,
                        Some(&lines),
                        &prediction,
                        None,
                        &single,
                    )
                })
                .filter(|v| v.best.result.termination.is_usable());
            let Some(registered) = registered else {
                // Back to the map the second scan was registered against.
                std::mem::swap(&mut self.map, &mut map);
                tracing::debug!(
                    round,
                    "settling the first scan: a registration was not usable"
                );
                return;
            };
            let pose = registered.best.result.world_from_sensor;
            let (dt, dr) = se3::magnitude(&(accepted.pose.inverse() * pose));
            tracing::debug!(round, dt, dr, "settling the first scan");
            if dt > SETTLE_MAX_MOVE.0 || dr > SETTLE_MAX_MOVE.1 {
                std::mem::swap(&mut self.map, &mut map);
                return;
            }
            accepted.pose = pose;
            accepted.covariance = registered.best.result.covariance;
            *points = second_points;
            *motion = second_motion;
            if dt < SETTLED.0 && dr < SETTLED.1 {
                return;
            }
        }
    }

    /// Update the map: insert the points with occupancy at `pose`.
    fn update_map(
        &mut self,
        scan: &Scan,
        points: &[Vector3<f64>],
        motion: &ScanMotion,
        pose: &Pose,
    ) -> Result<IntegrateReport, ProcessError> {
        let points = transform_points(pose, points);
        let no_return_dirs: Vec<Vector3<f32>> = scan
            .no_returns
            .iter()
            .map(|b| {
                let r = pose.rotation * motion.at(f64::from(b.time_offset_secs)).rotation;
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
        match report.rejected {
            Some(reason) => Err(ProcessError::MapRejected {
                seq: scan.seq,
                reason,
            }),
            None => Ok(report),
        }
    }
}

/// The time the points of a scan span (s).
fn duration(cropped: &Preprocessed) -> f64 {
    cropped
        .points
        .iter()
        .map(|p| f64::from(p.time_offset_secs))
        .fold(0.0, f64::max)
}

/// The topology of the deskewed points (the preprocessed points' rings and beams, in order).
fn line_beams(points: &[crate::scan::ScanPoint]) -> Vec<LineBeam> {
    points
        .iter()
        .map(|p| LineBeam {
            ring: p.ring,
            beam: p.beam,
        })
        .collect()
}
