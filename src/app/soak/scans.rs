//! The soak test's scan source: a corridor world (floor, two walls, a pillar every 5 m) sampled
//! around a sensor driving along x at a constant speed, `points` returns a scan.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{OdomSample, Scan, ScanPoint};

/// Half-width of the corridor (m).
const HALF_WIDTH: f32 = 6.0;
/// Floor height below the sensor (m).
const FLOOR: f32 = -1.5;
/// Points are sampled within this distance along x (m).
const REACH: f32 = 30.0;

/// Makes the scans of a drive down the corridor.
pub struct ScanSource {
    rng: ChaCha8Rng,
    points: usize,
    speed_mps: f64,
}

impl ScanSource {
    /// `points` per scan, the sensor moving at `speed_mps`.
    pub fn new(points: usize, speed_mps: f64, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            points,
            speed_mps,
        }
    }

    /// The sensor pose at `stamp_secs` (world frame = odometry frame).
    pub fn pose(&self, stamp_secs: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.speed_mps * stamp_secs, 0.0, 0.0),
            UnitQuaternion::identity(),
        )
    }

    /// The odometry sample at `stamp_secs`.
    pub fn odom(&self, stamp_secs: f64) -> OdomSample {
        OdomSample {
            stamp_secs,
            odom_from_sensor: self.pose(stamp_secs),
        }
    }

    /// Scan `seq` taken at `stamp_secs`, points in the sensor frame.
    pub fn scan(&mut self, seq: u64, stamp_secs: f64) -> Scan {
        let x0 = (self.speed_mps * stamp_secs) as f32;
        let points = (0..self.points)
            .map(|i| {
                let world = self.world_point(x0);
                let mut p = ScanPoint::at(world.x - x0, world.y, world.z);
                p.time_offset_secs = 0.1 * i as f32 / self.points as f32;
                p.ring = (i % 64) as u16;
                p
            })
            .collect();
        Scan {
            seq,
            stamp_secs,
            points,
            no_returns: Vec::new(),
        }
    }

    fn world_point(&mut self, x0: f32) -> Vector3<f32> {
        let r = &mut self.rng;
        let x = x0 + r.random_range(-REACH..REACH);
        let noise = r.random_range(-0.01..0.01);
        match r.random_range(0..4) {
            0 => Vector3::new(x, r.random_range(-HALF_WIDTH..HALF_WIDTH), FLOOR + noise),
            1 => Vector3::new(x, -HALF_WIDTH + noise, r.random_range(FLOOR..3.0)),
            2 => Vector3::new(x, HALF_WIDTH + noise, r.random_range(FLOOR..3.0)),
            _ => {
                // A 0.4 m square pillar every 5 m, on the centre line of the left half.
                let px = (x / 5.0).round() * 5.0;
                let side = r.random_range(-0.2..0.2);
                let (dx, dy) = if r.random() { (side, 0.2) } else { (0.2, side) };
                let sign = if r.random() { 1.0 } else { -1.0 };
                Vector3::new(px + sign * dx, -3.0 + sign * dy, r.random_range(FLOOR..3.0))
            }
        }
    }
}
