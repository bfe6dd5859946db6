//! Regression tests of issue 18's server items, each named after its defect: a snapshot flood
//! that stopped mapping, a path answered "free" through a wall, scans decoded before their size
//! was checked, and the smaller ones (occupancy levels, unknown parameters and keys, empty and
//! duplicate scans, huge numbers, control off loopback).

use std::sync::OnceLock;
use std::time::Duration;

use egomap::map::{OccupancyState, Unknown};
use egomap::server::handlers::Request;
use egomap::server::query::{occupancy, path};
use egomap::server::{Endpoint, Exposure, Mapper, Published, QueryLimits, StateId};
use egomap::wire::{self, proto};
use nalgebra::Vector3;
use proptest::prelude::*;
use prost::Message;

use super::*;

/// The room of [`room_scan`] mapped once, as the queries see it.
fn room() -> &'static Published {
    static ROOM: OnceLock<Published> = OnceLock::new();
    ROOM.get_or_init(|| {
        let mut mapper = test_mapper();
        mapper.process(&room_scan(1), &[]).expect("room scan");
        let map = mapper.map();
        Published {
            id: StateId::default(),
            view: map.view(),
            world_from_sensor: mapper.world_from_sensor(),
            cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
        }
    })
}

fn error_of(reply: Result<impl std::fmt::Debug, ClientError>) -> (proto::ErrorCode, String) {
    match reply {
        Err(ClientError::Server { code, message }) => (code, message),
        other => panic!("expected an error reply, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_snapshot_flood_does_not_stop_mapping() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "snapflood");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("snapflood"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/snapflood").await;
    let scans = scan_publisher(&session, "egomap/snapflood").await;
    let key = "egomap/snapflood/map/snapshot";
    let payload = proto::MapSnapshotRequest::default().encode_to_vec();

    // 10 Hz ingest for 3 s while 20,000 snapshot requests are sent without waiting for replies.
    let sent_scans = 30u64;
    let ingest = tokio::spawn(async move {
        let mut ticks = tokio::time::interval(Duration::from_millis(100));
        for seq in 1..=sent_scans {
            ticks.tick().await;
            let bytes = wire::scan_to_proto(&room_scan(seq), "lidar").encode_to_vec();
            scans.put(bytes).await.expect("put scan");
        }
        scans
    });
    let requests = 20_000;
    let mut pending = Vec::with_capacity(requests);
    for _ in 0..requests {
        let get = session
            .get(key)
            .payload(payload.clone())
            .encoding(egomap::server::encoding_of::<proto::MapSnapshotRequest>())
            .timeout(TIMEOUT);
        pending.push(within("send a snapshot request", get).await.expect("get"));
        tokio::task::yield_now().await;
    }
    let _scans = within("ingest ends", ingest).await.unwrap();
    let (mut answered, mut busy, mut unanswered) = (0u64, 0u64, 0u64);
    for replies in pending {
        match within("snapshot reply", replies.recv_async()).await {
            Ok(reply) => match reply.result() {
                Ok(_) => answered += 1,
                Err(e) => {
                    let error = proto::Error::decode(&*e.payload().to_bytes()).expect("Error");
                    assert_eq!(error.code(), proto::ErrorCode::Busy, "{}", error.message);
                    busy += 1;
                }
            },
            Err(_) => unanswered += 1,
        }
    }
    let status = wait_for_status(&client, |s| {
        s.scans_received == sent_scans && s.queue_depth == 0
    })
    .await;
    println!(
        "snapshot flood: {answered} snapshots, {busy} refused BUSY ({} counted), {} coalesced, \
         {unanswered} unanswered; scans processed {} of {sent_scans}, dropped {}",
        status.jobs_refused,
        status.snapshots_coalesced,
        status.scans_processed,
        status.scans_dropped
    );
    assert_eq!(unanswered, 0, "every request gets a snapshot or an error");
    assert_eq!(answered + busy, requests as u64);
    assert_eq!(busy, status.jobs_refused, "every refusal is counted");
    assert!(
        status.scans_processed * 10 >= sent_scans * 9,
        "only {} of {sent_scans} scans processed",
        status.scans_processed
    );
    drop(session);
    server.stop().await;
}

fn path_request(waypoints: &[[f64; 3]], radius_m: f64) -> Request {
    Request::message(&proto::PathRequest {
        waypoints_xyz: waypoints.iter().flatten().copied().collect(),
        radius_m,
        unknown: 0,
    })
}

#[test]
fn a_path_to_a_waypoint_at_1e22_m_is_refused_naming_the_limit() {
    let limits = QueryLimits::default();
    let far = path::parse(&path_request(&[[0.0; 3], [1e22, 0.0, 0.0]], 0.2), &limits);
    let e = far.unwrap_err();
    assert!(e.message.contains("server.limits.max_waypoint_m"), "{e}");
    assert!(e.message.contains("1e22"), "{e}");
    // Many short hops inside the waypoint bound, longer than the length bound in total.
    let hops: Vec<[f64; 3]> = (0..40).map(|i| [(i % 2) as f64 * 9e4, 0.0, 0.0]).collect();
    let long = path::parse(&path_request(&hops, 0.2), &limits).unwrap_err();
    assert!(
        long.message.contains("server.limits.max_path_length_m"),
        "{long}"
    );
}

#[test]
fn a_path_through_a_wall_at_1e21_m_collides_at_the_wall() {
    // Wall at x = 4 m; with the limits raised, the map itself must not step over it.
    let state = room();
    let far = [[0.0, 0.0, 0.0], [1e21, 0.0, 0.0]];
    let waypoints: Vec<_> = far.iter().map(|p| Vector3::from(*p)).collect();
    let check = state.view.check_path_with(&waypoints, 0.2, Unknown::Free);
    match check {
        egomap::map::PathCheck::Collision { distance, .. } => {
            assert!((3.0..4.0).contains(&distance), "contact at {distance} m")
        }
        egomap::map::PathCheck::Clear => panic!("a path through the wall answered free"),
    }
}

/// The parameter range `[t0, t1]` of `a + t (b - a)`, t in [0, 1], inside the box.
fn clip(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        let d = b[k] - a[k];
        if d == 0.0 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo[k] - a[k]) / d, (hi[k] - a[k]) / d);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some((t0, t1))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn a_path_of_any_accepted_length_never_answers_free_where_sampling_finds_an_obstacle(
        start in prop::array::uniform3(-6.0f64..6.0),
        dir in prop::array::uniform3(-1.0f64..1.0),
        log_len in -1.0f64..5.0,
        radius in 0.0f64..0.6,
    ) {
        let dir = Vector3::from(dir);
        prop_assume!(dir.norm() > 0.1);
        let limits = QueryLimits::default();
        let a = Vector3::from(start);
        let b = a + dir.normalize() * 10f64.powf(log_len).min(limits.max_path_length_m);
        let request = path_request(&[a.into(), b.into()], radius);
        let Ok(query) = path::parse(&request, &limits) else {
            // Refused (beyond a limit): safe, never a wrong "free".
            return Ok(());
        };
        let state = room();
        let reply = proto::PathReply::decode(&*path::answer(state, &query).unwrap().bytes).unwrap();
        if !reply.free {
            return Ok(());
        }
        // Brute force where obstacles can be: the part of the path within `radius` of the
        // map, sampled every 2 cm.
        let levels = state.view.num_levels();
        let (lo, hi) = state.view.level_bounds(levels - 1).unwrap();
        let r = Vector3::repeat(radius);
        let Some((t0, t1)) = clip(&a, &b, &(lo - r), &(hi + r)) else {
            return Ok(());
        };
        let (p0, p1) = (a + (b - a) * t0, a + (b - a) * t1);
        let steps = ((p1 - p0).norm() / 0.02).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let p = p0 + (p1 - p0) * (i as f64 / steps as f64);
            if let Some(n) = state.view.nearest_obstacle(&p, radius + 1.0) {
                prop_assert!(
                    n.distance > radius - 1e-6,
                    "free, but {:?} is {} m from an obstacle (radius {radius})", p, n.distance
                );
            }
        }
    }
}

#[test]
fn an_oversized_scan_is_refused_before_it_is_decoded() {
    let limits = wire::ScanLimits { max_points: 1000 };
    let max = wire::max_scan_bytes(&limits);
    // Bytes that are not protobuf at all: decoding them would fail with a decode error.
    let garbage = vec![0xff_u8; max + 1];
    match wire::decode_scan(&garbage, &limits) {
        Err(wire::WireError::TooLarge { bytes, .. }) => assert_eq!(bytes, max + 1),
        other => panic!("expected a size refusal before decoding, got {other:?}"),
    }
    // The largest scan the limits allow still fits under the bound.
    let full = proto::Scan {
        seq: 1,
        stamp_secs: 1.0,
        frame_id: "lidar".into(),
        points_xyz: vec![1e30; 3000],
        time_offsets_secs: vec![1e30; 1000],
        intensities: vec![1e30; 1000],
        rings: vec![65535; 1000],
        beams: vec![65535; 1000],
        no_return_directions_xyz: vec![1e30; 3000],
        no_return_time_offsets_secs: vec![1e30; 1000],
    };
    assert!(full.encode_to_vec().len() <= max);
}

#[test]
fn every_shipped_zenoh_config_bounds_the_message_size() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/zenoh");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let config = zenoh::Config::from_json5(&text).expect("valid zenoh config");
        let value = config
            .get_json("transport/link/rx/max_message_size")
            .expect("max_message_size");
        let bytes: u64 = value.parse().expect("a number");
        // Zenoh's default is 1 GiB; a shipped config sets its own, at most 2^28 + 2^24.
        assert!(
            text.contains("max_message_size") && bytes <= (256 + 16) << 20,
            "{}: max_message_size {bytes}",
            path.display()
        );
        seen += 1;
    }
    assert!(seen >= 5, "{seen} configs");
}

#[test]
fn occupancy_level_is_honoured_not_refused() {
    let state = room();
    let wall = Vector3::new(4.05, 0.05, 0.05);
    let levels = state.view.num_levels();
    for level in 0..levels {
        let request = Request::params(format!(
            "x={};y={};z={};level={level}",
            wall.x, wall.y, wall.z
        ));
        let parsed = occupancy::parse(&request, &QueryLimits::default()).unwrap();
        let reply = occupancy::answer(state, &parsed).expect("level accepted");
        let result = proto::OccupancyReply::decode(&*reply.bytes)
            .unwrap()
            .result
            .unwrap();
        let expected = state.view.occupancy_on_level(&wall, level);
        assert_eq!(result.level as usize, level);
        assert_eq!(result.log_odds, expected.log_odds.unwrap_or(0.0));
        assert_eq!(result.inside_map, expected.state != OccupancyState::Outside);
        assert_eq!(result.state, wire::cell_state(expected.state) as i32);
    }
    let beyond = Request::params(format!("x=0;y=0;z=0;level={levels}"));
    let parsed = occupancy::parse(&beyond, &QueryLimits::default()).unwrap();
    let e = occupancy::answer(state, &parsed).unwrap_err();
    assert!(
        e.message.contains(&format!("levels 0 to {}", levels - 1)),
        "{e}"
    );
}

#[test]
fn a_ray_direction_of_1e155_is_normalised_without_overflow() {
    let request = Request::params("ox=0;oy=0;oz=0;dx=1e155;dy=1e155;dz=0.05e155");
    let parsed = egomap::server::query::ray::parse(&request, &QueryLimits::default()).unwrap();
    let (_, d) = parsed.query.rays[0];
    assert!(
        (d - Vector3::new(1.0, 1.0, 0.05).normalize()).norm() < 1e-12,
        "{d:?}"
    );
}

#[test]
fn a_huge_radius_is_printed_sanely() {
    let request = Request::params("x=0;y=0;z=0;radius=1e308");
    let e = egomap::server::query::nearest::parse(&request, &QueryLimits::default()).unwrap_err();
    assert!(e.message.contains("1e308") && e.message.len() < 100, "{e}");
}

#[tokio::test(flavor = "multi_thread")]
async fn status_schema_and_unknown_keys_refuse_what_they_do_not_know() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "unknown");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("unk"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/unk").await;
    for endpoint in [Endpoint::Status, Endpoint::Schema] {
        let request = Request::params("verbose=1");
        let reply = client.ask_raw(endpoint, &request);
        let (code, message) = error_of(within("bad parameter", reply).await);
        assert_eq!(code, proto::ErrorCode::InvalidArgument);
        assert!(message.contains("`verbose`"), "{message}");
    }
    // A key below the prefix that names no endpoint gets an error reply, not silence.
    let replies = within("get control/stop", session.get("egomap/unk/control/stop"))
        .await
        .unwrap();
    let reply = within("reply to control/stop", replies.recv_async())
        .await
        .expect("a reply");
    let error = proto::Error::decode(&*reply.result().unwrap_err().payload().to_bytes()).unwrap();
    assert_eq!(error.code(), proto::ErrorCode::UnknownRequest);
    assert!(error.message.contains("control/stop"), "{}", error.message);
    // Known keys still get exactly one answer.
    let replies = within("get status", session.get("egomap/unk/status"))
        .await
        .unwrap();
    let mut count = 0;
    while let Ok(reply) = within("status replies", replies.recv_async()).await {
        assert!(reply.result().is_ok());
        count += 1;
    }
    assert_eq!(count, 1);
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn an_empty_scan_and_a_duplicate_seq_count_as_malformed() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "dup");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("dup"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/dup").await;
    let scans = scan_publisher(&session, "egomap/dup").await;
    within("empty scan", scans.put(Vec::new())).await.unwrap();
    let status = wait_for_status(&client, |s| s.messages_malformed == 1).await;
    assert_eq!(status.scans_processed, 0, "an empty payload is not a scan");

    let first = wire::scan_to_proto(&room_scan(5), "lidar");
    within("scan 5", scans.put(first.encode_to_vec()))
        .await
        .unwrap();
    wait_for_status(&client, |s| s.scans_processed == 1).await;
    let mut again = first.clone();
    again.stamp_secs += 0.1;
    within("scan 5 again, newer", scans.put(again.encode_to_vec()))
        .await
        .unwrap();
    let status = wait_for_status(&client, |s| s.messages_malformed == 2).await;
    assert_eq!(status.scans_processed, 1);
    assert_eq!(status.state.unwrap().scans_integrated, 1);
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn control_is_refused_off_loopback_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let open_exposure = Exposure::of_endpoints(&["tcp/0.0.0.0:7447".to_owned()], false);
    assert!(!open_exposure.is_local());
    for (name, allow) in [("ctl-closed", false), ("ctl-open", true)] {
        let endpoint = socket(dir.path(), name);
        let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
        let config = ServerConfig {
            allow_control: allow,
            ..server_config(name)
        };
        let options = ServerOptions {
            exposure: open_exposure.clone(),
            ..Default::default()
        };
        let server = Running::start_with(session, config, test_mapper(), options);
        let (session, client) = client(&endpoint, &format!("egomap/{name}")).await;
        let reset = within("reset", client.reset()).await;
        if allow {
            reset.expect("allowed by allow_control = true");
        } else {
            let (code, message) = error_of(reset);
            assert_eq!(code, proto::ErrorCode::PermissionDenied);
            assert!(message.contains("allow_control"), "{message}");
            // Queries are still served.
            within("status", client.status()).await.expect("status");
        }
        drop(session);
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn dropped_odometry_samples_are_counted() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "odomdrop");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let config = ServerConfig {
        odom_capacity: 2,
        ..server_config("odomdrop")
    };
    let server = Running::start(session, config, test_mapper());
    let (session, client) = client(&endpoint, "egomap/odomdrop").await;
    let publisher = scan_publisher(&session, "egomap/odomdrop").await;
    // Five samples and no scan to take them: the buffer of two keeps the newest, drops three.
    for i in 0..5 {
        let sample = egomap::OdomSample {
            stamp_secs: f64::from(i) * 0.01,
            odom_from_sensor: nalgebra::Isometry3::identity(),
        };
        within("put odometry", publisher.odom(&sample))
            .await
            .unwrap();
    }
    let status = wait_for_status(&client, |s| s.odom_received == 5).await;
    assert_eq!(status.odom_dropped, 3);
    drop(session);
    server.stop().await;
}

/// Peak and current resident memory of process `pid` (KiB): `VmHWM`, `VmRSS`.
fn resident_kib(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or_else(|| panic!("{name} in /proc/{pid}/status"))
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// Issue 18 item 5: one 480 MB scan took the server's RSS to 1461 MiB. Now the shipped
/// config's `max_message_size` (16 MiB) drops it in Zenoh's defragmentation, before egomap
/// sees a byte: the peak RSS of `egomap serve` (the binary, its default config) grows by less
/// than twice that limit, and the next scan is mapped.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn regression_issue18_a_480_mb_scan_keeps_serve_under_twice_the_message_limit() {
    const LIMIT_BYTES: u64 = 16 << 20;
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "huge");
    let mut serve = std::process::Command::new(env!("CARGO_BIN_EXE_egomap"))
        .args(["serve", "--robot", "huge", "--listen", &endpoint])
        .env_remove("ZENOH_CONFIG")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start egomap serve");
    let pid = serve.id();
    let path = dir.path().join("huge.sock");
    within("serve listens", async {
        while !path.exists() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    let session = open(zenoh_config("client", &[], &[endpoint.as_str()])).await;
    let (tx, mut poses) = tokio::sync::mpsc::channel(64);
    let _poses = session
        .declare_subscriber("egomap/huge/pose")
        .callback(move |s| {
            let _ = tx.try_send(proto::PoseEstimate::decode(&*s.payload().to_bytes()).unwrap());
        })
        .await
        .unwrap();
    let scans = scan_publisher(&session, "egomap/huge").await;
    within("scan 1", scans.scan(&room_scan(1), "lidar"))
        .await
        .unwrap();
    let first = within("pose 1", poses.recv()).await.unwrap();
    assert_eq!(first.scan_seq, 1);
    let (before_peak, before) = resident_kib(pid);

    // 480 MB: a valid header and then filler, as the reproducer sent.
    let huge = vec![0x55_u8; 480_000_000];
    let publisher = session
        .declare_publisher("egomap/huge/scan")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .unwrap();
    tokio::time::timeout(Duration::from_secs(120), publisher.put(huge))
        .await
        .expect("the 480 MB put ends")
        .unwrap();
    drop(publisher);
    within("scan 2", scans.scan(&room_scan(2), "lidar"))
        .await
        .unwrap();
    let second = within("pose 2", poses.recv()).await.unwrap();
    let (after_peak, after) = resident_kib(pid);
    let _ = serve.kill();
    let _ = serve.wait();
    println!(
        "serve RSS before {} MiB (peak {} MiB), after the 480 MB scan {} MiB (peak {} MiB); \
         growth of the peak {:.1} MiB against a limit of {} MiB",
        before / 1024,
        before_peak / 1024,
        after / 1024,
        after_peak / 1024,
        (after_peak - before_peak) as f64 / 1024.0,
        LIMIT_BYTES >> 20
    );
    assert_eq!(second.scan_seq, 2, "the scan after the huge one is mapped");
    assert!(
        (after_peak - before_peak) * 1024 < 2 * LIMIT_BYTES,
        "peak RSS grew by {} KiB",
        after_peak - before_peak
    );
}
