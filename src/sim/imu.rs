//! A MEMS-like IMU on the simulated platform: gyro and accelerometer at 200 Hz with a turn-on
//! bias, a bias random walk and white noise, mounted at a fixed `sensor_from_imu`.
//!
//! The true angular velocity and specific force come from the trajectory by central differences
//! of the IMU's own pose (`world_from_imu = world_from_sensor · sensor_from_imu`, so the lever
//! arm is included): `ω = log(R(t−h)ᵀ R(t+h)) / 2h` in the IMU frame, `h` = 1 ms, and
//! `f = R(t)ᵀ (p̈(t) + g)` with `g = 9.81 m/s²` up, where `p̈(t)` is the second difference over
//! one sample period `T` on either side, `(p(t+T) − 2p(t) + p(t−T)) / T²`: the acceleration
//! averaged over the samples' period, as an accelerometer's filter averages it. Summed over the
//! samples it gives the IMU's change of velocity exactly, also where the platform's rotation
//! rate jumps (the tilt follows the path's acceleration, which has kinks at the spline's knots,
//! and the lever arm turns such a jump into a jolt of the IMU's velocity that a 1 ms difference
//! samples as a spike or misses).

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::trajectory::Trajectory;
use crate::math::{Pose, se3};
use crate::scan::ImuSample;

/// Standard gravity (m/s²).
pub const GRAVITY: f64 = 9.81;

/// How the IMU errs (defaults: a consumer MEMS IMU such as a BMI088 / ICM-20948 class).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuModel {
    /// Samples per second.
    pub rate_hz: f64,
    /// Where the IMU sits on the sensor: `p_sensor = sensor_from_imu · p_imu`.
    pub sensor_from_imu: Pose,
    /// Standard deviation of the turn-on gyro bias per axis (rad/s).
    pub gyro_bias_sigma: f64,
    /// Gyro white noise density (rad/s/√Hz).
    pub gyro_noise_density: f64,
    /// Gyro bias random walk (rad/s/√s).
    pub gyro_bias_walk: f64,
    /// Standard deviation of the turn-on accelerometer bias per axis (m/s²).
    pub accel_bias_sigma: f64,
    /// Accelerometer white noise density (m/s²/√Hz).
    pub accel_noise_density: f64,
    /// Accelerometer bias random walk (m/s²/√s).
    pub accel_bias_walk: f64,
}

impl Default for ImuModel {
    /// 200 Hz; gyro bias 0.2°/s, noise 0.01°/s/√Hz, bias walk 0.001°/s/√s; accelerometer bias
    /// 0.05 m/s², noise 150 µg/√Hz, bias walk 1e-4 m/s²/√s; mounted 5 cm below the sensor,
    /// turned 90° about z.
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            rate_hz: 200.0,
            sensor_from_imu: Pose::from_parts(
                nalgebra::Translation3::new(0.02, -0.01, -0.05),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 90.0 * deg),
            ),
            gyro_bias_sigma: 0.2 * deg,
            gyro_noise_density: 0.01 * deg,
            gyro_bias_walk: 0.001 * deg,
            accel_bias_sigma: 0.05,
            accel_noise_density: 150e-6 * GRAVITY,
            accel_bias_walk: 1e-4,
        }
    }
}

/// Half the step of the central differences (s).
const H: f64 = 1e-3;

impl ImuModel {
    /// The IMU samples over `[from, to]` (s) on `trajectory`, deterministic for `seed`.
    pub fn samples(
        &self,
        trajectory: &Trajectory,
        from: f64,
        to: f64,
        seed: u64,
    ) -> Vec<ImuSample> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1_3u64.rotate_left(40));
        let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!("σ = 1 is valid"));
        let mut draw = |sigma: f64| {
            Vector3::new(
                unit.sample(&mut rng),
                unit.sample(&mut rng),
                unit.sample(&mut rng),
            ) * sigma
        };
        let dt = 1.0 / self.rate_hz;
        let mut gyro_bias = draw(self.gyro_bias_sigma);
        let mut accel_bias = draw(self.accel_bias_sigma);
        let (gyro_sigma, accel_sigma) = (
            self.gyro_noise_density * self.rate_hz.sqrt(),
            self.accel_noise_density * self.rate_hz.sqrt(),
        );
        let count = ((to - from) * self.rate_hz).floor().max(0.0) as usize + 1;
        (0..count)
            .map(|k| {
                let t = from + k as f64 * dt;
                let (omega, force) = self.truth(trajectory, t);
                let sample = ImuSample {
                    stamp_secs: t,
                    angular_velocity: omega + gyro_bias + draw(gyro_sigma),
                    linear_acceleration: force + accel_bias + draw(accel_sigma),
                };
                gyro_bias += draw(self.gyro_bias_walk * dt.sqrt());
                accel_bias += draw(self.accel_bias_walk * dt.sqrt());
                sample
            })
            .collect()
    }

    /// True angular velocity and specific force at `t`, in the IMU frame.
    pub fn truth(&self, trajectory: &Trajectory, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let pose = |t: f64| trajectory.pose_at(t) * self.sensor_from_imu;
        let (before, now, after) = (pose(t - H), pose(t), pose(t + H));
        let omega = se3::log(&Pose::from_parts(
            nalgebra::Translation3::identity(),
            before.rotation.inverse() * after.rotation,
        ))
        .fixed_rows::<3>(3)
            / (2.0 * H);
        let p = |t: f64| pose(t).translation.vector;
        let period = 1.0 / self.rate_hz;
        let accel = (p(t + period) - 2.0 * p(t) + p(t - period)) / (period * period);
        let force = now.rotation.inverse() * (accel + Vector3::new(0.0, 0.0, GRAVITY));
        (omega.into_owned(), force)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Twist;

    #[test]
    fn a_turning_platform_measures_its_rate_and_gravity() {
        let spin = Twist::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.5);
        let trajectory = Trajectory::constant_velocity(Pose::identity(), spin);
        let model = ImuModel {
            sensor_from_imu: Pose::identity(),
            ..ImuModel::default()
        };
        let (omega, force) = model.truth(&trajectory, 2.0);
        assert!(
            (omega - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-6,
            "{omega}"
        );
        // Centripetal acceleration v·ω = 0.5 m/s² towards the centre (+y in the body) and gravity.
        assert!(
            (force - Vector3::new(0.0, 0.5, GRAVITY)).norm() < 1e-3,
            "{force}"
        );
        let samples = model.samples(&trajectory, 0.0, 1.0, 7);
        assert_eq!(samples.len(), 201);
        let mean_z = samples.iter().map(|s| s.angular_velocity.z).sum::<f64>() / 201.0;
        assert!((mean_z - 0.5).abs() < 0.02, "{mean_z}");
    }
}
