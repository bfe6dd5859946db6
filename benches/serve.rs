//! `cargo bench --bench serve`: the Zenoh map server in its own process (`egomap serve`, the
//! registration pipeline) and this process as its clients, over TCP on loopback.
//!
//! Measures: `query/nearest` round trip (p50, p99) while simulated scans are published at 10 Hz;
//! throughput of 4 concurrent client sessions; a full snapshot's encode time (in process) and
//! size, and its round trip; the server's ingest overhead over the pipeline's own time per scan.
//! Prints one line per figure; `EGOMAP_BENCH_SECS` scales the durations (default 1).

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use egomap::server::client::Client;
use egomap::server::handlers::{self, Request};
use egomap::server::{Mapper, PipelineMapper, QueryLimits, StateId, percentile};
use egomap::sim::{
    OdometryModel, ScannerKind, ScannerModel, SimFrame, Simulation, Trajectory, World,
};
use egomap::wire::{self, proto};
use prost::Message;
use rand::{Rng, SeedableRng};

const SCAN_PERIOD: Duration = Duration::from_millis(100);

struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn scale() -> f64 {
    std::env::var("EGOMAP_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0)
}

fn summary(name: &str, mut samples_us: Vec<f64>) -> f64 {
    samples_us.sort_by(f64::total_cmp);
    let p50 = percentile(&samples_us, 0.5);
    println!(
        "{name}: n={} p50={p50:.1} us p99={:.1} us max={:.1} us",
        samples_us.len(),
        percentile(&samples_us, 0.99),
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
        percentile(&process_ms, 0.5)
    );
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

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

async fn session(endpoint: &str) -> Result<zenoh::Session> {
    let json = serde_json::json!({
        "mode": "peer", "listen": {"endpoints": []}, "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": false}},
    });
    let config = zenoh::Config::from_json5(&json.to_string()).map_err(anyhow::Error::msg)?;
    zenoh::open(config).await.map_err(anyhow::Error::msg)
}

/// Publishes the frames (scan and odometry) at 10 Hz until `stop`.
async fn ingest(
    session: zenoh::Session,
    frames: Arc<Vec<SimFrame>>,
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
) -> Result<()> {
    let block = zenoh::qos::CongestionControl::Block;
    let scans = session
        .declare_publisher("egomap/bench/scan")
        .congestion_control(block)
        .await
        .map_err(anyhow::Error::msg)?;
    let odom = session
        .declare_publisher("egomap/bench/odom")
        .congestion_control(block)
        .await
        .map_err(anyhow::Error::msg)?;
    let mut ticks = tokio::time::interval(SCAN_PERIOD);
    for frame in frames.iter() {
        ticks.tick().await;
        if stop.load(Ordering::Relaxed) {
            break;
        }
        for sample in &frame.odom {
            odom.put(proto::OdometrySample::from(sample).encode_to_vec())
                .await
                .map_err(anyhow::Error::msg)?;
        }
        scans
            .put(wire::scan_to_proto(&frame.scan, "sensor").encode_to_vec())
            .await
            .map_err(anyhow::Error::msg)?;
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

async fn throughput(endpoint: &str, clients: usize, duration: Duration) -> Result<f64> {
    let mut tasks = Vec::new();
    let started = Instant::now();
    for seed in 0..clients {
        let session = session(endpoint).await?;
        let client = Client::new(&session, "egomap/bench", Duration::from_secs(5)).await?;
        client.wait_for_server(Duration::from_secs(10)).await?;
        tasks.push(tokio::spawn(async move {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed as u64 + 10);
            let mut done = 0_u64;
            let end = Instant::now() + duration;
            while Instant::now() < end {
                client.nearest(query_point(&mut rng), Some(2.0)).await?;
                done += 1;
            }
            drop(session);
            anyhow::Ok(done)
        }));
    }
    let mut total = 0;
    for task in tasks {
        total += task.await??;
    }
    let _ = started;
    Ok(total as f64 / duration.as_secs_f64())
}

async fn over_the_wire(endpoint: String, frames: Vec<SimFrame>) -> Result<()> {
    let s = scale();
    let session = session(&endpoint).await?;
    let client = Client::new(&session, "egomap/bench", Duration::from_secs(10)).await?;
    client
        .wait_for_server(Duration::from_secs(20))
        .await
        .context("server did not appear")?;
    let frames = Arc::new(frames);
    let (stop, sent) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let ingest = tokio::spawn(ingest(
        session.clone(),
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
    summary("query/nearest round trip during 10 Hz ingest", us);
    let qps = throughput(&endpoint, 4, Duration::from_secs_f64(3.0 * s)).await?;
    println!("query/nearest throughput, 4 concurrent client sessions: {qps:.0} queries/s");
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
    Ok(())
}

fn main() -> Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(()); // `cargo bench -- --list` (and cargo test on benches) probes for tests
    }
    let frames = frames();
    in_process(&frames)?;
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let child = Command::new(env!("CARGO_BIN_EXE_egomap"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["serve", "--robot", "bench", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("start egomap serve")?;
    let server = Reaper(child);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(over_the_wire(endpoint, frames))?;
    drop(server);
    Ok(())
}
