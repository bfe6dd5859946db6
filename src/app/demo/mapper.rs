//! [`TappedMapper`]: any server [`Mapper`] with a tap that copies the map out of the mapping
//! thread now and then, into Foxglove clouds of a recording and cells for `map.png`.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;

use crate::app::map_cells_in;
use crate::io::mcap::foxglove::map_entries;
use crate::io::mcap::record::Recorder;
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{ImuReport, PoseEstimate, ProcessError};
use crate::plot::MapCell;
use crate::scan::{ImuSample, OdomSample, Scan};
use crate::server::Mapper;

/// The height slice of the demo's `map.png` below and above the robot (m).
const DEMO_SLICE_BELOW_M: f64 = 0.8;
/// See [`DEMO_SLICE_BELOW_M`].
const DEMO_SLICE_ABOVE_M: f64 = 0.8;

/// Copies the map every `period_secs` of sensor time: Foxglove clouds into a recorder (never
/// blocking: a full queue drops, counted by the recorder) and the cells into a shared slot.
pub struct MapTap {
    /// Where the map clouds go.
    pub recorder: Option<Arc<Recorder>>,
    /// The cells seen along the flight; [`SeenCells::resolved`] gives them for `map.png`.
    pub cells: Arc<Mutex<SeenCells>>,
    /// Sensor seconds between two copies.
    pub period_secs: f64,
    last: f64,
}

/// The occupied cells of every copy of the map, keyed by their edge and place: the map moves
/// with the robot and forgets what it leaves at fine resolution (the storey it flew through is
/// only coarse cells once it is outside), so the picture of a flight keeps what each place
/// looked like at the finest level that held it.
#[derive(Debug, Default)]
pub struct SeenCells {
    /// Edge length bits → cell index → the cell.
    by_size: HashMap<u64, HashMap<[i64; 3], MapCell>>,
}

impl SeenCells {
    fn index(centre: &Vector3<f64>, size: f64) -> [i64; 3] {
        [0, 1, 2].map(|k| (centre[k] / size).floor() as i64)
    }

    fn add(&mut self, cells: &[MapCell]) {
        for c in cells {
            let level = self.by_size.entry(c.size.to_bits()).or_default();
            level.insert(Self::index(&c.center, c.size), *c);
        }
    }

    /// The cells, coarsest first, each from the finest level that held it: a cell is left out
    /// where a finer cell lies inside it. Resolved once, when the picture is drawn, not on
    /// the mapping thread.
    pub fn resolved(&self) -> Vec<MapCell> {
        let mut sizes: Vec<f64> = self.by_size.keys().map(|b| f64::from_bits(*b)).collect();
        sizes.sort_by(|a, b| b.total_cmp(a));
        let mut out = Vec::new();
        for (i, &size) in sizes.iter().enumerate() {
            let finer: HashSet<[i64; 3]> = sizes[i + 1..]
                .iter()
                .flat_map(|s| self.by_size[&s.to_bits()].values())
                .map(|c| Self::index(&c.center, size))
                .collect();
            let level = &self.by_size[&size.to_bits()];
            out.extend(
                level
                    .iter()
                    .filter(|(index, _)| !finer.contains(*index))
                    .map(|(_, c)| *c),
            );
        }
        out
    }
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
        // The slice 0.8 m below and above the map's centre (the robot): the floor under the MAV
        // and the ceiling over it would otherwise cover the storey's walls seen from above.
        let z = map.centre().z;
        let cells = map_cells_in(map, Some((z - DEMO_SLICE_BELOW_M, z + DEMO_SLICE_ABOVE_M)));
        self.cells
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .add(&cells);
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

    fn add_imu(&mut self, samples: &[ImuSample]) -> ImuReport {
        self.inner.add_imu(samples)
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
