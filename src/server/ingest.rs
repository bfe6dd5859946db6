//! The mapping thread: takes scans from the bounded queue, runs the pipeline, publishes the pose,
//! the delta and a new immutable map state; also executes control commands, which change the map.

use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use prost::Message;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::query::Query;

use super::handlers::{self, Encoded};
use super::keys::Endpoint;
use super::mapper::Mapper;
use super::queue::Popped;
use super::reply;
use super::run::{Shared, request};
use super::state::{Published, StateId};
use super::stats::Counters;
use crate::wire::{self, proto};

/// A scan as it arrived: raw bytes (decoded on the mapping thread, off the network threads).
pub(crate) struct Inbound {
    pub(crate) payload: Vec<u8>,
    pub(crate) received: Instant,
}

/// A control request, answered by the mapping thread (the only writer of the map).
pub(crate) struct ControlJob {
    pub(crate) endpoint: Endpoint,
    pub(crate) key: String,
    pub(crate) query: Query,
}

/// The publishers the mapping thread writes to.
pub(crate) struct Outputs {
    pub(crate) pose: Publisher<'static>,
    pub(crate) delta: Publisher<'static>,
}

/// Runs until the queue is closed.
pub(crate) fn mapping_loop<M: Mapper>(
    mut mapper: M,
    shared: Arc<Shared>,
    controls: Receiver<ControlJob>,
    outputs: Outputs,
) {
    let mut id = StateId::default();
    loop {
        while let Ok(job) = controls.try_recv() {
            control(&mut mapper, &shared, &mut id, job);
        }
        match shared.queue.pop_timeout(Duration::from_millis(5)) {
            Popped::Item(inbound) => ingest(&mut mapper, &shared, &mut id, &outputs, inbound),
            Popped::Timeout => {}
            Popped::Closed => break,
        }
    }
}

fn ingest<M: Mapper>(
    mapper: &mut M,
    shared: &Shared,
    id: &mut StateId,
    outputs: &Outputs,
    inbound: Inbound,
) {
    let started = Instant::now();
    let queue_wait_ms = ms(started - inbound.received);
    let scan = match decode_scan(&inbound.payload, shared.config.max_points_per_scan) {
        Ok(scan) => scan,
        Err(message) => {
            Counters::bump(&shared.counters.messages_malformed);
            tracing::warn!("scan rejected: {message}");
            return;
        }
    };
    let odom = shared.odom_samples();
    let result = mapper.process(&scan, &odom);
    let registration_ms = ms(started.elapsed());
    Counters::bump(&shared.counters.scans_processed);
    let mut pose = match result {
        Ok(pose) => pose,
        Err(message) => {
            Counters::bump(&shared.counters.scans_failed);
            tracing::warn!("scan {} failed: {message}", scan.seq);
            return;
        }
    };
    *id = StateId {
        scan_seq: scan.seq,
        stamp_secs: scan.stamp_secs,
        scans_integrated: id.scans_integrated + 1,
    };
    publish_state(mapper, shared, *id);
    let timings = pose.timings.get_or_insert_with(Default::default);
    timings.queue_wait_ms = queue_wait_ms;
    let total_ms = ms(started.elapsed());
    shared.scan_time.record(total_ms);
    shared.registration_time.record(registration_ms);
    if let Err(e) = outputs.pose.put(pose.encode_to_vec()).wait() {
        tracing::warn!("cannot publish pose: {e}");
    }
    if shared.config.publish_deltas {
        let delta = handlers::delta(&shared.state.load(), id);
        if let Err(e) = outputs.delta.put(delta.encode_to_vec()).wait() {
            tracing::warn!("cannot publish delta: {e}");
        }
    }
}

fn decode_scan(payload: &[u8], max_points: usize) -> Result<crate::scan::Scan, String> {
    let msg = proto::Scan::decode(payload).map_err(|e| format!("malformed protobuf: {e}"))?;
    let limits = wire::ScanLimits { max_points };
    wire::scan_from_proto(&msg, &limits).map_err(|e| e.to_string())
}

fn publish_state<M: Mapper>(mapper: &M, shared: &Shared, id: StateId) {
    shared.state.store(Published {
        id,
        view: mapper.view(),
        world_from_sensor: mapper.world_from_sensor(),
    });
    shared.set_map_bytes(mapper.memory_bytes());
}

fn control<M: Mapper>(mapper: &mut M, shared: &Shared, id: &mut StateId, job: ControlJob) {
    let request = request(&job.query);
    let done = handlers::control(mapper, job.endpoint, &shared.config.limits, &request);
    if let Ok(done) = &done {
        if done.reset {
            *id = StateId::default();
        }
        publish_state(mapper, shared, *id);
    }
    let answer = done.map(|done| {
        Encoded::of(&proto::ControlReply {
            state: Some((*id).into()),
            cells_cleared: done.cells_cleared as u64,
            message: done.message,
        })
    });
    reply::send(&job.query, &job.key, shared, answer);
}

fn ms(duration: Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}
