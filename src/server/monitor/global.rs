//! One robot's allocentric layer in the monitor (a robot served with `--slam`): the keyframe
//! poses of its last `global/trajectory`, extended by the keyframes `global/keyframes`
//! announced since (as `slam.proto` tells a monitor to do), drawn as
//! `/<robot>/foxglove/global/trajectory`; and its global map, asked from `global/map` when
//! either came, drawn as `/<robot>/foxglove/global/map`.

use std::time::{Duration, Instant};

use prost::Message;

use crate::math::Pose;
use crate::server::foxglove::channels::Channels;
use crate::server::foxglove::robot::RobotView;
use crate::wire::{self, WireError, proto};

/// What the monitor holds of one robot's allocentric layer.
#[derive(Default)]
pub(super) struct GlobalLayer {
    /// The channels were declared in the view.
    declared: bool,
    /// The epoch (`control/reset`s) of `poses`.
    epoch: u64,
    /// Every keyframe's pose as last heard (optimised, or as it joined the graph), by id.
    poses: Vec<Pose>,
    /// The graph changed since the last map was asked.
    wants_map: bool,
    /// When the last map was asked.
    asked: Option<Instant>,
    /// The last map asked has not been answered yet.
    pending: bool,
}

impl GlobalLayer {
    /// A `global/trajectory` payload: its poses replace all those held, and are drawn.
    pub(super) fn trajectory(
        &mut self,
        view: &RobotView,
        channels: &Channels,
        counters: &mut proto::MonitorRobot,
        bytes: &[u8],
    ) -> Result<(), WireError> {
        let trajectory = proto::GlobalTrajectory::decode(bytes)?;
        let poses = wire::optimised_poses(&trajectory)?;
        (self.epoch, self.poses) = (trajectory.epoch, poses);
        counters.global_trajectories += 1;
        self.draw(view, channels, counters, trajectory.stamp_secs);
        Ok(())
    }

    /// A `global/keyframes` payload: the keyframe joins the poses held (a new epoch starts them
    /// again; one already held is updated), and they are drawn.
    pub(super) fn keyframe(
        &mut self,
        view: &RobotView,
        channels: &Channels,
        counters: &mut proto::MonitorRobot,
        bytes: &[u8],
    ) -> Result<(), WireError> {
        let added = proto::KeyframeAdded::decode(bytes)?;
        let keyframe = added.keyframe.ok_or(WireError::Missing("keyframe"))?;
        let pose = (keyframe.world_from_keyframe_optimised.as_ref())
            .ok_or(WireError::Missing("world_from_keyframe_optimised"))?;
        let pose = Pose::try_from(pose)?;
        if added.epoch != self.epoch {
            (self.epoch, self.poses) = (added.epoch, Vec::new());
        }
        let id = keyframe.id as usize;
        match self.poses.get_mut(id) {
            Some(held) => *held = pose,
            // Keyframes missed in between are drawn when the next trajectory brings them.
            None => self.poses.push(pose),
        }
        self.draw(view, channels, counters, keyframe.stamp_secs);
        Ok(())
    }

    fn draw(
        &mut self,
        view: &RobotView,
        channels: &Channels,
        counters: &mut proto::MonitorRobot,
        stamp_secs: f64,
    ) {
        self.declare(view, channels);
        view.draw_global_trajectory(channels, &self.poses, stamp_secs);
        counters.global_keyframes = self.poses.len() as u32;
        self.wants_map = true;
    }

    fn declare(&mut self, view: &RobotView, channels: &Channels) {
        if !self.declared {
            match view.declare_global(channels) {
                Ok(()) => self.declared = true,
                Err(e) => tracing::warn!("egomap view: global channels: {e}"),
            }
        }
    }

    /// A map should be asked now: the graph changed, the last one was asked `period` ago or
    /// more and none is pending; or the pending one's reply is lost (asked `lost` ago).
    pub(super) fn map_due(&self, period: Duration, lost: Duration) -> bool {
        let since = |d: Duration| self.asked.is_none_or(|t| t.elapsed() >= d);
        let changed = self.wants_map && since(period) && !self.pending;
        changed || (self.pending && since(lost))
    }

    /// A map is being asked (`sent`: the request went out; one that did not counts as failed
    /// and is asked again after the period).
    pub(super) fn asked(&mut self, sent: bool, counters: &mut proto::MonitorRobot) {
        self.asked = Some(Instant::now());
        self.wants_map = !sent;
        self.pending = sent;
        counters.global_map_failures += u64::from(!sent);
        counters.global_map_pending = sent;
    }

    /// The reply to the last `global/map` request: drawn, or counted as failed (a malformed
    /// map also as malformed); a failed map is asked again when the period is over.
    pub(super) fn map_reply(
        &mut self,
        view: &RobotView,
        channels: &Channels,
        counters: &mut proto::MonitorRobot,
        reply: Result<Vec<u8>, String>,
    ) -> Result<(), String> {
        self.pending = false;
        counters.global_map_pending = false;
        let decoded = reply.and_then(|bytes| {
            let points = proto::GlobalMap::decode(bytes.as_slice())
                .map_err(WireError::from)
                .and_then(|map| Ok((map.stamp_secs, wire::global_map_points(&map)?)));
            points.map_err(|e| {
                counters.malformed += 1;
                e.to_string()
            })
        });
        match decoded {
            Ok((stamp_secs, points)) => {
                self.declare(view, channels);
                view.draw_global_map(channels, &points, stamp_secs);
                counters.global_maps += 1;
                Ok(())
            }
            Err(e) => {
                counters.global_map_failures += 1;
                self.wants_map = true;
                Err(e)
            }
        }
    }
}
