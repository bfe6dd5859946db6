//! The lane between the mapping thread and the SLAM thread ([`super::slam`]): what the mapping
//! thread copies into it ([`KeyframeTap`]), its bounds, and what the SLAM thread reports for
//! `status`. Below the transport (generic over the job type), so that the transport's context
//! can hold it without importing the thread.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use super::inbox::{Capacities, Inbox};
use crate::config::ConfigError;
use crate::map::{MapConfig, MultiResMap};
use crate::math::Pose;
use crate::pipeline::PoseEstimate;
use crate::registration::RegistrationConfig;
use crate::slam::{KeyframeCopy, Slam, SlamConfig, SlamStats};
use crate::wire::proto;

/// Keyframes the lane to the SLAM thread holds. A keyframe is taken every metre or so, a few a
/// second at most, and one is registered in tens of milliseconds: eight waiting means the thread
/// is far behind (and bounds the memory held: eight copies of the finer levels' recent points,
/// 12 bytes a point).
pub const KEYFRAME_CAPACITY: usize = 8;

/// What the allocentric layer needs (`ServerOptions::slam`).
#[derive(Clone, Debug, PartialEq)]
pub struct SlamSetup {
    /// Keyframes, edges, loop closure, optimisation (`[slam]`).
    pub slam: SlamConfig,
    /// The map geometry keyframes are registered with (`[map]`).
    pub map: MapConfig,
    /// The registration of loop candidates (`[registration]`).
    pub registration: RegistrationConfig,
}

/// A keyframe's copy on its way to the SLAM thread, with the epoch (resets) it was taken in.
pub(crate) struct Captured {
    pub(crate) epoch: u64,
    pub(crate) copy: KeyframeCopy,
}

/// What the SLAM thread last reported.
#[derive(Default)]
struct Gauges {
    /// The epoch of the graph `stats` describe.
    epoch: u64,
    /// The current graph's counters.
    stats: SlamStats,
    /// The current graph's last optimisation (ms, 0 before its first).
    last_optimisation_ms: f64,
    /// Refusals in the graphs of earlier epochs (the `status` counters that are cumulative).
    earlier: Refusals,
}

/// The refusals of a graph: events that `status` counts since the start, across resets.
#[derive(Clone, Copy, Debug, Default)]
struct Refusals {
    keyframes: usize,
    loops: usize,
}

impl Refusals {
    fn of(stats: &SlamStats) -> Self {
        Self {
            keyframes: stats.keyframes_rejected,
            loops: stats.loop_closures_rejected,
        }
    }

    fn add(self, other: Self) -> Self {
        Self {
            keyframes: self.keyframes + other.keyframes,
            loops: self.loops + other.loops,
        }
    }
}

/// The lane between the mapping thread, the network callbacks and the SLAM thread, and what the
/// SLAM thread reports for `status`.
pub(crate) struct SlamLink<J> {
    pub(crate) inbox: Inbox<Captured, J, ()>,
    /// An empty layer of the configuration: each epoch starts from a copy.
    pub(crate) empty: Slam,
    gauges: Mutex<Gauges>,
    /// Copies the mapping thread did not queue: fewer points than `slam.min_keyframe_points`
    /// before subsampling (retried at the next scan).
    copies_refused: AtomicU64,
    /// Keyframes queued or being added: raised by the mapping thread before it queues one (and
    /// lowered when the queue dropped one), lowered by the SLAM thread once one is done and
    /// reported. 0 means the reported gauges are final for what was queued.
    pub(crate) pending: AtomicU64,
    /// The epoch the mapping thread is in (`control/reset`s so far): raised by
    /// [`KeyframeTap::reset`] before any keyframe of the new epoch is queued, so the SLAM thread
    /// and `status` know of a reset before the next keyframe arrives.
    epoch: AtomicU64,
}

impl<J> SlamLink<J> {
    /// The lane of `setup` (validated), its job lane `job_capacity` long.
    pub(crate) fn new(setup: &SlamSetup, job_capacity: usize) -> Result<Self, ConfigError> {
        Ok(Self {
            inbox: Inbox::new(Capacities {
                scans: KEYFRAME_CAPACITY,
                jobs: job_capacity,
                odom: 1,
                imu: 1,
            }),
            empty: Slam::new(&setup.slam, &setup.map, &setup.registration)?,
            gauges: Mutex::default(),
            copies_refused: AtomicU64::new(0),
            pending: AtomicU64::new(0),
            epoch: AtomicU64::new(0),
        })
    }

    /// The mapping thread's side of the lane.
    pub(crate) fn tap(&self) -> KeyframeTap {
        KeyframeTap {
            config: self.empty.config().clone(),
            last: None,
            epoch: 0,
        }
    }

    /// The epoch the mapping thread is in: the SLAM thread's graph must be of it.
    pub(crate) fn epoch(&self) -> u64 {
        self.epoch.load(Ordering::Acquire)
    }

    /// The SLAM thread's graph after a keyframe or an optimisation.
    pub(crate) fn report(&self, slam: &Slam, last_optimisation_ms: Option<f64>) {
        let mut gauges = self.gauges.lock().unwrap_or_else(|p| p.into_inner());
        gauges.stats = slam.stats();
        if let Some(ms) = last_optimisation_ms {
            gauges.last_optimisation_ms = ms;
        }
    }

    /// The SLAM thread dropped the graph of the last epoch for an empty one (`fresh`) of
    /// `epoch`: its refusals are kept, its graph's figures start again.
    pub(crate) fn start_epoch(&self, epoch: u64, fresh: &Slam) {
        let mut gauges = self.gauges.lock().unwrap_or_else(|p| p.into_inner());
        gauges.earlier = gauges.earlier.add(Refusals::of(&gauges.stats));
        gauges.stats = fresh.stats();
        gauges.last_optimisation_ms = 0.0;
        gauges.epoch = epoch;
    }

    /// Writes the `slam_*` fields of `status`: the current graph's figures (0 after a reset the
    /// SLAM thread has not yet taken up: the new graph is empty), the refusals since the start.
    pub(crate) fn fill_status(&self, status: &mut proto::Status) {
        let gauges = self.gauges.lock().unwrap_or_else(|p| p.into_inner());
        let refused = gauges.earlier.add(Refusals::of(&gauges.stats));
        status.slam_loops_rejected = refused.loops as u64;
        status.slam_keyframes_rejected =
            refused.keyframes as u64 + self.copies_refused.load(Ordering::Relaxed);
        if gauges.epoch == self.epoch() {
            let s = &gauges.stats;
            status.slam_keyframes = s.keyframes as u32;
            status.slam_edges = s.edges as u32;
            status.slam_loops_accepted = s.loop_closures_accepted as u64;
            status.slam_loops_switched_off = s.loop_closures_switched_off as u64;
            status.slam_optimisations = s.optimisations as u64;
            status.slam_last_optimisation_ms = gauges.last_optimisation_ms;
        }
        drop(gauges);
        status.slam_keyframes_dropped = self.inbox.scans_dropped();
        status.slam_queue_depth = self.pending.load(Ordering::Acquire) as u32;
    }
}

/// The mapping thread's part: decides when a keyframe is due and copies it into the lane.
pub(crate) struct KeyframeTap {
    config: SlamConfig,
    /// The pose of the last keyframe captured in this epoch.
    last: Option<Pose>,
    epoch: u64,
}

impl KeyframeTap {
    /// After an accepted scan: copies a keyframe's points when one is due and queues them
    /// (never waits; a full lane drops its oldest copy, counted). A copy with too few points is
    /// counted and retried at the next scan; one left with too few after subsampling is refused
    /// on the SLAM thread (counted), and the next is due after the distance or angle again.
    pub(crate) fn offer<J>(
        &mut self,
        link: &SlamLink<J>,
        map: &MultiResMap,
        estimate: &PoseEstimate,
    ) {
        let pose = &estimate.world_from_sensor;
        if !self.config.keyframe_due(self.last.as_ref(), pose) {
            return;
        }
        let copy = KeyframeCopy::of(
            map,
            estimate.stamp_secs,
            pose,
            &estimate.covariance,
            &self.config,
        );
        if copy.points_in_world.len() < self.config.min_keyframe_points {
            // Fewer before subsampling: it would be refused; the next scan tries again.
            link.copies_refused.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(
                "slam: scan {} gives no keyframe: too few points",
                estimate.seq
            );
            return;
        }
        self.last = Some(*pose);
        let captured = Captured {
            epoch: self.epoch,
            copy,
        };
        link.pending.fetch_add(1, Ordering::AcqRel);
        if link.inbox.push_scan(captured).is_some() {
            link.pending.fetch_sub(1, Ordering::AcqRel);
            tracing::debug!("slam: keyframe lane full, dropped the oldest keyframe");
        }
    }

    /// The map was reset: the next keyframe starts a new graph; the SLAM thread drops the old
    /// one when it next wakes (its keyframes still queued are not added).
    pub(crate) fn reset<J>(&mut self, link: &SlamLink<J>) {
        self.epoch += 1;
        self.last = None;
        link.epoch.store(self.epoch, Ordering::Release);
    }
}
