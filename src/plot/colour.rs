//! The colour map of every picture: Google's Turbo (Mikhailov 2019), sampled at 9 points and
//! interpolated linearly: dark blue (low) through green and yellow to dark red (high).

use plotters::style::RGBColor;

const TURBO: [(u8, u8, u8); 9] = [
    (48, 18, 59),
    (65, 105, 225),
    (40, 170, 230),
    (30, 215, 160),
    (120, 245, 80),
    (205, 230, 50),
    (250, 170, 40),
    (230, 80, 20),
    (122, 4, 3),
];

/// The Turbo colour of `v` in `[lo, hi]` (clamped; the middle colour when `lo == hi`).
pub fn turbo(v: f64, lo: f64, hi: f64) -> RGBColor {
    let s = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let s = if s.is_finite() { s } else { 0.0 };
    let x = s * (TURBO.len() - 1) as f64;
    let k = (x.floor() as usize).min(TURBO.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (TURBO[k], TURBO[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}
