//! Grid vocabulary shared by the map and registration: integer cell keys, the cell of a point,
//! the centre of a cell, and a fast hash for keys.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Vector3;

use super::floor_i32;

/// Global integer cell coordinates: `floor(p / cell_size)` per axis.
pub type CellKey = [i32; 3];

/// The key of `p` for a cell edge with inverse `inv_cell` (`floor(p · inv_cell)`: the map's
/// form, one multiplication a point).
#[inline]
pub fn key_of(p: &Vector3<f64>, inv_cell: f64) -> CellKey {
    [
        floor_i32(p.x * inv_cell),
        floor_i32(p.y * inv_cell),
        floor_i32(p.z * inv_cell),
    ]
}

/// The key of the cell of edge `size` containing `p` (`floor(p / size)`: exact for any edge,
/// where `1 / size` may round, e.g. a 0.1 m voxel).
#[inline]
pub fn cell_key(p: &Vector3<f64>, size: f64) -> CellKey {
    [
        floor_i32(p.x / size),
        floor_i32(p.y / size),
        floor_i32(p.z / size),
    ]
}

/// The centre of cell `key` of edge `size`.
#[inline]
pub fn cell_centre(key: CellKey, size: f64) -> Vector3<f64> {
    Vector3::new(
        (f64::from(key[0]) + 0.5) * size,
        (f64::from(key[1]) + 0.5) * size,
        (f64::from(key[2]) + 0.5) * size,
    )
}

/// FxHash (rustc's multiply–rotate hash): a few cycles per key, ample for integer cell keys.
#[derive(Default, Clone, Copy)]
pub struct FxHasher(u64);

impl Hasher for FxHasher {
    /// Eight bytes a round (a `[i32; 3]` key arrives here as one 12-byte slice).
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            let word = c.iter().rev().fold(0u64, |w, &b| w << 8 | u64::from(b));
            self.write_u64(word);
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let word = rest.iter().rev().fold(0u64, |w, &b| w << 8 | u64::from(b));
            self.write_u64(word);
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.write_u64(u64::from(v as u32));
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// A `HashMap` keyed by cell keys with [`FxHasher`].
pub type CellMap<V> = HashMap<CellKey, V, BuildHasherDefault<FxHasher>>;
