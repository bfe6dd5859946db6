//! The allocentric layer beside the server (DESIGN.md §10), off the mapping thread.
//!
//! The mapping thread only decides and copies a keyframe
//! ([`KeyframeTap`](super::slam_link::KeyframeTap): the rule of
//! [`crate::slam::SlamConfig::keyframe_due`], then [`crate::slam::KeyframeCopy::of`], the map's
//! recent points as they are) and hands it to the SLAM thread through a bounded lane that never
//! blocks it: when full, the oldest keyframe still waiting is dropped and counted
//! (`status.slam_keyframes_dropped`). The SLAM thread owns the [`Slam`]: it makes the keyframe
//! (moved into its frame, subsampled), adds it, publishes it on `global/keyframes`, looks for its
//! loop closures, optimises when one was added and publishes `global/trajectory`; between two
//! keyframes it answers `global/map` requests (its job lane, refused when full). With the live
//! view it also hands the view the optimised trajectory and, at most every
//! `slam.view_period_secs`, the global map ([`super::slam_view`]), never waiting on it. Obstacle
//! queries are answered from the egocentric map's state and never touch it.
//!
//! A `control/reset` restarts the trajectory in a new odometry frame: the mapping thread raises
//! the link's epoch, and the SLAM thread, when it next wakes (a keyframe or a `global/map`
//! request), starts a new graph; keyframes of the old epoch still queued are not added. The
//! graph's `status` figures start again with it, the refusals keep counting
//! (`SlamLink::start_epoch`).

use std::sync::Arc;
use std::sync::atomic::Ordering;

use prost::Message;
use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Publisher;

use super::inbox::Next;
use super::query::error::{ErrorKind, RequestError};
use super::query::global_map::{self, GraphState};
use super::slam_link::{Captured, SlamLink};
use super::slam_view::SlamView;
use super::transport::{self, Context, DeclareError, Job};
use crate::slam::Slam;
use crate::wire::{self, proto};

/// The publishers the SLAM thread writes to.
pub(crate) struct SlamOutputs {
    trajectory: Publisher<'static>,
    keyframes: Publisher<'static>,
}

impl SlamOutputs {
    /// Declares `global/trajectory` and `global/keyframes`.
    pub(crate) async fn declare(
        session: &Session,
        keys: &super::keys::Keys,
    ) -> Result<Self, DeclareError> {
        Ok(Self {
            trajectory: transport::publisher::<proto::GlobalTrajectory>(
                session,
                keys.global_trajectory(),
            )
            .await?,
            keyframes: transport::publisher::<proto::KeyframeAdded>(
                session,
                keys.global_keyframes(),
            )
            .await?,
        })
    }

    fn put(publisher: &Publisher<'static>, bytes: Vec<u8>) {
        if let Err(e) = publisher.put(bytes).wait() {
            tracing::warn!("cannot publish on {}: {e}", publisher.key_expr());
        }
    }
}

/// The SLAM thread's own state.
struct SlamThread {
    ctx: Arc<Context>,
    outputs: SlamOutputs,
    slam: Slam,
    epoch: u64,
    /// The live view's feed, when `serve --foxglove` runs one.
    view: Option<SlamView>,
}

/// Runs until the lane is closed; `global/map` requests still queued then are answered
/// "stopping".
pub(crate) fn slam_loop(ctx: Arc<Context>, outputs: SlamOutputs) {
    let Some(link) = ctx.slam.as_ref() else {
        return;
    };
    // The lowest priority: the graph is background work that must not delay query answers or
    // the mapper; under load it falls behind and its lane drops keyframes, counted.
    super::priority::idle_priority();
    let slam = link.empty.clone();
    let view = (ctx.viewer.clone()).map(|viewer| SlamView::new(viewer, &slam));
    let mut thread = SlamThread {
        ctx: ctx.clone(),
        outputs,
        slam,
        epoch: 0,
        view,
    };
    loop {
        let due_in = thread.view.as_ref().and_then(SlamView::due_in);
        let next = match due_in {
            Some(timeout) => link.inbox.wait_timeout(timeout),
            None => Some(link.inbox.wait()),
        };
        thread.catch_up(link);
        let Some(next) = next else {
            thread.draw_if_due();
            continue;
        };
        match next {
            Next::Scan(captured) => {
                thread.keyframe(link, captured);
                link.pending.fetch_sub(1, Ordering::AcqRel);
            }
            Next::Job(job) => thread.job(&job),
            Next::Closed => break,
        }
        thread.draw_if_due();
    }
    for job in link.inbox.drain_jobs() {
        let stopping = RequestError::new(ErrorKind::NotReady, "the server is stopping");
        job.reply.send(Err(stopping));
    }
}

impl SlamThread {
    /// After a `control/reset`: an empty graph of the mapping thread's epoch.
    fn catch_up(&mut self, link: &SlamLink<Job>) {
        let epoch = link.epoch();
        if epoch != self.epoch {
            self.slam = link.empty.clone();
            self.epoch = epoch;
            link.start_epoch(epoch, &self.slam);
            if let Some(view) = &mut self.view {
                view.optimised(&self.slam);
            }
        }
    }

    /// Hands the view the global map when it is due.
    fn draw_if_due(&mut self) {
        if let Some(view) = &mut self.view {
            view.draw_if_due(&self.slam);
        }
    }

    /// Adds the keyframe, publishes it, closes its loops and optimises when one was added; one
    /// of an epoch before a reset is left out (its graph is gone).
    fn keyframe(&mut self, link: &SlamLink<Job>, captured: Captured) {
        if captured.epoch != self.epoch {
            tracing::debug!(
                "slam: a keyframe of epoch {} after the reset to {}: not added",
                captured.epoch,
                self.epoch
            );
            return;
        }
        let config = self.slam.config();
        let added = match captured.copy.into_keyframe(config) {
            Ok(keyframe) => self.slam.add_keyframe(keyframe).map_err(|e| e.to_string()),
            Err(e) => {
                self.slam.count_rejected();
                Err(e.to_string())
            }
        };
        if let Err(e) = added {
            tracing::debug!("slam: keyframe refused: {e}");
            link.report(&self.slam, None);
            return;
        }
        if let Some(added) = wire::keyframe_added(&self.slam, self.epoch) {
            SlamOutputs::put(&self.outputs.keyframes, added.encode_to_vec());
        }
        if let Some(view) = &mut self.view {
            view.changed();
        }
        let mut optimisation_ms = None;
        if self.slam.close_loops() > 0 {
            match self.slam.optimise() {
                Ok(report) => {
                    let ms = report.secs * 1e3;
                    optimisation_ms = Some(ms);
                    let trajectory = wire::trajectory_to_proto(&self.slam, self.epoch, ms);
                    SlamOutputs::put(&self.outputs.trajectory, trajectory.encode_to_vec());
                    if let Some(view) = &mut self.view {
                        view.optimised(&self.slam);
                    }
                }
                Err(e) => tracing::warn!("slam: optimisation failed: {e}"),
            }
        }
        link.report(&self.slam, optimisation_ms);
    }

    fn job(&self, job: &Job) {
        let limits = &self.ctx.config.limits;
        let state = GraphState {
            slam: Some(&self.slam),
            epoch: self.epoch,
        };
        let answer = global_map::parse(&job.request, limits)
            .and_then(|q| global_map::answer(state, limits, &q));
        job.reply.send(answer);
    }
}
