//! The obstacle types of the detection experiment, placed at a horizontal distance along a
//! bearing from the sensor, standing on the ground plane `z = 0` of the simulated world.

use std::fmt;
use std::str::FromStr;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::sim::{Cylinder, OrientedBox, Shape, Sphere};

/// Leaves (clumps of leaves and twigs) of a tree crown: how many, and their radius (m). With
/// 1200 clumps of 5 cm in a crown of 1.5 m radius a beam through the crown's centre meets
/// `n · π r² · 2R ≈ 2.0` clumps on average (it passes untouched with probability e⁻² ≈ 14 %),
/// one along a chord a quarter of the radius deep about 1.3 (27 %): porous, as foliage is.
const CROWN_LEAVES: usize = 1200;
const LEAF_RADIUS_M: f64 = 0.05;
/// Crown radius and the height of its centre (m): 2.5–5.5 m above the ground.
const CROWN_RADIUS_M: f64 = 1.5;
const CROWN_CENTRE_M: f64 = 4.0;
/// The cable's radius (1 cm thick), length and height above the ground (m).
const CABLE_RADIUS_M: f64 = 0.005;
const CABLE_LENGTH_M: f64 = 20.0;
/// Poles stand this high (m).
const POLE_HEIGHT_M: f64 = 6.0;
/// The wall: thickness, width and height (m).
const WALL_SIZE_M: [f64; 3] = [0.2, 4.0, 4.0];

/// An obstacle type of the experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObstacleKind {
    /// A wall 4 m wide, 4 m high, 0.2 m thick, facing the sensor.
    Wall,
    /// A vertical pole of 10 cm diameter, 6 m high.
    Pole10cm,
    /// A vertical pole of 2 cm diameter, 6 m high.
    Pole2cm,
    /// A horizontal cable of 1 cm diameter, 20 m long, across the line of sight, 0.5 m above
    /// the sensor.
    Cable1cm,
    /// A tree crown without its trunk: 1200 clumps of leaves (spheres of 5 cm) scattered
    /// uniformly in a ball of 1.5 m radius whose centre is 4 m above the ground.
    TreeCrown,
    /// A standing person 1.71 m tall: two legs, a torso, two arms and a head.
    Person,
}

impl ObstacleKind {
    /// Every type, in the table's order.
    pub const ALL: [ObstacleKind; 6] = [
        Self::Wall,
        Self::Pole10cm,
        Self::Pole2cm,
        Self::Cable1cm,
        Self::TreeCrown,
        Self::Person,
    ];

    /// The name used in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Wall => "wall",
            Self::Pole10cm => "pole-10cm",
            Self::Pole2cm => "pole-2cm",
            Self::Cable1cm => "cable-1cm",
            Self::TreeCrown => "tree-crown",
            Self::Person => "person",
        }
    }

    /// The obstacle's shapes in the world for a sensor whose position seen from above is
    /// `sensor_xy`: its surface nearest to the sensor (seen from above) lies `distance_m`
    /// along the horizontal unit `bearing`. `sensor_z` is the sensor's height (the cable hangs
    /// 0.5 m above it); `seed` scatters the leaves of a crown.
    pub fn shapes(
        self,
        sensor_xy: Vector3<f64>,
        bearing: Vector3<f64>,
        distance_m: f64,
        sensor_z: f64,
        seed: u64,
    ) -> Vec<Shape> {
        let u = Vector3::new(bearing.x, bearing.y, 0.0).normalize();
        let across = Vector3::new(-u.y, u.x, 0.0);
        let foot = Vector3::new(sensor_xy.x, sensor_xy.y, 0.0) + u * distance_m;
        let yaw = u.y.atan2(u.x);
        match self {
            Self::Wall => {
                let size = Vector3::from(WALL_SIZE_M);
                let bottom = foot + u * (size.x / 2.0);
                vec![Shape::Box(OrientedBox::standing(bottom, size, yaw))]
            }
            Self::Pole10cm => vec![pole(foot, u, 0.05)],
            Self::Pole2cm => vec![pole(foot, u, 0.01)],
            Self::Cable1cm => {
                let centre = foot + u * CABLE_RADIUS_M + Vector3::z() * (sensor_z + 0.5);
                let half = across * (CABLE_LENGTH_M / 2.0);
                Cylinder::between(centre - half, centre + half, CABLE_RADIUS_M)
                    .map(Shape::Cylinder)
                    .into_iter()
                    .collect()
            }
            Self::TreeCrown => crown(foot + u * CROWN_RADIUS_M, seed),
            Self::Person => person(foot, u, across, yaw),
        }
    }
}

impl fmt::Display for ObstacleKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ObstacleKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let known: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                format!("unknown obstacle `{s}` (known: {})", known.join(", "))
            })
    }
}

fn pole(foot: Vector3<f64>, u: Vector3<f64>, radius: f64) -> Shape {
    Shape::Cylinder(Cylinder::vertical(foot + u * radius, radius, POLE_HEIGHT_M))
}

/// Leaves uniform in the crown's ball (rejection sampling), the ball's surface nearest the
/// sensor at the nominal distance.
fn crown(centre_xy: Vector3<f64>, seed: u64) -> Vec<Shape> {
    let centre = Vector3::new(centre_xy.x, centre_xy.y, CROWN_CENTRE_M);
    let reach = CROWN_RADIUS_M - LEAF_RADIUS_M;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut leaves = Vec::with_capacity(CROWN_LEAVES);
    while leaves.len() < CROWN_LEAVES {
        let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        if v.norm_squared() <= 1.0 {
            leaves.push(Shape::Sphere(Sphere {
                center: centre + v * reach,
                radius: LEAF_RADIUS_M,
            }));
        }
    }
    leaves
}

/// A person facing the sensor, the front of the torso at the nominal distance.
fn person(foot: Vector3<f64>, u: Vector3<f64>, across: Vector3<f64>, yaw: f64) -> Vec<Shape> {
    const TORSO_M: [f64; 3] = [0.25, 0.4, 0.6];
    let body = foot + u * (TORSO_M[0] / 2.0);
    let up = Vector3::z();
    let limb = |side: f64, offset: f64, radius: f64, from: f64, to: f64| {
        let at = body + across * (side * offset);
        Cylinder::between(at + up * from, at + up * to, radius).map(Shape::Cylinder)
    };
    let mut shapes: Vec<Shape> = [
        limb(1.0, 0.1, 0.08, 0.0, 0.85),
        limb(-1.0, 0.1, 0.08, 0.0, 0.85),
        limb(1.0, 0.25, 0.045, 0.8, 1.45),
        limb(-1.0, 0.25, 0.045, 0.8, 1.45),
    ]
    .into_iter()
    .flatten()
    .collect();
    let torso = OrientedBox::new(
        body + up * (0.85 + TORSO_M[2] / 2.0),
        Vector3::from(TORSO_M) / 2.0,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    shapes.push(Shape::Box(torso));
    shapes.push(Shape::Sphere(Sphere {
        center: body + up * 1.6,
        radius: 0.11,
    }));
    shapes
}

/// Distance (m) from `p` to the nearest of `shapes` (0 inside one; infinite for none).
pub fn distance_to(shapes: &[Shape], p: &Vector3<f64>) -> f64 {
    shapes
        .iter()
        .map(|s| s.distance_to(p))
        .fold(f64::INFINITY, f64::min)
}
