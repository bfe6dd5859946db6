//! One level of the map: an N³ window of cells in ring (wrap-around) addressing.
//!
//! Global key `k` lives in slot `k mod N` per axis, so the window `[min_key, min_key + N)` maps
//! one-to-one onto the slots and a shift only touches the slabs that leave and enter.
//! Points live in sparsely allocated cells (a dense `u32` index into a slab); occupancy is a
//! dense log-odds array (NaN = never observed).

use nalgebra::Vector3;

use crate::math::floor_i32;

use super::CellKey;
use super::cell::{Cell, PointRecord};

/// Marks a slot without an allocated cell.
pub const EMPTY: u32 = u32::MAX;

/// One level.
#[derive(Clone, Debug)]
pub struct Level {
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
    /// Slot → index into `cells`, or [`EMPTY`].
    pub index: Vec<u32>,
    /// The slab of cells (live and recycled).
    pub cells: Vec<Cell>,
    /// Recycled entries of `cells`.
    pub free: Vec<u32>,
    /// Slot → log-odds; NaN when never observed.
    pub log_odds: Vec<f32>,
    /// Cells whose surfel is stale.
    pub dirty: Vec<u32>,
}

/// The key of `p` for a cell edge with inverse `inv_cell`.
#[inline]
pub fn key_of(p: &Vector3<f64>, inv_cell: f64) -> CellKey {
    [
        floor_i32(p.x * inv_cell),
        floor_i32(p.y * inv_cell),
        floor_i32(p.z * inv_cell),
    ]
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

impl Level {
    /// An empty level of `n` cells per axis with edge `cell_size`, window starting at `min_key`.
    pub fn new(n: usize, cell_size: f64, min_key: CellKey) -> Self {
        let total = n * n * n;
        Self {
            n,
            bits: n.trailing_zeros(),
            cell_size,
            inv_cell: 1.0 / cell_size,
            min_key,
            index: vec![EMPTY; total],
            cells: Vec::new(),
            free: Vec::new(),
            log_odds: vec![f32::NAN; total],
            dirty: Vec::new(),
        }
    }

    /// The key of `p` at this level.
    #[inline]
    pub fn key(&self, p: &Vector3<f64>) -> CellKey {
        key_of(p, self.inv_cell)
    }

    /// Whether `key` lies in the current window.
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
        ((((key[0] & m) as usize) << (2 * b)) | (((key[1] & m) as usize) << b))
            | (key[2] & m) as usize
    }

    /// Centre of the cell `key` in the world frame.
    #[inline]
    pub fn centre(&self, key: CellKey) -> Vector3<f64> {
        Vector3::new(
            (f64::from(key[0]) + 0.5) * self.cell_size,
            (f64::from(key[1]) + 0.5) * self.cell_size,
            (f64::from(key[2]) + 0.5) * self.cell_size,
        )
    }

    /// World-frame bounds `(min, max)` of the window.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let lo = Vector3::new(
            f64::from(self.min_key[0]),
            f64::from(self.min_key[1]),
            f64::from(self.min_key[2]),
        ) * self.cell_size;
        (lo, lo + Vector3::repeat(self.n as f64 * self.cell_size))
    }

    /// The allocated cell at `key`, if any.
    #[inline]
    pub fn cell(&self, key: CellKey) -> Option<&Cell> {
        if !self.contains(key) {
            return None;
        }
        match self.index[self.slot(key)] {
            EMPTY => None,
            i => Some(&self.cells[i as usize]),
        }
    }

    /// Inserts a point into the cell `key` (inside the window), allocating it if needed; `coming`
    /// as in [`Cell::insert`].
    #[inline]
    pub fn insert(&mut self, key: CellKey, record: PointRecord, capacity: usize, coming: usize) {
        let slot = self.slot(key);
        let mut i = self.index[slot];
        if i == EMPTY {
            i = self.allocate(key);
            self.index[slot] = i;
        }
        if self.cells[i as usize].insert(record, capacity, coming) {
            self.dirty.push(i);
        }
    }

    fn allocate(&mut self, key: CellKey) -> u32 {
        let centre = self.centre(key);
        match self.free.pop() {
            Some(i) => {
                self.cells[i as usize].reset(key, centre);
                i
            }
            None => {
                self.cells.push(Cell::new(key, centre));
                (self.cells.len() - 1) as u32
            }
        }
    }

    /// Forgets everything at `key` (inside the window): points and occupancy.
    pub fn clear_key(&mut self, key: CellKey) {
        let slot = self.slot(key);
        self.log_odds[slot] = f32::NAN;
        let i = std::mem::replace(&mut self.index[slot], EMPTY);
        if i != EMPTY {
            let cell = &mut self.cells[i as usize];
            cell.reset(key, cell.centre);
            self.free.push(i);
        }
    }

    /// Forgets everything on the level (keeps the window).
    pub fn clear(&mut self) {
        self.index.fill(EMPTY);
        self.log_odds.fill(f32::NAN);
        self.dirty.clear();
        self.free = (0..self.cells.len() as u32).rev().collect();
        let (key, centre) = ([0; 3], Vector3::zeros());
        self.cells.iter_mut().for_each(|c| c.reset(key, centre));
    }

    /// Moves the window to `new_min`: clears the cells that leave (O(border)). Returns `false`
    /// when nothing moved.
    pub fn shift_to(&mut self, new_min: CellKey) -> bool {
        let old_min = self.min_key;
        if old_min == new_min {
            return false;
        }
        let n = self.n as i32;
        if (0..3).any(|a| (new_min[a] - old_min[a]).abs() >= n) {
            self.clear();
        } else {
            let mut leaving = Vec::new();
            for_each_key_in_a_not_b(old_min, new_min, self.n, |k| leaving.push(k));
            leaving.into_iter().for_each(|k| self.clear_key(k));
        }
        self.min_key = new_min;
        true
    }

    /// Number of allocated cells.
    pub fn live_cells(&self) -> usize {
        self.cells.len() - self.free.len()
    }

    /// Recomputes the surfels of all dirty cells.
    pub fn refresh_dirty(&mut self, min_points: u32, min_eigenvalue: f64) {
        for i in std::mem::take(&mut self.dirty) {
            let cell = &mut self.cells[i as usize];
            if cell.dirty {
                cell.refresh_surfel(min_points, min_eigenvalue);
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
