//! Geometry shared by every part of egomap: SE(3) with one written convention.
//!
//! Poses are `nalgebra::Isometry3<f64>` named `a_from_b` (`world_from_sensor * p_sensor = p_world`).
//! Points in scans are `f32` (metres); everything that accumulates is `f64`.

pub mod se3;

pub use se3::{Pose, Twist};
