//! The IMU prior: gyro samples integrated into the IMU's attitude over time, so that the
//! rotation between any two instants they cover is known (DESIGN.md §8). The track also keeps
//! the specific force of every sample, rotated into the track's frame and integrated once and
//! twice over any interval it covers ([`AttitudeTrack::force_integrals`]): the velocity change
//! that [`super::inertial`] adds to the registered poses, over one step at a time (a MEMS
//! accelerometer's bias, integrated blindly, doubles into metres within seconds; over half a
//! second between two registered poses it is millimetres).
//!
//! Bad samples never reach the track: a sample that is not finite or not after the last one is
//! skipped and counted; a gap longer than [`ImuConfig::max_gap_secs`] ends the track (the
//! prediction falls back to constant velocity until the samples cover a scan again) and is
//! counted; a gyro that repeats bit-identical readings [`ImuConfig::stuck_samples`] times in a
//! row is stuck: its samples are skipped and the track ends until the readings change.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::math::Pose;
use crate::scan::ImuSample;

/// Samples are extrapolated at most this far beyond the last one (s).
const EXTRAPOLATE_SECS: f64 = 0.1;
/// Samples older than this before the newest are forgotten (s).
const KEEP_SECS: f64 = 4.0;

/// IMU settings (`[pipeline.imu]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuConfig {
    /// Extrinsic: the IMU's position in the sensor frame (m), `p_sensor = sensor_from_imu · p_imu`.
    pub sensor_from_imu_xyz_m: [f64; 3],
    /// Extrinsic: the IMU's orientation in the sensor frame, roll, pitch, yaw (degrees, applied
    /// about fixed x, y, z).
    pub sensor_from_imu_rpy_deg: [f64; 3],
    /// A longer gap between two samples ends the attitude track (s).
    pub max_gap_secs: f64,
    /// This many bit-identical gyro readings in a row: the gyro is stuck.
    pub stuck_samples: u32,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            sensor_from_imu_xyz_m: [0.0; 3],
            sensor_from_imu_rpy_deg: [0.0; 3],
            max_gap_secs: 0.1,
            stuck_samples: 20,
        }
    }
}

impl ImuConfig {
    /// Rejects values the track cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let all = self
            .sensor_from_imu_xyz_m
            .iter()
            .chain(&self.sensor_from_imu_rpy_deg);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(ConfigError::invalid(
                "pipeline.imu.sensor_from_imu_*",
                "must be finite",
            ));
        }
        if !(self.max_gap_secs.is_finite() && self.max_gap_secs > 0.0) {
            return Err(ConfigError::invalid(
                "pipeline.imu.max_gap_secs",
                "must be finite and > 0",
            ));
        }
        if self.stuck_samples < 2 {
            return Err(ConfigError::invalid(
                "pipeline.imu.stuck_samples",
                "must be ≥ 2",
            ));
        }
        Ok(())
    }

    /// `sensor_from_imu`.
    pub fn sensor_from_imu(&self) -> Pose {
        let [x, y, z] = self.sensor_from_imu_xyz_m;
        let [r, p, w] = self.sensor_from_imu_rpy_deg.map(f64::to_radians);
        Pose::from_parts(
            nalgebra::Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, w),
        )
    }
}

/// Where an IMU sits on the sensor, spelled as `[pipeline.imu]` spells it: what a dataset or
/// recording says of its own IMU (`dataset.json`, the MCAP metadata record `egomap.imu`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuMount {
    /// The IMU's position in the sensor frame (m).
    pub sensor_from_imu_xyz_m: [f64; 3],
    /// The IMU's orientation in the sensor frame, roll, pitch, yaw (degrees, about fixed x, y, z).
    pub sensor_from_imu_rpy_deg: [f64; 3],
}

impl ImuMount {
    /// The mount of `sensor_from_imu`.
    pub fn of(sensor_from_imu: &Pose) -> Self {
        let t = sensor_from_imu.translation.vector;
        let (r, p, y) = sensor_from_imu.rotation.euler_angles();
        Self {
            sensor_from_imu_xyz_m: [t.x, t.y, t.z],
            sensor_from_imu_rpy_deg: [r, p, y].map(f64::to_degrees),
        }
    }
}

impl ImuConfig {
    /// The configured mount.
    pub fn mount(&self) -> ImuMount {
        ImuMount {
            sensor_from_imu_xyz_m: self.sensor_from_imu_xyz_m,
            sensor_from_imu_rpy_deg: self.sensor_from_imu_rpy_deg,
        }
    }

    /// `true` when the mount is the default one (the IMU at the sensor's origin, its axes the
    /// sensor's): the configuration says nothing of the IMU's place.
    pub fn mount_is_default(&self) -> bool {
        self.mount() == ImuConfig::default().mount()
    }

    /// Sets the mount.
    pub fn set_mount(&mut self, mount: &ImuMount) {
        self.sensor_from_imu_xyz_m = mount.sensor_from_imu_xyz_m;
        self.sensor_from_imu_rpy_deg = mount.sensor_from_imu_rpy_deg;
    }
}

/// What became of the IMU samples handed to the mapper (cumulative).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImuReport {
    /// Samples integrated.
    pub accepted: u64,
    /// Samples with a non-finite value.
    pub non_finite: u64,
    /// Samples not after the previous one.
    pub out_of_order: u64,
    /// Samples skipped while the gyro was stuck.
    pub stuck: u64,
    /// Gaps longer than `max_gap_secs` (each ends the track).
    pub gaps: u64,
}

impl ImuReport {
    /// The counts added since `earlier` (a report of the same track).
    pub fn since(&self, earlier: &ImuReport) -> ImuReport {
        ImuReport {
            accepted: self.accepted.saturating_sub(earlier.accepted),
            non_finite: self.non_finite.saturating_sub(earlier.non_finite),
            out_of_order: self.out_of_order.saturating_sub(earlier.out_of_order),
            stuck: self.stuck.saturating_sub(earlier.stuck),
            gaps: self.gaps.saturating_sub(earlier.gaps),
        }
    }

    /// Every sample counted (integrated or skipped).
    pub fn samples(&self) -> u64 {
        self.accepted + self.non_finite + self.out_of_order + self.stuck
    }
}

/// One integrated sample.
#[derive(Clone, Copy, Debug)]
struct Tracked {
    stamp: f64,
    /// `track_from_imu` at the stamp.
    attitude: UnitQuaternion<f64>,
    /// Angular velocity (rad/s, IMU frame).
    omega: Vector3<f64>,
    /// Specific force (m/s², IMU frame).
    force: Vector3<f64>,
}

/// The specific force over an interval `[from, to]`, in the track's frame: `dv = ∫ f dτ` and
/// `dp = ∫∫ f dτ ds` (gravity not removed: the caller adds `g·Δt` and `½ g Δt²`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceIntegrals {
    /// Velocity change (m/s).
    pub dv: Vector3<f64>,
    /// Position change from rest (m).
    pub dp: Vector3<f64>,
}

/// The gyro integrated over time: `track_from_imu(t)` at each sample.
#[derive(Clone, Debug)]
pub struct AttitudeTrack {
    config: ImuConfig,
    sensor_from_imu: Pose,
    /// Increasing stamps.
    samples: Vec<Tracked>,
    last_stamp: Option<f64>,
    repeats: (Vector3<f64>, u32),
    report: ImuReport,
}

impl Default for AttitudeTrack {
    fn default() -> Self {
        Self::new(&ImuConfig::default())
    }
}

impl AttitudeTrack {
    /// An empty track with `config`'s extrinsic and limits.
    pub fn new(config: &ImuConfig) -> Self {
        Self {
            sensor_from_imu: config.sensor_from_imu(),
            config: config.clone(),
            samples: Vec::new(),
            last_stamp: None,
            repeats: (Vector3::from_element(f64::NAN), 0),
            report: ImuReport::default(),
        }
    }

    /// The counts so far.
    pub fn report(&self) -> ImuReport {
        self.report
    }

    /// `true` once any sample was integrated.
    pub fn is_used(&self) -> bool {
        self.report.accepted > 0
    }

    /// Integrates one sample, or skips and counts it.
    pub fn add(&mut self, s: &ImuSample) {
        if !s.is_finite() {
            self.report.non_finite += 1;
            return;
        }
        if self.last_stamp.is_some_and(|l| s.stamp_secs <= l) {
            self.report.out_of_order += 1;
            return;
        }
        self.last_stamp = Some(s.stamp_secs);
        if s.angular_velocity == self.repeats.0 {
            self.repeats.1 += 1;
        } else {
            self.repeats = (s.angular_velocity, 1);
        }
        if self.repeats.1 >= self.config.stuck_samples {
            if self.repeats.1 == self.config.stuck_samples {
                tracing::warn!(
                    stamp = s.stamp_secs,
                    "gyro stuck: {} identical readings; IMU ignored until they change",
                    self.repeats.1
                );
            }
            self.report.stuck += 1;
            self.samples.clear();
            return;
        }
        let next = match self.samples.last() {
            Some(l) if s.stamp_secs - l.stamp <= self.config.max_gap_secs => {
                let dt = s.stamp_secs - l.stamp;
                l.attitude
                    * UnitQuaternion::from_scaled_axis((l.omega + s.angular_velocity) * 0.5 * dt)
            }
            Some(l) => {
                tracing::warn!(
                    gap_secs = s.stamp_secs - l.stamp,
                    "IMU gap: the attitude track restarts (constant velocity meanwhile)"
                );
                self.report.gaps += 1;
                self.samples.clear();
                UnitQuaternion::identity()
            }
            None => UnitQuaternion::identity(),
        };
        self.samples.push(Tracked {
            stamp: s.stamp_secs,
            attitude: next,
            omega: s.angular_velocity,
            force: s.linear_acceleration,
        });
        self.report.accepted += 1;
        let keep_from = s.stamp_secs - KEEP_SECS;
        let first_kept = self.samples.partition_point(|x| x.stamp < keep_from);
        self.samples.drain(..first_kept);
    }

    /// `true` when the track covers `t` (up to the extrapolation beyond its last sample).
    fn covers(&self, t: f64) -> bool {
        match (self.samples.first(), self.samples.last()) {
            (Some(first), Some(last)) => first.stamp <= t && t <= last.stamp + EXTRAPOLATE_SECS,
            _ => false,
        }
    }

    /// `track_from_imu` at `t`: interpolated between samples, extrapolated a little beyond.
    fn at(&self, t: f64) -> Option<UnitQuaternion<f64>> {
        if !self.covers(t) {
            return None;
        }
        let last = self.samples.last()?;
        if t >= last.stamp {
            let turn = UnitQuaternion::from_scaled_axis(last.omega * (t - last.stamp));
            return Some(last.attitude * turn);
        }
        let k = self.samples.partition_point(|x| x.stamp <= t);
        let (a, b) = (&self.samples[k - 1], &self.samples[k]);
        let s = (t - a.stamp) / (b.stamp - a.stamp);
        Some(a.attitude.slerp(&b.attitude, s))
    }

    /// The specific force less `bias` at `t` in the track's frame (interpolated; the last one
    /// held beyond).
    fn track_force(&self, t: f64, bias: &Vector3<f64>) -> Option<Vector3<f64>> {
        let attitude = self.at(t)?;
        let k = self.samples.partition_point(|x| x.stamp <= t);
        let force = match (
            k.checked_sub(1).map(|i| &self.samples[i]),
            self.samples.get(k),
        ) {
            (Some(a), Some(b)) => a.force.lerp(&b.force, (t - a.stamp) / (b.stamp - a.stamp)),
            (Some(a), None) => a.force,
            (None, _) => return None,
        };
        Some(attitude * (force - bias))
    }

    /// The sensor's rotation from `from` to `to` (`sensor(from)_from_sensor(to)`), when the
    /// track covers both.
    pub fn sensor_rotation(&self, from: f64, to: f64) -> Option<UnitQuaternion<f64>> {
        let (a, b) = (self.at(from)?, self.at(to)?);
        let imu = a.inverse() * b;
        let r = self.sensor_from_imu.rotation;
        Some(r * imu * r.inverse())
    }

    /// `sensor_from_imu` of the configuration.
    pub fn sensor_from_imu(&self) -> &Pose {
        &self.sensor_from_imu
    }

    /// `world_from_track`, given the IMU's sensor at `t` in the world at `world_from_sensor`.
    pub fn world_from_track(
        &self,
        t: f64,
        world_from_sensor: &UnitQuaternion<f64>,
    ) -> Option<UnitQuaternion<f64>> {
        Some(world_from_sensor * self.sensor_from_imu.rotation * self.at(t)?.inverse())
    }

    /// The specific force less `bias` (IMU frame) integrated from `from` to each of `times`
    /// (ascending, none before `from`), in the track's frame, when the track covers them all:
    /// the samples' forces interpolated linearly between samples, integrated exactly for that.
    pub fn force_integrals(
        &self,
        from: f64,
        times: &[f64],
        bias: &Vector3<f64>,
    ) -> Option<Vec<ForceIntegrals>> {
        let zero = Vector3::zeros();
        let integrals = self.integrate(from, times, zero, |t| self.track_force(t, bias))?;
        Some(
            integrals
                .into_iter()
                .map(|(dv, dp)| ForceIntegrals { dv, dp })
                .collect(),
        )
    }

    /// `∫ track_from_imu dτ` and `∫∫ track_from_imu dτ ds` from `from` to `to`: how a constant
    /// force in the IMU's frame (a bias) enters [`ForceIntegrals::dv`] and `dp`.
    pub fn attitude_integrals(&self, from: f64, to: f64) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
        let attitude = |t: f64| Some(self.at(t)?.to_rotation_matrix().into_inner());
        self.integrate(from, &[to], Matrix3::zeros(), attitude)
            .map(|v| v[0])
    }

    /// `value(t)` integrated once and twice from `from` to each of `times` (see
    /// [`AttitudeTrack::force_integrals`]), linear between samples.
    fn integrate<T>(
        &self,
        from: f64,
        times: &[f64],
        zero: T,
        value: impl Fn(f64) -> Option<T>,
    ) -> Option<Vec<(T, T)>>
    where
        T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
    {
        let end = *times.last()?;
        if !(self.covers(from) && self.covers(end)) || times[0] < from {
            return None;
        }
        let (mut t, mut a) = (from, value(from)?);
        let (mut once, mut twice) = (zero, zero);
        let mut next_sample = self.samples.partition_point(|x| x.stamp <= from);
        let mut out = Vec::with_capacity(times.len());
        for &target in times {
            if target < t {
                return None;
            }
            loop {
                let stop = match self.samples.get(next_sample) {
                    Some(s) if s.stamp < target => {
                        next_sample += 1;
                        s.stamp
                    }
                    _ => target,
                };
                let (h, b) = (stop - t, value(stop)?);
                twice = twice + once * h + (a * 2.0 + b) * (h * h / 6.0);
                once = once + (a + b) * (h / 2.0);
                (t, a) = (stop, b);
                if stop == target {
                    break;
                }
            }
            out.push((once, twice));
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, wz: f64) -> ImuSample {
        ImuSample {
            stamp_secs: t,
            angular_velocity: Vector3::new(0.0, 0.0, wz),
            linear_acceleration: Vector3::new(0.0, 0.0, 9.81),
        }
    }

    #[test]
    fn a_constant_rate_integrates_to_its_angle_in_the_sensor_frame() {
        let config = ImuConfig {
            sensor_from_imu_rpy_deg: [90.0, 0.0, 0.0],
            ..ImuConfig::default()
        };
        let mut track = AttitudeTrack::new(&config);
        (0..=200).for_each(|k| track.add(&sample(k as f64 * 0.005, 1.0 + 1e-9 * k as f64)));
        let r = track.sensor_rotation(0.1, 0.6).unwrap();
        // 0.5 rad about the IMU's z, which is the sensor's −y after a roll of 90°.
        let axis = r.axis().unwrap();
        assert!((r.angle() - 0.5).abs() < 1e-6, "{}", r.angle());
        assert!((axis.into_inner() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9);
        assert!(track.sensor_rotation(0.1, 1.2).is_none());
    }

    #[test]
    fn bad_samples_are_counted_and_skipped() {
        let mut track = AttitudeTrack::new(&ImuConfig::default());
        track.add(&sample(0.0, 0.1));
        track.add(&sample(f64::NAN, 0.1));
        track.add(&sample(0.01, f64::INFINITY));
        track.add(&sample(-1.0, 0.1));
        track.add(&sample(0.01, 0.2));
        track.add(&sample(3.0, 0.2));
        let r = track.report();
        assert_eq!(
            (r.accepted, r.non_finite, r.out_of_order, r.gaps),
            (3, 2, 1, 1)
        );
        // Across the gap the track knows nothing.
        assert!(track.sensor_rotation(0.0, 3.0).is_none());
        for k in 0..30 {
            track.add(&sample(3.0 + 0.005 * f64::from(k + 1), 0.3));
        }
        assert_eq!(track.report().stuck, 11);
        assert!(track.sensor_rotation(3.0, 3.1).is_none());
    }
}
