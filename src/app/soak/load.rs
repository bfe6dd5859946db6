//! The soak's actors: the server, the producer, the query clients, the monitor, the reporter.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{ScanSource, SoakError, SoakOptions, rss_mib};
use crate::math::stats::percentile;
use crate::server::client::{Client, ScanPublisher, loopback_config};
use crate::server::{self, Keys, Mapper, PipelineMapper, ServerConfig, ServerOptions};
use crate::wire::{self, proto};

/// The figures of one interval.
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalRow {
    /// Seconds since the start, at the end of the interval.
    pub t_secs: f64,
    /// Resident set size (MiB).
    pub rss_mib: f64,
    /// Queries answered in the interval.
    pub queries: usize,
    /// Query latency percentiles (ms): median, p95, p99, max.
    pub latency_ms: [f64; 4],
    /// Snapshot latency, the largest in the interval (ms).
    pub snapshot_max_ms: f64,
    /// Scans sent by the producer so far.
    pub sent: u64,
    /// The server's counters so far: received, processed, dropped (queue full).
    pub received: u64,
    /// See `received`.
    pub processed: u64,
    /// See `received`.
    pub dropped: u64,
}

/// What the soak measured and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakReport {
    /// One row per interval.
    pub rows: Vec<IntervalRow>,
    /// Scans the producer sent (nominal, overloaded phase).
    pub sent: [u64; 2],
    /// Queries that got an error or no reply.
    pub query_errors: u64,
    /// The server's final status, after the queue drained.
    pub status: proto::Status,
    /// The sequence number of the producer's last scan.
    pub last_sent_seq: u64,
    /// The scan sequence numbers of the poses published, in arrival order.
    pub pose_seqs: Vec<u64>,
}

impl SoakReport {
    /// Every violated guarantee, for a person (empty: all held).
    pub fn violations(&self) -> Vec<String> {
        let s = &self.status;
        let sent = self.sent[0] + self.sent[1];
        let mut out = Vec::new();
        if s.scans_received != sent {
            out.push(format!(
                "sent {sent} scans, the server received {}",
                s.scans_received
            ));
        }
        let accounted = s.scans_processed + s.scans_dropped + s.messages_malformed;
        if accounted + u64::from(s.queue_depth) != s.scans_received {
            out.push(format!(
                "received {} = processed {} + dropped {} + malformed {} + queued {} does not hold",
                s.scans_received,
                s.scans_processed,
                s.scans_dropped,
                s.messages_malformed,
                s.queue_depth
            ));
        }
        if !self.pose_seqs.windows(2).all(|w| w[0] < w[1]) {
            out.push("poses came out of scan order: the queue is not first-in first-out".into());
        }
        if self.pose_seqs.last() != Some(&self.last_sent_seq) {
            out.push(format!(
                "the newest scan {} was not processed last (last pose: {:?})",
                self.last_sent_seq,
                self.pose_seqs.last()
            ));
        }
        out
    }
}

/// The rows, as text.
pub fn table(rows: &[IntervalRow]) -> String {
    let mut out = String::from(
        "   t[s] rss[MiB] queries   p50[ms]   p95[ms]   p99[ms]   max[ms] snap[ms]   sent  recv  proc  drop\n",
    );
    for r in rows {
        out.push_str(&format!(
            "{:7.0} {:8.1} {:7} {:9.3} {:9.3} {:9.3} {:9.2} {:8.1} {:6} {:5} {:5} {:5}\n",
            r.t_secs,
            r.rss_mib,
            r.queries,
            r.latency_ms[0],
            r.latency_ms[1],
            r.latency_ms[2],
            r.latency_ms[3],
            r.snapshot_max_ms,
            r.sent,
            r.received,
            r.processed,
            r.dropped
        ));
    }
    out
}

type ServerTask = tokio::task::JoinHandle<Result<server::ServerReport, server::ServerError>>;

/// The server on its own task, in process and on loopback (its default options).
fn spawn_server<M: Mapper>(
    session: zenoh::Session,
    config: ServerConfig,
    mapper: M,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> ServerTask {
    let options = ServerOptions::default();
    tokio::spawn(server::run(session, config, mapper, shutdown, options))
}

fn zenoh_err(e: impl std::fmt::Display) -> SoakError {
    SoakError::Zenoh(e.to_string())
}

fn session_config(listen: Option<&str>, connect: Option<&str>) -> Result<zenoh::Config, SoakError> {
    let (listen, connect): (Vec<&str>, Vec<&str>) =
        (listen.into_iter().collect(), connect.into_iter().collect());
    Ok(loopback_config("peer", &listen, &connect)?)
}

async fn connect(endpoint: &str) -> Result<zenoh::Session, SoakError> {
    zenoh::open(session_config(None, Some(endpoint))?)
        .await
        .map_err(zenoh_err)
}

fn free_loopback_port() -> Result<u16, SoakError> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(zenoh_err)?;
    Ok(listener.local_addr().map_err(zenoh_err)?.port())
}

/// Shared between the actors.
struct Shared {
    stop_queries: AtomicBool,
    latencies_ms: Mutex<Vec<f64>>,
    snapshot_ms: Mutex<Vec<f64>>,
    query_errors: AtomicU64,
    sent: AtomicU64,
    /// The sensor x position of the newest scan (mm), where queries look.
    robot_x_mm: AtomicU64,
}

fn take(values: &Mutex<Vec<f64>>) -> Vec<f64> {
    std::mem::take(&mut *values.lock().unwrap_or_else(|p| p.into_inner()))
}

fn push(values: &Mutex<Vec<f64>>, v: f64) {
    values.lock().unwrap_or_else(|p| p.into_inner()).push(v);
}

pub(super) async fn run(options: &SoakOptions) -> Result<SoakReport, SoakError> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port()?);
    let server_session = zenoh::open(session_config(Some(&endpoint), None)?)
        .await
        .map_err(zenoh_err)?;
    let config = ServerConfig {
        robot: "soak".into(),
        ..ServerConfig::default()
    };
    let prefix = config.key_prefix();
    let (stop_server, stopped) = tokio::sync::oneshot::channel::<()>();
    let shutdown = async move {
        let _ = stopped.await;
    };
    let session = server_session;
    let mapper_config = crate::pipeline::MapperConfig::default();
    let mapper = if options.registration {
        PipelineMapper::new(mapper_config)?
    } else {
        PipelineMapper::odometry_only(mapper_config)?
    };
    let server = spawn_server(session, config, mapper, shutdown);
    let shared = Arc::new(Shared {
        stop_queries: AtomicBool::new(false),
        latencies_ms: Mutex::new(Vec::new()),
        snapshot_ms: Mutex::new(Vec::new()),
        query_errors: AtomicU64::new(0),
        sent: AtomicU64::new(0),
        robot_x_mm: AtomicU64::new(0),
    });
    let timeout = Duration::from_secs(10);
    let monitor_session = connect(&endpoint).await?;
    let monitor = Client::new(&monitor_session, &prefix, timeout).await?;
    monitor.wait_for_server(timeout).await?;

    let pose_seqs = Arc::new(Mutex::new(Vec::new()));
    let pose_sub = {
        let seqs = pose_seqs.clone();
        monitor_session
            .declare_subscriber(format!("{prefix}/pose"))
            .callback(move |sample| {
                if let Ok(pose) = proto::PoseEstimate::decode(&*sample.payload().to_bytes()) {
                    seqs.lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push(pose.scan_seq);
                }
            })
            .await
            .map_err(zenoh_err)?
    };
    let mut query_tasks = Vec::new();
    let mut query_sessions = Vec::new();
    for k in 0..options.query_clients {
        let session = connect(&endpoint).await?;
        let client = Client::new(&session, &prefix, timeout).await?;
        client.wait_for_server(timeout).await?;
        query_sessions.push(session);
        query_tasks.push(tokio::spawn(query_loop(client, shared.clone(), k as u64)));
    }
    let producer_session = connect(&endpoint).await?;
    let publisher =
        ScanPublisher::declare(&producer_session, &Keys::new(prefix.clone()), timeout).await?;
    let producer = {
        let (options, shared) = (options.clone(), shared.clone());
        std::thread::Builder::new()
            .name("soak-producer".into())
            .spawn(move || {
                let produced = produce(&publisher, &options, &shared);
                drop(producer_session);
                produced
            })
            .map_err(zenoh_err)?
    };

    let rows = report_loop(options, &monitor, &shared).await;
    let (sent, last_sent_seq) = producer
        .join()
        .map_err(|_| SoakError::Zenoh("the producer thread panicked".into()))??;
    let status = drain(&monitor).await?;
    shared.stop_queries.store(true, Ordering::Relaxed);
    for task in query_tasks {
        let _ = task.await;
    }
    drop(pose_sub);
    let _ = stop_server.send(());
    server
        .await
        .map_err(|e| SoakError::Zenoh(format!("server task: {e}")))??;
    let pose_seqs = pose_seqs.lock().unwrap_or_else(|p| p.into_inner()).clone();
    Ok(SoakReport {
        rows,
        sent,
        query_errors: shared.query_errors.load(Ordering::Relaxed),
        status,
        last_sent_seq,
        pose_seqs,
    })
}

/// Scans at the nominal rate for the first half, overloaded for the second; odometry with each.
fn produce(
    publisher: &ScanPublisher,
    options: &SoakOptions,
    shared: &Shared,
) -> Result<([u64; 2], u64), SoakError> {
    let mut source = ScanSource::new(options.points, 1.0, 42);
    let started = Instant::now();
    let half = options.duration / 2;
    let (mut sent, mut seq, mut stamp) = ([0u64; 2], 0u64, 0.0f64);
    let mut next = started;
    while started.elapsed() < options.duration {
        let phase = usize::from(started.elapsed() >= half);
        let period = 1.0 / [options.nominal_hz, options.overload_hz][phase];
        seq += 1;
        stamp += period;
        let scan = source.scan(seq, stamp);
        let sample = proto::OdometrySample::from(&source.odom(stamp));
        publisher.put_odom_blocking(sample.encode_to_vec())?;
        let payload = wire::scan_to_proto(&scan, "lidar").encode_to_vec();
        publisher.put_blocking(payload)?;
        sent[phase] += 1;
        shared.sent.fetch_add(1, Ordering::Relaxed);
        shared
            .robot_x_mm
            .store((stamp * 1e3) as u64, Ordering::Relaxed);
        next += Duration::from_secs_f64(period);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    Ok((sent, seq))
}

/// One random query near the robot after another, each timed.
async fn query_loop(client: Client, shared: Arc<Shared>, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    while !shared.stop_queries.load(Ordering::Relaxed) {
        let x = shared.robot_x_mm.load(Ordering::Relaxed) as f64 * 1e-3;
        let p = [
            x + rng.random_range(-8.0..8.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-1.0..2.0),
        ];
        let started = Instant::now();
        let ok = match rng.random_range(0..5) {
            0 => client.nearest(p, Some(3.0)).await.is_ok(),
            1 => client.occupancy(p, None).await.is_ok(),
            2 => client
                .ray(p, [1.0, rng.random_range(-1.0..1.0), 0.0], 30.0, false)
                .await
                .is_ok(),
            3 => {
                let min = [p[0] - 1.0, p[1] - 1.0, p[2] - 1.0];
                client
                    .boxed(min, [p[0] + 1.0, p[1] + 1.0, p[2] + 1.0], None)
                    .await
                    .is_ok()
            }
            _ => {
                let request = proto::PathRequest {
                    waypoints_xyz: vec![
                        p[0],
                        p[1],
                        p[2],
                        p[0] + 5.0,
                        -p[1],
                        p[2],
                        p[0] + 10.0,
                        0.0,
                        0.0,
                    ],
                    radius_m: 0.4,
                    unknown: 0,
                };
                client.path(&request).await.is_ok()
            }
        };
        if ok {
            push(&shared.latencies_ms, started.elapsed().as_secs_f64() * 1e3);
        } else {
            shared.query_errors.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Pulls a snapshot and the status every monitor period; a row at every interval.
async fn report_loop(options: &SoakOptions, monitor: &Client, shared: &Shared) -> Vec<IntervalRow> {
    let started = Instant::now();
    let mut rows = Vec::new();
    let mut next_row = options.interval;
    let snapshot = proto::MapSnapshotRequest {
        level: Some(1),
        r#box: None,
        content: 4,
    };
    while started.elapsed() < options.duration {
        tokio::time::sleep(options.monitor_period).await;
        let asked = Instant::now();
        match monitor.snapshot(&snapshot).await {
            Ok(_) => push(&shared.snapshot_ms, asked.elapsed().as_secs_f64() * 1e3),
            Err(e) => {
                tracing::warn!("soak snapshot: {e}");
                shared.query_errors.fetch_add(1, Ordering::Relaxed);
            }
        }
        if started.elapsed() >= next_row || started.elapsed() >= options.duration {
            next_row += options.interval;
            let status = monitor.status().await.unwrap_or_default();
            let row = row(started, shared, &status);
            println!(
                "{}",
                table(std::slice::from_ref(&row))
                    .lines()
                    .nth(1)
                    .unwrap_or_default()
            );
            rows.push(row);
        }
    }
    rows
}

fn row(started: Instant, shared: &Shared, status: &proto::Status) -> IntervalRow {
    let mut latencies = take(&shared.latencies_ms);
    latencies.sort_by(f64::total_cmp);
    let latency_ms = if latencies.is_empty() {
        [0.0; 4]
    } else {
        [50.0, 95.0, 99.0, 100.0].map(|p| percentile(&latencies, p).unwrap_or(0.0))
    };
    IntervalRow {
        t_secs: started.elapsed().as_secs_f64(),
        rss_mib: rss_mib().unwrap_or(0.0),
        queries: latencies.len(),
        latency_ms,
        snapshot_max_ms: take(&shared.snapshot_ms).into_iter().fold(0.0, f64::max),
        sent: shared.sent.load(Ordering::Relaxed),
        received: status.scans_received,
        processed: status.scans_processed,
        dropped: status.scans_dropped,
    }
}

/// The status once the queue is empty and nothing is in flight (at most 60 s).
async fn drain(monitor: &Client) -> Result<proto::Status, SoakError> {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = monitor.status().await?;
        let settled = s.queue_depth == 0
            && s.scans_processed + s.scans_dropped + s.messages_malformed == s.scans_received;
        if settled || Instant::now() > deadline {
            // One more status period so the last pose has been published and received.
            tokio::time::sleep(Duration::from_millis(200)).await;
            return Ok(monitor.status().await?);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
