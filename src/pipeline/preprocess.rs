//! Preprocessing: drop non-finite points and those outside the range band (counted), and the
//! optional voxel subsampling of the points registration sees.

use nalgebra::Vector3;

use crate::registration::{CellMap, cell_key};
use crate::scan::{Scan, ScanPoint};

/// The usable points of a scan and what was dropped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Preprocessed {
    /// Finite points within `[min_range, max_range)`, in acquisition order.
    pub points: Vec<ScanPoint>,
    /// Points with a NaN or infinite coordinate or time.
    pub dropped_non_finite: usize,
    /// Points closer than the minimum or beyond the maximum range.
    pub dropped_range: usize,
}

/// Keeps the finite points of `scan` with range in `[min_range_m, max_range_m)`.
pub fn crop(scan: &Scan, min_range_m: f64, max_range_m: f64) -> Preprocessed {
    let mut out = Preprocessed {
        points: Vec::with_capacity(scan.points.len()),
        ..Preprocessed::default()
    };
    for p in &scan.points {
        if !p.is_finite() || p.time_offset_secs < 0.0 {
            out.dropped_non_finite += 1;
            continue;
        }
        let range = f64::from(p.position.norm());
        if range < min_range_m || range >= max_range_m {
            out.dropped_range += 1;
            continue;
        }
        out.points.push(*p);
    }
    out
}

/// The first point of every voxel of edge `voxel_m`, in input order.
pub fn voxel_subsample(points: &[Vector3<f64>], voxel_m: f64) -> Vec<Vector3<f64>> {
    let mut seen: CellMap<()> = CellMap::default();
    seen.reserve(points.len() / 4);
    points
        .iter()
        .filter(|p| seen.insert(cell_key(p, voxel_m), ()).is_none())
        .copied()
        .collect()
}

/// `true` when the points span less than `extent_m` on every axis (all at one spot).
pub fn is_collapsed(points: &[Vector3<f64>], extent_m: f64) -> bool {
    let Some(first) = points.first() else {
        return true;
    };
    let (mut lo, mut hi) = (*first, *first);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (hi - lo).max() < extent_m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_counts_what_it_drops() {
        let mut scan = Scan::from_positions(
            0,
            0.0,
            [
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.1, 0.0, 0.0),
                Vector3::new(f32::NAN, 0.0, 0.0),
                Vector3::new(100.0, 0.0, 0.0),
            ],
        );
        scan.points[0].time_offset_secs = 0.1;
        let out = crop(&scan, 0.3, 30.0);
        assert_eq!(out.points.len(), 1);
        assert_eq!((out.dropped_non_finite, out.dropped_range), (1, 2));
    }

    #[test]
    fn voxel_subsample_keeps_one_point_per_voxel() {
        let points: Vec<_> = (0..100)
            .map(|i| Vector3::new(i as f64 * 0.01, 0.0, 0.0))
            .collect();
        let kept = voxel_subsample(&points, 0.1);
        assert_eq!(kept.len(), 10);
        assert_eq!(kept[0], points[0]);
        assert!(is_collapsed(&[Vector3::zeros(); 5], 0.01));
        assert!(!is_collapsed(&points, 0.5));
    }
}
