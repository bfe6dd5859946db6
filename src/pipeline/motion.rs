//! The motion model: prediction of the next pose and of the motion over a scan, from the
//! odometry prior when it is given, otherwise from constant velocity of the last two estimates;
//! an IMU's gyro replaces the rotation of either, and without odometry its accelerometer the
//! translation of constant velocity ([`super::inertial`]).

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};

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
}

impl Prediction {
    fn other(pose: Pose) -> Self {
        Self {
            pose,
            from_odometry: false,
            blind: false,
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
            };
        }
        if let Some(r) = gyro {
            let rotation = last_pose.rotation * r;
            let t = self
                .inertial
                .sensor_positions(&self.imu, &[stamp_secs], |_| rotation)
                .map_or_else(
                    || {
                        let v = self.world_velocity().unwrap_or_else(Vector3::zeros);
                        last_pose.translation.vector + v * (stamp_secs - last_stamp)
                    },
                    |p| p[0],
                );
            return Prediction::other(Pose::from_parts(t.into(), rotation));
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
