//! An odometry prior like the visual odometry of the MAV papers: the true motion increments,
//! integrated with a scale error, a yaw drift and white noise, so it drifts away from the truth.

use std::f64::consts::PI;

use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::trajectory::Trajectory;
use crate::math::Pose;

/// How odometry errs. Each sample's body-frame motion increment `Δ = T_k⁻¹ T_{k+1}` becomes
/// `Δ̃`: translation scaled by `1 + drift_fraction` plus noise, rotation turned by
/// `yaw_drift_rad_per_s · dt` about the gravity axis plus noise. `odom_from_sensor` starts at the
/// true pose at time 0 and integrates `Δ̃`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryModel {
    /// Samples per second.
    pub rate_hz: f64,
    /// Scale error of the translation (0.02 = 2 % of the distance travelled; may be negative).
    pub drift_fraction: f64,
    /// Yaw bias (rad/s; 0.5°/s by default; may be negative).
    pub yaw_drift_rad_per_s: f64,
    /// Standard deviation of the white translation noise per sample and axis (m).
    pub translation_noise_sigma_m: f64,
    /// Standard deviation of the white rotation noise per sample and axis (rad).
    pub rotation_noise_sigma_rad: f64,
}

impl Default for OdometryModel {
    /// 50 Hz, 2 % scale drift, 0.5°/s yaw drift, 0.5 mm and 0.01° white noise per sample.
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            drift_fraction: 0.02,
            yaw_drift_rad_per_s: 0.5 * PI / 180.0,
            translation_noise_sigma_m: 0.0005,
            rotation_noise_sigma_rad: 0.01 * PI / 180.0,
        }
    }
}

impl OdometryModel {
    /// Odometry without error: it reproduces the true motion exactly.
    pub fn perfect(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            drift_fraction: 0.0,
            yaw_drift_rad_per_s: 0.0,
            translation_noise_sigma_m: 0.0,
            rotation_noise_sigma_rad: 0.0,
        }
    }

    /// `Δ̃`: one true increment as odometry measures it over `dt` seconds. `gravity_in_body` is
    /// the world z axis in the body frame at the start of the increment.
    fn measure(
        &self,
        delta: &Pose,
        gravity_in_body: &Unit<Vector3<f64>>,
        dt: f64,
        rng: &mut ChaCha8Rng,
    ) -> Pose {
        let mut gauss = |sigma: f64| match Normal::new(0.0, sigma) {
            Ok(n) if sigma > 0.0 => Vector3::new(n.sample(rng), n.sample(rng), n.sample(rng)),
            _ => Vector3::zeros(),
        };
        let t_noise = gauss(self.translation_noise_sigma_m);
        let r_noise = gauss(self.rotation_noise_sigma_rad);
        let translation = delta.translation.vector * (1.0 + self.drift_fraction) + t_noise;
        let yaw = UnitQuaternion::from_axis_angle(gravity_in_body, self.yaw_drift_rad_per_s * dt);
        let rotation = yaw * delta.rotation * UnitQuaternion::from_scaled_axis(r_noise);
        Pose::from_parts(Translation3::from(translation), rotation)
    }
}

/// The odometry samples at times `k / rate_hz`, integrated lazily from sample 0.
#[derive(Debug)]
pub(crate) struct OdometryTrack {
    model: OdometryModel,
    samples: Vec<Pose>,
    rng: ChaCha8Rng,
}

impl OdometryTrack {
    pub(crate) fn new(model: OdometryModel, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::MAX);
        Self {
            model,
            samples: Vec::new(),
            rng,
        }
    }

    /// `odom_from_sensor` of sample `k`, integrating the samples before it when needed.
    pub(crate) fn sample(&mut self, k: usize, truth: &Trajectory) -> Pose {
        let dt = 1.0 / self.model.rate_hz;
        if self.samples.is_empty() {
            self.samples.push(truth.pose_at(0.0));
        }
        while self.samples.len() <= k {
            let i = self.samples.len() - 1;
            let (a, b) = (
                truth.pose_at(i as f64 * dt),
                truth.pose_at((i + 1) as f64 * dt),
            );
            let gravity_in_body = Unit::new_normalize(a.rotation.inverse() * Vector3::z());
            let delta = a.inverse() * b;
            let measured = self
                .model
                .measure(&delta, &gravity_in_body, dt, &mut self.rng);
            let next = self.samples[i] * measured;
            self.samples.push(next);
        }
        self.samples[k]
    }
}
