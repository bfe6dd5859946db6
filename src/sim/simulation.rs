//! The simulation: a scanner on a trajectory through a world, with an odometry prior.
//!
//! Every beam is cast from the ground-truth pose at its own time (exact to micrometres, see
//! `sampler.rs`), and its point is reported in the sensor frame of that instant, so a moving
//! platform's scans carry the same motion skew a real sensor's do.

use std::sync::Mutex;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::odometry::{OdometryModel, OdometryTrack};
use super::sampler::PoseSampler;
use super::scanner::{Beam, ScannerModel, beam_table, scan_rotation};
use super::trajectory::Trajectory;
use super::world::World;
use crate::math::Pose;
use crate::scan::{NoReturn, OdomSample, Scan, ScanPoint};

/// Intensity of a surface of reflectivity 1 hit head-on.
const FULL_INTENSITY: f64 = 255.0;
/// Range jump (m) between a beam and its footprint's edge that makes a depth edge.
const EDGE_JUMP_M: f64 = 0.1;

/// What one beam measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Measured {
    /// A return at `range` (m) of `intensity`.
    Return { range: f64, intensity: f32 },
    /// Nothing within the maximum range (or a dropout).
    NoReturn,
    /// A return closer than the minimum range (discarded).
    TooClose,
}

/// One simulated scan with its ground truth and the odometry samples during it.
#[derive(Clone, Debug, PartialEq)]
pub struct SimFrame {
    /// The scan, points in the sensor frame at their own instants.
    pub scan: Scan,
    /// True `world_from_sensor` at `scan.stamp_secs` (the first return).
    pub gt_world_from_sensor: Pose,
    /// When the scan's first beam fired (s): its stamp when the first beams return nothing is
    /// later. The lines of the same scan ([`Simulation::laser_inputs`]) start here.
    pub start_secs: f64,
    /// Odometry samples from the last one at or before the stamp to the first one at or after
    /// the scan's last beam.
    pub odom: Vec<OdomSample>,
}

/// A deterministic simulation: the same inputs and seed give the same frames.
#[derive(Debug)]
pub struct Simulation {
    world: World,
    scanner: ScannerModel,
    trajectory: Trajectory,
    odometry: OdometryModel,
    seed: u64,
    beams: Vec<Beam>,
    odom_track: Mutex<OdometryTrack>,
}

impl Simulation {
    /// A simulation of `scanner` moving along `trajectory` through `world`.
    pub fn new(
        world: World,
        scanner: ScannerModel,
        trajectory: Trajectory,
        odometry: OdometryModel,
        seed: u64,
    ) -> Self {
        Self {
            beams: beam_table(&scanner),
            odom_track: Mutex::new(OdometryTrack::new(odometry, seed)),
            world,
            scanner,
            trajectory,
            odometry,
            seed,
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The scanner model.
    pub fn scanner(&self) -> &ScannerModel {
        &self.scanner
    }

    /// The ground-truth trajectory.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The odometry model.
    pub fn odometry(&self) -> &OdometryModel {
        &self.odometry
    }

    /// Seconds from a scan's stamp to its last beam.
    pub fn scan_duration_secs(&self) -> f64 {
        self.beams.last().map_or(0.0, |b| b.time_offset_secs)
    }

    /// The consecutive scans of the first `seconds` (those that start and end within it),
    /// scan `k` at `k · scan_period`.
    pub fn frames(&self, seconds: f64) -> impl Iterator<Item = SimFrame> + '_ {
        let period = self.scanner.scan_period_secs();
        let count = ((seconds - self.scan_duration_secs()) / period + 1.0)
            .floor()
            .max(0.0);
        (0..count as u64).map(move |k| self.scan_at(k as f64 * period, k))
    }

    /// The scan whose first beam fires at `stamp` (s), with sequence number `seq`. Its noise
    /// depends on the seed, `seq` and `stamp`, so it is the same however scans are requested.
    ///
    /// The scan is stamped at its first *return*, as a driver stamps it and as a point file
    /// (which holds no no-returns) can tell it: when the first beams return nothing, the stamp
    /// is later than `stamp` by their time, and the ground-truth pose is taken there.
    pub fn scan_at(&self, stamp: f64, seq: u64) -> SimFrame {
        let mut scan = Scan {
            seq,
            stamp_secs: stamp,
            points: Vec::with_capacity(self.beams.len()),
            no_returns: Vec::new(),
        };
        self.measure_scan(stamp, seq, |beam, in_sensor, _, measured| {
            let time_offset_secs = beam.time_offset_secs as f32;
            match measured {
                Measured::Return { range, intensity } => scan.points.push(ScanPoint {
                    position: (in_sensor * range).cast::<f32>(),
                    time_offset_secs,
                    intensity,
                    ring: beam.ring,
                    beam: beam.index,
                }),
                Measured::NoReturn => scan.no_returns.push(NoReturn {
                    direction: in_sensor.cast::<f32>(),
                    time_offset_secs,
                }),
                Measured::TooClose => {}
            }
        });
        scan.rebase_on_first_return();
        SimFrame {
            start_secs: stamp,
            gt_world_from_sensor: self.trajectory.pose_at(scan.stamp_secs),
            odom: self.odom_samples(stamp, stamp + self.scan_duration_secs()),
            scan,
        }
    }

    /// Measures every beam of the scan starting at `stamp` in acquisition order, handing each
    /// beam, its direction in the sensor frame and its measurement to `out`. The scans and the
    /// 2D lines of the simulator are both made from it, so they hold the same measurements.
    pub(crate) fn measure_scan(
        &self,
        stamp: f64,
        seq: u64,
        mut out: impl FnMut(&Beam, &Vector3<f64>, &Pose, Measured),
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ stamp.to_bits().rotate_left(29));
        rng.set_stream(seq);
        let turn = scan_rotation(&self.scanner, stamp);
        let poses = PoseSampler::new(&self.trajectory, stamp, self.scan_duration_secs());
        let mut cached: Option<(f64, Pose)> = None;
        for beam in &self.beams {
            let pose = match cached {
                Some((t, pose)) if t == beam.time_offset_secs => pose,
                _ => {
                    let pose = poses.at(beam.time_offset_secs);
                    cached = Some((beam.time_offset_secs, pose));
                    pose
                }
            };
            let in_sensor = turn * beam.direction;
            let measured = self.measure(beam, &in_sensor, &pose, stamp, &mut rng);
            out(beam, &in_sensor, &pose, measured);
        }
    }

    /// Casts one beam (direction `in_sensor`) from `world_from_sensor`.
    fn measure(
        &self,
        beam: &Beam,
        in_sensor: &Vector3<f64>,
        world_from_sensor: &Pose,
        stamp: f64,
        rng: &mut ChaCha8Rng,
    ) -> Measured {
        let s = &self.scanner;
        // Draw the same random numbers for every beam, so a change of geometry does not shift
        // the noise of later beams (effects that are off draw nothing).
        let dropout = s.dropout_probability > 0.0 && rng.random::<f64>() < s.dropout_probability;
        let noise = gaussian(rng, s.range_noise_sigma_m);
        let (mixed, mix) = if s.mixed_pixel_probability > 0.0 {
            (
                rng.random::<f64>() < s.mixed_pixel_probability,
                rng.random::<f64>(),
            )
        } else {
            (false, 0.0)
        };
        let origin = world_from_sensor.translation.vector;
        let in_world = world_from_sensor.rotation * in_sensor;
        let time = stamp + beam.time_offset_secs;
        let hit = self
            .world
            .raycast_hit(&origin, &in_world, s.max_range_m, time);
        let Some(hit) = hit.filter(|_| !dropout) else {
            return Measured::NoReturn;
        };
        let mut range = hit.distance;
        if mixed {
            range = self.mixed_range(&origin, &in_world, range, mix, time);
        }
        range += noise;
        if range > s.max_range_m {
            Measured::NoReturn
        } else if range >= s.min_range_m {
            let incidence = hit.normal.dot(&in_world).abs();
            Measured::Return {
                range,
                intensity: (FULL_INTENSITY * hit.reflectivity as f64 * incidence) as f32,
            }
        } else {
            Measured::TooClose
        }
    }

    /// The range of the surface behind a depth edge inside the footprint of the beam from
    /// `world_from_sensor` along `in_sensor` that returned at `range`, if one is more than
    /// 10 cm behind it (the second echo of a multi-echo laser).
    pub(crate) fn echo_behind(
        &self,
        world_from_sensor: &Pose,
        in_sensor: &Vector3<f64>,
        range: f64,
        time: f64,
    ) -> Option<f64> {
        let origin = world_from_sensor.translation.vector;
        let dir = world_from_sensor.rotation * in_sensor;
        let side = dir
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let max = self.scanner.max_range_m;
        [1.0, -1.0]
            .iter()
            .filter_map(|s| {
                let edge = dir + side * (s * self.scanner.beam_divergence_rad);
                self.world.raycast(&origin, &edge, max, time)
            })
            .filter(|&behind| behind - range > EDGE_JUMP_M)
            .reduce(f64::max)
    }

    /// At a depth edge inside the beam footprint, a range between the two surfaces.
    fn mixed_range(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        range: f64,
        mix: f64,
        time: f64,
    ) -> f64 {
        let side = dir
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let edge_dir = dir + side * self.scanner.beam_divergence_rad;
        match self
            .world
            .raycast(origin, &edge_dir, self.scanner.max_range_m, time)
        {
            Some(edge) if (edge - range).abs() > EDGE_JUMP_M => range + mix * (edge - range),
            _ => range,
        }
    }

    /// Odometry samples covering `[from, to]`: from the last at or before `from` to the first
    /// at or after `to` (never before time 0).
    pub fn odom_samples(&self, from: f64, to: f64) -> Vec<OdomSample> {
        let rate = self.odometry.rate_hz;
        let first = (from * rate).floor().max(0.0) as usize;
        let last = ((to * rate).ceil().max(0.0) as usize).max(first);
        let mut track = self.odom_track.lock().unwrap_or_else(|e| e.into_inner());
        (first..=last)
            .map(|k| OdomSample {
                stamp_secs: k as f64 / rate,
                odom_from_sensor: track.sample(k, &self.trajectory),
            })
            .collect()
    }
}

/// A zero-mean Gaussian sample (0 when `sigma` is not positive).
fn gaussian(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    match Normal::new(0.0, sigma) {
        Ok(n) if sigma > 0.0 => n.sample(rng),
        _ => 0.0,
    }
}
