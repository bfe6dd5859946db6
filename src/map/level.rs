//! One level of the map: an N³ [`Window`] of cells in ring (wrap-around) addressing.
//! Points live in sparsely allocated cells (a dense `u32` index into a slab); occupancy is a
//! dense log-odds array (NaN = never observed).

use std::ops::{Deref, DerefMut};

use nalgebra::Vector3;

use super::CellKey;
use super::cell::{Cell, PointRecord};
use super::window::{Window, for_each_key_in_a_not_b};

/// Marks a slot without an allocated cell.
pub const EMPTY: u32 = u32::MAX;

/// One level.
#[derive(Clone, Debug)]
pub struct Level {
    /// The window's geometry (the level derefs to it).
    pub window: Window,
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

impl Deref for Level {
    type Target = Window;
    fn deref(&self) -> &Window {
        &self.window
    }
}

impl DerefMut for Level {
    fn deref_mut(&mut self) -> &mut Window {
        &mut self.window
    }
}

impl Level {
    /// An empty level of `n` cells per axis with edge `cell_size`, window starting at `min_key`.
    pub fn new(n: usize, cell_size: f64, min_key: CellKey) -> Self {
        let total = n * n * n;
        Self {
            window: Window::new(n, cell_size, min_key),
            index: vec![EMPTY; total],
            cells: Vec::new(),
            free: Vec::new(),
            log_odds: vec![f32::NAN; total],
            dirty: Vec::new(),
        }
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

    /// Inserts a point into the cell `key` (inside the window), allocating it if needed; `view`
    /// and `coming` as in [`Cell::insert`].
    #[inline]
    pub fn insert(
        &mut self,
        key: CellKey,
        record: PointRecord,
        view: &Vector3<f32>,
        capacity: usize,
        coming: usize,
    ) {
        let slot = self.slot(key);
        let mut i = self.index[slot];
        if i == EMPTY {
            i = self.allocate(key);
            self.index[slot] = i;
        }
        if self.cells[i as usize].insert(record, view, capacity, coming) {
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
