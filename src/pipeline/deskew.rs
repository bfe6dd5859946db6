//! Deskew: every point is moved into the sensor frame at the scan stamp with the motion over the
//! scan, `p₀ = sensor0_from_sensor(τ) · p(τ)`.
//!
//! The motion comes from the odometry prior (its samples interpolated in SE(3)) or, without one,
//! from constant velocity of the previous two estimates, or from the IMU (see
//! `src/pipeline/motion.rs`).

use glam::{Affine3A, Vec3A};
use nalgebra::Vector3;

use crate::math::{Pose, Twist, se3};
use crate::scan::{OdomSample, ScanPoint};

/// Resolution of the motion table: the motion is evaluated at this many instants over the scan
/// (1 ms for a 0.5 s scan) and each point takes the nearest one.
const TABLE_STEPS: usize = 512;

/// The sensor motion over one scan: `sensor0_from_sensor(τ)` for `τ ∈ [0, duration]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanMotion {
    duration_secs: f64,
    table: Vec<Pose>,
    /// `table` as `f32` SIMD transforms, for the per-point deskew.
    affine: Vec<Affine3A>,
}

/// `pose` as an `f32` SIMD affine transform (the per-point hot paths; estimation stays `f64`).
pub fn affine_of(pose: &Pose) -> Affine3A {
    let r = pose.rotation.to_rotation_matrix();
    let (m, t) = (r.matrix(), &pose.translation.vector);
    let col = |j: usize| Vec3A::new(m[(0, j)] as f32, m[(1, j)] as f32, m[(2, j)] as f32);
    let translation = Vec3A::new(t.x as f32, t.y as f32, t.z as f32);
    Affine3A::from_cols(col(0), col(1), col(2), translation)
}

impl ScanMotion {
    /// No motion (deskew off, or nothing known yet).
    pub fn identity() -> Self {
        Self {
            duration_secs: 0.0,
            table: vec![Pose::identity()],
            affine: vec![Affine3A::IDENTITY],
        }
    }

    /// Constant body velocity `xi_per_sec` (twist per second, body frame).
    pub fn constant_velocity(xi_per_sec: &Twist, duration_secs: f64) -> Self {
        Self::tabulate(duration_secs, |tau| se3::exp(&(xi_per_sec * tau)))
    }

    /// The odometry's relative motion from `stamp_secs` to `stamp_secs + τ`; `None` with fewer
    /// than two samples or non-increasing sample times.
    pub fn from_odometry(odom: &[OdomSample], stamp_secs: f64, duration_secs: f64) -> Option<Self> {
        let start = odometry_at(odom, stamp_secs)?;
        let start_inv = start.inverse();
        Some(Self::tabulate(duration_secs, |tau| {
            start_inv * odometry_at(odom, stamp_secs + tau).unwrap_or(start)
        }))
    }

    /// Translation and rotation given separately: `sensor0_from_sensor(τ) = (t(τ), R(τ))`.
    pub fn from_parts(
        duration_secs: f64,
        motion: impl Fn(f64) -> (Vector3<f64>, nalgebra::UnitQuaternion<f64>),
    ) -> Self {
        Self::tabulate(duration_secs, |tau| {
            let (t, r) = motion(tau);
            Pose::from_parts(t.into(), r)
        })
    }

    /// The instants `τ` at which the motion is tabulated over a scan of `duration_secs`
    /// (one, `0`, for a scan without duration).
    pub fn instants(duration_secs: f64) -> Vec<f64> {
        if !(duration_secs.is_finite() && duration_secs > 0.0) {
            return vec![0.0];
        }
        (0..=TABLE_STEPS)
            .map(|k| duration_secs * k as f64 / TABLE_STEPS as f64)
            .collect()
    }

    /// The motion tabulated at [`ScanMotion::instants`] of `duration_secs`; no motion when
    /// `table` does not have one pose per instant.
    pub fn from_table(duration_secs: f64, table: Vec<Pose>) -> Self {
        if table.len() != Self::instants(duration_secs).len() || table.len() == 1 {
            return Self::identity();
        }
        Self {
            duration_secs,
            affine: table.iter().map(affine_of).collect(),
            table,
        }
    }

    /// The same translation with the rotation `rotation(τ)` where it is known.
    pub fn with_rotation(
        &self,
        rotation: impl Fn(f64) -> Option<nalgebra::UnitQuaternion<f64>>,
    ) -> Self {
        let steps = self.table.len().saturating_sub(1).max(1) as f64;
        let table: Vec<Pose> = self
            .table
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let tau = self.duration_secs * k as f64 / steps;
                rotation(tau).map_or(*p, |r| Pose::from_parts(p.translation, r))
            })
            .collect();
        Self {
            duration_secs: self.duration_secs,
            affine: table.iter().map(affine_of).collect(),
            table,
        }
    }

    fn tabulate(duration_secs: f64, motion: impl Fn(f64) -> Pose) -> Self {
        if !(duration_secs.is_finite() && duration_secs > 0.0) {
            return Self::identity();
        }
        let table: Vec<Pose> = Self::instants(duration_secs)
            .into_iter()
            .map(motion)
            .collect();
        Self {
            duration_secs,
            affine: table.iter().map(affine_of).collect(),
            table,
        }
    }

    /// `sensor0_from_sensor(τ)` (nearest tabulated instant, clamped to the scan).
    pub fn at(&self, tau_secs: f64) -> &Pose {
        &self.table[self.index(tau_secs)]
    }

    /// The table entry nearest to `tau_secs`.
    #[inline]
    fn index(&self, tau_secs: f64) -> usize {
        if self.table.len() == 1 {
            return 0;
        }
        let k = (tau_secs / self.duration_secs * TABLE_STEPS as f64).round();
        k.clamp(0.0, TABLE_STEPS as f64) as usize
    }

    /// The motion over the whole scan, `sensor0_from_sensor(duration)`.
    pub fn end(&self) -> &Pose {
        self.table.last().expect("table is never empty")
    }

    /// The deskewed positions of `points`, in the sensor frame at the scan stamp.
    pub fn deskew(&self, points: &[ScanPoint]) -> Vec<Vector3<f64>> {
        points
            .iter()
            .map(|p| {
                let a = &self.affine[self.index(f64::from(p.time_offset_secs))];
                let (x, y, z) = (p.position.x, p.position.y, p.position.z);
                let q = a.transform_point3a(Vec3A::new(x, y, z));
                Vector3::new(f64::from(q.x), f64::from(q.y), f64::from(q.z))
            })
            .collect()
    }
}

/// `pose · p` for every point, as `f32` (the map's points).
pub fn transform_points(pose: &Pose, points: &[Vector3<f64>]) -> Vec<Vector3<f32>> {
    let a = affine_of(pose);
    points
        .iter()
        .map(|p| {
            let q = a.transform_point3a(Vec3A::new(p.x as f32, p.y as f32, p.z as f32));
            Vector3::new(q.x, q.y, q.z)
        })
        .collect()
}

/// `odom_from_sensor` at `t`, interpolated (or extrapolated at the ends) in SE(3).
pub fn odometry_at(odom: &[OdomSample], t: f64) -> Option<Pose> {
    if odom.len() < 2 || odom.windows(2).any(|w| w[1].stamp_secs <= w[0].stamp_secs) {
        return None;
    }
    let k = odom
        .partition_point(|s| s.stamp_secs <= t)
        .clamp(1, odom.len() - 1);
    let (a, b) = (&odom[k - 1], &odom[k]);
    let s = (t - a.stamp_secs) / (b.stamp_secs - a.stamp_secs);
    Some(se3::interpolate(
        &a.odom_from_sensor,
        &b.odom_from_sensor,
        s,
    ))
}

/// The body velocity (twist per second) between two poses `dt_secs` apart.
pub fn body_velocity(earlier: &Pose, later: &Pose, dt_secs: f64) -> Option<Twist> {
    (dt_secs.is_finite() && dt_secs > 0.0).then(|| se3::log(&(earlier.inverse() * later)) / dt_secs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn odom(t: f64, x: f64, yaw: f64) -> OdomSample {
        OdomSample {
            stamp_secs: t,
            odom_from_sensor: se3::exp(&Twist::new(x, 0.0, 0.0, 0.0, 0.0, yaw)),
        }
    }

    #[test]
    fn odometry_interpolates_and_extrapolates() {
        let samples = [
            odom(0.0, 0.0, 0.0),
            odom(1.0, 1.0, 0.0),
            odom(2.0, 3.0, 0.0),
        ];
        let mid = odometry_at(&samples, 0.5).unwrap();
        assert!((mid.translation.vector.x - 0.5).abs() < 1e-12);
        let beyond = odometry_at(&samples, 3.0).unwrap();
        assert!((beyond.translation.vector.x - 5.0).abs() < 1e-12);
        assert!(odometry_at(&samples[..1], 0.5).is_none());
        let unordered = [odom(1.0, 0.0, 0.0), odom(0.5, 0.0, 0.0)];
        assert!(odometry_at(&unordered, 0.7).is_none());
    }

    #[test]
    fn deskew_undoes_constant_velocity_motion() {
        // The sensor moves at 2 m/s along x and yaws at 1 rad/s; a static world point.
        let xi = Twist::new(2.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let world_point = Vector3::new(5.0, 1.0, 0.5);
        let points: Vec<ScanPoint> = (0..50)
            .map(|k| {
                let tau = k as f64 * 0.01;
                let sensor0_from_sensor = se3::exp(&(xi * tau));
                let p = sensor0_from_sensor.inverse() * Point3::from(world_point);
                ScanPoint {
                    time_offset_secs: tau as f32,
                    ..ScanPoint::at(p.x as f32, p.y as f32, p.z as f32)
                }
            })
            .collect();
        let motion = ScanMotion::constant_velocity(&xi, 0.49);
        for p in motion.deskew(&points) {
            assert!((p - world_point).norm() < 5e-3, "{p}");
        }
        let smeared = ScanMotion::identity().deskew(&points);
        assert!(smeared.iter().any(|p| (p - world_point).norm() > 0.5));
    }

    #[test]
    fn the_f32_transforms_match_the_f64_poses() {
        let pose = se3::exp(&Twist::new(120.0, -40.0, 3.0, 0.05, -0.02, 1.2));
        let points: Vec<Vector3<f64>> = (0..100)
            .map(|k| Vector3::new(k as f64 * 0.5 - 25.0, 10.0 - k as f64 * 0.1, 1.5))
            .collect();
        for (p, q) in points.iter().zip(transform_points(&pose, &points)) {
            let exact = (pose * Point3::from(*p)).coords;
            assert!(
                (q.cast::<f64>() - exact).norm() < 1e-4,
                "{q} against {exact}"
            );
        }
    }

    #[test]
    fn velocity_of_a_known_step() {
        let a = se3::exp(&Twist::new(1.0, 2.0, 0.0, 0.0, 0.0, 0.3));
        let step = se3::exp(&Twist::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.1));
        let v = body_velocity(&a, &(a * step), 0.5).unwrap();
        assert!((v - Twist::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.2)).norm() < 1e-12);
        assert!(body_velocity(&a, &a, 0.0).is_none());
    }
}
