//! A coarse uniform grid over the bounded primitives, walked by 3D DDA (Amanatides & Woo), so a
//! ray tests only the few primitives of the cells it passes, nearest first.

use nalgebra::Vector3;

use super::shape::{Ray, Shape, max, min};

/// About this many cells per primitive (the usual uniform-grid rule `cells ≈ λ·N`).
const CELLS_PER_PRIMITIVE: f64 = 16.0;
/// Slots of the per-ray cache of tested primitives.
const MAILBOX: usize = 32;
/// No cell edge below this (m): indoor scenes would otherwise get needlessly fine cells.
const MIN_CELL_M: f64 = 0.5;

/// Cells in compressed-row form: the primitives of cell `c` are `items[start[c]..start[c + 1]]`.
#[derive(Clone, Debug)]
pub(crate) struct UniformGrid {
    min: Vector3<f64>,
    max: Vector3<f64>,
    cell_m: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl UniformGrid {
    /// Builds the grid over `shapes[i]` for the given indices (all bounded).
    pub(crate) fn build(shapes: &[Shape], indices: &[usize]) -> Self {
        let bounds: Vec<(usize, Vector3<f64>, Vector3<f64>)> = indices
            .iter()
            .filter_map(|&i| shapes[i].bounds().map(|(lo, hi)| (i, lo, hi)))
            .collect();
        let (mut min, mut max) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(-f64::INFINITY),
        );
        for (_, lo, hi) in &bounds {
            min = min.inf(lo);
            max = max.sup(hi);
        }
        if bounds.is_empty() {
            (min, max) = (Vector3::zeros(), Vector3::repeat(MIN_CELL_M));
        }
        let size = max - min;
        let volume = size.iter().map(|s| s.max(MIN_CELL_M)).product::<f64>();
        let target_cells = CELLS_PER_PRIMITIVE * bounds.len().max(1) as f64;
        let cell_m = (volume / target_cells).cbrt().max(MIN_CELL_M);
        let dims = [0, 1, 2].map(|k| ((size[k] / cell_m).ceil() as usize).max(1));
        let mut grid = Self {
            min,
            max,
            cell_m,
            dims,
            start: Vec::new(),
            items: Vec::new(),
        };
        grid.fill(&bounds);
        grid
    }

    fn fill(&mut self, bounds: &[(usize, Vector3<f64>, Vector3<f64>)]) {
        let cells = self.dims.iter().product::<usize>();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cells];
        for (i, lo, hi) in bounds {
            let (a, b) = (self.cell_of(lo), self.cell_of(hi));
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        lists[self.index([x, y, z])].push(*i as u32);
                    }
                }
            }
        }
        self.start = Vec::with_capacity(cells + 1);
        self.start.push(0);
        for list in &lists {
            self.items.extend_from_slice(list);
            self.start.push(self.items.len() as u32);
        }
    }

    fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut cell = [0; 3];
        for k in 0..3 {
            // `as` saturates: negative (and NaN) coordinates give cell 0.
            let c = ((p[k] - self.min[k]) / self.cell_m) as usize;
            cell[k] = c.min(self.dims[k] - 1);
        }
        cell
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The ray's parameter interval inside the grid bounds, clipped to `[0, t_max]`.
    fn clip(&self, ray: &Ray, t_max: f64) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (0.0f64, t_max);
        for k in 0..3 {
            let a = (self.min[k] - ray.origin[k]) * ray.inv_dir[k];
            let b = (self.max[k] - ray.origin[k]) * ray.inv_dir[k];
            t0 = max(t0, min(a, b));
            t1 = min(t1, max(a, b));
        }
        (t0 <= t1).then_some((t0, t1))
    }

    /// The nearest hit `(t, primitive index)` with `t < t_max` among the grid's primitives.
    /// `dir` must be unit length.
    pub(crate) fn raycast(&self, shapes: &[Shape], ray: &Ray, t_max: f64) -> Option<(f64, usize)> {
        let (origin, dir) = (&ray.origin, &ray.dir);
        let inside = (0..3).all(|k| self.min[k] <= origin[k] && origin[k] <= self.max[k]);
        let (t_enter, t_exit) = if inside {
            (0.0, t_max)
        } else {
            self.clip(ray, t_max)?
        };
        let cell = self.cell_of(&(origin + dir * t_enter));
        let stride = [1, self.dims[0], self.dims[0] * self.dims[1]];
        let mut linear = self.index(cell);
        // Per axis: cells left before leaving the grid, index step, next boundary, spacing.
        let mut left = [usize::MAX; 3];
        let mut step = [0isize; 3];
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for k in 0..3 {
            let lower = self.min[k] + cell[k] as f64 * self.cell_m;
            if dir[k] > 0.0 {
                (left[k], step[k]) = (self.dims[k] - 1 - cell[k], stride[k] as isize);
                t_next[k] = (lower + self.cell_m - origin[k]) * ray.inv_dir[k];
                t_delta[k] = self.cell_m * ray.inv_dir[k];
            } else if dir[k] < 0.0 {
                (left[k], step[k]) = (cell[k], -(stride[k] as isize));
                t_next[k] = (lower - origin[k]) * ray.inv_dir[k];
                t_delta[k] = -self.cell_m * ray.inv_dir[k];
            }
        }
        let (mut best_t, mut best_i) = (t_max, usize::MAX);
        // Primitives recently tested by this ray (direct-mapped by index): a primitive that
        // spans many cells is tested once, not once per cell.
        let mut tested = [u32::MAX; MAILBOX];
        loop {
            let items = &self.items[self.start[linear] as usize..self.start[linear + 1] as usize];
            for &i in items {
                let slot = &mut tested[i as usize % MAILBOX];
                if *slot == i {
                    continue;
                }
                *slot = i;
                if let Some(t) = shapes[i as usize].hit(ray)
                    && t < best_t
                {
                    (best_t, best_i) = (t, i as usize);
                }
            }
            let k = argmin(&t_next);
            let t_cell_exit = t_next[k];
            if best_t <= t_cell_exit || t_cell_exit > t_exit || left[k] == 0 {
                break;
            }
            left[k] -= 1;
            linear = linear.wrapping_add_signed(step[k]);
            t_next[k] += t_delta[k];
        }
        (best_i != usize::MAX).then_some((best_t, best_i))
    }
}

fn argmin(t: &[f64; 3]) -> usize {
    if t[0] <= t[1] {
        if t[0] <= t[2] { 0 } else { 2 }
    } else if t[1] <= t[2] {
        1
    } else {
        2
    }
}
