//! The hand-off from the mapping thread to the live view (`server::foxglove`): one slot that
//! keeps the newest frame, and the view's counters. The mapping thread never waits on it; a frame
//! the view had no time to draw is replaced by the next one and counted
//! (`status.viewer_frames_dropped`).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use nalgebra::{Matrix6, Vector3};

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

    /// Waits up to `timeout` for a frame.
    pub fn wait(&self, timeout: Duration) -> Waited {
        let slot = self.lock();
        let (mut slot, _) = self
            .ready
            .wait_timeout_while(slot, timeout, |s| s.frame.is_none() && !s.closed)
            .unwrap_or_else(|p| p.into_inner());
        match slot.frame.take() {
            Some(frame) => Waited::Frame(Box::new(frame)),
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
        feed.close();
        assert!(matches!(feed.wait(Duration::from_secs(5)), Waited::Closed));
    }
}
