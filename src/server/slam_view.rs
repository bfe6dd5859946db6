//! What the SLAM thread hands to the live view (`serve --foxglove --slam`): the optimised
//! trajectory after each optimisation, and the global map (the keyframes fused at their
//! optimised poses, [`Slam::global_map`] at `slam.view_voxel_m`, as `global/map` answers it at
//! that voxel) rebuilt when keyframes were added or the graph optimised, at most every
//! `slam.view_period_secs`, and only while a viewer is connected (a viewer that connects later
//! gets it within a second). Both go to the view's keep-newest [`Feed`]: the SLAM thread never
//! waits on the viewer, and a frame the view had no time to draw is replaced, counted
//! (`status.viewer_frames_dropped`).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::feed::{GlobalFrame, ViewerCounters};
use crate::slam::Slam;

/// How often the SLAM thread looks again for a viewer while the map waits for one.
const NO_VIEWER_POLL: Duration = Duration::from_secs(1);

/// The SLAM thread's side of the live view.
pub(crate) struct SlamView {
    viewer: Arc<ViewerCounters>,
    voxel_m: f64,
    period: Duration,
    /// When the map was last built.
    built: Option<Instant>,
    /// Keyframes were added or the graph optimised since the map was built.
    dirty: bool,
}

impl SlamView {
    /// The view of `viewer`, at the layer's `slam.view_voxel_m` and `view_period_secs`.
    pub(crate) fn new(viewer: Arc<ViewerCounters>, slam: &Slam) -> Self {
        let config = slam.config();
        Self {
            viewer,
            voxel_m: config.view_voxel_m,
            period: Duration::from_secs_f64(config.view_period_secs),
            built: None,
            dirty: true,
        }
    }

    /// The graph changed (a keyframe, a reset): the map is rebuilt when due.
    pub(crate) fn changed(&mut self) {
        self.dirty = true;
    }

    /// The graph was optimised (or reset): its trajectory now, the map when due.
    pub(crate) fn optimised(&mut self, slam: &Slam) {
        self.dirty = true;
        self.viewer.feed.offer_global(GlobalFrame {
            stamp_secs: stamp(slam),
            trajectory: Some(slam.keyframe_poses().to_vec()),
            map: None,
        });
    }

    /// How long the SLAM thread may sleep before [`SlamView::draw_if_due`] has work: `None`
    /// when the map is up to date.
    pub(crate) fn due_in(&self) -> Option<Duration> {
        if !self.dirty {
            return None;
        }
        if self.viewer.connected.load(Ordering::Relaxed) == 0 {
            return Some(NO_VIEWER_POLL);
        }
        let since = self.built.map_or(self.period, |b| b.elapsed());
        Some(self.period.saturating_sub(since))
    }

    /// Builds the global map and hands it to the view when it changed, its period is over and
    /// a viewer is connected.
    pub(crate) fn draw_if_due(&mut self, slam: &Slam) {
        if self.due_in() != Some(Duration::ZERO) {
            return;
        }
        let start = Instant::now();
        let map = slam.global_map(self.voxel_m);
        tracing::debug!(
            "slam view: global map of {} keyframes, {} points at {} m in {:.1} ms",
            slam.keyframes().len(),
            map.len(),
            self.voxel_m,
            start.elapsed().as_secs_f64() * 1e3
        );
        self.viewer.feed.offer_global(GlobalFrame {
            stamp_secs: stamp(slam),
            trajectory: None,
            map: Some(map),
        });
        self.built = Some(Instant::now());
        self.dirty = false;
    }
}

/// The newest keyframe's stamp (0 for an empty graph).
fn stamp(slam: &Slam) -> f64 {
    slam.keyframes().last().map_or(0.0, |k| k.stamp_secs)
}
