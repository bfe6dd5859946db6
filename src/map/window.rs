//! [`Window`]: the geometry of one level's N³ window of cells in ring (wrap-around) addressing,
//! shared by the map's [`Level`](super::level::Level) and the query view's `LevelView`.
//!
//! Global key `k` lives in slot `k mod N` per axis, so the window `[min_key, min_key + N)` maps
//! one-to-one onto the slots and a shift only touches the slabs that leave and enter.

use nalgebra::Vector3;

use crate::math::grid::{CellKey, cell_centre, key_of};

/// One level's window: N cells per axis of edge `cell_size` from `min_key`.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Cells per axis N (power of two).
    pub n: usize,
    /// log2(N).
    pub bits: u32,
    /// Cell edge (m).
    pub cell_size: f64,
    /// 1 / cell edge: keys are `floor(p · inv_cell)`.
    pub inv_cell: f64,
    /// Smallest key of the window per axis.
    pub min_key: CellKey,
}

impl Window {
    /// The window of `n` cells per axis of edge `cell_size` starting at `min_key`.
    pub fn new(n: usize, cell_size: f64, min_key: CellKey) -> Self {
        Self {
            n,
            bits: n.trailing_zeros(),
            cell_size,
            inv_cell: 1.0 / cell_size,
            min_key,
        }
    }

    /// The key of `p` at this level.
    #[inline]
    pub fn key(&self, p: &Vector3<f64>) -> CellKey {
        key_of(p, self.inv_cell)
    }

    /// Whether `key` lies in the window.
    #[inline]
    pub fn contains(&self, key: CellKey) -> bool {
        let n = self.n as u32;
        (0..3).all(|a| (key[a].wrapping_sub(self.min_key[a]) as u32) < n)
    }

    /// The ring slot of `key` (meaningful for keys inside the window).
    #[inline]
    pub fn slot(&self, key: CellKey) -> usize {
        let m = (self.n - 1) as i32;
        let b = self.bits;
        (((key[0] & m) as usize) << (2 * b))
            | (((key[1] & m) as usize) << b)
            | (key[2] & m) as usize
    }

    /// Centre of the cell `key` in the world frame.
    #[inline]
    pub fn centre(&self, key: CellKey) -> Vector3<f64> {
        cell_centre(key, self.cell_size)
    }

    /// World bounds `(min, max)` of the cell `key`.
    #[inline]
    pub fn cube(&self, key: CellKey) -> (Vector3<f64>, Vector3<f64>) {
        let lo =
            Vector3::new(f64::from(key[0]), f64::from(key[1]), f64::from(key[2])) * self.cell_size;
        (lo, lo + Vector3::repeat(self.cell_size))
    }

    /// World bounds `(min, max)` of the window.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (lo, _) = self.cube(self.min_key);
        (lo, lo + Vector3::repeat(self.n as f64 * self.cell_size))
    }

    /// Keys `lo..=hi` of the box `[min, max]` clipped to the window, or `None` if disjoint.
    pub fn key_range(&self, min: &Vector3<f64>, max: &Vector3<f64>) -> Option<(CellKey, CellKey)> {
        let (a, b) = (self.key(min), self.key(max));
        let n = self.n as i32;
        let lo: CellKey = std::array::from_fn(|i| a[i].max(self.min_key[i]));
        let hi: CellKey = std::array::from_fn(|i| b[i].min(self.min_key[i] + n - 1));
        (0..3).all(|i| lo[i] <= hi[i]).then_some((lo, hi))
    }
}

/// Calls `f` for every key of the window at `a_min` that is not in the window at `b_min`
/// (both N wide). O(N² + number of keys visited).
pub fn for_each_key_in_a_not_b(
    a_min: CellKey,
    b_min: CellKey,
    n: usize,
    mut f: impl FnMut(CellKey),
) {
    let n = n as i32;
    let in_b = |axis: usize, k: i32| (k - b_min[axis]) >= 0 && (k - b_min[axis]) < n;
    for x in a_min[0]..a_min[0] + n {
        let x_in = in_b(0, x);
        for y in a_min[1]..a_min[1] + n {
            if x_in && in_b(1, y) {
                let lo = a_min[2];
                let (s0, e0) = (lo, b_min[2].clamp(lo, lo + n));
                let (s1, e1) = ((b_min[2] + n).clamp(lo, lo + n), lo + n);
                (s0..e0).chain(s1..e1).for_each(|z| f([x, y, z]));
            } else {
                (a_min[2]..a_min[2] + n).for_each(|z| f([x, y, z]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_enumeration_covers_exactly_the_difference() {
        let (a, b) = ([0, 0, 0], [3, -2, 1]);
        let mut got = Vec::new();
        for_each_key_in_a_not_b(a, b, 8, |k| got.push(k));
        let inside = |m: CellKey, k: CellKey| (0..3).all(|i| k[i] >= m[i] && k[i] < m[i] + 8);
        let mut want = Vec::new();
        for x in 0..8 {
            for y in 0..8 {
                for z in 0..8 {
                    if !inside(b, [x, y, z]) {
                        want.push([x, y, z]);
                    }
                }
            }
        }
        got.sort_unstable();
        assert_eq!(got, want);
    }
}
