//! 3D DDA (Amanatides & Woo) over one level's window, in cell units.

use nalgebra::Vector3;

use super::CellKey;
use crate::math::floor_i32;

/// Visits, in order, the cells of the window `[min, min + n)³` (cell units) that the segment
/// `a → b` (cell units) crosses, stopping before the cell `stop` (the cell of the ray's end).
/// Cells outside the window are skipped: the segment is clipped to the window first.
pub fn walk(
    min: CellKey,
    n: usize,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    stop: CellKey,
    mut visit: impl FnMut(CellKey),
) {
    let d = b - a;
    let Some((t0, t1)) = clip(min, n as f64, a, &d) else {
        return;
    };
    let Walk {
        hi,
        mut cell,
        step,
        mut t_max,
        t_delta,
    } = Walk::start(min, n, a, &d, t0);
    for _ in 0..3 * n + 3 {
        if cell == stop {
            return;
        }
        visit(cell);
        let ax = argmin3(&t_max);
        if t_max[ax] >= t1 {
            return;
        }
        cell[ax] += step[ax];
        if cell[ax] < min[ax] || cell[ax] > hi[ax] {
            return;
        }
        t_max[ax] += t_delta[ax];
    }
}

/// The first cell (inside the window `[min, min + n)³`) along the segment `a → b` (cell units)
/// for which `pred` holds, with the segment parameter `u ∈ [0, 1]` at which the segment enters
/// it.
pub fn first_cell(
    min: CellKey,
    n: usize,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    mut pred: impl FnMut(CellKey) -> bool,
) -> Option<(CellKey, f64)> {
    let d = b - a;
    let (t0, t1) = clip(min, n as f64, a, &d)?;
    let Walk {
        hi,
        mut cell,
        step,
        mut t_max,
        t_delta,
    } = Walk::start(min, n, a, &d, t0);
    let mut entry = t0;
    for _ in 0..3 * n + 3 {
        if pred(cell) {
            return Some((cell, entry));
        }
        let ax = argmin3(&t_max);
        if t_max[ax] >= t1 {
            return None;
        }
        entry = t_max[ax];
        cell[ax] += step[ax];
        if cell[ax] < min[ax] || cell[ax] > hi[ax] {
            return None;
        }
        t_max[ax] += t_delta[ax];
    }
    None
}

#[inline]
fn argmin3(t: &[f64; 3]) -> usize {
    if t[0] < t[1] {
        if t[0] < t[2] { 0 } else { 2 }
    } else if t[1] < t[2] {
        1
    } else {
        2
    }
}

/// The parameter interval of `a + t·d`, t ∈ [0, 1], inside the box `[min, min + n]`.
fn clip(min: CellKey, n: f64, a: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for ax in 0..3 {
        let lo = f64::from(min[ax]);
        let hi = lo + n;
        if d[ax] == 0.0 {
            if a[ax] < lo || a[ax] >= hi {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo - a[ax]) / d[ax], (hi - a[ax]) / d[ax]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 < t1).then_some((t0, t1))
}

/// The 3D DDA state of a segment `a + t·d` clipped to a window (cell units): the last cell of
/// the window per axis, the current cell, the step direction, the parameter `t` of the next
/// cell boundary per axis and its increment.
struct Walk {
    hi: CellKey,
    cell: CellKey,
    step: [i32; 3],
    t_max: [f64; 3],
    t_delta: [f64; 3],
}

impl Walk {
    /// The walk from the segment's entry `t0` into the window `[min, min + n)³`.
    #[inline]
    fn start(min: CellKey, n: usize, a: &Vector3<f64>, d: &Vector3<f64>, t0: f64) -> Self {
        let start = a + d * t0;
        let hi = [
            min[0] + n as i32 - 1,
            min[1] + n as i32 - 1,
            min[2] + n as i32 - 1,
        ];
        let mut walk = Walk {
            hi,
            cell: [0; 3],
            step: [0; 3],
            t_max: [f64::INFINITY; 3],
            t_delta: [f64::INFINITY; 3],
        };
        for ax in 0..3 {
            walk.cell[ax] = floor_i32(start[ax]).clamp(min[ax], hi[ax]);
            if d[ax] > 0.0 {
                walk.step[ax] = 1;
                walk.t_max[ax] = (f64::from(walk.cell[ax] + 1) - a[ax]) / d[ax];
                walk.t_delta[ax] = 1.0 / d[ax];
            } else if d[ax] < 0.0 {
                walk.step[ax] = -1;
                walk.t_max[ax] = (f64::from(walk.cell[ax]) - a[ax]) / d[ax];
                walk.t_delta[ax] = -1.0 / d[ax];
            }
        }
        walk
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: [f64; 3], b: [f64; 3]) -> Vec<CellKey> {
        let (a, b) = (Vector3::from(a), Vector3::from(b));
        let stop = [floor_i32(b.x), floor_i32(b.y), floor_i32(b.z)];
        let mut out = Vec::new();
        walk([-8, -8, -8], 16, &a, &b, stop, |k| out.push(k));
        out
    }

    #[test]
    fn axis_ray_visits_each_cell_once_and_stops_before_the_end() {
        let v = cells([0.5, 0.5, 0.5], [4.5, 0.5, 0.5]);
        assert_eq!(v, vec![[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]);
    }

    #[test]
    fn ray_from_outside_is_clipped_to_the_window() {
        let v = cells([-20.5, 0.5, 0.5], [-5.5, 0.5, 0.5]);
        assert_eq!(v, vec![[-8, 0, 0], [-7, 0, 0]]);
    }

    #[test]
    fn diagonal_ray_visits_face_connected_cells() {
        let v = cells([0.2, 0.3, 0.1], [5.7, 3.9, -2.6]);
        for w in v.windows(2) {
            let dist: i32 = (0..3).map(|a| (w[0][a] - w[1][a]).abs()).sum();
            assert_eq!(dist, 1, "{w:?}");
        }
        assert_eq!(v[0], [0, 0, 0]);
        let last = *v.last().unwrap();
        let dist: i32 = (0..3).map(|a| (last[a] - [5, 3, -3][a]).abs()).sum();
        assert_eq!(dist, 1);
    }

    #[test]
    fn ray_missing_the_window_visits_nothing() {
        assert!(cells([-20.0, 20.0, 0.5], [-19.0, 25.0, 0.5]).is_empty());
    }
}
