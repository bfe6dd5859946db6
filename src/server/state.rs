//! What the mapping thread publishes after each scan: an immutable view of the map and the state
//! it belongs to. Queries load the latest one (one atomic pointer load) and never wait.

use std::sync::Arc;

use arc_swap::ArcSwap;

use crate::map::MapView;
use crate::math::Pose;
use crate::wire::proto;

/// The map state a reply was answered from.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateId {
    /// Sequence number of the last integrated scan (0 with `scans_integrated` 0).
    pub scan_seq: u64,
    /// Its stamp (s).
    pub stamp_secs: f64,
    /// Scans integrated since the start or the last reset.
    pub scans_integrated: u64,
}

/// One consistent, immutable map state.
#[derive(Debug)]
pub struct Published {
    /// Which state this is.
    pub id: StateId,
    /// The map at that state.
    pub view: MapView,
    /// The sensor pose at that state.
    pub world_from_sensor: Pose,
    /// Cell edge of each level (m).
    pub cell_sizes: Vec<f64>,
}

/// The latest [`Published`] state, swapped atomically by the mapping thread.
#[derive(Debug)]
pub struct LatestState(ArcSwap<Published>);

impl LatestState {
    /// Starts at `first`.
    pub fn new(first: Published) -> Self {
        Self(ArcSwap::from_pointee(first))
    }

    /// The latest state (a pointer copy: never blocks on the mapper).
    pub fn load(&self) -> Arc<Published> {
        self.0.load_full()
    }

    /// Replaces the latest state.
    pub fn store(&self, next: Published) {
        self.0.store(Arc::new(next));
    }
}

impl From<StateId> for proto::MapState {
    fn from(id: StateId) -> Self {
        Self {
            scan_seq: id.scan_seq,
            stamp_secs: id.stamp_secs,
            scans_integrated: id.scans_integrated,
        }
    }
}
