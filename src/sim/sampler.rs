//! The ground-truth pose during one scan, sampled densely and interpolated, so each of the
//! scan's beams gets the pose at its own time without a full trajectory evaluation per beam.
//!
//! At 4 kHz the interpolation error is second order in the sample spacing: below a micrometre
//! of translation and a microradian of rotation for multicopter and car motions, i.e. below the
//! f32 resolution of the points. At the sample times the pose is exact.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::trajectory::Trajectory;
use crate::math::Pose;

/// Spacing of the pose samples (s).
const SAMPLE_SECS: f64 = 0.25e-3;

/// Poses at `stamp + i · SAMPLE_SECS` covering `[stamp, stamp + duration]`.
pub(crate) struct PoseSampler {
    translations: Vec<Vector3<f64>>,
    rotations: Vec<Quaternion<f64>>,
}

impl PoseSampler {
    pub(crate) fn new(trajectory: &Trajectory, stamp: f64, duration_secs: f64) -> Self {
        let count = (duration_secs / SAMPLE_SECS).ceil() as usize + 2;
        let mut translations = Vec::with_capacity(count);
        let mut rotations: Vec<Quaternion<f64>> = Vec::with_capacity(count);
        for i in 0..count {
            let pose = trajectory.pose_at(stamp + i as f64 * SAMPLE_SECS);
            let mut q = *pose.rotation.quaternion();
            // Keep neighbours in the same hemisphere so interpolation takes the short way.
            if rotations.last().is_some_and(|prev| prev.dot(&q) < 0.0) {
                q = -q;
            }
            translations.push(pose.translation.vector);
            rotations.push(q);
        }
        Self {
            translations,
            rotations,
        }
    }

    /// `world_from_sensor` at `offset_secs` after the stamp (clamped to the sampled span).
    pub(crate) fn at(&self, offset_secs: f64) -> Pose {
        let u = (offset_secs / SAMPLE_SECS).max(0.0);
        let i = (u as usize).min(self.translations.len() - 2);
        let f = u - i as f64;
        if f == 0.0 {
            let rotation = UnitQuaternion::new_unchecked(self.rotations[i]);
            return Pose::from_parts(self.translations[i].into(), rotation);
        }
        let t = self.translations[i].lerp(&self.translations[i + 1], f);
        let q = self.rotations[i].lerp(&self.rotations[i + 1], f);
        Pose::from_parts(t.into(), UnitQuaternion::new_normalize(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolated_poses_match_the_trajectory_to_micrometres() {
        let trajectory = Trajectory::mav_flight("indoor", 0).unwrap();
        for stamp in [0.0, 3.5, 11.0, 20.0] {
            let sampler = PoseSampler::new(&trajectory, stamp, 0.5);
            for k in 0..997 {
                let offset = k as f64 * 0.5 / 997.0;
                let exact = trajectory.pose_at(stamp + offset);
                let error = exact.inverse() * sampler.at(offset);
                assert!(
                    error.translation.vector.norm() < 1e-6,
                    "t = {}",
                    stamp + offset
                );
                assert!(error.rotation.angle() < 1e-6, "t = {}", stamp + offset);
            }
        }
    }
}
