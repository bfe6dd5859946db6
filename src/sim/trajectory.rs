//! Ground-truth trajectories: `world_from_sensor` at any time, smooth, inside free space.

use nalgebra::{UnitQuaternion, Vector3};

use super::SimError;
use super::flight::{FlightPlan, Waypoint, flight_pose, flight_spline};
use super::paths;
use super::spline::PeriodicSpline;
use super::world::World;
use super::worlds::outdoor_terrain;
use crate::math::{Pose, Twist, se3};

/// Car geometry for terrain following (m): wheelbase, track, lidar height above the ground.
const WHEELBASE_M: f64 = 2.7;
const TRACK_M: f64 = 1.6;
const SENSOR_HEIGHT_M: f64 = 1.9;

/// A sensor trajectory with ground truth at any time. Flights and drives are closed loops
/// that repeat, so any duration is valid.
#[derive(Clone, Debug)]
pub struct Trajectory {
    kind: Kind,
}

#[derive(Clone, Debug)]
enum Kind {
    Stationary(Pose),
    ConstantVelocity {
        start: Pose,
        body_twist: Twist,
    },
    Flight(PeriodicSpline),
    Hover {
        centre: Pose,
        jitter: HoverJitter,
    },
    Drive {
        path: PeriodicSpline,
        terrain: Box<World>,
    },
}

impl Trajectory {
    /// A sensor that never moves.
    pub fn stationary(world_from_sensor: Pose) -> Self {
        Self {
            kind: Kind::Stationary(world_from_sensor),
        }
    }

    /// `pose(t) = start · exp(t · body_twist)`: constant velocity in the sensor frame
    /// (twist order as in [`crate::math::se3`]: translation, then rotation, per second).
    pub fn constant_velocity(start: Pose, body_twist: Twist) -> Self {
        Self {
            kind: Kind::ConstantVelocity { start, body_twist },
        }
    }

    /// A multicopter hovering at `centre`: `pose(t) = centre · exp(δ(t))`, each of the six
    /// twist components of `δ` a sine of its own frequency (0.2–0.7 Hz) and a phase drawn from
    /// `seed`, with amplitude `translation_m` (x, y, z) and `rotation_rad` (roll, pitch, yaw),
    /// as a position-holding multicopter wobbles.
    pub fn hover(centre: Pose, translation_m: f64, rotation_rad: f64, seed: u64) -> Self {
        Self {
            kind: Kind::Hover {
                centre,
                jitter: HoverJitter::new(translation_m, rotation_rad, seed),
            },
        }
    }

    /// A multicopter flight through the named world (`"indoor"`, `"outdoor"`, `"mixed"`,
    /// `"identical_rooms"`):
    /// a closed loop through doors (indoors) with hovering, yaw rates up to 90°/s and the tilt
    /// a multicopter needs for its accelerations. `seed` varies the path by a few centimetres
    /// (indoors) to decimetres (outdoors).
    pub fn mav_flight(world_name: &str, seed: u64) -> Result<Self, SimError> {
        let (waypoints, plan): (Vec<Waypoint>, FlightPlan) = match world_name {
            "indoor" => paths::indoor_flight(),
            "outdoor" => paths::outdoor_flight(),
            "mixed" => paths::mixed_flight(),
            "identical_rooms" => paths::identical_rooms_flight(),
            other => return Err(SimError::UnknownWorld(other.to_owned())),
        };
        Ok(Self {
            kind: Kind::Flight(flight_spline(&waypoints, &plan, seed)),
        })
    }

    /// A car driving the road loop of the outdoor world at about 5 m/s, its lidar 1.9 m above
    /// the ground, pitching and rolling with the terrain under its wheels.
    pub fn ground_vehicle(seed: u64) -> Self {
        let (waypoints, plan) = paths::road_loop();
        let terrain = World::from_parts(
            "terrain",
            outdoor_terrain().into_iter().map(|s| (s, 0.0, true)),
        );
        Self {
            kind: Kind::Drive {
                path: flight_spline(&waypoints, &plan, seed),
                terrain: Box::new(terrain),
            },
        }
    }

    /// Duration of one loop (s), after which the motion repeats; `None` for the open-ended
    /// stationary and constant-velocity trajectories.
    pub fn period_secs(&self) -> Option<f64> {
        match &self.kind {
            Kind::Flight(s) | Kind::Drive { path: s, .. } => Some(s.period_secs()),
            _ => None,
        }
    }

    /// Ground truth `world_from_sensor` at time `t` (s).
    pub fn pose_at(&self, t: f64) -> Pose {
        match &self.kind {
            Kind::Stationary(pose) => *pose,
            Kind::ConstantVelocity { start, body_twist } => start * se3::exp(&(body_twist * t)),
            Kind::Flight(spline) => flight_pose(spline, t),
            Kind::Hover { centre, jitter } => centre * se3::exp(&jitter.at(t)),
            Kind::Drive { path, terrain } => drive_pose(path, terrain, t),
        }
    }
}

/// Per twist component (translation x y z, rotation x y z): amplitude, angular frequency
/// (rad/s) and phase (rad) of the hover wobble.
#[derive(Clone, Debug)]
struct HoverJitter {
    amplitude: [f64; 6],
    omega: [f64; 6],
    phase: [f64; 6],
}

impl HoverJitter {
    /// Frequencies (Hz) of the six components: distinct and not multiples of each other, so the
    /// wobble does not repeat within a trial.
    const FREQUENCIES_HZ: [f64; 6] = [0.23, 0.31, 0.41, 0.53, 0.61, 0.67];

    fn new(translation_m: f64, rotation_rad: f64, seed: u64) -> Self {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let amplitude = std::array::from_fn(|k| if k < 3 { translation_m } else { rotation_rad });
        Self {
            amplitude,
            omega: Self::FREQUENCIES_HZ.map(|f| std::f64::consts::TAU * f),
            phase: std::array::from_fn(|_| rng.random::<f64>() * std::f64::consts::TAU),
        }
    }

    fn at(&self, t: f64) -> Twist {
        Twist::from_fn(|k, _| self.amplitude[k] * (self.omega[k] * t + self.phase[k]).sin())
    }
}

/// A car on the path at time `t`: heading along its velocity, height, pitch and roll from the
/// ground under its four wheels.
fn drive_pose(path: &PeriodicSpline, terrain: &World, t: f64) -> Pose {
    let s = path.sample(t);
    let yaw = s.velocity.y.atan2(s.velocity.x);
    let (forward, left) = (
        Vector3::new(yaw.cos(), yaw.sin(), 0.0),
        Vector3::new(-yaw.sin(), yaw.cos(), 0.0),
    );
    let centre = Vector3::new(s.value.x, s.value.y, 0.0);
    let height = |dx: f64, dy: f64| {
        let p = centre + forward * dx + left * dy;
        terrain.ground_height(p.x, p.y).unwrap_or(0.0)
    };
    let (fl, fr) = (
        height(WHEELBASE_M / 2.0, TRACK_M / 2.0),
        height(WHEELBASE_M / 2.0, -TRACK_M / 2.0),
    );
    let (rl, rr) = (
        height(-WHEELBASE_M / 2.0, TRACK_M / 2.0),
        height(-WHEELBASE_M / 2.0, -TRACK_M / 2.0),
    );
    let pitch = -(((fl + fr) - (rl + rr)) / 2.0).atan2(WHEELBASE_M);
    let roll = (((fl + rl) - (fr + rr)) / 2.0).atan2(TRACK_M);
    let rotation = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let ground = centre + Vector3::new(0.0, 0.0, (fl + fr + rl + rr) / 4.0);
    let position = ground + rotation * Vector3::new(0.0, 0.0, SENSOR_HEIGHT_M);
    Pose::from_parts(position.into(), rotation)
}
