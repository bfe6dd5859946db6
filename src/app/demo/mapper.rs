//! [`TappedMapper`]: any server [`Mapper`] with a tap that copies the map out of the mapping
//! thread now and then, into Foxglove clouds of a recording and cells for `map.png`.

use std::sync::{Arc, Mutex};

use nalgebra::Vector3;

use crate::app::map_cells_in;

/// The height slice of the demo's `map.png` below and above the robot (m).
const DEMO_SLICE_BELOW_M: f64 = 0.8;
/// See [`DEMO_SLICE_BELOW_M`].
const DEMO_SLICE_ABOVE_M: f64 = 2.0;
use crate::io::mcap::foxglove::map_entries;
use crate::io::mcap::record::Recorder;
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{PoseEstimate, ProcessError};
use crate::plot::MapCell;
use crate::scan::{OdomSample, Scan};
use crate::server::Mapper;

/// Copies the map every `period_secs` of sensor time: Foxglove clouds into a recorder (never
/// blocking: a full queue drops, counted by the recorder) and the cells into a shared slot.
pub struct MapTap {
    /// Where the map clouds go.
    pub recorder: Option<Arc<Recorder>>,
    /// The latest cells (all levels, coarsest first).
    pub cells: Arc<Mutex<Vec<MapCell>>>,
    /// Sensor seconds between two copies.
    pub period_secs: f64,
    last: f64,
}

impl MapTap {
    /// A tap every `period_secs`.
    pub fn new(recorder: Option<Arc<Recorder>>, period_secs: f64) -> Self {
        Self {
            recorder,
            cells: Arc::default(),
            period_secs,
            last: f64::NEG_INFINITY,
        }
    }

    fn observe(&mut self, map: &MultiResMap, stamp_secs: f64) {
        if stamp_secs - self.last < self.period_secs {
            return;
        }
        self.last = stamp_secs;
        if let Some(recorder) = &self.recorder {
            for entry in map_entries(map, stamp_secs) {
                recorder.record(entry);
            }
        }
        // The slice from 0.8 m below to 2 m above the map's centre (the robot): the floor under the MAV would
        // otherwise cover the storey's walls in the picture from above.
        let z = map.centre().z;
        let cells = map_cells_in(map, Some((z - DEMO_SLICE_BELOW_M, z + DEMO_SLICE_ABOVE_M)));
        *self.cells.lock().unwrap_or_else(|p| p.into_inner()) = cells;
    }
}

/// A mapper whose map is tapped after each processed scan.
pub struct TappedMapper<M> {
    inner: M,
    tap: MapTap,
}

impl<M: Mapper> TappedMapper<M> {
    /// `inner` with `tap`.
    pub fn new(inner: M, tap: MapTap) -> Self {
        Self { inner, tap }
    }
}

impl<M: Mapper> Mapper for TappedMapper<M> {
    fn process(&mut self, scan: &Scan, odom: &[OdomSample]) -> Result<PoseEstimate, ProcessError> {
        let estimate = self.inner.process(scan, odom)?;
        self.tap.observe(self.inner.map(), estimate.stamp_secs);
        Ok(estimate)
    }

    fn map(&self) -> &MultiResMap {
        self.inner.map()
    }

    fn world_from_sensor(&self) -> Pose {
        self.inner.world_from_sensor()
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn clear_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        self.inner.clear_box(min, max);
    }
}
