//! The motion model: prediction of the next pose and of the motion over a scan, from the
//! odometry prior when it is given, otherwise from constant velocity of the last two estimates;
//! an IMU's gyro replaces the rotation of either, and without odometry its accelerometer the
//! translation of constant velocity ([`super::inertial`]).

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};

use super::PoseSource;
use super::imu::AttitudeTrack;
use super::inertial::Inertial;
use crate::math::{Pose, se3};
use crate::pipeline::deskew::{ScanMotion, body_velocity, odometry_at};
use crate::scan::OdomSample;

/// Odometry is used only for times at most this far beyond its samples (s); past that a
/// stale or broken prior would be extrapolated blindly, so constant velocity takes over.
const ODOM_EXTRAPOLATE_SECS: f64 = 0.1;

/// Odometry whose samples are further apart than this (s) inside a step does not cover it:
/// interpolating over a blackout of the odometry (the sensor and its prior lost together, then
/// back) would be as blind as extrapolating, and the odometry gate would hold the robot to it.
const ODOM_MAX_GAP_SECS: f64 = 0.5;

/// Constant velocity is extrapolated over at most this many seconds since the last accepted
/// scan; a longer step (a blackout of the sensor, scans refused in a row) is *blind*: the
/// prediction is the last pose, and the mapper searches for the pose globally as well.
pub const MAX_BLIND_STEP_SECS: f64 = 1.0;

/// Odometry older than this before the last accepted scan is forgotten (s).
const ODOM_KEEP_SECS: f64 = 2.0;

/// Once the accelerometer has predicted [`IMU_TRUSTED_STEPS`] registrations in a row (within
/// [`IMU_AGREED_M`]), a registration may leave an IMU prediction by at most this translation (m): its
/// predictions of the simulated flights are 0.2–5 cm off then, the wrong minima that verified
/// 13–53 cm.
const IMU_GATE_M: f64 = 0.1;

/// ... and by at most this rotation (rad): the gyro over a step of half a second is off by
/// about 0.1° (bias 0.2°/s), the predictions of the simulated flights by at most 0.35°.
const IMU_GATE_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// See [`IMU_GATE_M`].
const IMU_TRUSTED_STEPS: usize = 4;

/// A registration agrees with the accelerometer's prediction when they are at most this far
/// apart (m; and [`IMU_GATE_RAD`]). Counting agreement up to the gate itself (10 cm) let the
/// gate take predictions 10–45 cm off (outdoor seed 2 at a hover after a bad start, mixed
/// seed 3), which the registrations before had left by 5–10 cm.
const IMU_AGREED_M: f64 = 0.04;

/// After this many scans in a row taken at the prediction by the gate, the accelerometer's
/// translation is no longer trusted (the prediction, not the registrations, may be what is
/// wrong).
const IMU_MAX_GATED: usize = 2;

/// How far registration may leave an IMU prediction before the prediction is taken instead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuGate {
    /// Translation (m).
    pub translation_m: f64,
    /// Rotation (rad).
    pub rotation_rad: f64,
}

impl ImuGate {
    /// `true` when `registered` left `predicted` by more than the gate.
    pub fn is_outside(&self, predicted: &Pose, registered: &Pose) -> bool {
        let (dt, dr) = se3::magnitude(&(predicted.inverse() * registered));
        dr > self.rotation_rad || dt > self.translation_m
    }
}

/// A predicted `world_from_sensor` and where it came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// The pose.
    pub pose: Pose,
    /// `true` when the odometry prior gave it (else constant velocity, the last pose or the
    /// identity).
    pub from_odometry: bool,
    /// `true` when neither odometry nor an IMU covered a step longer than
    /// [`MAX_BLIND_STEP_SECS`]: the pose is the last one, and no better than a guess.
    pub blind: bool,
    /// Set when the IMU without odometry gave the prediction and its accelerometer has
    /// predicted the last registrations ([`IMU_TRUSTED_STEPS`]): how far registration may
    /// leave it.
    pub imu_gate: Option<ImuGate>,
}

impl Prediction {
    /// A prediction from neither odometry nor the IMU.
    pub fn other(pose: Pose) -> Self {
        Self {
            pose,
            from_odometry: false,
            blind: false,
            imu_gate: None,
        }
    }
}

/// The last accepted estimates and the recent odometry.
#[derive(Clone, Debug, Default)]
pub struct MotionHistory {
    /// `(stamp, world_from_sensor)` of the last two accepted scans, oldest first.
    poses: VecDeque<(f64, Pose)>,
    odom: Vec<OdomSample>,
    /// The gyro's attitude track (empty without an IMU).
    pub(super) imu: AttitudeTrack,
    /// The accelerometer's translation between accepted poses.
    inertial: Inertial,
    /// Accepted registrations in a row that the accelerometer predicted within [`IMU_AGREED_M`].
    imu_agreed: usize,
    /// Scans in a row that the IMU gate gave the prediction's pose.
    imu_gated_in_row: usize,
}

impl MotionHistory {
    /// The last accepted `(stamp, world_from_sensor)`.
    pub fn last(&self) -> Option<&(f64, Pose)> {
        self.poses.back()
    }

    /// Seconds between the last two accepted scans.
    pub fn last_step_secs(&self) -> Option<f64> {
        (self.poses.len() == 2).then(|| self.poses[1].0 - self.poses[0].0)
    }

    /// Forgets all but the last accepted estimate: after a jump of the clock, constant velocity
    /// over the gap would be a blind extrapolation.
    pub fn forget_velocity(&mut self) {
        while self.poses.len() > 1 {
            self.poses.pop_front();
        }
        self.inertial.forget_velocity();
        self.imu_agreed = 0;
    }

    /// Appends odometry samples that are newer than the ones held.
    pub fn add_odometry(&mut self, samples: &[OdomSample]) {
        for s in samples {
            if self.odom.last().is_none_or(|l| s.stamp_secs > l.stamp_secs) {
                self.odom.push(*s);
            }
        }
    }

    /// Records an accepted estimate and forgets old odometry.
    pub fn accept(&mut self, stamp_secs: f64, world_from_sensor: Pose) {
        self.poses.push_back((stamp_secs, world_from_sensor));
        while self.poses.len() > 2 {
            self.poses.pop_front();
        }
        self.inertial
            .accept(&self.imu, stamp_secs, world_from_sensor);
        let keep_from = stamp_secs - ODOM_KEEP_SECS;
        let first_kept = self
            .odom
            .partition_point(|s| s.stamp_secs < keep_from)
            .saturating_sub(1);
        self.odom.drain(..first_kept);
    }

    /// The predicted `world_from_sensor` at `stamp_secs`: odometry increment, else constant
    /// velocity, else the last pose, else the identity (the first scan defines the world).
    /// With an IMU covering the step, its rotation replaces the rotation of either, and without
    /// odometry its accelerometer ([`super::inertial`]) the translation of constant velocity.
    pub fn predict(&self, stamp_secs: f64) -> Prediction {
        let Some(&(last_stamp, last_pose)) = self.last() else {
            return Prediction::other(Pose::identity());
        };
        let gyro = self.imu.sensor_rotation(last_stamp, stamp_secs);
        if let Some(pose) = self.odometry_increment(last_stamp, last_pose, stamp_secs) {
            let rotation = gyro.map_or(pose.rotation, |r| last_pose.rotation * r);
            return Prediction {
                pose: Pose::from_parts(pose.translation, rotation),
                from_odometry: true,
                blind: false,
                imu_gate: None,
            };
        }
        if let Some(r) = gyro {
            let rotation = last_pose.rotation * r;
            let inertial = self
                .inertial
                .sensor_positions(&self.imu, &[stamp_secs], |_| rotation);
            let trusted = inertial.is_some()
                && self.inertial.gravity_from_poses()
                && self.imu_agreed >= IMU_TRUSTED_STEPS;
            let t = inertial.map_or_else(
                || {
                    let v = self.world_velocity().unwrap_or_else(Vector3::zeros);
                    last_pose.translation.vector + v * (stamp_secs - last_stamp)
                },
                |p| p[0],
            );
            return Prediction {
                imu_gate: trusted.then_some(ImuGate {
                    translation_m: IMU_GATE_M,
                    rotation_rad: IMU_GATE_RAD,
                }),
                ..Prediction::other(Pose::from_parts(t.into(), rotation))
            };
        }
        let step_secs = stamp_secs - last_stamp;
        if step_secs > MAX_BLIND_STEP_SECS {
            return Prediction {
                blind: true,
                ..Prediction::other(last_pose)
            };
        }
        Prediction::other(match self.velocity() {
            Some(xi) => last_pose * se3::exp(&(xi * step_secs)),
            None => last_pose,
        })
    }

    /// Records how the accepted pose of a scan relates to its prediction. A registration
    /// within [`IMU_AGREED_M`] of the prediction counts towards trusting the accelerometer's
    /// translation; the gate taking the prediction ([`PoseSource::ImuGate`]) leaves the count,
    /// unless it did so [`IMU_MAX_GATED`] times in a row (then the prediction is what is wrong);
    /// anything else ends it.
    pub fn record_imu_agreement(
        &mut self,
        prediction: &Prediction,
        pose: &Pose,
        source: PoseSource,
    ) {
        let gate = ImuGate {
            translation_m: IMU_AGREED_M,
            rotation_rad: IMU_GATE_RAD,
        };
        let agreed = source == PoseSource::Registration && !gate.is_outside(&prediction.pose, pose);
        if source == PoseSource::ImuGate {
            self.imu_gated_in_row += 1;
            if self.imu_gated_in_row < IMU_MAX_GATED {
                return;
            }
        }
        self.imu_gated_in_row = 0;
        self.imu_agreed = if agreed { self.imu_agreed + 1 } else { 0 };
    }

    /// The odometry's own pose at `stamp_secs` (`odom_from_sensor`, for a mapper without
    /// registration whose world is the odometry frame): interpolated where the samples cover
    /// the stamp, else the sample closest in time; `None` without odometry.
    pub fn odometry_pose(&self, stamp_secs: f64) -> Option<Pose> {
        if self.odometry_covers(stamp_secs, stamp_secs)
            && let Some(pose) = odometry_at(&self.odom, stamp_secs)
        {
            return Some(pose);
        }
        self.odom
            .iter()
            .min_by(|a, b| {
                (a.stamp_secs - stamp_secs)
                    .abs()
                    .total_cmp(&(b.stamp_secs - stamp_secs).abs())
            })
            .map(|s| s.odom_from_sensor)
    }

    /// `last_pose` moved by the odometry from `last_stamp` to `stamp_secs`, when it covers both.
    fn odometry_increment(
        &self,
        last_stamp: f64,
        last_pose: Pose,
        stamp_secs: f64,
    ) -> Option<Pose> {
        if !self.odometry_covers(last_stamp, stamp_secs) {
            return None;
        }
        let a = odometry_at(&self.odom, last_stamp)?;
        let b = odometry_at(&self.odom, stamp_secs)?;
        Some(last_pose * (a.inverse() * b))
    }

    /// The motion over a scan of `duration_secs` starting at `stamp_secs`.
    /// With an IMU covering the scan, its rotation replaces the rotation of either.
    pub fn scan_motion(&self, stamp_secs: f64, duration_secs: f64) -> ScanMotion {
        let end = stamp_secs + duration_secs;
        let gyro_covers = self.imu.sensor_rotation(stamp_secs, end).is_some();
        if self.odometry_covers(stamp_secs, end)
            && let Some(m) = ScanMotion::from_odometry(&self.odom, stamp_secs, duration_secs)
        {
            if gyro_covers {
                return m
                    .with_rotation(|tau| self.imu.sensor_rotation(stamp_secs, stamp_secs + tau));
            }
            return m;
        }
        if gyro_covers {
            let start = self.predict(stamp_secs).pose.rotation;
            // Translation: the accelerometer's positions over the scan, else the world velocity
            // in the sensor frame at the stamp (predicted).
            let from_imu = self.imu_motion(stamp_secs, duration_secs, start, |times, rotation| {
                self.inertial.sensor_positions(&self.imu, times, rotation)
            });
            if let Some(motion) = from_imu {
                return motion;
            }
            let turn = |tau: f64| {
                self.imu
                    .sensor_rotation(stamp_secs, stamp_secs + tau)
                    .unwrap_or_else(UnitQuaternion::identity)
            };
            let v_sensor = start.inverse() * self.world_velocity().unwrap_or_else(Vector3::zeros);
            return ScanMotion::from_parts(duration_secs, |tau| (v_sensor * tau, turn(tau)));
        }
        match self.velocity() {
            Some(xi) => ScanMotion::constant_velocity(&xi, duration_secs),
            None => ScanMotion::identity(),
        }
    }

    /// The motion over a scan of `duration_secs` starting at `stamp_secs`, the stamp of the
    /// last but one accepted pose, as the last two accepted poses bound it: the path between
    /// them that the IMU says (gyro rotation, accelerometer translation), else constant velocity
    /// from one to the other. For a scan that was inserted before the motion over it was known.
    pub fn motion_between_last_two(&self, stamp_secs: f64, duration_secs: f64) -> ScanMotion {
        let (Some(first), Some(last)) = (self.poses.front(), self.poses.back()) else {
            return ScanMotion::identity();
        };
        let bounded = first.0 == stamp_secs && last.0 > stamp_secs;
        let from_imu = bounded.then(|| {
            self.imu_motion(
                stamp_secs,
                duration_secs,
                first.1.rotation,
                |times, rotation| {
                    self.inertial
                        .sensor_positions_between(&self.imu, times, rotation)
                },
            )
        });
        if let Some(Some(motion)) = from_imu {
            return motion;
        }
        match self.velocity() {
            Some(xi) => ScanMotion::constant_velocity(&xi, duration_secs),
            None => ScanMotion::identity(),
        }
    }

    /// The motion over a scan of `duration_secs` from `stamp_secs`, where the sensor's world
    /// rotation is `start`: the gyro's turn and the world positions that `positions(times,
    /// rotation)` gives at the motion table's instants, when both cover all of them.
    fn imu_motion(
        &self,
        stamp_secs: f64,
        duration_secs: f64,
        start: UnitQuaternion<f64>,
        positions: impl FnOnce(&[f64], &dyn Fn(f64) -> UnitQuaternion<f64>) -> Option<Vec<Vector3<f64>>>,
    ) -> Option<ScanMotion> {
        let instants = ScanMotion::instants(duration_secs);
        let times: Vec<f64> = instants.iter().map(|tau| stamp_secs + tau).collect();
        let turns = times
            .iter()
            .map(|&t| self.imu.sensor_rotation(stamp_secs, t))
            .collect::<Option<Vec<UnitQuaternion<f64>>>>()?;
        // `positions` asks for the rotation at the instants it was given.
        let rotation = |t: f64| {
            let k = times.partition_point(|&x| x < t).min(turns.len() - 1);
            start * turns[k]
        };
        let p = positions(&times, &rotation)?;
        let table = turns
            .iter()
            .zip(&p)
            .map(|(r, p_tau)| Pose::from_parts((start.inverse() * (p_tau - p[0])).into(), *r))
            .collect();
        Some(ScanMotion::from_table(duration_secs, table))
    }

    /// `true` when the odometry covers a scan of `duration_secs` from `stamp_secs`.
    pub fn odometry_covers_scan(&self, stamp_secs: f64, duration_secs: f64) -> bool {
        self.odometry_covers(stamp_secs, stamp_secs + duration_secs)
    }

    /// `true` when the odometry samples span `[from, to]` (up to the extrapolation margin) with
    /// no gap longer than [`ODOM_MAX_GAP_SECS`] between the samples around it.
    fn odometry_covers(&self, from: f64, to: f64) -> bool {
        let spans = match (self.odom.first(), self.odom.last()) {
            (Some(a), Some(b)) => {
                a.stamp_secs - ODOM_EXTRAPOLATE_SECS <= from
                    && to <= b.stamp_secs + ODOM_EXTRAPOLATE_SECS
            }
            _ => false,
        };
        // The samples from the last one at or before `from` to the first one at or after `to`.
        let start = self
            .odom
            .partition_point(|s| s.stamp_secs <= from)
            .saturating_sub(1);
        let end = (self.odom.partition_point(|s| s.stamp_secs < to) + 1).min(self.odom.len());
        spans
            && self.odom[start..end]
                .windows(2)
                .all(|w| w[1].stamp_secs - w[0].stamp_secs <= ODOM_MAX_GAP_SECS)
    }

    /// World-frame translational velocity between the last two accepted estimates (m/s).
    fn world_velocity(&self) -> Option<Vector3<f64>> {
        let (a, b) = (self.poses.front()?, self.poses.back()?);
        let dt = b.0 - a.0;
        (dt > 0.0).then(|| (b.1.translation.vector - a.1.translation.vector) / dt)
    }

    /// Body velocity between the last two accepted estimates.
    fn velocity(&self) -> Option<crate::math::Twist> {
        let (a, b) = (self.poses.front()?, self.poses.back()?);
        body_velocity(&a.1, &b.1, b.0 - a.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> Pose {
        Pose::from_parts(Vector3::new(x, 0.0, 0.0).into(), UnitQuaternion::identity())
    }

    fn gated(x: f64) -> Prediction {
        Prediction {
            imu_gate: Some(ImuGate {
                translation_m: IMU_GATE_M,
                rotation_rad: IMU_GATE_RAD,
            }),
            ..Prediction::other(at(x))
        }
    }

    #[test]
    fn the_gate_measures_translation_and_rotation() {
        let gate = ImuGate {
            translation_m: 0.1,
            rotation_rad: 0.02,
        };
        assert!(!gate.is_outside(&at(0.0), &at(0.09)));
        assert!(gate.is_outside(&at(0.0), &at(0.11)));
        let turned = Pose::from_parts(
            at(0.0).translation,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.03),
        );
        assert!(gate.is_outside(&at(0.0), &turned));
    }

    #[test]
    fn agreement_is_counted_and_lost() {
        let mut history = MotionHistory::default();
        for _ in 0..IMU_TRUSTED_STEPS {
            history.record_imu_agreement(&gated(0.0), &at(0.03), PoseSource::Registration);
        }
        assert_eq!(history.imu_agreed, IMU_TRUSTED_STEPS);
        // One gated scan keeps the count, the second in a row ends it.
        history.record_imu_agreement(&gated(0.0), &at(0.0), PoseSource::ImuGate);
        assert_eq!(history.imu_agreed, IMU_TRUSTED_STEPS);
        history.record_imu_agreement(&gated(0.0), &at(0.0), PoseSource::ImuGate);
        assert_eq!(history.imu_agreed, 0);
        // A registration further than the agreement from the prediction ends it too.
        history.record_imu_agreement(&gated(0.0), &at(0.0), PoseSource::Registration);
        assert_eq!(history.imu_agreed, 1);
        history.record_imu_agreement(&gated(0.0), &at(0.05), PoseSource::Registration);
        assert_eq!(history.imu_agreed, 0);
        // Agreement is with whatever predicted the scan (the gate is off until it is trusted).
        history.record_imu_agreement(
            &Prediction::other(at(0.0)),
            &at(0.0),
            PoseSource::Registration,
        );
        assert_eq!(history.imu_agreed, 1);
    }
}
