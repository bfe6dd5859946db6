//! One trial: a world with one obstacle, a hovering or passing MAV, the real pipeline, and
//! what the map says about the obstacle after each checkpoint.

use std::f64::consts::TAU;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::obstacles::{ObstacleKind, distance_to};
use super::{CHECKPOINT_SCANS, DetectionOptions, Motion};
use crate::app::RunError;
use crate::map::MapView;
use crate::math::grid::cell_centre;
use crate::math::{Pose, Twist};
use crate::pipeline::LocalMapper;
use crate::sim::World;
use crate::sim::{
    BeamPattern, OdometryModel, OrientedBox, Plane, ScannerKind, ScannerModel, Shape, Simulation,
    Trajectory,
};

/// Cells reaching below this height (m above the true ground) belong to the ground: its
/// points (σ 1.5 cm) and a map tilted by the hover's wobble stay below it.
pub(super) const GROUND_BAND_TOP_M: f64 = 0.15;
/// Landmarks: three walls (6 m wide, 5 m high, 0.3 m thick, facing the MAV) 12 m from the
/// MAV's hover (or abeam) point at 100°, 180° and 260° from the obstacle's bearing, so that
/// registration has surfaces facing three directions far from the obstacle (the ground alone
/// leaves x, y and yaw unconstrained; with pillars of 0.8 m instead, too thin at 12 m for the
/// 9° lines, registration erred by 0.2–0.5 m within 3 s of hovering in 3 of 8 trials traced).
const LANDMARK_RANGE_M: f64 = 12.0;
const LANDMARK_BEARINGS_DEG: [f64; 3] = [100.0, 180.0, 260.0];
const LANDMARK_SIZE_M: [f64; 3] = [0.3, 6.0, 5.0];
/// Hover bearings lie within this of the heading (rad): the laser's 270° field of view turned
/// about the forward axis leaves a cone of 45° half-angle behind the MAV unseen, and an
/// obstacle at 120° is still wholly outside it.
const HOVER_BEARING_MAX_RAD: f64 = 120.0 * std::f64::consts::PI / 180.0;
/// Hover wobble: position (m) and attitude (rad) amplitudes.
const HOVER_WOBBLE_M: f64 = 0.03;
const HOVER_WOBBLE_RAD: f64 = 0.005;

/// What the map says about the obstacle at one checkpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sighting {
    /// An occupied cell lies within one cell edge of the obstacle.
    pub detected: bool,
    /// Of the obstacle's cells, the one nearest to the sensor: the distance (m) from its centre
    /// to the true obstacle (0 inside the solid); `None` when not detected.
    pub centre_error_m: Option<f64>,
    /// The sensor's distance to that cell's cube minus its true distance to the obstacle (m;
    /// negative: the map puts the obstacle closer than it is).
    pub range_error_m: Option<f64>,
    /// The edge (m) of that cell's level.
    pub cell_m: Option<f64>,
    /// Occupied cells neither ground nor within one edge of the obstacle or a landmark (smear,
    /// noise).
    pub spurious_cells: usize,
    /// Distance (m) between the estimated and the true sensor position at the last scan the
    /// pipeline accepted (both relative to the first scan's pose, the map's world frame).
    pub pose_error_m: f64,
}

/// One trial's outcome: a sighting per checkpoint, and the scans the pipeline refused.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialResult {
    /// The obstacle.
    pub kind: ObstacleKind,
    /// Nominal horizontal distance (m).
    pub distance_m: f64,
    /// Hovering or passing.
    pub motion: Motion,
    /// Trial index within its cell of the table.
    pub trial: usize,
    /// One per [`CHECKPOINT_SCANS`] entry.
    pub sightings: Vec<Sighting>,
    /// Scans the pipeline refused (not inserted).
    pub scans_refused: usize,
}

/// The placement of a trial, drawn from its seed.
struct Setup {
    world: World,
    trajectory: Trajectory,
    obstacle: Vec<Shape>,
    landmarks: Vec<Shape>,
    start_secs: f64,
}

fn setup(
    kind: ObstacleKind,
    distance_m: f64,
    motion: Motion,
    options: &DetectionOptions,
    seed: u64,
) -> Setup {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let heading = rng.random::<f64>() * TAU;
    let bearing_angle = heading + rng.random_range(-HOVER_BEARING_MAX_RAD..HOVER_BEARING_MAX_RAD);
    // The rotator's phase at the first scan (the simulator turns it with absolute time).
    let start_secs = rng.random::<f64>() * 0.5;
    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let z = options.altitude_m;
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading);
    let forward = yaw * Vector3::x();
    let (sensor_xy, bearing, trajectory) = match motion {
        Motion::Hover => {
            let centre = Pose::from_parts(Vector3::new(0.0, 0.0, z).into(), yaw);
            let bearing = Vector3::new(bearing_angle.cos(), bearing_angle.sin(), 0.0);
            let hover = Trajectory::hover(centre, HOVER_WOBBLE_M, HOVER_WOBBLE_RAD, seed);
            (Vector3::zeros(), bearing, hover)
        }
        Motion::Passing => {
            // Abeam of the obstacle (closest approach) in the middle of the trial.
            let abeam_secs = start_secs + options.duration_secs() / 2.0;
            let start = Vector3::new(0.0, 0.0, z) - forward * (options.speed_mps * abeam_secs);
            let start = Pose::from_parts(start.into(), yaw);
            let twist = Twist::new(options.speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0);
            let bearing = Vector3::new(-forward.y, forward.x, 0.0) * side;
            (
                Vector3::zeros(),
                bearing,
                Trajectory::constant_velocity(start, twist),
            )
        }
    };
    let obstacle = kind.shapes(sensor_xy, bearing, distance_m, z, seed ^ 0x5eed);
    let landmarks = if options.landmarks {
        landmarks(sensor_xy, bearing)
    } else {
        Vec::new()
    };
    let ground = Shape::Plane(Plane::new(Vector3::z(), Vector3::zeros()));
    let world = World::from_shapes(
        kind.name(),
        std::iter::once(ground).chain(obstacle.iter().chain(&landmarks).copied()),
    );
    Setup {
        world,
        trajectory,
        obstacle,
        landmarks,
        start_secs,
    }
}

fn landmarks(centre: Vector3<f64>, bearing: Vector3<f64>) -> Vec<Shape> {
    let base = bearing.y.atan2(bearing.x);
    LANDMARK_BEARINGS_DEG
        .iter()
        .map(|deg| {
            let angle = base + deg.to_radians();
            let at = centre + Vector3::new(angle.cos(), angle.sin(), 0.0) * LANDMARK_RANGE_M;
            let bottom = Vector3::new(at.x, at.y, 0.0);
            Shape::Box(OrientedBox::standing(
                bottom,
                Vector3::from(LANDMARK_SIZE_M),
                angle,
            ))
        })
        .collect()
}

/// Runs one trial: the scans of `options.duration_secs()` through a fresh [`LocalMapper`]
/// with the options' configuration and the drifting odometry prior, the map examined after
/// each checkpoint. Options that [`DetectionOptions::validate`] refuses are an error.
pub fn run_trial(
    kind: ObstacleKind,
    distance_m: f64,
    motion: Motion,
    trial: usize,
    options: &DetectionOptions,
) -> Result<TrialResult, RunError> {
    options.validate()?;
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(RunError::BadInput(format!(
            "detection trial: distance {distance_m} m is not positive"
        )));
    }
    let seed = trial_seed(options.seed, kind, distance_m, motion, trial);
    let s = setup(kind, distance_m, motion, options, seed);
    let mut scanner = ScannerModel::new(ScannerKind::Rotating2d);
    if let BeamPattern::Rotating2d(p) = &mut scanner.pattern {
        p.rotation_hz = options.rotator_hz;
    }
    let sim = Simulation::new(
        s.world,
        scanner,
        s.trajectory,
        OdometryModel::default(),
        seed,
    );
    let period = sim.scanner().scan_period_secs();
    let mut mapper = if options.registration {
        LocalMapper::new(&options.config)
    } else {
        LocalMapper::odometry_only(&options.config)
    };
    let mut world_from_map = None;
    // The last accepted scan: its estimate and its true pose.
    let mut accepted: Option<(Pose, Pose)> = None;
    let mut sightings = Vec::with_capacity(CHECKPOINT_SCANS.len());
    let mut scans_refused = 0;
    let last = CHECKPOINT_SCANS.iter().copied().max().unwrap_or(0);
    for k in 0..last {
        let frame = sim.scan_at(s.start_secs + k as f64 * period, k as u64);
        match mapper.process(&frame.scan, &frame.odom) {
            Ok(e) => {
                // The registering mapper's world is the sensor at its first scan; the
                // odometry-only mapper's is the odometry frame, which the simulator starts at
                // the true pose at time 0 (the simulated world).
                world_from_map.get_or_insert(if options.registration {
                    frame.gt_world_from_sensor
                } else {
                    Pose::identity()
                });
                accepted = Some((e.world_from_sensor, frame.gt_world_from_sensor));
            }
            Err(error) => {
                tracing::debug!("{kind} at {distance_m} m, trial {trial}: {error}");
                scans_refused += 1;
            }
        }
        if CHECKPOINT_SCANS.contains(&(k + 1)) {
            let truth = frame.gt_world_from_sensor;
            let origin = world_from_map.unwrap_or(truth);
            let pose_error_m = accepted.map_or(0.0, |(estimate, true_pose)| {
                ((origin.inverse() * true_pose).translation.vector - estimate.translation.vector)
                    .norm()
            });
            let look = Look {
                view: &mapper.map().view(),
                world_from_map: &origin,
                sensor_in_world: truth.translation.vector,
                obstacle: &s.obstacle,
                landmarks: &s.landmarks,
                cell_sizes: &(0..mapper.map().num_levels())
                    .map(|l| mapper.map().cell_size(l))
                    .collect::<Vec<_>>(),
            };
            sightings.push(look.sighting(pose_error_m));
        }
    }
    Ok(TrialResult {
        kind,
        distance_m,
        motion,
        trial,
        sightings,
        scans_refused,
    })
}

/// A seed per trial, the same whichever other trials run.
fn trial_seed(base: u64, kind: ObstacleKind, distance_m: f64, motion: Motion, trial: usize) -> u64 {
    let mut h = base ^ 0x9e37_79b9_7f4a_7c15;
    for v in [
        kind as u64,
        distance_m.to_bits(),
        motion as u64,
        trial as u64,
    ] {
        h = (h ^ v).wrapping_mul(0x0100_0000_01b3).rotate_left(23);
    }
    h
}

/// The map at a checkpoint, with what is needed to compare it with the truth.
struct Look<'a> {
    view: &'a MapView,
    world_from_map: &'a Pose,
    sensor_in_world: Vector3<f64>,
    obstacle: &'a [Shape],
    landmarks: &'a [Shape],
    cell_sizes: &'a [f64],
}

impl Look<'_> {
    /// Every occupied cell as its level answers for it (the finest window holding it), sorted
    /// into ground, obstacle (centre within one edge of the obstacle) and spurious.
    fn sighting(&self, pose_error_m: f64) -> Sighting {
        let sensor_in_map =
            self.world_from_map.inverse() * nalgebra::Point3::from(self.sensor_in_world);
        let true_range = distance_to(self.obstacle, &self.sensor_in_world);
        let mut spurious_cells = 0;
        // (range to the cube, centre error, edge) of the obstacle cell nearest the sensor.
        let mut nearest: Option<(f64, f64, f64)> = None;
        for (level, &edge) in self.cell_sizes.iter().enumerate() {
            for (key, _) in self.view.occupied_on_level(level) {
                let centre_in_map = cell_centre(key, edge);
                let centre = self.world_from_map * nalgebra::Point3::from(centre_in_map);
                if centre.z - edge / 2.0 <= GROUND_BAND_TOP_M {
                    continue;
                }
                let error = distance_to(self.obstacle, &centre.coords);
                if error > edge && distance_to(self.landmarks, &centre.coords) <= edge {
                    continue;
                }
                if error > edge {
                    spurious_cells += 1;
                    continue;
                }
                let half = Vector3::repeat(edge / 2.0);
                let closest = (sensor_in_map.coords)
                    .sup(&(centre_in_map - half))
                    .inf(&(centre_in_map + half));
                let range = (closest - sensor_in_map.coords).norm();
                if nearest.is_none_or(|(r, _, _)| range < r) {
                    nearest = Some((range, error, edge));
                }
            }
        }
        Sighting {
            detected: nearest.is_some(),
            centre_error_m: nearest.map(|n| n.1),
            range_error_m: nearest.map(|n| n.0 - true_range),
            cell_m: nearest.map(|n| n.2),
            spurious_cells,
            pose_error_m,
        }
    }
}
