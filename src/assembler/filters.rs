//! The seed's filters on a line: the self filter (points on the robot's own body and
//! propellers, configured as boxes and cylinders in the base frame) and the shadow (veiling)
//! filter for mixed pixels at jump edges (as ROS's laser shadow filter and the seed's
//! `mod_laser_filters`): neighbouring returns whose segment lies within `min_angle_deg` of the
//! line of sight are a jump edge and both dropped, unless they lie on a surface seen at
//! grazing incidence (a floor far ahead: steady range steps).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// One part of the robot's body, in the base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case")]
pub enum BodyPart {
    /// An axis-aligned box.
    Box {
        /// Lower corner (m).
        min_m: [f64; 3],
        /// Upper corner (m).
        max_m: [f64; 3],
    },
    /// A cylinder (a propeller disc, an arm).
    Cylinder {
        /// Centre (m).
        centre_m: [f64; 3],
        /// Direction of the axis (normalised here).
        axis: [f64; 3],
        /// Radius (m).
        radius_m: f64,
        /// Length along the axis (m), centred on `centre_m`.
        length_m: f64,
    },
}

impl BodyPart {
    /// `true` when `p` (base frame) is inside the part (its surface included).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        match self {
            Self::Box { min_m, max_m } => (0..3).all(|i| p[i] >= min_m[i] && p[i] <= max_m[i]),
            Self::Cylinder {
                centre_m,
                axis,
                radius_m,
                length_m,
            } => {
                let axis = Vector3::from(*axis).normalize();
                let d = p - Vector3::from(*centre_m);
                let along = d.dot(&axis);
                along.abs() <= length_m / 2.0 && (d - axis * along).norm() <= *radius_m
            }
        }
    }

    /// Rejects empty, inverted or non-finite parts.
    pub fn validate(&self, key: &str) -> Result<(), ConfigError> {
        let ok = match self {
            Self::Box { min_m, max_m } => {
                (0..3).all(|i| min_m[i].is_finite() && max_m[i].is_finite() && min_m[i] <= max_m[i])
            }
            Self::Cylinder {
                centre_m,
                axis,
                radius_m,
                length_m,
            } => {
                let axis = Vector3::from(*axis);
                centre_m.iter().all(|v| v.is_finite())
                    && axis.iter().all(|v| v.is_finite())
                    && axis.norm() > 1e-9
                    && *radius_m > 0.0
                    && radius_m.is_finite()
                    && *length_m > 0.0
                    && length_m.is_finite()
            }
        };
        if ok {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                key,
                "a box needs finite min_m <= max_m; a cylinder a finite centre, a non-zero axis, \
                 radius_m > 0 and length_m > 0",
            ))
        }
    }
}

/// The shadow filter's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowFilter {
    /// Whether the filter runs.
    pub enabled: bool,
    /// Neighbouring returns whose segment is closer than this to the line of sight (degrees)
    /// are a jump edge and dropped.
    pub min_angle_deg: f64,
    /// Neighbours on each side compared with a return.
    pub window: usize,
    /// A range step shorter than this is noise or a surface, never a veil (m). Without it a
    /// near wall's range noise (1.5 cm on the Hokuyo, beams 4 mm apart at 1 m) looks like a
    /// jump along the line of sight; a mixed pixel between surfaces closer than this errs by
    /// less than it.
    pub min_jump_m: f64,
}

impl Default for ShadowFilter {
    fn default() -> Self {
        Self {
            enabled: true,
            min_angle_deg: 10.0,
            window: 1,
            min_jump_m: 0.1,
        }
    }
}

impl ShadowFilter {
    /// Rejects angles outside (0, 90) degrees, windows outside 1..=16 and a negative or
    /// non-finite minimum jump.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.min_jump_m.is_finite() && self.min_jump_m >= 0.0) {
            return Err(ConfigError::invalid(
                "assembler.shadow_filter.min_jump_m",
                "must be a finite length >= 0",
            ));
        }
        if !(self.min_angle_deg > 0.0 && self.min_angle_deg < 90.0) {
            return Err(ConfigError::invalid(
                "assembler.shadow_filter.min_angle_deg",
                "must be in (0, 90) degrees",
            ));
        }
        if !(1..=16).contains(&self.window) {
            return Err(ConfigError::invalid(
                "assembler.shadow_filter.window",
                "must be in 1..=16",
            ));
        }
        Ok(())
    }

    /// Marks in `shadowed` the beams of `ranges` (returns: finite, in `[min, max]`) at a jump
    /// edge: both ends of every pair within `window` beams whose range step exceeds
    /// `min_jump_m` and whose segment lies within `min_angle_deg` of the line of sight (the
    /// mixed pixels and the edge's own last returns, as ROS's shadow filter), except returns
    /// whose range steps are those of a surface seen at grazing incidence. `increment_rad` is
    /// the angle between beams.
    pub(super) fn mark(
        &self,
        ranges: &[f32],
        (min, max): (f32, f32),
        increment_rad: f64,
        shadowed: &mut Vec<bool>,
    ) {
        shadowed.clear();
        shadowed.resize(ranges.len(), false);
        if !self.enabled {
            return;
        }
        let tan_min = self.min_angle_deg.to_radians().tan();
        let min_jump = self.min_jump_m;
        // Comparisons are false for NaN; +inf (no return) is above `max`, -inf below `min`.
        let valid = |r: f32| (r >= min) & (r <= max);
        // (cos, sin) of the angle between beams `k` apart, for k in 1..=window (at most 16).
        let mut trig = [(0.0, 0.0); 17];
        for (k, t) in trig.iter_mut().enumerate().take(self.window + 1) {
            let (sin, cos) = (k as f64 * increment_rad.abs()).sin_cos();
            *t = (cos, sin);
        }
        // Whether the segment between returns `a` and `b`, `k` beams apart, veils.
        let veils = |a: f64, b: f64, k: usize| {
            let (cos, sin) = trig[k];
            let (near, far) = if a <= b { (a, b) } else { (b, a) };
            let along = far * cos - near;
            along > min_jump && far * sin < tan_min * along
        };
        // The step test in `f32`: `x <= threshold` exactly when `f64::from(x) <= min_jump`.
        let threshold = {
            let t = min_jump as f32;
            if f64::from(t) > min_jump {
                t.next_down()
            } else {
                t
            }
        };
        let n = ranges.len();
        for k in 1..=self.window.min(n.saturating_sub(1)) {
            // A veil's step is longer than `min_jump` (`along` is at most the step): the pairs
            // that pass this branch-free pass (a few per line) take the full test.
            let (near, far) = (&ranges[..n - k], &ranges[k..]);
            let mut i = 0;
            for (a, b) in near.chunks(CHUNK).zip(far.chunks(CHUNK)) {
                let mut any = false;
                for (&ri, &rj) in a.iter().zip(b) {
                    any |= valid(ri) & valid(rj) & ((rj - ri).abs() > threshold);
                }
                if any {
                    for (offset, (&ri, &rj)) in a.iter().zip(b).enumerate() {
                        let step = valid(ri) & valid(rj) & ((rj - ri).abs() > threshold);
                        if step && veils(f64::from(ri), f64::from(rj), k) {
                            for end in [i + offset, i + offset + k] {
                                if !grazing(ranges, end, &valid) {
                                    shadowed[end] = true;
                                }
                            }
                        }
                    }
                }
                i += a.len();
            }
        }
    }
}

/// Beams per block of the shadow filter's step pass.
const CHUNK: usize = 32;

/// Relative tolerance between consecutive range steps of a surface at grazing incidence: on a
/// plane seen at angle θ the step ratio of beams δ apart is about 1 − 2δ/θ, within 0.17 for
/// θ ≥ 3° at the Hokuyo's 0.25°.
const GRAZING_STEP_RELATIVE: f64 = 0.17;
/// Absolute tolerance between consecutive range steps (m): the range noise of the steps.
const GRAZING_STEP_ABSOLUTE_M: f64 = 0.02;

/// `true` when return `i` lies on a surface seen at grazing incidence: its range steps to
/// both neighbours and the next step on each side agree in sign and size (a floor far ahead:
/// a slowly changing progression), unlike a mixed pixel, whose range is drawn anywhere between
/// the two surfaces it floats between, so that its steps to its neighbours (themselves mixed
/// along an edge that a scan line runs down) do not progress.
fn grazing(ranges: &[f32], i: usize, valid: &impl Fn(f32) -> bool) -> bool {
    let step = |a: usize, b: usize| -> Option<f64> {
        let (ra, rb) = (*ranges.get(a)?, *ranges.get(b)?);
        (valid(ra) && valid(rb)).then(|| f64::from(rb) - f64::from(ra))
    };
    let agree = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => {
            let tolerance = GRAZING_STEP_RELATIVE * a.abs().max(b.abs()) + GRAZING_STEP_ABSOLUTE_M;
            a * b > 0.0 && (a - b).abs() <= tolerance
        }
        _ => false,
    };
    let (d1, d2) = (i.checked_sub(1).and_then(|h| step(h, i)), step(i, i + 1));
    let d0 = i.checked_sub(2).and_then(|g| step(g, g + 1));
    let d3 = step(i + 1, i + 2);
    agree(d1, d2) && agree(d0, d1) && agree(d2, d3)
}
