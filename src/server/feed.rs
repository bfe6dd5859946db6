//! The hand-off from the mapping thread and the SLAM thread to the live view
//! (`server::foxglove`): one slot that keeps the newest frame of each, and the view's counters.
//! Neither thread ever waits on it; a frame the view had no time to draw is replaced by the next
//! one and counted (`status.viewer_frames_dropped`, both kinds).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use nalgebra::{Matrix6, Vector3};

use crate::math::Pose;
use crate::server::state::Published;

/// What the live view draws of one scan.
#[derive(Debug)]
pub struct Frame {
    /// The map state after the scan (shared with the queries, not copied).
    pub state: Arc<Published>,
    /// The scan's stamp (s).
    pub stamp_secs: f64,
    /// The pose covariance over the left twist.
    pub covariance: Matrix6<f64>,
    /// The scan's points in the sensor frame.
    pub points: Vec<Vector3<f32>>,
}

/// What the live view draws of the allocentric layer, after an optimisation or a rebuilt map.
#[derive(Debug, Default)]
pub struct GlobalFrame {
    /// The newest keyframe's stamp (s).
    pub stamp_secs: f64,
    /// The optimised keyframe poses, oldest first; `None`: unchanged since the last frame.
    pub trajectory: Option<Vec<Pose>>,
    /// The global map's points (voxel centroids in the world frame); `None`: unchanged.
    pub map: Option<Vec<Vector3<f64>>>,
}

impl GlobalFrame {
    /// `self`, with what it leaves unchanged taken from `older` (a frame not drawn yet).
    fn over(mut self, older: Self) -> Self {
        self.trajectory = self.trajectory.or(older.trajectory);
        self.map = self.map.or(older.map);
        self
    }
}

/// What the live view counts, reported in `status`.
#[derive(Debug, Default)]
pub struct ViewerCounters {
    /// Viewers connected now.
    pub connected: Arc<AtomicU64>,
    /// Frames drawn and logged.
    pub frames_sent: AtomicU64,
    /// The feed, whose replaced frames are the drops.
    pub feed: Arc<Feed>,
}

/// The newest frame and whether the feed is closed.
#[derive(Debug, Default)]
struct Slot {
    frame: Option<Frame>,
    global: Option<GlobalFrame>,
    closed: bool,
}

/// A keep-newest slot between the mapping thread and the live view.
#[derive(Debug, Default)]
pub struct Feed {
    slot: Mutex<Slot>,
    ready: Condvar,
    dropped: AtomicU64,
}

/// What [`Feed::wait`] returns.
#[derive(Debug)]
pub enum Waited {
    /// The newest frame.
    Frame(Box<Frame>),
    /// The allocentric layer's newest frame (served after the mapping thread's).
    Global(Box<GlobalFrame>),
    /// No frame within the timeout.
    Idle,
    /// The feed was closed.
    Closed,
}

impl Feed {
    fn lock(&self) -> std::sync::MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Offers `frame`; a frame still waiting is replaced and counted as dropped. Never blocks
    /// beyond the slot's lock.
    pub fn offer(&self, frame: Frame) {
        let mut slot = self.lock();
        if slot.frame.replace(frame).is_some() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        drop(slot);
        self.ready.notify_one();
    }

    /// Offers the allocentric layer's `frame`; one still waiting is replaced (what `frame`
    /// leaves unchanged is kept from it) and counted as dropped. Never blocks beyond the lock.
    pub fn offer_global(&self, frame: GlobalFrame) {
        let mut slot = self.lock();
        let frame = match slot.global.take() {
            Some(older) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                frame.over(older)
            }
            None => frame,
        };
        slot.global = Some(frame);
        drop(slot);
        self.ready.notify_one();
    }

    /// Waits up to `timeout` for a frame: the mapping thread's first, then the SLAM thread's.
    pub fn wait(&self, timeout: Duration) -> Waited {
        let slot = self.lock();
        let (mut slot, _) = self
            .ready
            .wait_timeout_while(slot, timeout, |s| {
                s.frame.is_none() && s.global.is_none() && !s.closed
            })
            .unwrap_or_else(|p| p.into_inner());
        if let Some(frame) = slot.frame.take() {
            return Waited::Frame(Box::new(frame));
        }
        match slot.global.take() {
            Some(global) => Waited::Global(Box::new(global)),
            None if slot.closed => Waited::Closed,
            None => Waited::Idle,
        }
    }

    /// Closes the feed: the view stops after the frame still waiting.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Frames replaced before the view took them, since construction.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MultiResMap;
    use crate::server::state::StateId;

    fn frame(stamp_secs: f64) -> Frame {
        let map = MultiResMap::new(crate::map::MapConfig::default());
        Frame {
            state: Arc::new(Published {
                id: StateId::default(),
                view: map.view(),
                world_from_sensor: crate::math::Pose::identity(),
                cell_sizes: vec![],
            }),
            stamp_secs,
            covariance: Matrix6::identity(),
            points: vec![],
        }
    }

    #[test]
    fn keeps_the_newest_and_counts_the_replaced() {
        let feed = Feed::default();
        for s in 0..3 {
            feed.offer(frame(f64::from(s)));
        }
        assert_eq!(feed.dropped(), 2);
        match feed.wait(Duration::ZERO) {
            Waited::Frame(f) => assert_eq!(f.stamp_secs, 2.0),
            other => panic!("expected a frame, got {other:?}"),
        }
        assert!(matches!(feed.wait(Duration::ZERO), Waited::Idle));
        let map = vec![Vector3::new(1.0, 2.0, 3.0)];
        feed.offer_global(GlobalFrame {
            stamp_secs: 1.0,
            trajectory: Some(vec![Pose::identity()]),
            map: Some(map.clone()),
        });
        feed.offer(frame(3.0));
        feed.offer_global(GlobalFrame {
            stamp_secs: 2.0,
            trajectory: Some(vec![Pose::identity(); 2]),
            map: None,
        });
        assert_eq!(feed.dropped(), 3);
        assert!(matches!(feed.wait(Duration::ZERO), Waited::Frame(f) if f.stamp_secs == 3.0));
        match feed.wait(Duration::ZERO) {
            Waited::Global(g) => {
                assert_eq!(g.stamp_secs, 2.0);
                assert_eq!(g.trajectory.map(|t| t.len()), Some(2));
                assert_eq!(g.map, Some(map), "the map not drawn yet is kept");
            }
            other => panic!("expected a global frame, got {other:?}"),
        }
        feed.close();
        assert!(matches!(feed.wait(Duration::from_secs(5)), Waited::Closed));
    }
}
