//! Geometry shared by every part of egomap: SE(3) with one written convention, and the grid
//! vocabulary (cell keys, cell centres, a hash for keys).
//!
//! Poses are `nalgebra::Isometry3<f64>` named `a_from_b` (`world_from_sensor * p_sensor = p_world`).
//! Points in scans are `f32` (metres); everything that accumulates is `f64`.

pub mod grid;
pub mod se3;
pub mod stats;

pub use se3::{Pose, Twist};

/// `x.floor() as i32` (saturating, NaN → 0) without a libm call on targets lacking SSE4.1.
#[inline]
pub fn floor_i32(x: f64) -> i32 {
    let i = x as i32;
    if f64::from(i) > x {
        i.saturating_sub(1)
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_floor_equals_floor() {
        let xs = [
            0.0, -0.0, 0.5, -0.5, 1.0, -1.0, -1e-300, 2.999_999, -2.000_001, 1e12, -1e12,
        ];
        for x in xs {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
        assert_eq!(floor_i32(f64::NAN), 0);
    }
}
