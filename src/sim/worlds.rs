//! The built-in worlds. Coordinates in metres, z up, the ground at z = 0 unless on a slope.
//!
//! - `indoor`: one storey (20 m × 12 m × 3 m) of four furnished rooms off a corridor, with doors,
//!   pillars, stairs, a ramp, tables, shelves and crates.
//! - `outdoor`: sloped ground (a hill the road crosses), buildings (axis-aligned and rotated),
//!   trees (trunk cylinders with sphere crowns), street poles, parked cars and a fence, around a
//!   48 m × 44 m road loop.
//! - `mixed`: the indoor storey standing in a yard (trees, poles, sheds, a garage, a ramp, a
//!   garden wall), doors open at both corridor ends.
//! - `identical_rooms`: a closed corridor (24 m × 1.8 m) between two rows of six identical
//!   furnished rooms (4 m × 3.9 m), every room's door and furniture at the same place in it:
//!   the seed's self-similar "parallel aisles", where a loop closure can match the wrong room.

use nalgebra::{UnitQuaternion, Vector3};

use super::shape::{Cylinder, OrientedBox, Plane, Shape, Sphere};
use super::world::{MovingObstacle, World};

const WALL: f32 = 0.6;
const FLOOR: f32 = 0.3;
const WOOD: f32 = 0.45;
const METAL: f32 = 0.8;
const BARK: f32 = 0.3;
const LEAVES: f32 = 0.2;
const CLOTH: f32 = 0.35;

/// Ceiling height of the indoor storey (m).
pub(crate) const STOREY_HEIGHT_M: f64 = 3.0;
/// Door opening height (m).
pub(crate) const DOOR_HEIGHT_M: f64 = 2.2;
const WALL_M: f64 = 0.2;

/// The parts of a world under construction: `(shape, reflectivity, is_ground)`.
#[derive(Default)]
struct Parts(Vec<(Shape, f32, bool)>);

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

impl Parts {
    fn add(&mut self, shape: Shape, reflectivity: f32) {
        self.0.push((shape, reflectivity, false));
    }

    fn ground(&mut self, shape: Shape) {
        self.0.push((shape, FLOOR, true));
    }

    fn aabb(&mut self, min: [f64; 3], max: [f64; 3], reflectivity: f32) {
        let b = OrientedBox::axis_aligned(min.into(), max.into());
        self.add(Shape::Box(b), reflectivity);
    }

    fn standing(&mut self, bottom: [f64; 3], size: [f64; 3], yaw: f64, reflectivity: f32) {
        let b = OrientedBox::standing(bottom.into(), size.into(), yaw);
        self.add(Shape::Box(b), reflectivity);
    }

    fn cylinder(&mut self, x: f64, y: f64, radius: f64, height: f64, reflectivity: f32) {
        let c = Cylinder::vertical(v(x, y, 0.0), radius, height);
        self.add(Shape::Cylinder(c), reflectivity);
    }

    fn sphere(&mut self, center: [f64; 3], radius: f64, reflectivity: f32) {
        let s = Sphere {
            center: center.into(),
            radius,
        };
        self.add(Shape::Sphere(s), reflectivity);
    }

    /// A slab whose top face slopes along x from `(x0, z0)` to `(x1, z1)` over `y0..y1`.
    fn ramp(&mut self, x: [f64; 2], y: [f64; 2], z: [f64; 2], thickness: f64) -> Shape {
        let (dx, dz) = (x[1] - x[0], z[1] - z[0]);
        let angle = dz.atan2(dx);
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -angle);
        let top_center = v(
            (x[0] + x[1]) / 2.0,
            (y[0] + y[1]) / 2.0,
            (z[0] + z[1]) / 2.0,
        );
        let center = top_center - rotation * Vector3::z() * (thickness / 2.0);
        let half = v(dx.hypot(dz) / 2.0, (y[1] - y[0]) / 2.0, thickness / 2.0);
        Shape::Box(OrientedBox::new(center, half, rotation))
    }

    fn tree(&mut self, x: f64, y: f64, trunk_height: f64, crown_radius: f64) {
        self.cylinder(x, y, 0.18, trunk_height + crown_radius * 0.5, BARK);
        self.sphere([x, y, trunk_height + crown_radius], crown_radius, LEAVES);
    }

    fn pole(&mut self, x: f64, y: f64, height: f64) {
        self.cylinder(x, y, 0.08, height, METAL);
        self.aabb(
            [x - 0.15, y - 0.15, height],
            [x + 0.15, y + 0.15, height + 0.2],
            METAL,
        );
    }

    fn flat_ground(&mut self) {
        self.ground(Shape::Plane(Plane::new(Vector3::z(), Vector3::zeros())));
    }

    fn build(self, name: &str) -> World {
        World::from_parts(name, self.0)
    }
}

/// A wall along x (`along` = x range, `across` = y range), or along y when `along_x` is false,
/// full height, with door openings `(from, to)` along it and lintels above them.
fn wall(parts: &mut Parts, along_x: bool, along: [f64; 2], across: [f64; 2], doors: &[[f64; 2]]) {
    let mut piece = |a: [f64; 2], z: [f64; 2]| {
        let (min, max) = if along_x {
            ([a[0], across[0], z[0]], [a[1], across[1], z[1]])
        } else {
            ([across[0], a[0], z[0]], [across[1], a[1], z[1]])
        };
        parts.aabb(min, max, WALL);
    };
    let mut from = along[0];
    for door in doors {
        piece([from, door[0]], [0.0, STOREY_HEIGHT_M]);
        piece(*door, [DOOR_HEIGHT_M, STOREY_HEIGHT_M]);
        from = door[1];
    }
    piece([from, along[1]], [0.0, STOREY_HEIGHT_M]);
}

/// The storey's shell: outer walls (doors at both corridor ends), corridor walls, room walls,
/// ceiling. Footprint x 0..20, y 0..12; corridor y 5.1..6.9.
fn storey_shell(p: &mut Parts) {
    let (t, h) = (WALL_M, STOREY_HEIGHT_M);
    wall(p, true, [0.0, 20.0], [0.0, t], &[]);
    wall(p, true, [0.0, 20.0], [12.0 - t, 12.0], &[]);
    wall(p, false, [t, 12.0 - t], [0.0, t], &[[5.4, 6.6]]);
    wall(p, false, [t, 12.0 - t], [20.0 - t, 20.0], &[[5.4, 6.6]]);
    wall(
        p,
        true,
        [t, 20.0 - t],
        [4.9, 5.1],
        &[[3.4, 4.6], [13.4, 14.6]],
    );
    wall(
        p,
        true,
        [t, 20.0 - t],
        [6.9, 7.1],
        &[[4.4, 5.6], [15.4, 16.6]],
    );
    wall(p, false, [t, 4.9], [7.9, 8.1], &[[1.9, 3.1]]);
    wall(p, false, [7.1, 12.0 - t], [9.9, 10.1], &[[9.4, 10.6]]);
    p.aabb([0.0, 0.0, h], [20.0, 12.0, h + 0.2], WALL);
}

/// A table of the given top corners, height 0.76 m, on four legs.
fn table(p: &mut Parts, min: [f64; 2], max: [f64; 2]) {
    p.aabb([min[0], min[1], 0.72], [max[0], max[1], 0.76], WOOD);
    for (x, y) in [
        (min[0], min[1]),
        (max[0] - 0.05, min[1]),
        (min[0], max[1] - 0.05),
        (max[0] - 0.05, max[1] - 0.05),
    ] {
        p.aabb([x, y, 0.0], [x + 0.05, y + 0.05, 0.72], WOOD);
    }
}

/// Furniture of the four rooms and the corridor (kept clear of the flight paths).
fn storey_furniture(p: &mut Parts) {
    // Room A (x 0.2..7.9, y 0.2..4.9): table with chairs, cabinet, shelf, crate.
    table(p, [0.8, 1.0], [2.4, 1.8]);
    p.standing([1.2, 0.6, 0.0], [0.45, 0.45, 0.9], 0.2, WOOD);
    p.standing([2.0, 2.2, 0.0], [0.45, 0.45, 0.9], -0.3, WOOD);
    p.standing([1.0, 4.2, 0.0], [0.8, 0.5, 1.9], 0.3, METAL);
    p.aabb([4.5, 0.2, 0.0], [7.5, 0.6, 2.0], WOOD);
    p.standing([5.5, 4.0, 0.0], [0.6, 0.6, 0.6], 0.5, WOOD);
    // Room B (x 8.1..19.8, y 0.2..4.9): a hall with pillars, stacked crates, a ramp.
    for (x, y) in [(10.0, 1.0), (12.0, 4.0), (16.0, 1.5), (17.5, 2.5)] {
        p.cylinder(x, y, 0.25, STOREY_HEIGHT_M, WALL);
    }
    p.aabb([18.3, 0.4, 0.0], [19.5, 1.6, 1.0], WOOD);
    p.standing([18.9, 1.0, 1.0], [0.8, 0.8, 0.8], 0.4, WOOD);
    let board = p.ramp([15.5, 19.5], [3.5, 4.7], [0.0, 1.0], 0.1);
    p.add(board, WOOD);
    // Room C (x 0.2..9.9, y 7.1..11.8): stairs up along the north wall, a sofa, a round table.
    for i in 0..10 {
        let x0 = 1.0 + 0.3 * i as f64;
        p.aabb([x0, 10.6, 0.0], [4.0, 11.8, 0.18 * (i + 1) as f64], WOOD);
    }
    p.aabb([6.5, 7.3, 0.0], [9.0, 8.1, 0.8], WOOD);
    p.cylinder(2.5, 8.5, 0.5, 0.75, WOOD);
    // Room D (x 10.1..19.8, y 7.1..11.8): desks, a ball, a barrel, a bookshelf, a pillar.
    p.aabb([17.2, 8.0, 0.0], [19.6, 9.0, 0.75], WOOD);
    p.aabb([17.2, 10.0, 0.0], [19.6, 11.0, 0.75], WOOD);
    p.sphere([13.0, 8.0, 0.3], 0.3, METAL);
    p.cylinder(11.0, 8.0, 0.3, 0.9, METAL);
    p.aabb([11.0, 11.3, 0.0], [15.0, 11.8, 2.2], WOOD);
    p.cylinder(14.5, 8.2, 0.2, STOREY_HEIGHT_M, WALL);
    // Corridor: a radiator and a cabinet along the walls.
    p.aabb([8.0, 6.7, 0.3], [9.0, 6.9, 0.9], METAL);
    p.aabb([10.0, 5.1, 0.0], [10.6, 5.4, 1.2], METAL);
}

/// Width of one room of the `identical_rooms` world along its corridor (m): the period of
/// the world's self-similarity.
pub const IDENTICAL_ROOM_WIDTH_M: f64 = 4.0;
/// Rooms on each side of the `identical_rooms` corridor.
const IDENTICAL_ROOMS: usize = 6;

/// One room of the `identical_rooms` world, its west wall at `x0`: a door to the corridor and
/// the same furniture in each (south rooms `north = false`, y 0.1..3.9; north rooms y
/// 6.1..9.9, the same layout mirrored across the corridor).
fn identical_room(p: &mut Parts, x0: f64, north: bool) {
    let y = |d: f64| if north { 10.0 - d } else { d };
    let (door_wall, door) = (y(4.0), [x0 + 2.6, x0 + 3.6]);
    let half = WALL_M / 2.0;
    wall(
        p,
        true,
        [x0 + half, x0 + 4.0 - half],
        [door_wall - half, door_wall + half],
        &[door],
    );
    let (a, b) = (y(1.0), y(1.8));
    table(p, [x0 + 0.8, a.min(b)], [x0 + 2.2, a.max(b)]);
    let (a, b) = (y(0.1), y(0.6));
    p.aabb([x0 + 2.9, a.min(b), 0.0], [x0 + 3.8, a.max(b), 1.8], WOOD);
    p.standing([x0 + 0.8, y(3.0), 0.0], [0.6, 0.6, 0.7], 0.3, WOOD);
    p.cylinder(x0 + 3.2, y(2.6), 0.2, 1.1, METAL);
}

/// Terrain of the outdoor world: flat ground with a hill that the south road crosses
/// (ramps up over x 8..18 to 1.2 m, a plateau to x 26, down to x 34, over y −22..−6).
pub(crate) fn outdoor_terrain() -> Vec<Shape> {
    let mut p = Parts::default();
    let y = [-22.0, -6.0];
    vec![
        Shape::Plane(Plane::new(Vector3::z(), Vector3::zeros())),
        p.ramp([8.0, 18.0], y, [0.0, 1.2], 1.0),
        Shape::Box(OrientedBox::axis_aligned(
            v(18.0, y[0], -0.5),
            v(26.0, y[1], 1.2),
        )),
        p.ramp([26.0, 34.0], y, [1.2, 0.0], 1.0),
    ]
}

fn outdoor_parts() -> Parts {
    let mut p = Parts::default();
    for s in outdoor_terrain() {
        p.ground(s);
    }
    // Inside the road loop (x −6..42, y −14..30).
    p.aabb([2.0, 2.0, 0.0], [14.0, 12.0, 9.0], WALL);
    p.standing([26.0, 16.0, 0.0], [10.0, 7.0, 6.0], 0.5, WALL);
    for (x, y) in [(20.0, 2.0), (30.0, 4.0), (8.0, 20.0), (14.0, 24.0)] {
        p.tree(x, y, 3.0, 2.0);
    }
    // Outside it: buildings, trees, poles, parked cars, a fence.
    p.aabb([-26.0, 0.0, 0.0], [-13.0, 18.0, 7.0], WALL);
    p.aabb([49.0, -8.0, 0.0], [62.0, 14.0, 8.0], WALL);
    p.aabb([49.0, 14.0, 0.0], [55.0, 20.0, 4.0], WALL);
    p.standing([16.0, 42.0, 0.0], [20.0, 8.0, 10.0], 0.1, WALL);
    for x in [-4.0, 6.0, 16.0, 26.0, 36.0] {
        p.tree(x, -26.0, 2.5, 1.8);
    }
    for x in [0.0, 30.0] {
        p.tree(x, 34.0, 2.7, 1.8);
    }
    for y in [-8.0, 4.0, 16.0, 28.0] {
        p.pole(45.0, y, 6.0);
    }
    for y in [-5.0, 8.0, 21.0] {
        p.pole(-9.0, y, 6.0);
    }
    for (x, y, yaw) in [(38.5, 0.0, 1.57), (38.5, 7.0, 1.6), (10.0, 33.5, 0.0)] {
        p.standing([x, y, 0.0], [4.5, 1.8, 1.5], yaw, METAL);
    }
    p.aabb([-10.0, 36.0, 0.0], [0.0, 36.1, 1.2], WOOD);
    p
}

impl World {
    /// One storey of four furnished rooms off a corridor (x 0..20 m, y 0..12 m, 3 m high).
    pub fn indoor() -> Self {
        let mut p = Parts::default();
        p.flat_ground();
        storey_shell(&mut p);
        storey_furniture(&mut p);
        p.build("indoor")
    }

    /// Sloped ground, buildings, trees, poles and cars around a road loop.
    pub fn outdoor() -> Self {
        outdoor_parts().build("outdoor")
    }

    /// The indoor storey in a yard with trees, poles, sheds, a garage, a car, a ramp, a garden
    /// wall and crates.
    pub fn mixed() -> Self {
        let mut p = Parts::default();
        p.flat_ground();
        storey_shell(&mut p);
        storey_furniture(&mut p);
        let ramp = p.ramp([0.0, 12.0], [-8.0, -3.0], [0.0, 1.0], 1.0);
        p.ground(ramp);
        p.aabb([34.0, -6.0, 0.0], [44.0, 8.0, 8.0], WALL);
        for (x, y) in [
            (26.0, -4.0),
            (32.0, 2.0),
            (-12.0, 0.0),
            (10.0, 22.0),
            (20.0, 24.0),
        ] {
            p.tree(x, y, 2.8, 1.8);
        }
        for (x, y) in [(-4.0, 12.0), (24.0, 14.0), (-3.0, -2.0)] {
            p.pole(x, y, 5.0);
        }
        p.standing([24.0, -2.0, 0.0], [4.5, 1.8, 1.5], 0.3, METAL);
        p.aabb([-26.0, 4.0, 0.0], [-17.0, 24.0, 6.0], WALL);
        p.aabb([0.0, 23.0, 0.0], [7.0, 29.0, 3.5], WALL);
        p.aabb([-14.0, -11.0, 0.0], [30.0, -10.75, 1.2], WALL);
        p.standing([-5.0, 2.0, 0.0], [1.0, 1.0, 1.0], 0.2, WOOD);
        p.standing([22.0, 10.0, 0.0], [2.0, 1.0, 1.2], -0.4, METAL);
        p.build("mixed")
    }

    /// A closed corridor (x 0..24 m, y 4..6) between two rows of six identical furnished
    /// rooms, 3 m high ([`IDENTICAL_ROOM_WIDTH_M`] apart along the corridor).
    pub fn identical_rooms() -> Self {
        let mut p = Parts::default();
        p.flat_ground();
        let (half, length) = (
            WALL_M / 2.0,
            IDENTICAL_ROOM_WIDTH_M * IDENTICAL_ROOMS as f64,
        );
        wall(&mut p, true, [-half, length + half], [-half, half], &[]);
        wall(
            &mut p,
            true,
            [-half, length + half],
            [10.0 - half, 10.0 + half],
            &[],
        );
        for k in 0..=IDENTICAL_ROOMS {
            let x = [-half, half].map(|d| IDENTICAL_ROOM_WIDTH_M * k as f64 + d);
            if k == 0 || k == IDENTICAL_ROOMS {
                wall(&mut p, false, [half, 10.0 - half], x, &[]);
            } else {
                wall(&mut p, false, [half, 4.0 - half], x, &[]);
                wall(&mut p, false, [6.0 + half, 10.0 - half], x, &[]);
            }
        }
        for k in 0..IDENTICAL_ROOMS {
            for north in [false, true] {
                identical_room(&mut p, IDENTICAL_ROOM_WIDTH_M * k as f64, north);
            }
        }
        p.aabb(
            [-half, -half, STOREY_HEIGHT_M],
            [length + half, 10.0 + half, 3.2],
            WALL,
        );
        p.build("identical_rooms")
    }

    /// Adds two people walking to and fro inside the storey (the `indoor` and `mixed` worlds):
    /// one along the corridor (x 7..12), one across the pillar hall (x 9..12.6), both clear of
    /// the flight paths. For testing that free-space clearing removes what moved.
    pub fn with_walking_people(mut self) -> Self {
        let person = |x: f64, y: f64| Shape::Cylinder(Cylinder::vertical(v(x, y, 0.0), 0.25, 1.8));
        for (x, y, amplitude, period_secs) in [(9.5, 6.0, 2.5, 8.0), (10.8, 4.3, 1.8, 6.0)] {
            self.add_moving(MovingObstacle {
                shape: person(x, y),
                amplitude: v(amplitude, 0.0, 0.0),
                period_secs,
                reflectivity: CLOTH,
            });
        }
        self
    }
}
