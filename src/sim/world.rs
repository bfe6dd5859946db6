//! A world: static primitives behind a uniform grid, unbounded planes, and optional moving
//! obstacles, with exact ray intersection.

use nalgebra::Vector3;

use super::grid::UniformGrid;
use super::shape::{Ray, Shape};

/// Reflectivity given to shapes added without one (unitless, 0..1).
pub const DEFAULT_REFLECTIVITY: f32 = 0.5;

/// An obstacle that oscillates along a straight line: `offset(t) = amplitude · sin(2π t / period)`
/// (a person walking to and fro, a box pushed back and forth).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingObstacle {
    /// The shape at zero offset.
    pub shape: Shape,
    /// The largest displacement (m), with its direction.
    pub amplitude: Vector3<f64>,
    /// Period of one back-and-forth (s).
    pub period_secs: f64,
    /// Reflectivity (0..1).
    pub reflectivity: f32,
}

impl MovingObstacle {
    /// The shape at time `t`.
    pub fn shape_at(&self, time_secs: f64) -> Shape {
        let phase = std::f64::consts::TAU * time_secs / self.period_secs;
        self.shape.translated(&(self.amplitude * phase.sin()))
    }
}

/// The first surface a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin (m).
    pub distance: f64,
    /// Outward unit surface normal at the hit.
    pub normal: Vector3<f64>,
    /// Reflectivity of the surface (0..1).
    pub reflectivity: f32,
}

/// A scene of analytic primitives. See [`World::indoor`], [`World::outdoor`], [`World::mixed`].
#[derive(Clone, Debug)]
pub struct World {
    name: String,
    shapes: Vec<Shape>,
    reflectivity: Vec<f32>,
    unbounded: Vec<usize>,
    ground: Vec<usize>,
    grid: UniformGrid,
    moving: Vec<MovingObstacle>,
}

impl World {
    /// A world of the given shapes, all with [`DEFAULT_REFLECTIVITY`]; planes count as ground.
    pub fn from_shapes(name: &str, shapes: impl IntoIterator<Item = Shape>) -> Self {
        let parts = shapes
            .into_iter()
            .map(|s| (s, DEFAULT_REFLECTIVITY, matches!(s, Shape::Plane(_))));
        Self::from_parts(name, parts)
    }

    /// A world of `(shape, reflectivity, is_ground)` parts. Ground parts are what
    /// [`World::ground_height`] sees (terrain for ground vehicles).
    pub fn from_parts(name: &str, parts: impl IntoIterator<Item = (Shape, f32, bool)>) -> Self {
        let (mut shapes, mut reflectivity, mut ground) = (Vec::new(), Vec::new(), Vec::new());
        for (i, (shape, refl, is_ground)) in parts.into_iter().enumerate() {
            shapes.push(shape);
            reflectivity.push(refl);
            if is_ground {
                ground.push(i);
            }
        }
        let (bounded, unbounded): (Vec<usize>, Vec<usize>) =
            (0..shapes.len()).partition(|&i| shapes[i].bounds().is_some());
        let grid = UniformGrid::build(&shapes, &bounded);
        Self {
            name: name.to_owned(),
            shapes,
            reflectivity,
            unbounded,
            ground,
            grid,
            moving: Vec::new(),
        }
    }

    /// The built-in world of that name: `"indoor"`, `"outdoor"`, `"mixed"` or
    /// `"identical_rooms"`.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "indoor" => Some(Self::indoor()),
            "outdoor" => Some(Self::outdoor()),
            "mixed" => Some(Self::mixed()),
            "identical_rooms" => Some(Self::identical_rooms()),
            _ => None,
        }
    }

    /// The names [`World::by_name`] accepts.
    pub const NAMES: [&'static str; 4] = ["indoor", "outdoor", "mixed", "identical_rooms"];

    /// Adds an obstacle that moves (it is not part of the grid; each ray tests it).
    pub fn add_moving(&mut self, obstacle: MovingObstacle) {
        self.moving.push(obstacle);
    }

    /// The world's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The static shapes.
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// The moving obstacles.
    pub fn moving(&self) -> &[MovingObstacle] {
        &self.moving
    }

    /// Distance (m) to the first surface along `dir` from `origin`, if one lies within
    /// `max_range`; moving obstacles are taken at `time_secs`. `dir` need not be unit length.
    pub fn raycast(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        time_secs: f64,
    ) -> Option<f64> {
        let unit = dir.try_normalize(0.0)?;
        self.nearest(origin, &unit, max_range, time_secs)
            .map(|(t, _)| t)
    }

    /// Like [`World::raycast`], with the surface normal and reflectivity at the hit.
    pub fn raycast_hit(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        time_secs: f64,
    ) -> Option<Hit> {
        let unit = dir.try_normalize(0.0)?;
        let (distance, source) = self.nearest(origin, &unit, max_range, time_secs)?;
        let point = origin + unit * distance;
        let (normal, reflectivity) = match source {
            Source::Static(i) => (self.shapes[i].normal_at(&point), self.reflectivity[i]),
            Source::Moving(i) => {
                let m = &self.moving[i];
                (m.shape_at(time_secs).normal_at(&point), m.reflectivity)
            }
        };
        Some(Hit {
            distance,
            normal,
            reflectivity,
        })
    }

    /// The nearest hit with a unit `dir`: its distance and what was hit.
    fn nearest(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        time_secs: f64,
    ) -> Option<(f64, Source)> {
        let ray = Ray::new(*origin, *dir);
        let mut best: Option<(f64, Source)> = None;
        let mut limit = max_range;
        let mut offer = |t: Option<f64>, source: Source, limit: &mut f64| {
            if let Some(t) = t
                && t <= *limit
            {
                *limit = t;
                best = Some((t, source));
            }
        };
        for &i in &self.unbounded {
            offer(
                self.shapes[i].hit_distance(origin, dir),
                Source::Static(i),
                &mut limit,
            );
        }
        for (i, m) in self.moving.iter().enumerate() {
            let t = m.shape_at(time_secs).hit(&ray);
            offer(t, Source::Moving(i), &mut limit);
        }
        let grid_hit = self.grid.raycast(&self.shapes, &ray, limit);
        if let Some((t, i)) = grid_hit {
            offer(Some(t), Source::Static(i), &mut limit);
        }
        best
    }

    /// `true` when `p` lies inside (or on) any solid at `time_secs`.
    pub fn contains(&self, p: &Vector3<f64>, time_secs: f64) -> bool {
        self.shapes.iter().any(|s| s.contains(p))
            || self
                .moving
                .iter()
                .any(|m| m.shape_at(time_secs).contains(p))
    }

    /// Height of the ground (the highest ground part) below `(x, y)`, if any.
    pub fn ground_height(&self, x: f64, y: f64) -> Option<f64> {
        const ABOVE_M: f64 = 1000.0;
        let origin = Vector3::new(x, y, ABOVE_M);
        let down = -Vector3::z();
        self.ground
            .iter()
            .filter_map(|&i| self.shapes[i].hit_distance(&origin, &down))
            .reduce(f64::min)
            .map(|t| ABOVE_M - t)
    }
}

/// What a ray hit.
#[derive(Clone, Copy, Debug)]
enum Source {
    Static(usize),
    Moving(usize),
}
