//! Translation from the accelerometer, between registered poses (no odometry; DESIGN.md §8).
//!
//! Constant velocity is wrong by `½ a Δt²` wherever the robot accelerates: for a multicopter at
//! 2 Hz that is decimetres at every stop and turn, and the deskew of the next scan carries the
//! same error. The accelerometer measures the change of velocity that constant velocity misses;
//! what it cannot measure, the velocity itself and the direction of gravity in the map's world
//! frame (the first scan's sensor frame, tilted as the robot was), comes from the registered
//! poses. With the IMU's world positions `p`, the span `Δ` from an earlier accepted scan to the
//! last one ([`STRIDE`] scans back), and the specific force integrated over it in the world
//! (`dv`, `dp`, see [`AttitudeTrack::force_integrals`]):
//!
//! - `p_k = p_{k−1} + v_{k−1} Δ + ½ g Δ² + dp` and `v_k = v_{k−1} + g Δ + dv`, so the velocity
//!   at the last accepted scan is `v_k = (p_k − p_{k−1} − ½ g Δ² − dp) / Δ + g Δ + dv`;
//! - two spans `A`, `B` in a row give one estimate of gravity (equating the velocity at their
//!   common pose): `½ g (Δ_A + Δ_B) = (p_k − p_{k−1}) / Δ_B − (p_{k−1} − p_{k−2}) / Δ_A
//!   − dp_B / Δ_B − dv_A + dp_A / Δ_A`. Gravity is the median (per axis) of the last
//!   [`GRAVITY_ESTIMATES`], and before the first one the accelerometer's mean over the last
//!   second (the robot taken as unaccelerated). An estimate far from standard gravity or from
//!   the gravity known so far (a wrong pose) is dropped.
//!
//! The accelerometer's bias enters as `½ b Δt²` over one span only: 6 mm over half a second at
//! 0.05 m/s².

use std::collections::VecDeque;

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};

use super::imu::AttitudeTrack;
use crate::math::Pose;

/// Standard gravity (m/s²).
const GRAVITY: f64 = 9.806_65;
/// A gravity estimate whose magnitude is further than this from [`GRAVITY`] is a wrong pose
/// (m/s²).
const GRAVITY_NORM_TOLERANCE: f64 = 1.0;
/// A gravity estimate further than this from the gravity known so far (the estimates' median,
/// else the accelerometer's guess) is a wrong pose (m/s²). Checking only the magnitude until
/// three were kept (the guess is off by the robot's acceleration) did no better: outdoors, ATE
/// 24.8 / 21.6 / 83.6 / 18.0 cm against 16.1 / 19.7 / 93.9 / 17.9 cm on seeds 1–4, indoors and
/// in the mixed world the same.
const GRAVITY_TOLERANCE: f64 = 1.0;
/// Gravity is the median of this many recent estimates.
const GRAVITY_ESTIMATES: usize = 40;
/// Gravity and the bias are solved together from this many estimates on (ten seconds of a
/// 2 Hz scanner).
const BIAS_MIN_ESTIMATES: usize = 20;
/// The bias's prior, `(σ_g / σ_b)²`: an estimate's gravity scatters by about 0.05 m/s², and the
/// bias is taken as 0.05 m/s² (the simulated MEMS accelerometer's per axis). Measured on the
/// flights (60 s, seeds 0–4), against no bias: ATE summed over the seeds 41 / 18 / 163 cm against
/// 53 / 19 / 163 cm (indoor / mixed / outdoor), RPE medians 0.7–0.9 cm against 0.9–1.0 cm
/// indoors; a weaker prior (0.25, from 10 estimates on) made one outdoor seed 70 cm off instead
/// of 14.
const BIAS_PRIOR: f64 = 1.0;
/// Spans longer than this are not integrated (s): the bias's `½ b Δt²` grows with the square.
const MAX_SPAN_SECS: f64 = 1.25;
/// Velocity and gravity come from spans of this many accepted scans: an error that alternates
/// from scan to scan (each scan's deskew taking the velocity of the step before) cancels over
/// two steps, where over one it would double in the velocity and quadruple in gravity.
const STRIDE: usize = 2;
/// Accepted poses kept: two spans of [`STRIDE`].
const KEPT_POSES: usize = 2 * STRIDE + 1;
/// Before the first estimate, gravity is the mean specific force over this long (s).
const GUESS_WINDOW_SECS: f64 = 1.0;

/// The last accepted poses and the gravity estimated from them.
#[derive(Clone, Debug, Default)]
pub(super) struct Inertial {
    /// `(stamp, world_from_sensor)` of the last [`KEPT_POSES`] accepted scans, oldest first.
    poses: VecDeque<(f64, Pose)>,
    /// Recent estimates of gravity in the world frame (m/s², pointing down), each with its
    /// equation in gravity and the accelerometer's bias.
    gravity: VecDeque<(Vector3<f64>, BiasRow)>,
    /// Gravity (world) and the accelerometer's bias (IMU frame) solved from `gravity`'s
    /// equations, once there are [`BIAS_MIN_ESTIMATES`].
    solved: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// One pair of spans as an equation in gravity `g` and the bias `b`: `g − m b = y` (each side
/// divided by `½ (Δ_A + Δ_B)`).
#[derive(Clone, Copy, Debug)]
struct BiasRow {
    m: Matrix3<f64>,
    y: Vector3<f64>,
}

/// What the accelerometer and the last two poses say at the last accepted scan.
struct State {
    stamp: f64,
    /// `world_from_track` at the last accepted pose.
    world_from_track: UnitQuaternion<f64>,
    /// The IMU's world position and velocity.
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    gravity: Vector3<f64>,
    /// The accelerometer's bias (IMU frame).
    bias: Vector3<f64>,
}

impl Inertial {
    /// Records an accepted pose; five in a row covered by the track estimate gravity, kept
    /// when its magnitude is near standard gravity ([`GRAVITY_NORM_TOLERANCE`]) and it is near
    /// the gravity known so far ([`GRAVITY_TOLERANCE`]).
    pub fn accept(&mut self, track: &AttitudeTrack, stamp: f64, pose: Pose) {
        self.poses.push_back((stamp, pose));
        while self.poses.len() > KEPT_POSES {
            self.poses.pop_front();
        }
        let Some((g, row)) = self.gravity_of_last_steps(track) else {
            return;
        };
        let known = track
            .world_from_track(stamp, &pose.rotation)
            .and_then(|r| self.gravity(track, stamp, &r));
        let near = |reference: Vector3<f64>| (g - reference).norm() <= GRAVITY_TOLERANCE;
        let kept = (g.norm() - GRAVITY).abs() <= GRAVITY_NORM_TOLERANCE && known.is_some_and(near);
        tracing::debug!(stamp, ?g, ?known, kept, "gravity estimate");
        if kept {
            self.gravity.push_back((g, row));
            while self.gravity.len() > GRAVITY_ESTIMATES {
                self.gravity.pop_front();
            }
            self.solved = self.solve_bias();
        }
    }

    /// `true` once gravity comes from the poses (not the accelerometer's mean alone).
    pub fn gravity_from_poses(&self) -> bool {
        !self.gravity.is_empty()
    }

    /// Forgets all but the last pose (the velocity is unknown after a jump of the clock).
    pub fn forget_velocity(&mut self) {
        while self.poses.len() > 1 {
            self.poses.pop_front();
        }
    }

    /// Gravity in the world frame: the estimates' median, else the mean specific force over the
    /// last [`GUESS_WINDOW_SECS`] before `stamp` rotated by `world_from_track`, negated.
    fn gravity(
        &self,
        track: &AttitudeTrack,
        stamp: f64,
        world_from_track: &UnitQuaternion<f64>,
    ) -> Option<Vector3<f64>> {
        if let Some((g, _)) = self.solved {
            return Some(g);
        }
        if !self.gravity.is_empty() {
            let median = |axis: usize| {
                let mut values: Vec<f64> = self.gravity.iter().map(|g| g.0[axis]).collect();
                values.sort_by(f64::total_cmp);
                values[values.len() / 2]
            };
            return Some(Vector3::new(median(0), median(1), median(2)));
        }
        let from = stamp - GUESS_WINDOW_SECS;
        let dv = track.force_integrals(from, &[stamp], &self.bias())?[0].dv;
        Some(-(world_from_track * dv) / GUESS_WINDOW_SECS)
    }

    /// The IMU's world position for `world_from_sensor`.
    fn imu_position(track: &AttitudeTrack, world_from_sensor: &Pose) -> Vector3<f64> {
        (world_from_sensor * track.sensor_from_imu())
            .translation
            .vector
    }

    /// The IMU's world position and stamp of the pose `back` accepted scans before the last.
    fn back(&self, track: &AttitudeTrack, back: usize) -> Option<(f64, Vector3<f64>)> {
        let k = self.poses.len().checked_sub(back + 1)?;
        let (t, pose) = self.poses.get(k)?;
        Some((*t, Self::imu_position(track, pose)))
    }

    /// The accelerometer's bias (IMU frame) solved so far; zero before.
    fn bias(&self) -> Vector3<f64> {
        self.solved.map_or_else(Vector3::zeros, |(_, b)| b)
    }

    /// Gravity and the bias from the estimates' equations, least squares with the bias's prior
    /// ([`BIAS_PRIOR`]); `None` before [`BIAS_MIN_ESTIMATES`].
    fn solve_bias(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        if self.gravity.len() < BIAS_MIN_ESTIMATES {
            return None;
        }
        let mut n =
            Matrix6::from_diagonal(&Vector6::new(0.0, 0.0, 0.0, 1.0, 1.0, 1.0)) * BIAS_PRIOR;
        let mut rhs = Vector6::zeros();
        for (_, row) in &self.gravity {
            let mut a = nalgebra::Matrix3x6::zeros();
            a.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&Matrix3::identity());
            a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-row.m));
            n += a.transpose() * a;
            rhs += a.transpose() * row.y;
        }
        let x = n.cholesky()?.solve(&rhs);
        let (g, b) = (
            x.fixed_rows::<3>(0).into_owned(),
            x.fixed_rows::<3>(3).into_owned(),
        );
        tracing::debug!(?g, ?b, "gravity and accelerometer bias");
        Some((g, b))
    }

    /// One gravity estimate from the last two spans of [`STRIDE`] steps each (five poses),
    /// when the track covers them, at the bias solved so far; and its equation.
    fn gravity_of_last_steps(&self, track: &AttitudeTrack) -> Option<(Vector3<f64>, BiasRow)> {
        let [(t0, p0), (t1, p1), (t2, p2)] = [
            self.back(track, 2 * STRIDE)?,
            self.back(track, STRIDE)?,
            self.back(track, 0)?,
        ];
        let (da, db) = (t1 - t0, t2 - t1);
        if !(da > 0.0 && db > 0.0 && da <= MAX_SPAN_SECS && db <= MAX_SPAN_SECS) {
            return None;
        }
        let last = self.poses.back()?;
        let r = track.world_from_track(last.0, &last.1.rotation)?;
        let zero = Vector3::zeros();
        let a = track.force_integrals(t0, &[t1], &zero)?[0];
        let b = track.force_integrals(t1, &[t2], &zero)?[0];
        let (jva, jpa) = track.attitude_integrals(t0, t1)?;
        let (_, jpb) = track.attitude_integrals(t1, t2)?;
        let rhs = (p2 - p1) / db - (p1 - p0) / da - r * b.dp / db - r * a.dv + r * a.dp / da;
        let c = 0.5 * (da + db);
        let rm = r.to_rotation_matrix().into_inner();
        let row = BiasRow {
            m: rm * (jpb / db + jva - jpa / da) / c,
            y: rhs / c,
        };
        Some((row.y + row.m * self.bias(), row))
    }

    /// The IMU's state at the last accepted scan, from the last pose and the one [`STRIDE`]
    /// scans before it (the one just before when that is all there is).
    fn state(&self, track: &AttitudeTrack) -> Option<State> {
        let t1 = self.poses.back()?.0;
        let back = match self.back(track, STRIDE) {
            Some((t0, _)) if t1 - t0 <= MAX_SPAN_SECS => STRIDE,
            _ => 1,
        };
        self.span_state(track, back, false)
    }

    /// The IMU's state at one end of the span from the pose `back` scans before the last one
    /// to the last one (`at_start`: at the earlier pose), its velocity from the span.
    fn span_state(&self, track: &AttitudeTrack, back: usize, at_start: bool) -> Option<State> {
        let (t0, p0) = self.back(track, back)?;
        let (t1, p1) = self.back(track, 0)?;
        let dt = t1 - t0;
        if !(dt > 0.0 && dt <= MAX_SPAN_SECS) {
            return None;
        }
        let last = self.poses.back()?;
        let world_from_track = track.world_from_track(t1, &last.1.rotation)?;
        let gravity = self.gravity(track, t1, &world_from_track)?;
        let step = track.force_integrals(t0, &[t1], &self.bias())?[0];
        let v0 = (p1 - p0 - gravity * (0.5 * dt * dt) - world_from_track * step.dp) / dt;
        let (stamp, position, velocity) = if at_start {
            (t0, p0, v0)
        } else {
            (t1, p1, v0 + gravity * dt + world_from_track * step.dv)
        };
        Some(State {
            stamp,
            world_from_track,
            position,
            velocity,
            gravity,
            bias: self.bias(),
        })
    }

    /// The sensor's world positions at `times` (ascending, from `s`'s stamp on) that `s` and the
    /// accelerometer say, for the sensor's world rotations `rotation(t)` there; `None` when one
    /// is not finite (the caller falls back to constant velocity).
    fn positions(
        track: &AttitudeTrack,
        s: &State,
        times: &[f64],
        rotation: impl Fn(f64) -> UnitQuaternion<f64>,
    ) -> Option<Vec<Vector3<f64>>> {
        let integrals = track.force_integrals(s.stamp, times, &s.bias)?;
        let lever = track.sensor_from_imu().translation.vector;
        Some(
            times
                .iter()
                .zip(integrals)
                .map(|(&t, f)| {
                    let h = t - s.stamp;
                    let imu = s.position
                        + s.velocity * h
                        + s.gravity * (0.5 * h * h)
                        + s.world_from_track * f.dp;
                    imu - rotation(t) * lever
                })
                .collect::<Vec<_>>(),
        )
        // Finite but absurd samples (a broken sensor) must not reach the deskew.
        .filter(|p| p.iter().all(|v| v.iter().all(|x| x.is_finite())))
    }

    /// The sensor's world positions at `times` (ascending, from the last but one accepted scan
    /// to the last one), for the sensor's world rotations `rotation(t)` there: the path between
    /// the two poses that the accelerometer says; `None` before two poses or where the track
    /// does not cover the times.
    pub fn sensor_positions_between(
        &self,
        track: &AttitudeTrack,
        times: &[f64],
        rotation: impl Fn(f64) -> UnitQuaternion<f64>,
    ) -> Option<Vec<Vector3<f64>>> {
        Self::positions(track, &self.span_state(track, 1, true)?, times, rotation)
    }

    /// The sensor's world positions at `times` (ascending, after the last accepted scan), for
    /// the sensor's world rotations `rotation(t)` there; `None` before two accepted poses or
    /// where the track does not cover the times.
    pub fn sensor_positions(
        &self,
        track: &AttitudeTrack,
        times: &[f64],
        rotation: impl Fn(f64) -> UnitQuaternion<f64>,
    ) -> Option<Vec<Vector3<f64>>> {
        let s = self.state(track)?;
        tracing::debug!(stamp = s.stamp, v = ?s.velocity, g = ?s.gravity, "inertial state");
        Self::positions(track, &s, times, rotation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::ImuConfig;
    use crate::scan::ImuSample;

    /// A platform tilted by `tilt` about x, moving with velocity `v0` and acceleration `accel`
    /// (world), its IMU at `lever` in the sensor frame turned by 90° about z; samples at 200 Hz.
    struct Platform {
        tilt: UnitQuaternion<f64>,
        v0: Vector3<f64>,
        accel: Vector3<f64>,
    }

    /// A gyro at rest whose readings differ (identical ones in a row are a stuck gyro).
    fn still(k: usize) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, 1e-12 * k as f64)
    }

    impl Platform {
        fn world_from_sensor(&self, t: f64) -> Pose {
            let p = self.v0 * t + self.accel * (0.5 * t * t);
            Pose::from_parts(p.into(), self.tilt)
        }
    }

    #[test]
    fn positions_follow_an_accelerating_tilted_platform() {
        let config = ImuConfig {
            sensor_from_imu_xyz_m: [0.1, -0.05, 0.2],
            sensor_from_imu_rpy_deg: [0.0, 0.0, 90.0],
            ..ImuConfig::default()
        };
        let mut track = AttitudeTrack::new(&config);
        let platform = Platform {
            tilt: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.3),
            v0: Vector3::new(1.0, 0.2, 0.0),
            accel: Vector3::new(0.0, 0.8, -0.3),
        };
        let world_from_imu_rotation = platform.tilt * config.sensor_from_imu().rotation;
        let force = world_from_imu_rotation.inverse() * (platform.accel + Vector3::z() * GRAVITY);
        for k in 0..=600 {
            track.add(&ImuSample {
                stamp_secs: k as f64 * 0.005,
                angular_velocity: still(k),
                linear_acceleration: force,
            });
        }
        let mut inertial = Inertial::default();
        // Before two poses: nothing.
        inertial.accept(&track, 0.25, platform.world_from_sensor(0.25));
        assert!(
            inertial
                .sensor_positions(&track, &[1.2], |_| platform.tilt)
                .is_none()
        );
        // Two to four poses: gravity from the accelerometer (wrong by the acceleration), then
        // five: gravity from the poses, exact.
        for t in [0.5, 0.75, 1.0] {
            inertial.accept(&track, t, platform.world_from_sensor(t));
        }
        assert!(inertial.gravity.is_empty());
        let guessed = inertial
            .sensor_positions(&track, &[2.0], |_| platform.tilt)
            .unwrap()[0];
        inertial.accept(&track, 1.25, platform.world_from_sensor(1.25));
        assert_eq!(inertial.gravity.len(), 1);
        let g = inertial.gravity[0].0;
        assert!((g - Vector3::new(0.0, 0.0, -GRAVITY)).norm() < 1e-6, "{g}");
        let truth = platform.world_from_sensor(2.0).translation.vector;
        assert!(
            (guessed - truth).norm() > 0.01,
            "the guess is off by the acceleration"
        );
        let times = [1.4, 1.8, 2.0];
        let got = inertial
            .sensor_positions(&track, &times, |_| platform.tilt)
            .unwrap();
        for (t, p) in times.iter().zip(got) {
            let truth = platform.world_from_sensor(*t).translation.vector;
            assert!((p - truth).norm() < 1e-6, "{t}: {p} vs {truth}");
        }
    }

    #[test]
    fn a_turning_platform_reveals_the_accelerometers_bias() {
        let mut track = AttitudeTrack::new(&ImuConfig::default());
        let (rate, bias) = (0.8, Vector3::new(0.06, -0.04, 0.03));
        let (v0, accel) = (Vector3::new(0.5, 0.2, 0.1), Vector3::new(0.3, -0.2, 0.05));
        let pose = |t: f64| {
            let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rate * t);
            Pose::from_parts((v0 * t + accel * (0.5 * t * t)).into(), rotation)
        };
        let samples: Vec<ImuSample> = (0..=1700)
            .map(|k| {
                let t = k as f64 * 0.005;
                let force = pose(t).rotation.inverse() * (accel + Vector3::z() * GRAVITY) + bias;
                ImuSample {
                    stamp_secs: t,
                    angular_velocity: Vector3::new(0.0, 0.0, rate) + still(k),
                    linear_acceleration: force,
                }
            })
            .collect();
        // As a mapper gets them: the samples up to a scan, then its pose.
        let mut inertial = Inertial::default();
        let mut fed = 0;
        for k in 4..=30 {
            let t = k as f64 * 0.25;
            while fed < samples.len() && samples[fed].stamp_secs <= t + 0.05 {
                track.add(&samples[fed]);
                fed += 1;
            }
            inertial.accept(&track, t, pose(t));
        }
        samples[fed..].iter().for_each(|s| track.add(s));
        let (g, b) = inertial.solved.expect("solved");
        // A yaw turn separates the horizontal bias from gravity; the vertical one stays with
        // gravity (and its prior keeps it small), which predicts the same.
        assert!((b.xy() - bias.xy()).norm() < 0.005, "{b} vs {bias}");
        assert!((g.xy()).norm() < 0.005, "{g}");
        let t = 7.6;
        let p = inertial
            .sensor_positions(&track, &[t], |t| pose(t).rotation)
            .unwrap()[0];
        let truth = pose(t).translation.vector;
        assert!((p - truth).norm() < 1e-3, "{p} vs {truth}");
        // Without the bias the same prediction is off by millimetres more.
        let unbiased = Inertial {
            solved: None,
            ..inertial.clone()
        };
        let q = unbiased
            .sensor_positions(&track, &[t], |t| pose(t).rotation)
            .unwrap()[0];
        assert!((q - truth).norm() > (p - truth).norm() + 2e-3, "{q} vs {p}");
    }

    #[test]
    fn a_wrong_pose_gives_no_gravity_estimate() {
        let mut track = AttitudeTrack::new(&ImuConfig::default());
        for k in 0..=600 {
            track.add(&ImuSample {
                stamp_secs: k as f64 * 0.005,
                angular_velocity: still(k),
                linear_acceleration: Vector3::z() * GRAVITY,
            });
        }
        let mut inertial = Inertial::default();
        let at =
            |x: f64| Pose::from_parts(Vector3::new(x, 0.0, 0.0).into(), UnitQuaternion::identity());
        for t in [0.25, 0.5, 0.75, 1.0] {
            inertial.accept(&track, t, at(0.0));
        }
        // A jump of 1 m in a quarter second from rest: an acceleration the IMU did not feel.
        inertial.accept(&track, 1.25, at(1.0));
        assert!(inertial.gravity_of_last_steps(&track).is_some());
        assert!(inertial.gravity.is_empty());
        inertial.accept(&track, 1.5, at(1.0));
        assert!(inertial.gravity.is_empty(), "the next span is as wrong");
        // At rest again: right estimates are kept.
        for t in [1.75, 2.0, 2.25] {
            inertial.accept(&track, t, at(1.0));
        }
        assert_eq!(inertial.gravity.len(), 1);
    }
}
