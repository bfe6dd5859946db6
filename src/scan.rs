//! The domain type of one 3D scan, as every source (simulator, files, Zenoh, MCAP) delivers it.

use nalgebra::Vector3;

/// One measured return, in the sensor frame at the instant it was measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanPoint {
    /// Position in the sensor frame (m), measured at `stamp + time_offset_secs`.
    pub position: Vector3<f32>,
    /// Seconds since the scan's `stamp` (≥ 0).
    pub time_offset_secs: f32,
    /// Return intensity as the sensor reports it (unitless; 0 when unknown).
    pub intensity: f32,
    /// Scan line: the ring of a multi-beam lidar, the line index of a rotating 2D scanner.
    pub ring: u16,
    /// Beam within its line: the beam index of a rotating 2D scanner's line (with `ring`, the
    /// point's place in the scan's topology); 0 when the source does not say.
    pub beam: u16,
}

/// A beam that returned nothing (sky, or beyond range): its direction clears free space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoReturn {
    /// Unit direction in the sensor frame at the instant of the beam.
    pub direction: Vector3<f32>,
    /// Seconds since the scan's `stamp` (≥ 0).
    pub time_offset_secs: f32,
}

/// One 3D scan: points in acquisition order (line by line), each with its own time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// Sequence number from the source (monotonic per source).
    pub seq: u64,
    /// Time of the first point (s, any fixed epoch; UNIX time for real sensors).
    pub stamp_secs: f64,
    /// Returns in acquisition order.
    pub points: Vec<ScanPoint>,
    /// Beams without a return, for free-space clearing (may be empty).
    pub no_returns: Vec<NoReturn>,
}

impl ScanPoint {
    /// A point with no intensity, ring 0, measured at the scan stamp.
    pub fn at(x: f32, y: f32, z: f32) -> Self {
        Self {
            position: Vector3::new(x, y, z),
            time_offset_secs: 0.0,
            intensity: 0.0,
            ring: 0,
            beam: 0,
        }
    }

    /// `true` when all coordinates and the time are finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|c| c.is_finite()) && self.time_offset_secs.is_finite()
    }
}

impl Scan {
    /// A scan of points measured all at `stamp_secs` (no motion during the scan).
    pub fn from_positions(
        seq: u64,
        stamp_secs: f64,
        positions: impl IntoIterator<Item = Vector3<f32>>,
    ) -> Self {
        let points = positions
            .into_iter()
            .map(|position| ScanPoint {
                position,
                time_offset_secs: 0.0,
                intensity: 0.0,
                ring: 0,
                beam: 0,
            })
            .collect();
        Self {
            seq,
            stamp_secs,
            points,
            no_returns: Vec::new(),
        }
    }

    /// Seconds from the first to the last measurement (0 for an empty scan).
    pub fn duration_secs(&self) -> f32 {
        self.points
            .iter()
            .map(|p| p.time_offset_secs)
            .fold(0.0, f32::max)
    }

    /// Moves the stamp to the first return, so that the earliest point has offset 0: the
    /// convention of every scan egomap makes (simulated or assembled from lines) and of files
    /// whose points carry absolute times. Clearing rays measured before the first return keep
    /// offset 0. A scan without returns, or already stamped so, is left as it is.
    pub fn rebase_on_first_return(&mut self) {
        let first = self
            .points
            .iter()
            .map(|p| p.time_offset_secs)
            .fold(f32::INFINITY, f32::min);
        if !(first.is_finite() && first > 0.0) {
            return;
        }
        self.stamp_secs += f64::from(first);
        for p in &mut self.points {
            p.time_offset_secs -= first;
        }
        for n in &mut self.no_returns {
            n.time_offset_secs = (n.time_offset_secs - first).max(0.0);
        }
    }
}

/// One sample of an odometry source (visual odometry, wheel odometry, IMU integration): the
/// sensor pose in the odometry's own drifting frame. Only its motion between samples is used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdomSample {
    /// Time of the sample (s, the same epoch as [`Scan::stamp_secs`]).
    pub stamp_secs: f64,
    /// `odom_from_sensor` at that time.
    pub odom_from_sensor: crate::math::Pose,
}

impl OdomSample {
    /// `true` when the stamp and every pose component are finite.
    pub fn is_finite(&self) -> bool {
        let pose = &self.odom_from_sensor;
        self.stamp_secs.is_finite()
            && pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite())
    }
}

/// One sample of an inertial measurement unit, in the IMU's own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Time of the sample (s, the same epoch as [`Scan::stamp_secs`]).
    pub stamp_secs: f64,
    /// Angular velocity (rad/s).
    pub angular_velocity: nalgebra::Vector3<f64>,
    /// Specific force (m/s², gravity included: ≈ +9.81 up at rest).
    pub linear_acceleration: nalgebra::Vector3<f64>,
}

impl ImuSample {
    /// `true` when the stamp and every component are finite.
    pub fn is_finite(&self) -> bool {
        self.stamp_secs.is_finite()
            && self.angular_velocity.iter().all(|v| v.is_finite())
            && self.linear_acceleration.iter().all(|v| v.is_finite())
    }
}
