//! `cargo bench --bench serve`: the Zenoh map server in its own process (`egomap serve`, the
//! registration pipeline) and this process as its clients, over TCP on loopback.
//!
//! Measures: `query/nearest` round trip (p50, p99) while simulated scans are published at 10 Hz;
//! throughput of 4 concurrent client sessions; a full snapshot's encode time (in process) and
//! size, and its round trip; the server's ingest overhead over the pipeline's own time per scan.
//! Prints one line per figure; `EGOMAP_BENCH_SECS` scales the durations (default 1). The live
//! view's cost: the mapper's time per scan with and without a connected Foxglove viewer
//! (`EGOMAP_BENCH_ONLY=live_view` runs only that). The snapshot flood of issue 18: 30 scans at
//! 10 Hz to a fresh `egomap serve`, without and then with 20,000 snapshot requests in flight;
//! scans processed, requests answered and refused, time to drain (`EGOMAP_BENCH_ONLY=flood`).
//! The SLAM case of issue 17: the `query/nearest` round trip while a flight that returns through
//! its rooms is ingested at 10 Hz, by `egomap serve` and then by `egomap serve --slam` (loops
//! close, the graph optimises), and the ratio of their p50 and p99 (`EGOMAP_BENCH_ONLY=slam`).
//!
//! The baseline, run first in the same command: a bare Zenoh queryable in a child process (this
//! binary again, a fixed reply, no map), measured with the same client settings; the last line
//! gives the server's figures as ratios of it. `EGOMAP_BENCH_UNIX=/tmp/x.sock` runs the baseline
//! over a unix socket instead of TCP. `EGOMAP_BENCH_SERVE_CONFIG=FILE` runs every `egomap serve`
//! with `--config FILE` (default: the built-in configuration).
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use egomap::math::stats::percentile_of_sorted;
use egomap::server::client::{Client, ScanPublisher, loopback_config};
use egomap::server::handlers::{self, Request};
use egomap::server::{Mapper, PipelineMapper, QueryLimits, StateId};
use egomap::sim::{
    OdometryModel, ScannerKind, ScannerModel, SimFrame, Simulation, Trajectory, World,
};
use egomap::wire::{self, proto};
use prost::Message;
use rand::{Rng, SeedableRng};
use zenoh::qos::CongestionControl;

const SCAN_PERIOD: Duration = Duration::from_millis(100);

/// Set in the child process that serves the bare Zenoh echo (the baseline).
const ECHO_ENV: &str = "EGOMAP_BENCH_ECHO_LISTEN";
const ECHO_KEY: &str = "egomap/echo/query/nearest";

struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `egomap ARGS` (the binary of this build) from the repository, quiet, killed when dropped.
fn spawn_egomap(args: &[&str]) -> Result<Reaper> {
    let mut command = Command::new(env!("CARGO_BIN_EXE_egomap"));
    command.current_dir(env!("CARGO_MANIFEST_DIR")).args(args);
    if let Some(config) = std::env::var_os("EGOMAP_BENCH_SERVE_CONFIG") {
        command.arg("--config").arg(config);
    }
    let child = command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("start egomap serve")?;
    Ok(Reaper(child))
}

fn scale() -> f64 {
    std::env::var("EGOMAP_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0)
}

/// The `p`-th percentile (0-100) of sorted samples (0 for none).
fn pct(sorted: &[f64], p: f64) -> f64 {
    percentile_of_sorted(sorted, p).unwrap_or(0.0)
}

fn summary(name: &str, mut samples_us: Vec<f64>) -> f64 {
    samples_us.sort_by(f64::total_cmp);
    let p50 = pct(&samples_us, 50.0);
    println!(
        "{name}: n={} p50={p50:.1} us p99={:.1} us max={:.1} us",
        samples_us.len(),
        pct(&samples_us, 99.0),
        samples_us[samples_us.len() - 1]
    );
    p50
}

fn frames() -> Vec<SimFrame> {
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 7).expect("indoor flight"),
        OdometryModel::default(),
        7,
    );
    sim.frames(20.0).collect()
}

/// The pipeline over every frame in process; then the snapshot encode time and size.
fn in_process(frames: &[SimFrame]) -> Result<()> {
    let mut mapper = PipelineMapper::new(&egomap::Config::default())?;
    let mut process_ms = Vec::new();
    for frame in frames {
        let t = Instant::now();
        mapper
            .process(&frame.scan, &frame.odom)
            .map_err(anyhow::Error::msg)?;
        process_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    process_ms.sort_by(f64::total_cmp);
    println!(
        "pipeline in process: {} scans of ~{} points, median {:.1} ms per scan",
        frames.len(),
        frames[0].scan.points.len(),
        pct(&process_ms, 50.0)
    );
    ingest_parts(frames.last().expect("frames"), &mapper)?;
    let request = Request::message(&proto::MapSnapshotRequest::default());
    let query = handlers::requests::snapshot(&request, &QueryLimits::default())?.query;
    let mut encode_us = Vec::new();
    let mut size = 0;
    for _ in 0..20 {
        let t = Instant::now();
        let id = StateId::default();
        let encoded = handlers::answer_snapshot(
            mapper.map(),
            id,
            &mapper.world_from_sensor(),
            &QueryLimits::default(),
            &query,
        )?;
        encode_us.push(t.elapsed().as_secs_f64() * 1e6);
        size = encoded.bytes.len();
    }
    let p50 = summary(
        "full snapshot build+encode (points, surfels, occupied cells)",
        encode_us,
    );
    println!(
        "full snapshot: {size} bytes ({:.2} MB), encode median {:.2} ms",
        size as f64 / 1e6,
        p50 / 1e3
    );
    Ok(())
}

/// Median microseconds of `f` over 20 runs.
fn median_us(mut f: impl FnMut()) -> f64 {
    let mut us: Vec<f64> = (0..20)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    us.sort_by(f64::total_cmp);
    pct(&us, 50.0)
}

/// What the server adds per scan besides the pipeline, part by part (in process).
fn ingest_parts(frame: &SimFrame, mapper: &PipelineMapper) -> Result<()> {
    let bytes = wire::scan_to_proto(&frame.scan, "sensor").encode_to_vec();
    let limits = wire::ScanLimits {
        max_points: 300_000,
    };
    let decode = median_us(|| {
        let msg = proto::Scan::decode(bytes.as_slice()).expect("decode");
        std::hint::black_box(wire::scan_from_proto(&msg, &limits).expect("scan"));
    });
    let map = mapper.map();
    let view = median_us(|| {
        std::hint::black_box(map.view());
    });
    let memory = median_us(|| {
        std::hint::black_box(map.memory_bytes());
    });
    let index = median_us(|| {
        std::hint::black_box(handlers::occupied_index(map));
    });
    println!(
        "ingest parts (median us): decode {decode:.0} ({} bytes), map view {view:.0}, memory_bytes {memory:.0}, occupied index for a delta {index:.0}",
        bytes.len()
    );
    Ok(())
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

async fn session(endpoint: &str) -> Result<zenoh::Session> {
    let config = loopback_config("peer", &[], &[endpoint])?;
    zenoh::open(config).await.map_err(anyhow::Error::msg)
}

/// One frame as a sensor driver sends it: its odometry samples and its scan, encoded.
struct Encoded {
    odom: Vec<Vec<u8>>,
    scan: Vec<u8>,
}

impl Encoded {
    fn of(frame: &SimFrame) -> Self {
        Self {
            odom: (frame.odom.iter())
                .map(|s| proto::OdometrySample::from(s).encode_to_vec())
                .collect(),
            scan: wire::scan_to_proto(&frame.scan, "sensor").encode_to_vec(),
        }
    }
}

/// Publishes the frames (odometry, then the scan) at 10 Hz until `stop`. Encoded beforehand: the
/// encoding is the driver's work, not the server's, and would compete here with the clients.
async fn ingest(
    session: zenoh::Session,
    frames: Arc<Vec<Encoded>>,
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
) -> Result<()> {
    let keys = egomap::server::Keys::new("egomap/bench");
    let publisher = ScanPublisher::declare(&session, &keys, Duration::from_secs(10)).await?;
    let mut ticks = tokio::time::interval(SCAN_PERIOD);
    for frame in frames.iter() {
        ticks.tick().await;
        if stop.load(Ordering::Relaxed) {
            break;
        }
        for sample in &frame.odom {
            publisher.put_odom(sample.clone()).await?;
        }
        publisher.put(frame.scan.clone()).await?;
        sent.fetch_add(1, Ordering::Relaxed);
    }
    Ok(())
}

fn query_point(rng: &mut impl Rng) -> [f64; 3] {
    [
        rng.random_range(-4.0..4.0),
        rng.random_range(-4.0..4.0),
        rng.random_range(-1.0..2.0),
    ]
}

async fn latency(client: &Client, count: usize) -> Result<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut us = Vec::with_capacity(count);
    for _ in 0..count {
        let p = query_point(&mut rng);
        let t = Instant::now();
        client.nearest(p, Some(2.0)).await?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok(us)
}

/// Queries per second from `clients` sessions, each with `in_flight` queries outstanding (one
/// task per outstanding query, sequential within a task), for `duration`. `open` makes a client
/// on a session; `ask` sends one query.
async fn throughput<C, Open, OpenFut, Ask, AskFut>(
    endpoint: &str,
    clients: usize,
    in_flight: usize,
    duration: Duration,
    open: Open,
    ask: Ask,
) -> Result<f64>
where
    C: Send + Sync + 'static,
    Open: Fn(zenoh::Session) -> OpenFut,
    OpenFut: std::future::Future<Output = Result<C>>,
    Ask: Fn(Arc<C>, [f64; 3]) -> AskFut + Send + Sync + Copy + 'static,
    AskFut: std::future::Future<Output = Result<()>> + Send,
{
    let mut sessions = Vec::new();
    let mut tasks = Vec::new();
    for c in 0..clients {
        let session = session(endpoint).await?;
        let client = Arc::new(open(session.clone()).await?);
        sessions.push(session);
        for t in 0..in_flight {
            let client = client.clone();
            tasks.push(tokio::spawn(async move {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64((c * 64 + t) as u64 + 10);
                let mut done = 0_u64;
                let end = Instant::now() + duration;
                while Instant::now() < end {
                    ask(client.clone(), query_point(&mut rng)).await?;
                    done += 1;
                }
                anyhow::Ok(done)
            }));
        }
    }
    let mut total = 0;
    for task in tasks {
        total += task.await??;
    }
    for session in sessions {
        session.close().await.map_err(anyhow::Error::msg)?;
    }
    Ok(total as f64 / duration.as_secs_f64())
}

/// [`throughput`] against the egomap server under `egomap/bench`.
async fn server_throughput(endpoint: &str, in_flight: usize, duration: Duration) -> Result<f64> {
    let open = |session: zenoh::Session| async move {
        let client = Client::new(&session, "egomap/bench", Duration::from_secs(5)).await?;
        client.wait_for_server(Duration::from_secs(10)).await?;
        anyhow::Ok(client)
    };
    let ask = |client: Arc<Client>, p: [f64; 3]| async move {
        client.nearest(p, Some(2.0)).await?;
        anyhow::Ok(())
    };
    throughput(endpoint, 4, in_flight, duration, open, ask).await
}

/// The baseline: a bare Zenoh queryable (same session settings, a fixed 40-byte reply, no map),
/// in this binary started again as a child process. Runs until killed.
fn echo_server(endpoint: &str) -> Result<()> {
    let runtime = egomap::server::client::runtime()?;
    runtime.block_on(async {
        let config = loopback_config("peer", &[endpoint], &[])?;
        let session = zenoh::open(config).await.map_err(anyhow::Error::msg)?;
        let reply = vec![7_u8; 40];
        let _queryable = session
            .declare_queryable(ECHO_KEY)
            .callback(move |query| {
                use zenoh::Wait;
                let _ = query.reply(ECHO_KEY, reply.clone()).wait();
            })
            .await
            .map_err(anyhow::Error::msg)?;
        std::future::pending::<()>().await;
        Ok(())
    })
}

/// A querier on the echo with the options the egomap client uses.
async fn echo_querier(session: &zenoh::Session) -> Result<zenoh::query::Querier<'static>> {
    let querier = session
        .declare_querier(ECHO_KEY)
        .target(zenoh::query::QueryTarget::BestMatching)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .timeout(Duration::from_secs(5))
        .await
        .map_err(anyhow::Error::msg)?;
    while !querier
        .matching_status()
        .await
        .map_err(anyhow::Error::msg)?
        .matching()
    {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    Ok(querier)
}

async fn echo_once(querier: &zenoh::query::Querier<'static>) -> Result<()> {
    let replies = querier
        .get()
        .parameters("x=1;y=2;z=0.5;max=2")
        .await
        .map_err(anyhow::Error::msg)?;
    let reply = replies.recv_async().await.map_err(anyhow::Error::msg)?;
    std::hint::black_box(reply.result().map_err(|_| anyhow::anyhow!("echo error"))?);
    Ok(())
}

/// Round trips and 4-session throughput against the bare Zenoh echo.
async fn echo_baseline(
    endpoint: &str,
    count: usize,
    duration: Duration,
) -> Result<(f64, f64, f64)> {
    let session = session(endpoint).await?;
    let querier = echo_querier(&session).await?;
    for _ in 0..200 {
        echo_once(&querier).await?;
    }
    let mut us = Vec::with_capacity(count);
    for _ in 0..count {
        let t = Instant::now();
        echo_once(&querier).await?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let p50 = summary("baseline: bare Zenoh query round trip (echo process)", us);
    let open = |session: zenoh::Session| async move { echo_querier(&session).await };
    let ask = |querier: Arc<zenoh::query::Querier<'static>>, _p: [f64; 3]| async move {
        echo_once(&querier).await
    };
    let qps = throughput(endpoint, 4, 1, duration, open, ask).await?;
    println!(
        "baseline: bare Zenoh throughput, 4 client sessions, 1 query in flight each: {qps:.0} queries/s"
    );
    let qps4 = throughput(endpoint, 4, 4, duration, open, ask).await?;
    println!(
        "baseline: bare Zenoh throughput, 4 client sessions, 4 queries in flight each: {qps4:.0} queries/s"
    );
    session.close().await.map_err(anyhow::Error::msg)?;
    Ok((p50, qps, qps4))
}

/// The server's figures over the wire; returns the nearest round trip p50 (µs) and the two
/// throughputs.
async fn over_the_wire(endpoint: String, frames: Vec<SimFrame>) -> Result<(f64, f64, f64)> {
    let s = scale();
    let session = session(&endpoint).await?;
    let client = Client::new(&session, "egomap/bench", Duration::from_secs(10)).await?;
    client
        .wait_for_server(Duration::from_secs(20))
        .await
        .context("server did not appear")?;
    let frames = Arc::new(frames.iter().map(Encoded::of).collect::<Vec<_>>());
    let (stop, sent) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    // The sensor driver's own session (a separate program on a robot), as the planner's queries
    // come from the client's session.
    let driver = self::session(&endpoint).await?;
    let ingest = tokio::spawn(ingest(
        driver.clone(),
        frames.clone(),
        stop.clone(),
        sent.clone(),
    ));
    while client.status().await?.scans_processed < 3 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let idle_free = latency(&client, 200).await?; // warm-up
    drop(idle_free);
    let us = latency(&client, (3000.0 * s) as usize).await?;
    let p50 = summary("query/nearest round trip during 10 Hz ingest", us);
    let duration = Duration::from_secs_f64(3.0 * s);
    let qps = server_throughput(&endpoint, 1, duration).await?;
    println!(
        "query/nearest throughput, 4 client sessions, 1 query in flight each: {qps:.0} queries/s"
    );
    let qps4 = server_throughput(&endpoint, 4, duration).await?;
    println!(
        "query/nearest throughput, 4 client sessions, 4 queries in flight each: {qps4:.0} queries/s"
    );
    let mut snap_us = Vec::new();
    let mut size = 0;
    for _ in 0..5 {
        let t = Instant::now();
        let snapshot = client
            .snapshot(&proto::MapSnapshotRequest::default())
            .await?;
        snap_us.push(t.elapsed().as_secs_f64() * 1e6);
        size = snapshot.encoded_len();
    }
    summary(&format!("full snapshot round trip ({size} bytes)"), snap_us);
    stop.store(true, Ordering::Relaxed);
    ingest.await??;
    driver.close().await.map_err(anyhow::Error::msg)?;
    let idle = latency(&client, (3000.0 * s) as usize).await?;
    summary("query/nearest round trip, no ingest (same map)", idle);
    tokio::time::sleep(Duration::from_millis(500)).await;
    let status = client.status().await?;
    let (scan, reg) = (
        status.scan_time.unwrap_or_default(),
        status.registration_time.unwrap_or_default(),
    );
    println!(
        "ingest: {} scans sent, {} received, {} processed, {} dropped (queue full), {} failed",
        sent.load(Ordering::Relaxed),
        status.scans_received,
        status.scans_processed,
        status.scans_dropped,
        status.scans_failed
    );
    println!(
        "ingest overhead: dequeue-to-published median {:.2} ms vs pipeline median {:.2} ms: {:.2} ms (decode, view, pose, delta)",
        scan.median_ms,
        reg.median_ms,
        scan.median_ms - reg.median_ms
    );
    drop(client);
    session.close().await.map_err(anyhow::Error::msg)?;
    Ok((p50, qps, qps4))
}

/// A Foxglove viewer that subscribes to every channel of the live view at `addr` and reads
/// until `stop`; returns the messages it received.
async fn foxglove_viewer(addr: String, stop: Arc<AtomicBool>) -> Result<u64> {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::{Message as Ws, client::IntoClientRequest};
    let mut request = format!("ws://{addr}").into_client_request()?;
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let (mut socket, _) = tokio_tungstenite::connect_async(request).await?;
    let mut received = 0;
    while !stop.load(Ordering::Relaxed) {
        let next = tokio::time::timeout(Duration::from_millis(100), socket.next()).await;
        let Ok(Some(message)) = next else { continue };
        match message? {
            Ws::Text(text) => {
                let msg: serde_json::Value = serde_json::from_str(&text)?;
                if msg["op"] == "advertise" {
                    let subscriptions: Vec<_> = msg["channels"]
                        .as_array()
                        .context("channels")?
                        .iter()
                        .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
                        .collect();
                    let subscribe =
                        serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
                    socket.send(Ws::Text(subscribe.to_string().into())).await?;
                }
            }
            Ws::Binary(_) => received += 1,
            _ => {}
        }
    }
    Ok(received)
}

/// The mapper's time per scan in `egomap serve` with and without a connected Foxglove viewer:
/// the same frames at 10 Hz, each waited for, then the server's own timing windows.
async fn live_view_cost(frames: &[SimFrame]) -> Result<()> {
    for viewer in [false, true] {
        let port = free_port()?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let fox = format!("127.0.0.1:{}", free_port()?);
        let mut args = vec!["serve", "--robot", "bench", "--listen", &endpoint];
        if viewer {
            args.extend(["--foxglove", &fox]);
        }
        let server = spawn_egomap(&args)?;
        let session = session(&endpoint).await?;
        let client = Client::new(&session, "egomap/bench", Duration::from_secs(10)).await?;
        client.wait_for_server(Duration::from_secs(20)).await?;
        let stop = Arc::new(AtomicBool::new(false));
        let reader = viewer.then(|| tokio::spawn(foxglove_viewer(fox.clone(), stop.clone())));
        let publisher = ScanPublisher::declare(
            &session,
            &egomap::server::Keys::new("egomap/bench"),
            Duration::from_secs(10),
        )
        .await?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        for (i, frame) in frames.iter().enumerate() {
            let encoded = Encoded::of(frame);
            for odom in encoded.odom {
                publisher.put_odom(odom).await?;
            }
            publisher.put(encoded.scan).await?;
            while client.status().await?.scans_processed < i as u64 + 1 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            tokio::time::sleep(SCAN_PERIOD).await;
        }
        let status = client.status().await?;
        stop.store(true, Ordering::Relaxed);
        let received = match reader {
            Some(task) => task.await??,
            None => 0,
        };
        let (scan, reg) = (
            status.scan_time.unwrap_or_default(),
            status.registration_time.unwrap_or_default(),
        );
        println!(
            "live view {}: {} scans, mapper dequeue-to-published median {:.2} ms (pipeline {:.2} ms, server {:.2} ms); viewer frames sent {} dropped {}, messages received {received}",
            if viewer {
                "with a connected Foxglove viewer"
            } else {
                "off"
            },
            status.scans_processed,
            scan.median_ms,
            reg.median_ms,
            scan.median_ms - reg.median_ms,
            status.viewer_frames_sent,
            status.viewer_frames_dropped
        );
        drop(client);
        session.close().await.map_err(anyhow::Error::msg)?;
        drop(server);
    }
    Ok(())
}

/// One round of the snapshot flood against a fresh `egomap serve`: 30 scans at 10 Hz, with
/// `requests` snapshot requests sent meanwhile without waiting for replies. Prints and returns
/// the fraction of the scans processed.
async fn flood_round(frames: &[Encoded], requests: usize) -> Result<f64> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let _server = spawn_egomap(&["serve", "--robot", "bench", "--listen", &endpoint])?;
    let session = connect_when_up(&endpoint).await?;
    let client = Client::new(&session, "egomap/bench", Duration::from_secs(10)).await?;
    client.wait_for_server(Duration::from_secs(20)).await?;
    let keys = egomap::server::Keys::new("egomap/bench");
    let publisher = ScanPublisher::declare(&session, &keys, Duration::from_secs(10)).await?;
    let scans: Vec<Vec<u8>> = frames.iter().take(30).map(|f| f.scan.clone()).collect();
    let sent = scans.len() as u64;
    let ingest = tokio::spawn(async move {
        let mut ticks = tokio::time::interval(SCAN_PERIOD);
        for scan in scans {
            ticks.tick().await;
            publisher.put(scan).await?;
        }
        anyhow::Ok(())
    });
    let payload = proto::MapSnapshotRequest::default().encode_to_vec();
    let mut pending = Vec::with_capacity(requests);
    for _ in 0..requests {
        let get = session
            .get("egomap/bench/map/snapshot")
            .payload(payload.clone())
            .encoding(egomap::server::encoding_of::<proto::MapSnapshotRequest>())
            .timeout(Duration::from_secs(30));
        pending.push(get.await.map_err(anyhow::Error::msg)?);
        tokio::task::yield_now().await;
    }
    ingest.await??;
    let sending_done = Instant::now();
    let (mut answered, mut refused, mut unanswered) = (0u64, 0u64, 0u64);
    for replies in pending {
        match replies.recv_async().await {
            Ok(reply) => match reply.result() {
                Ok(_) => answered += 1,
                Err(_) => refused += 1,
            },
            Err(_) => unanswered += 1,
        }
    }
    let status = loop {
        let status = client.status().await?;
        if status.scans_received >= sent && status.queue_depth == 0 {
            break status;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let drained = sending_done.elapsed().as_secs_f64();
    let fraction = status.scans_processed as f64 / sent as f64;
    println!(
        "snapshot flood of {requests}: scans processed {} of {sent} ({:.0} %), dropped {}, failed {}; \
         {answered} snapshots answered, {refused} refused ({} counted BUSY, {} coalesced), \
         {unanswered} unanswered; drained {drained:.2} s after the last scan",
        status.scans_processed,
        fraction * 100.0,
        status.scans_dropped,
        status.scans_failed,
        status.jobs_refused,
        status.snapshots_coalesced,
    );
    drop(client);
    session.close().await.map_err(anyhow::Error::msg)?;
    Ok(fraction)
}

/// A session of `endpoint`, retried while the server starts.
async fn connect_when_up(endpoint: &str) -> Result<zenoh::Session> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match session(endpoint).await {
            Ok(s) => return Ok(s),
            Err(e) if Instant::now() > deadline => return Err(e),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// The flood against the same ingest without it (the baseline, run first).
async fn flood_cost(frames: &[SimFrame]) -> Result<()> {
    let encoded: Vec<Encoded> = frames.iter().map(Encoded::of).collect();
    let calm = flood_round(&encoded, 0).await?;
    let flooded = flood_round(&encoded, 20_000).await?;
    println!(
        "snapshot flood: scans processed {:.2}x of the same ingest without it",
        flooded / calm
    );
    Ok(())
}

/// The flight of the SLAM case: the indoor flight of the SLAM tests (1.3 periods, it returns
/// through its first rooms, so loops close and the graph optimises while queries run).
fn returning_flight() -> Vec<SimFrame> {
    let trajectory = Trajectory::mav_flight("indoor", 3).expect("indoor flight");
    let seconds = trajectory.period_secs().expect("a flight has a period") * 1.3;
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        trajectory,
        OdometryModel::default(),
        3,
    );
    sim.frames(seconds).collect()
}

/// One round of the SLAM case: a fresh `egomap serve` (with `--slam` or not) ingests the flight
/// at 10 Hz while one client asks `query/nearest` back to back until the last scan is sent; the
/// round trips (µs) and the status once the server (and its SLAM thread) are done.
async fn slam_round(slam: bool, frames: Arc<Vec<Encoded>>) -> Result<(Vec<f64>, proto::Status)> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let mut args = vec!["serve", "--robot", "bench", "--listen", &endpoint];
    if slam {
        args.push("--slam");
    }
    let _server = spawn_egomap(&args)?;
    let session = connect_when_up(&endpoint).await?;
    let client = Client::new(&session, "egomap/bench", Duration::from_secs(10)).await?;
    client.wait_for_server(Duration::from_secs(20)).await?;
    let driver = self::session(&endpoint).await?;
    let (stop, sent) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let ingest = tokio::spawn(ingest(driver.clone(), frames, stop, sent.clone()));
    drop(latency(&client, 200).await?); // warm-up
    let mut us = Vec::new();
    while !ingest.is_finished() {
        us.extend(latency(&client, 100).await?);
    }
    ingest.await??;
    let sent = sent.load(Ordering::Relaxed);
    let status = loop {
        let status = client.status().await?;
        if status.scans_received >= sent && status.queue_depth == 0 && status.slam_queue_depth == 0
        {
            break status;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    driver.close().await.map_err(anyhow::Error::msg)?;
    drop(client);
    session.close().await.map_err(anyhow::Error::msg)?;
    Ok((us, status))
}

/// Issue 17: `query/nearest` while the graph works, without and then with `--slam`, the same
/// flight and the same client (`EGOMAP_BENCH_ONLY=slam` runs only this).
async fn slam_cost() -> Result<()> {
    let frames = Arc::new(
        returning_flight()
            .iter()
            .map(Encoded::of)
            .collect::<Vec<_>>(),
    );
    // Rounds alternate without and with `--slam` (`EGOMAP_BENCH_ROUNDS`, default 3): the
    // machine's load drifts, and one round each measured the drift as much as the graph.
    let rounds: usize = std::env::var("EGOMAP_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(3)
        .max(1);
    let mut pooled = [Vec::new(), Vec::new()];
    let mut ratios = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let mut p50_p99 = Vec::new();
        for slam in [false, true] {
            let (mut us, status) = slam_round(slam, frames.clone()).await?;
            us.sort_by(f64::total_cmp);
            let name = if slam {
                "with --slam"
            } else {
                "without --slam"
            };
            let p50 = summary(
                &format!("round {round}: query/nearest round trip, 10 Hz ingest, {name}"),
                us.clone(),
            );
            p50_p99.push((p50, pct(&us, 99.0)));
            let scan = status.scan_time.unwrap_or_default();
            println!(
                "  {name}: {} scans processed, {} dropped, scan time median {:.1} ms; slam {} keyframes ({} dropped at the channel), {} loops accepted, {} rejected, {} optimisations (last {:.1} ms)",
                status.scans_processed,
                status.scans_dropped,
                scan.median_ms,
                status.slam_keyframes,
                status.slam_keyframes_dropped,
                status.slam_loops_accepted,
                status.slam_loops_rejected,
                status.slam_optimisations,
                status.slam_last_optimisation_ms
            );
            pooled[usize::from(slam)].extend(us);
        }
        let ((p50, p99), (p50_slam, p99_slam)) = (p50_p99[0], p50_p99[1]);
        ratios.0.push(p50_slam / p50);
        ratios.1.push(p99_slam / p99);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        pct(v, 50.0)
    };
    let [mut without, mut with] = pooled;
    let (p50, p99) = (median(&mut without), pct(&without, 99.0));
    let (p50_slam, p99_slam) = (median(&mut with), pct(&with, 99.0));
    println!(
        "query/nearest with --slam vs without, {rounds} alternating rounds: pooled p50 {:.2}x, p99 {:.2}x; median of the rounds' ratios p50 {:.2}x, p99 {:.2}x (target p99 within 1.10x)",
        p50_slam / p50,
        p99_slam / p99,
        median(&mut ratios.0),
        median(&mut ratios.1)
    );
    Ok(())
}

fn main() -> Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(()); // `cargo bench -- --list` (and cargo test on benches) probes for tests
    }
    if let Ok(endpoint) = std::env::var(ECHO_ENV) {
        return echo_server(&endpoint);
    }
    let frames = frames();
    let runtime = egomap::server::client::runtime()?;
    match std::env::var("EGOMAP_BENCH_ONLY").as_deref() {
        Ok("live_view") => return runtime.block_on(live_view_cost(&frames)),
        Ok("flood") => return runtime.block_on(flood_cost(&frames)),
        Ok("slam") => return runtime.block_on(slam_cost()),
        _ => {}
    }
    in_process(&frames)?;
    let echo_endpoint = match std::env::var("EGOMAP_BENCH_UNIX") {
        Ok(path) => format!("unixsock-stream/{path}"),
        Err(_) => format!("tcp/127.0.0.1:{}", free_port()?),
    };
    let echo = Reaper(
        Command::new(std::env::current_exe()?)
            .env(ECHO_ENV, &echo_endpoint)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("start the echo process")?,
    );
    std::thread::sleep(Duration::from_millis(300));
    let s = scale();
    let (echo_p50, echo_qps, echo_qps4) = runtime.block_on(echo_baseline(
        &echo_endpoint,
        (3000.0 * s) as usize,
        Duration::from_secs_f64(3.0 * s),
    ))?;
    drop(echo);
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let server = spawn_egomap(&["serve", "--robot", "bench", "--listen", &endpoint])?;
    let (p50, qps, qps4) = runtime.block_on(over_the_wire(endpoint, frames.clone()))?;
    drop(server);
    runtime.block_on(live_view_cost(&frames))?;
    runtime.block_on(flood_cost(&frames))?;
    runtime.block_on(slam_cost())?;
    println!(
        "against the bare Zenoh echo: nearest p50 {:.2}x its round trip; throughput {:.2}x its rate (1 in flight), {:.2}x (4 in flight)",
        p50 / echo_p50,
        qps / echo_qps,
        qps4 / echo_qps4
    );
    Ok(())
}
