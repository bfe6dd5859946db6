//! [`PointCloud`]: the columns a file reader found, before they become a [`Scan`].

use crate::scan::{Scan, ScanPoint};
use nalgebra::Vector3;

/// The points of one frame as a file holds them, column by column. Non-finite positions
/// (the "no return" of organised PCL clouds) are kept here and dropped by [`Self::into_scan`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions in the sensor frame (m).
    pub positions: Vec<Vector3<f32>>,
    /// Return intensity, one per point, when the file has it.
    pub intensity: Option<Vec<f32>>,
    /// Seconds from the scan start (the earliest point time, so the minimum is 0), one per
    /// point, when the file has a time field (`t`, `time`, `timestamp`, `offset_time`).
    pub time: Option<Vec<f32>>,
    /// Scan line (ring) of each point, when the file has one.
    pub ring: Option<Vec<u16>>,
}

impl PointCloud {
    /// A cloud of positions only.
    pub fn from_positions(positions: Vec<Vector3<f32>>) -> Self {
        Self {
            positions,
            ..Self::default()
        }
    }

    /// Number of points (finite or not).
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// `true` when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Points whose position (or time, when present) is NaN or infinite.
    pub fn non_finite_count(&self) -> usize {
        (0..self.len())
            .filter(|&i| !self.point(i).is_finite())
            .count()
    }

    /// The scan of this cloud with its first point at `stamp_secs`, dropping non-finite points.
    pub fn into_scan(self, seq: u64, stamp_secs: f64) -> Scan {
        self.into_scan_counted(seq, stamp_secs).0
    }

    /// Like [`Self::into_scan`], also returning how many non-finite points were dropped.
    pub fn into_scan_counted(self, seq: u64, stamp_secs: f64) -> (Scan, usize) {
        let points: Vec<ScanPoint> = (0..self.len())
            .map(|i| self.point(i))
            .filter(ScanPoint::is_finite)
            .collect();
        let dropped = self.len() - points.len();
        let scan = Scan {
            seq,
            stamp_secs,
            points,
            no_returns: Vec::new(),
        };
        (scan, dropped)
    }

    /// Point `i` as a [`ScanPoint`]: missing columns give 0, a NaN intensity gives 0.
    fn point(&self, i: usize) -> ScanPoint {
        let intensity = self.intensity.as_ref().map_or(0.0, |v| v[i]);
        ScanPoint {
            position: self.positions[i],
            time_offset_secs: self.time.as_ref().map_or(0.0, |v| v[i]),
            intensity: if intensity.is_finite() {
                intensity
            } else {
                0.0
            },
            ring: self.ring.as_ref().map_or(0, |v| v[i]),
            beam: 0,
        }
    }

    /// Checks that every present column has one value per point (a bug otherwise).
    pub fn assert_well_formed(&self) {
        let n = self.len();
        assert!(self.intensity.as_ref().is_none_or(|v| v.len() == n));
        assert!(self.time.as_ref().is_none_or(|v| v.len() == n));
        assert!(self.ring.as_ref().is_none_or(|v| v.len() == n));
    }
}
