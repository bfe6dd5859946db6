//! Faults, each on real Zenoh over loopback with a timeout on every await, each stating what
//! was lost: a client gone mid-query, a subscriber that stops reading, a flooding publisher, the
//! server killed and restarted, a recording disk that fills, clock jumps in scan stamps.

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egomap::server::client::Client;
use egomap::server::handlers::Request;
use egomap::server::{Endpoint, PipelineMapper, encoding_of};
use egomap::wire::proto;
use prost::Message;
use zenoh::sample::SampleKind;

use crate::server::{
    Running, TIMEOUT, client, open, room_scan, scan_publisher, server_config, socket, test_mapper,
    wait_for_status, within, zenoh_config,
};

fn scan_bytes(seq: u64) -> Vec<u8> {
    egomap::wire::scan_to_proto(&room_scan(seq), "lidar").encode_to_vec()
}

async fn serve(
    name: &str,
    config: egomap::server::ServerConfig,
) -> (tempfile::TempDir, String, Running) {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), name);
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, config, test_mapper());
    (dir, endpoint, server)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_client_that_disconnects_mid_query_costs_only_its_reply() {
    let (_dir, endpoint, server) = serve("gone", server_config("gone")).await;
    let (_s, watcher) = client(&endpoint, "egomap/gone").await;
    let (leaver, _c) = client(&endpoint, "egomap/gone").await;
    // A large batch (100k rays of 200 m) takes the server a while; the client leaves at once.
    let rays = proto::RayBatchRequest {
        origins_xyz: vec![0.0; 300_000],
        directions_xyz: [1.0, 0.0, 0.0].repeat(100_000),
        max_range_m: 200.0,
        unknown: 0,
    };
    let request = Request::message(&rays);
    let replies = within(
        "send the batch",
        leaver
            .get(format!("egomap/gone/{}", Endpoint::Ray.suffix()))
            .payload(request.payload.unwrap())
            .encoding(encoding_of::<proto::RayBatchRequest>()),
    )
    .await
    .expect("get");
    within("close the leaving session", leaver.close())
        .await
        .expect("close");
    drop(replies);
    // The server answers the others as before, and counted the orphan query as answered.
    let status = wait_for_status(&watcher, |s| s.queries_answered >= 1).await;
    within("nearest after", watcher.nearest([0.0, 0.0, 0.0], None))
        .await
        .expect("nearest");
    println!(
        "lost: the reply to the closed client ({} queries answered, {} failed)",
        status.queries_answered, status.queries_failed
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_subscriber_that_stops_reading_stalls_nobody_for_long() {
    let (_dir, endpoint, server) = serve("stuck", server_config("stuck")).await;
    let (session, watcher) = client(&endpoint, "egomap/stuck").await;
    // A second session whose pose and delta callbacks block: its reader stops reading.
    let stuck = open(zenoh_config("peer", &[], &[endpoint.as_str()])).await;
    let release = Arc::new(AtomicBool::new(false));
    let mut subscribers = Vec::new();
    for key in ["pose", "map/delta"] {
        let release = release.clone();
        let sub = within(
            "stuck subscriber",
            stuck
                .declare_subscriber(format!("egomap/stuck/{key}"))
                .callback(move |_| {
                    while !release.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }),
        )
        .await
        .unwrap();
        subscribers.push(sub);
    }
    let scans = scan_publisher(&session, "egomap/stuck").await;
    let n = 60;
    let started = Instant::now();
    for seq in 1..=n {
        within("put", scans.put(scan_bytes(seq))).await.unwrap();
    }
    let status = wait_for_status(&watcher, |s| s.scans_processed + s.scans_dropped == n).await;
    let took = started.elapsed();
    release.store(true, Ordering::Relaxed);
    let scan_time = status.scan_time.unwrap_or_default();
    println!(
        "{n} scans with a stuck subscriber: {} processed, {} dropped in {:.1} s, slowest scan {:.0} ms",
        status.scans_processed,
        status.scans_dropped,
        took.as_secs_f64(),
        scan_time.max_ms
    );
    println!("lost: the outputs the stuck subscriber did not read (its link may be closed)");
    assert_eq!(status.scans_received, n);
    assert!(status.scans_processed >= 1);
    drop(subscribers);
    drop(stuck);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_flooding_publisher_loses_counted_scans_and_queries_go_on() {
    let config = egomap::server::ServerConfig {
        queue_capacity: 2,
        ..server_config("flood")
    };
    let (_dir, endpoint, server) = serve("flood", config).await;
    let (session, watcher) = client(&endpoint, "egomap/flood").await;
    let scans = scan_publisher(&session, "egomap/flood").await;
    let n = 400;
    let flood = tokio::spawn(async move {
        for seq in 1..=n {
            scans.put(scan_bytes(seq)).await.unwrap();
        }
        scans
    });
    // Queries during the flood are answered.
    let mut slowest = Duration::ZERO;
    while !flood.is_finished() {
        let asked = Instant::now();
        within(
            "nearest during the flood",
            watcher.nearest([1.0, 0.0, 0.0], None),
        )
        .await
        .expect("nearest");
        slowest = slowest.max(asked.elapsed());
    }
    let _scans = within("flood ends", flood).await.unwrap();
    let s = wait_for_status(&watcher, |s| {
        s.scans_received == n && s.queue_depth == 0 && s.scans_processed + s.scans_dropped == n
    })
    .await;
    println!(
        "flood of {n}: processed {}, dropped {} (counted), slowest query during it {:.1} ms",
        s.scans_processed,
        s.scans_dropped,
        slowest.as_secs_f64() * 1e3
    );
    println!(
        "lost: the {} dropped scans, oldest first (keep-newest)",
        s.scans_dropped
    );
    assert_eq!(
        s.state.unwrap_or_default().scan_seq,
        n,
        "the newest scan was not kept"
    );
    server.stop().await;
}

/// Kills the child when the test ends, whatever happens.
struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn_server(endpoint: &str) -> Reaper {
    let child = Command::new(env!("CARGO_BIN_EXE_egomap"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "serve",
            "--robot",
            "phoenix",
            "--no-registration",
            "--listen",
            endpoint,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start egomap serve");
    Reaper(child)
}

/// A client session to `endpoint`, retried until the server process listens.
async fn open_when_listening(endpoint: &str) -> zenoh::Session {
    within("the server listens", async {
        loop {
            if let Ok(session) = zenoh::open(zenoh_config("client", &[], &[endpoint])).await {
                return session;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await
}

async fn next(events: &mut tokio::sync::mpsc::UnboundedReceiver<SampleKind>) -> SampleKind {
    within("liveliness event", events.recv())
        .await
        .expect("event")
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    listener.local_addr().expect("addr").port()
}

#[tokio::test(flavor = "multi_thread")]
async fn a_killed_server_is_seen_gone_and_clients_recover_after_its_restart() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut first = spawn_server(&endpoint);
    let session = open_when_listening(&endpoint).await;
    let (events_tx, mut events) = tokio::sync::mpsc::unbounded_channel();
    let _alive = within(
        "liveliness subscriber",
        session
            .liveliness()
            .declare_subscriber("egomap/phoenix/alive")
            .history(true)
            .callback(move |sample| {
                let _ = events_tx.send(sample.kind());
            }),
    )
    .await
    .unwrap();
    assert_eq!(
        next(&mut events).await,
        SampleKind::Put,
        "the server is alive"
    );
    let client = within("client", Client::new(&session, "egomap/phoenix", TIMEOUT))
        .await
        .unwrap();
    within("server", client.wait_for_server(TIMEOUT))
        .await
        .unwrap();
    let scans = scan_publisher(&session, "egomap/phoenix").await;
    within("put", scans.put(scan_bytes(1))).await.unwrap();
    wait_for_status(&client, |s| s.scans_processed == 1).await;

    first.0.kill().expect("SIGKILL the server");
    let _ = first.0.wait();
    assert_eq!(
        next(&mut events).await,
        SampleKind::Delete,
        "the token is gone with the server"
    );
    let _second = spawn_server(&endpoint);
    assert_eq!(
        next(&mut events).await,
        SampleKind::Put,
        "the restarted server is alive"
    );
    within("server again", client.wait_for_server(TIMEOUT))
        .await
        .unwrap();
    let status = wait_for_status(&client, |_| true).await;
    assert_eq!(
        status.scans_received, 0,
        "a new server process starts from nothing"
    );
    within("put after restart", scans.put(scan_bytes(2)))
        .await
        .unwrap();
    wait_for_status(&client, |s| s.scans_processed == 1).await;
    println!(
        "lost: the map and counters of the killed process (no persistence); the clients' sessions survived"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn clock_jumps_in_scan_stamps_leave_the_server_serving() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "clock");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let mapper = PipelineMapper::new(&egomap::Config::default()).expect("pipeline");
    let server = Running::start(session, server_config("clock"), mapper);
    let (session, watcher) = client(&endpoint, "egomap/clock").await;
    let scans = scan_publisher(&session, "egomap/clock").await;
    // 1..=5 at 0.1 s steps, then back by 100 s, then forward by a day, then back to normal.
    let stamps = [0.1, 0.2, 0.3, 0.4, 0.5, -99.5, 86_400.0, 86_400.1, 0.6];
    for (i, stamp) in stamps.iter().enumerate() {
        let mut scan = room_scan(i as u64 + 1);
        scan.stamp_secs = *stamp;
        let payload = egomap::wire::scan_to_proto(&scan, "lidar").encode_to_vec();
        within("put", scans.put(payload)).await.unwrap();
        let done = i as u64 + 1;
        wait_for_status(&watcher, |s| {
            s.scans_processed + s.messages_malformed == done
        })
        .await;
    }
    let s = watcher.status().await.expect("status");
    let pose = s.state.unwrap_or_default();
    println!(
        "clock jumps: {} processed, {} failed, last integrated seq {} at {} s",
        s.scans_processed, s.scans_failed, pose.scan_seq, pose.stamp_secs
    );
    println!(
        "lost: {} scans refused as failed; the map and the queries go on",
        s.scans_failed
    );
    assert_eq!(s.scans_processed, stamps.len() as u64);
    let nearest = within("nearest", watcher.nearest([0.0, 0.0, 0.0], None))
        .await
        .unwrap();
    assert!(
        nearest.result.unwrap_or_default().found,
        "the map is gone after the jumps"
    );
    server.stop().await;
}

/// A 256 KiB tmpfs at `dir` (we run as root in CI); `None` where mounting is not allowed.
#[cfg(feature = "mcap")]
fn tiny_disk(dir: &std::path::Path) -> Option<TinyDisk> {
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"])
        .arg(dir)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    mounted.then(|| TinyDisk(dir.to_owned()))
}

#[cfg(feature = "mcap")]
struct TinyDisk(std::path::PathBuf);

#[cfg(feature = "mcap")]
impl Drop for TinyDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[cfg(feature = "mcap")]
#[test]
fn a_recording_disk_that_fills_stops_the_recording_and_mapping_goes_on() {
    use egomap::io::mcap::read::{ReadOptions, RecordingReader};
    use egomap::io::mcap::record::{Recorder, RecorderConfig};
    use egomap::server::Mapper;

    let dir = tempfile::tempdir().unwrap();
    let disk = tiny_disk(dir.path());
    // Without a tmpfs, a file whose every write fails with ENOSPC.
    let path = match &disk {
        Some(_) => dir.path().join("full.mcap"),
        None => std::path::PathBuf::from("/dev/full"),
    };
    let config = RecorderConfig {
        chunk_interval_secs: 0.01,
        chunk_bytes: 64 << 10,
        zstd_level: 1,
        ..RecorderConfig::default()
    };
    let recorder = Recorder::create(&path, &config).expect("create the recording");
    let mut mapper = test_mapper();
    let n = 150;
    let mut refused = 0;
    for seq in 1..=n {
        let scan = room_scan(seq);
        if !recorder.record_scan(Arc::new(scan.clone()), "lidar") {
            refused += 1;
        }
        mapper.process(&scan, &[]).expect("mapping goes on");
        std::thread::sleep(Duration::from_millis(3));
    }
    let error = recorder.finish().expect_err("the disk is full");
    let message = error.to_string();
    assert!(
        message.contains("No space left on device"),
        "the error does not say why: {message}"
    );
    assert!(
        refused > 0,
        "record() kept accepting after the writer failed"
    );
    let recovered = if disk.is_some() {
        RecordingReader::open(&path, ReadOptions::default())
            .expect("open what was written")
            .filter(Result::is_ok)
            .count()
    } else {
        0
    };
    println!(
        "disk full ({}): {message}; {refused} of {n} scans refused by the recorder, {recovered} \
         recovered from the file, all {n} mapped",
        if disk.is_some() {
            "256 KiB tmpfs"
        } else {
            "/dev/full"
        }
    );
    println!("lost: every scan after the disk filled, from the recording only");
}

#[tokio::test(flavor = "multi_thread")]
async fn soak_smoke_holds_every_guarantee() {
    let options = egomap::app::soak::SoakOptions {
        duration: Duration::from_secs(4),
        interval: Duration::from_secs(1),
        points: 5_000,
        nominal_hz: 10.0,
        overload_hz: 200.0,
        query_clients: 2,
        monitor_period: Duration::from_millis(250),
        registration: false,
    };
    let report = tokio::time::timeout(TIMEOUT * 3, egomap::app::soak::run(&options))
        .await
        .expect("soak within a minute")
        .expect("soak runs");
    print!("{}", egomap::app::soak::table(&report.rows));
    assert!(report.violations().is_empty(), "{:?}", report.violations());
    assert!(report.rows.len() >= 3, "a row a second");
    assert!(
        report.rows.iter().all(|r| r.queries > 0),
        "queries every interval"
    );
}
