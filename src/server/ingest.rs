//! The mapping thread: takes scans from the bounded queue, runs the pipeline, publishes the pose,
//! the delta and a new immutable map state. It also answers the requests that need the whole map
//! (control commands, which change it, and snapshots, which read its points and surfels), between
//! two scans, so they see a consistent state.

use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use prost::Message;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::query::Query;

use super::handlers::{self, Encoded, OccupiedIndex};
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

/// A request for the mapping thread (control, snapshot).
pub(crate) struct MapJob {
    pub(crate) endpoint: Endpoint,
    pub(crate) key: String,
    pub(crate) query: Query,
}

/// The publishers the mapping thread writes to.
pub(crate) struct Outputs {
    pub(crate) pose: Publisher<'static>,
    pub(crate) delta: Publisher<'static>,
}

/// The mapping thread's own state.
struct Mapping<M> {
    mapper: M,
    shared: Arc<Shared>,
    outputs: Outputs,
    id: StateId,
    /// The occupied cells at `occupied_state`, the base of the next delta.
    occupied: OccupiedIndex,
    occupied_state: StateId,
}

/// Runs until the queue is closed.
pub(crate) fn mapping_loop<M: Mapper>(
    mapper: M,
    shared: Arc<Shared>,
    jobs: Receiver<MapJob>,
    outputs: Outputs,
) {
    lower_priority(shared.config.mapping_nice);
    let mut m = Mapping {
        mapper,
        shared,
        outputs,
        id: StateId::default(),
        occupied: OccupiedIndex::new(),
        occupied_state: StateId::default(),
    };
    loop {
        while let Ok(job) = jobs.try_recv() {
            m.job(job);
        }
        match m.shared.queue.pop_timeout(Duration::from_millis(2)) {
            Popped::Item(inbound) => m.ingest(inbound),
            Popped::Timeout => {}
            Popped::Closed => break,
        }
    }
}

fn ms(duration: Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}

fn decode_scan(payload: &[u8], max_points: usize) -> Result<crate::scan::Scan, String> {
    let msg = proto::Scan::decode(payload).map_err(|e| format!("malformed protobuf: {e}"))?;
    let limits = wire::ScanLimits { max_points };
    wire::scan_from_proto(&msg, &limits).map_err(|e| e.to_string())
}

impl<M: Mapper> Mapping<M> {
    fn ingest(&mut self, inbound: Inbound) {
        let started = Instant::now();
        let queue_wait_ms = ms(started - inbound.received);
        let shared = self.shared.clone();
        let scan = match decode_scan(&inbound.payload, shared.config.max_points_per_scan) {
            Ok(scan) => scan,
            Err(message) => {
                Counters::bump(&shared.counters.messages_malformed);
                tracing::warn!("scan rejected: {message}");
                return;
            }
        };
        let odom = shared.take_odom();
        let processing = Instant::now();
        let result = self.mapper.process(&scan, &odom);
        let registration_ms = ms(processing.elapsed());
        Counters::bump(&shared.counters.scans_processed);
        let mut pose = match result {
            Ok(pose) => pose,
            Err(message) => {
                Counters::bump(&shared.counters.scans_failed);
                tracing::warn!("scan {} failed: {message}", scan.seq);
                return;
            }
        };
        let scans_integrated = self.id.scans_integrated;
        self.id = StateId {
            scan_seq: scan.seq,
            stamp_secs: scan.stamp_secs,
            scans_integrated: scans_integrated + 1,
        };
        self.publish_state();
        let timings = pose.timings.get_or_insert_with(Default::default);
        timings.queue_wait_ms = queue_wait_ms;
        if let Err(e) = self.outputs.pose.put(pose.encode_to_vec()).wait() {
            tracing::warn!("cannot publish pose: {e}");
        }
        if shared.config.publish_deltas {
            self.publish_delta();
        }
        // Dequeue to published, and the pipeline alone: their difference is the server's cost.
        shared.scan_time.record(ms(started.elapsed()));
        shared.registration_time.record(registration_ms);
    }

    /// Publishes the change since the last delta. Without a subscriber nothing is computed and
    /// the base is dropped: the next delta then lists every occupied cell, with the empty state
    /// as `previous`, which tells a new subscriber it is complete.
    fn publish_delta(&mut self) {
        let listened = self.outputs.delta.matching_status().wait();
        if !listened.is_ok_and(|s| s.matching()) {
            self.occupied.clear();
            self.occupied_state = StateId::default();
            return;
        }
        let map = self.mapper.map();
        let (delta, now) = handlers::delta(map, &self.occupied, self.occupied_state, self.id);
        self.occupied = now;
        self.occupied_state = self.id;
        if let Err(e) = self.outputs.delta.put(delta.encode_to_vec()).wait() {
            tracing::warn!("cannot publish delta: {e}");
        }
    }

    fn publish_state(&self) {
        let map = self.mapper.map();
        self.shared.state.store(Published {
            id: self.id,
            view: map.view(),
            world_from_sensor: self.mapper.world_from_sensor(),
            cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
        });
        self.shared.set_map_bytes(map.memory_bytes());
    }

    fn job(&mut self, job: MapJob) {
        let request = request(&job.query);
        let limits = &self.shared.config.limits;
        let answer = match job.endpoint {
            Endpoint::Snapshot => requests_snapshot(&request, limits).and_then(|q| {
                let pose = self.mapper.world_from_sensor();
                handlers::answer_snapshot(self.mapper.map(), self.id, &pose, limits, &q)
            }),
            _ => self.control(job.endpoint, &request),
        };
        reply::send(&job.query, &job.key, &self.shared, answer);
    }

    fn control(
        &mut self,
        endpoint: Endpoint,
        request: &handlers::Request,
    ) -> Result<Encoded, super::RequestError> {
        let limits = self.shared.config.limits.clone();
        let done = handlers::control(&mut self.mapper, endpoint, &limits, request)?;
        if done.reset {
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

fn requests_snapshot(
    request: &handlers::Request,
    limits: &super::QueryLimits,
) -> Result<handlers::parse::SnapshotQuery, super::RequestError> {
    handlers::requests::snapshot(request, limits).map(|parsed| parsed.query)
}

/// Gives the calling thread the nice value `nice` (Linux: nice is per thread); a failure only
/// costs query latency under load, so it is logged, not fatal.
fn lower_priority(nice: i32) {
    #[cfg(target_os = "linux")]
    if nice != 0 {
        // SAFETY: plain system calls on the calling thread, no memory is passed.
        let result = unsafe {
            let tid = libc::gettid() as libc::id_t;
            libc::setpriority(libc::PRIO_PROCESS, tid, nice)
        };
        if result != 0 {
            tracing::warn!(
                "cannot set the mapping thread's nice value to {nice}: {}",
                std::io::Error::last_os_error()
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = nice;
}
