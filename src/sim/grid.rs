//! A coarse uniform grid over the bounded primitives, walked by 3D DDA (Amanatides & Woo), so a
//! ray tests only the few primitives of the cells it passes, nearest first.

use nalgebra::Vector3;

use super::shape::Shape;

/// About this many cells over the bounds of the scene (fewer for small scenes).
const TARGET_CELLS: f64 = 60_000.0;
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
        let cell_m = (volume / TARGET_CELLS).cbrt().max(MIN_CELL_M);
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
        [0, 1, 2].map(|k| {
            let c = ((p[k] - self.min[k]) / self.cell_m).floor();
            (c.max(0.0) as usize).min(self.dims[k] - 1)
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The ray's parameter interval inside the grid bounds, clipped to `[0, t_max]`.
    fn clip(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, t_max: f64) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (0.0f64, t_max);
        for k in 0..3 {
            let inv = 1.0 / dir[k];
            let a = (self.min[k] - origin[k]) * inv;
            let b = (self.max[k] - origin[k]) * inv;
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1).then_some((t0, t1))
    }

    /// The nearest hit `(t, primitive index)` with `t < t_max` among the grid's primitives.
    /// `dir` must be unit length.
    pub(crate) fn raycast(
        &self,
        shapes: &[Shape],
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        t_max: f64,
    ) -> Option<(f64, usize)> {
        let (t_enter, t_exit) = self.clip(origin, dir, t_max)?;
        let mut cell = self.cell_of(&(origin + dir * t_enter));
        let mut step = [0i64; 3];
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for k in 0..3 {
            if dir[k] > 0.0 {
                step[k] = 1;
                let boundary = self.min[k] + (cell[k] + 1) as f64 * self.cell_m;
                t_next[k] = (boundary - origin[k]) / dir[k];
                t_delta[k] = self.cell_m / dir[k];
            } else if dir[k] < 0.0 {
                step[k] = -1;
                let boundary = self.min[k] + cell[k] as f64 * self.cell_m;
                t_next[k] = (boundary - origin[k]) / dir[k];
                t_delta[k] = -self.cell_m / dir[k];
            }
        }
        let mut best: Option<(f64, usize)> = None;
        loop {
            let c = self.index(cell);
            for &i in &self.items[self.start[c] as usize..self.start[c + 1] as usize] {
                let i = i as usize;
                if let Some(t) = shapes[i].hit_distance(origin, dir)
                    && t < t_max
                    && best.is_none_or(|(b, _)| t < b)
                {
                    best = Some((t, i));
                }
            }
            let k = argmin(&t_next);
            let t_cell_exit = t_next[k];
            if best.is_some_and(|(b, _)| b <= t_cell_exit) || t_cell_exit > t_exit {
                return best;
            }
            let next = cell[k] as i64 + step[k];
            if next < 0 || next >= self.dims[k] as i64 {
                return best;
            }
            cell[k] = next as usize;
            t_next[k] += t_delta[k];
        }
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
