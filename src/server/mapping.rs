//! The mapping thread, the only owner of the map: takes scans and jobs from the inbox (one
//! blocking wait), runs the pipeline, publishes the pose, the delta and a new immutable map
//! state; answers the requests that need the whole map (control, which changes it, and
//! snapshots, which read its points and surfels) between two scans, so they see a consistent
//! state. Identical snapshot requests waiting together are answered from one build.

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::delta::{OccupiedIndex, delta};
use super::inbox::Next;
use super::keys::Endpoint;
use super::mapper::Mapper;
use super::priority::thread_priority;
use super::query::control::control;
use super::query::error::{ErrorKind, RequestError};
use super::query::request::{Encoded, Request};
use super::query::snapshot;
use super::slam_link::{KeyframeTap, SlamLink};
use super::state::{Published, StateId};
use super::telemetry::Counters;
use super::transport::{Context, Inbound, Job, Outputs, Payload};
use crate::wire::{self, proto};

/// The mapping thread's own state.
struct Mapping<M> {
    mapper: M,
    ctx: Arc<Context>,
    outputs: Outputs,
    id: StateId,
    /// The occupied cells at `occupied_state`, the base of the next delta.
    occupied: OccupiedIndex,
    occupied_state: StateId,
    /// Keyframes for the SLAM thread, when the allocentric layer runs.
    tap: Option<KeyframeTap>,
}

/// Runs until the inbox is closed; jobs still queued then are answered "stopping".
pub(crate) fn mapping_loop<M: Mapper>(mapper: M, ctx: Arc<Context>, outputs: Outputs) {
    thread_priority(ctx.config.mapping_nice, ctx.config.mapping_slice_ms);
    let tap = ctx.slam.as_ref().map(SlamLink::tap);
    let mut m = Mapping {
        tap,
        mapper,
        ctx,
        outputs,
        id: StateId::default(),
        occupied: OccupiedIndex::new(),
        occupied_state: StateId::default(),
    };
    loop {
        match m.ctx.inbox.wait() {
            Next::Scan(inbound) => m.ingest(inbound),
            Next::Job(job) => m.job(job),
            Next::Closed => break,
        }
    }
    for job in m.ctx.inbox.drain_jobs() {
        let stopping = RequestError::new(ErrorKind::NotReady, "the server is stopping");
        job.reply.send(Err(stopping));
    }
}

fn ms(duration: Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}

impl<M: Mapper> Mapping<M> {
    fn ingest(&mut self, inbound: Inbound) {
        let started = Instant::now();
        let queue_wait_ms = ms(started - inbound.received);
        let ctx = self.ctx.clone();
        let counters = &ctx.telemetry.counters;
        let limits = ctx.config.scan_limits();
        let decoded = match inbound.payload {
            Payload::Encoded(bytes) => wire::decode_scan(&bytes, &limits),
            Payload::Assembled(scan) => Ok(*scan),
        };
        let scan = match decoded {
            Ok(scan) => scan,
            Err(e) => {
                Counters::bump(&counters.messages_malformed);
                tracing::warn!("scan rejected: {e}");
                return;
            }
        };
        if self.id.scans_integrated > 0 && scan.seq == self.id.scan_seq {
            Counters::bump(&counters.messages_malformed);
            tracing::warn!(
                "scan rejected: seq {} repeats the last integrated scan's",
                scan.seq
            );
            return;
        }
        let odom = ctx.inbox.take_odom();
        self.add_imu(&ctx.inbox.take_imu());
        let processing = Instant::now();
        let result = self.mapper.process(&scan, &odom);
        let registration_ms = ms(processing.elapsed());
        // `scans_processed` is bumped once the scan's outcome is visible (its state published,
        // or its failure counted), so a status that counts it also shows its state.
        let estimate = match result {
            Ok(estimate) => estimate,
            Err(e) => {
                Counters::bump(&counters.scans_failed);
                Counters::bump(&counters.scans_processed);
                tracing::warn!("scan {} failed: {e}", scan.seq);
                return;
            }
        };
        self.id = StateId {
            scan_seq: scan.seq,
            stamp_secs: scan.stamp_secs,
            scans_integrated: self.id.scans_integrated + 1,
        };
        self.publish_state();
        std::sync::atomic::fence(std::sync::atomic::Ordering::Release);
        Counters::bump(&counters.scans_processed);
        let mut pose = wire::pose_to_proto(&estimate);
        let world_from_base = estimate.world_from_sensor * ctx.base_from_sensor.inverse();
        pose.world_from_base = Some((&world_from_base).into());
        if let Some(timings) = pose.timings.as_mut() {
            timings.queue_wait_ms = queue_wait_ms;
        }
        self.outputs.pose(&pose);
        if let Some(viewer) = &ctx.viewer {
            viewer.feed.offer(super::feed::Frame {
                state: ctx.state.load(),
                stamp_secs: scan.stamp_secs,
                covariance: estimate.covariance,
                points: scan.points.iter().map(|p| p.position).collect(),
            });
        }
        if ctx.config.publish_deltas {
            self.publish_delta();
        }
        if let (Some(tap), Some(link)) = (self.tap.as_mut(), ctx.slam.as_ref()) {
            tap.offer(link, self.mapper.map(), &estimate);
        }
        // Dequeue to published, and the pipeline alone: their difference is the server's cost.
        ctx.telemetry.scan_time.record(ms(started.elapsed()));
        ctx.telemetry.registration_time.record(registration_ms);
    }

    /// Hands the IMU samples buffered since the last scan to the mapper and counts what became
    /// of them.
    fn add_imu(&mut self, samples: &[crate::scan::ImuSample]) {
        if samples.is_empty() {
            return;
        }
        let report = self.mapper.add_imu(samples);
        let c = &self.ctx.telemetry.counters;
        Counters::add(&c.imu_accepted, report.accepted);
        Counters::add(&c.imu_rejected, report.non_finite);
        Counters::add(&c.imu_out_of_order, report.out_of_order);
        Counters::add(&c.imu_stuck, report.stuck);
        Counters::add(&c.imu_gaps, report.gaps);
    }

    /// Publishes the change since the last delta. Without a subscriber nothing is computed and
    /// the base is dropped: the next delta then lists every occupied cell, with the empty state
    /// as `previous`, which tells a new subscriber it is complete.
    fn publish_delta(&mut self) {
        if !self.outputs.delta_listened() {
            self.occupied.clear();
            self.occupied_state = StateId::default();
            return;
        }
        let (delta, now) = delta(
            self.mapper.map(),
            &self.occupied,
            self.occupied_state,
            self.id,
        );
        self.occupied = now;
        self.occupied_state = self.id;
        self.outputs.delta(&delta);
    }

    fn publish_state(&self) {
        let map = self.mapper.map();
        self.ctx.state.store(Published {
            id: self.id,
            view: map.view(),
            world_from_sensor: self.mapper.world_from_sensor(),
            cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
        });
        self.ctx.telemetry.set_map_bytes(map.memory_bytes());
    }

    fn job(&mut self, job: Job) {
        match job.endpoint {
            Endpoint::Snapshot => self.snapshot(job),
            _ => {
                let answer = self.control(job.endpoint, &job.request);
                job.reply.send(answer);
            }
        }
    }

    /// Builds the snapshot once for this request and every identical one waiting.
    fn snapshot(&mut self, job: Job) {
        let limits = &self.ctx.config.limits;
        let answer = snapshot::parse(&job.request, limits).and_then(|q| {
            let pose = self.mapper.world_from_sensor();
            snapshot::answer(self.mapper.map(), self.id, &pose, limits, &q.query)
        });
        let same = |j: &Job| j.endpoint == Endpoint::Snapshot && j.request == job.request;
        let twins = self.ctx.inbox.take_jobs(same);
        for twin in twins {
            Counters::bump(&self.ctx.telemetry.counters.snapshots_coalesced);
            twin.reply.send(answer.clone());
        }
        job.reply.send(answer);
    }

    fn control(&mut self, endpoint: Endpoint, request: &Request) -> Result<Encoded, RequestError> {
        let limits = self.ctx.config.limits.clone();
        let done = control(&mut self.mapper, endpoint, &limits, request)?;
        if done.reset {
            if let (Some(tap), Some(link)) = (self.tap.as_mut(), self.ctx.slam.as_ref()) {
                tap.reset(link);
            }
            self.id = StateId::default();
            self.occupied.clear();
            self.occupied_state = StateId::default();
        }
        self.publish_state();
        Ok(Encoded::of(&proto::ControlReply {
            state: Some(self.id.into()),
            cells_cleared: done.cells_cleared as u64,
            message: done.message,
        }))
    }
}
