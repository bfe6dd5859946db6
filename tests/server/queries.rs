//! Every queryable answers exactly what the in-process map answers; snapshots round-trip;
//! reset and clear work; the liveliness token follows the server's life.

use egomap::map::{PathCheck, Unknown};
use egomap::server::handlers::{self, Request};
use egomap::server::{Endpoint, Mapper, QueryLimits, StateId};
use egomap::wire::{self, proto};
use nalgebra::Vector3;
use prost::Message;

use super::*;

/// Publishes `scans` and waits for each pose; returns the poses.
async fn feed(
    session: &zenoh::Session,
    prefix: &str,
    scans: &[egomap::Scan],
) -> Vec<proto::PoseEstimate> {
    let poses = within(
        "subscribe poses",
        session.declare_subscriber(format!("{prefix}/pose")),
    )
    .await
    .unwrap();
    let publisher = scan_publisher(session, prefix).await;
    let mut out = Vec::new();
    for scan in scans {
        let msg = wire::scan_to_proto(scan, "sensor");
        within("put scan", publisher.put(msg.encode_to_vec()))
            .await
            .unwrap();
        let sample = within("pose arrives", poses.recv_async()).await.unwrap();
        out.push(proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap());
    }
    out
}

fn v(p: [f64; 3]) -> Vector3<f64> {
    Vector3::from(p)
}

#[tokio::test(flavor = "multi_thread")]
async fn every_queryable_answers_like_the_in_process_map() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "queries");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("q"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/q").await;
    let scans: Vec<_> = (1..=3).map(room_scan).collect();
    let poses = feed(&session, "egomap/q", &scans).await;
    assert_eq!(
        poses.iter().map(|p| p.scan_seq).collect::<Vec<_>>(),
        [1, 2, 3]
    );

    let mut reference = test_mapper();
    for scan in &scans {
        reference.process(scan, &[]).unwrap();
    }
    let view = reference.map().view();
    let stamp_secs = scans[2].stamp_secs;
    let state = proto::MapState {
        scan_seq: 3,
        stamp_secs,
        scans_integrated: 3,
    };

    for p in [
        [0.0, 0.0, 0.0],
        [3.5, 0.2, 0.1],
        [-2.0, -2.5, -0.5],
        [30.0, 0.0, 0.0],
    ] {
        let reply = within("nearest", client.nearest(p, Some(2.0)))
            .await
            .unwrap();
        assert_eq!(reply.state, Some(state));
        let expected = view.nearest_obstacle(&v(p), 2.0);
        let got = reply.result.unwrap();
        assert_eq!(got.found, expected.is_some(), "{p:?}");
        if let Some(n) = expected {
            assert_eq!((got.distance_m, got.level as usize), (n.distance, n.level));
            assert_eq!(got.point, Some(proto::Vec3::from(&n.point)));
        }
        let occ = within("occupancy", client.occupancy(p, None))
            .await
            .unwrap();
        let expected = view.occupancy(&v(p));
        assert_eq!(
            occ.result.unwrap().log_odds,
            expected.log_odds.unwrap_or(0.0),
            "{p:?}"
        );
    }
    assert!(
        within(
            "nearest at the wall",
            client.nearest([3.9, 0.0, 0.0], Some(1.0))
        )
        .await
        .unwrap()
        .result
        .unwrap()
        .found
    );

    let batch = proto::NearestBatchRequest {
        points_xyz: vec![0.0, 0.0, 0.0, 3.5, 0.0, 0.0],
        max_distance_m: Some(1.0),
    };
    let reply: proto::NearestBatchReply = within(
        "nearest batch",
        client.ask(Endpoint::Nearest, &Request::message(&batch)),
    )
    .await
    .unwrap();
    let expected = view.nearest_obstacle_batch(&[v([0.0; 3]), v([3.5, 0.0, 0.0])], 1.0);
    assert_eq!(
        reply.results.iter().map(|r| r.found).collect::<Vec<_>>(),
        expected.iter().map(Option::is_some).collect::<Vec<_>>()
    );

    let boxed = within(
        "box",
        client.boxed([3.0, -1.0, -1.0], [5.0, 1.0, 1.0], None),
    )
    .await
    .unwrap();
    let expected = view.obstacles_in_box(&v([3.0, -1.0, -1.0]), &v([5.0, 1.0, 1.0]), 100_000);
    assert!(!expected.is_empty());
    assert_eq!(boxed.occupied.len(), expected.len());
    assert_eq!(
        boxed.occupied[0].center,
        Some(proto::Vec3::from(&expected[0].centre))
    );

    let ray = within(
        "ray",
        client.ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 20.0, false),
    )
    .await
    .unwrap();
    let expected = view
        .raycast(&v([0.0; 3]), &v([1.0, 0.0, 0.0]), 20.0)
        .expect("the wall is hit");
    let got = ray.result.unwrap();
    assert!(got.hit);
    assert_eq!(got.distance_m, expected.distance);

    let path = proto::PathRequest {
        waypoints_xyz: vec![0.0, 0.0, 0.0, 8.0, 0.0, 0.0],
        radius_m: 0.3,
        unknown: 0,
    };
    let reply = within("path", client.path(&path)).await.unwrap();
    match view.check_path(&[v([0.0; 3]), v([8.0, 0.0, 0.0])], 0.3) {
        PathCheck::Collision {
            segment, distance, ..
        } => {
            assert!(!reply.free);
            assert_eq!(
                (reply.segment as usize, reply.distance_along_m),
                (segment, distance)
            );
        }
        PathCheck::Clear => panic!("the path through the wall must collide"),
    }

    // The conservative policy: unknown space (here: upwards, out of the scanned room, and the
    // map's edge) stops rays and paths, and the replies say which policy they applied.
    for dir in [[0.0, 0.0, 1.0], [0.3, -0.8, 0.5], [1.0, 0.0, 0.0]] {
        let ray = within("ray", client.ray([0.0, 0.0, 0.0], dir, 60.0, true))
            .await
            .unwrap();
        assert_eq!(ray.unknown, proto::UnknownPolicy::Occupied as i32);
        let expected = view
            .raycast_with(&v([0.0; 3]), &v(dir), 60.0, Unknown::Occupied)
            .expect("unknown space or the map's edge within 60 m");
        let got = ray.result.unwrap();
        assert!(got.hit);
        assert_eq!(got.distance_m, expected.distance);
    }
    let path = proto::PathRequest {
        waypoints_xyz: vec![0.0, 0.0, 0.0, 0.0, 0.0, 30.0],
        radius_m: 0.3,
        unknown: proto::UnknownPolicy::Occupied as i32,
    };
    let reply = within("path", client.path(&path)).await.unwrap();
    assert_eq!(reply.unknown, proto::UnknownPolicy::Occupied as i32);
    let waypoints = [v([0.0; 3]), v([0.0, 0.0, 30.0])];
    match view.check_path_with(&waypoints, 0.3, Unknown::Occupied) {
        PathCheck::Collision { distance, .. } => {
            assert!(!reply.free);
            assert_eq!(reply.distance_along_m, distance);
        }
        PathCheck::Clear => panic!("a path out of the map must collide under unknown=occupied"),
    }

    // Snapshot: the server's bytes decode to what the in-process map gives.
    let request = proto::MapSnapshotRequest::default();
    let snapshot = within("snapshot", client.snapshot(&request)).await.unwrap();
    let id = StateId {
        scan_seq: 3,
        stamp_secs,
        scans_integrated: 3,
    };
    let query = handlers::requests::snapshot(&Request::message(&request), &QueryLimits::default())
        .unwrap()
        .query;
    let local = handlers::answer_snapshot(
        reference.map(),
        id,
        &reference.world_from_sensor(),
        &QueryLimits::default(),
        &query,
    )
    .unwrap();
    assert_eq!(snapshot, proto::MapSnapshot::decode(&*local.bytes).unwrap());
    assert!(
        snapshot
            .levels
            .iter()
            .any(|l| !l.occupied.is_empty() && !l.surfels.is_empty() && !l.points_xyz.is_empty())
    );

    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn clear_and_reset_empty_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "control");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("c"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/c").await;
    feed(&session, "egomap/c", &[room_scan(1)]).await;

    let (min, max) = ([3.0, -4.0, -2.0], [5.0, 4.0, 3.0]);
    let before = within("box before clear", client.boxed(min, max, None))
        .await
        .unwrap();
    assert!(before.any_occupied);
    let cleared = within("clear", client.clear(min, max)).await.unwrap();
    assert_eq!(cleared.cells_cleared as usize, before.occupied.len());
    let after = within("box after clear", client.boxed(min, max, None))
        .await
        .unwrap();
    assert!(!after.any_occupied, "{} cells left", after.occupied.len());
    assert!(
        within(
            "other wall kept",
            client.nearest([0.0, -2.8, 0.0], Some(0.5))
        )
        .await
        .unwrap()
        .result
        .unwrap()
        .found
    );

    let reset = within("reset", client.reset()).await.unwrap();
    assert_eq!(reset.state.unwrap().scans_integrated, 0);
    let nearest = within(
        "nearest after reset",
        client.nearest([0.0, -2.8, 0.0], Some(0.5)),
    )
    .await
    .unwrap();
    assert!(!nearest.result.unwrap().found);
    assert_eq!(nearest.state.unwrap().scans_integrated, 0);
    let poses = feed(&session, "egomap/c", &[room_scan(2)]).await;
    assert_eq!(poses[0].scan_seq, 2);
    let status = within("status", client.status()).await.unwrap();
    assert_eq!(status.state.unwrap().scans_integrated, 1);
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn status_reports_the_recorders_drops() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "recdrops");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(7));
    let options = egomap::server::ServerOptions {
        recorder_dropped: Some(dropped.clone()),
        ..Default::default()
    };
    let server = Running::start_with(session, server_config("r"), test_mapper(), options);
    let (session, client) = client(&endpoint, "egomap/r").await;
    let status = within("status", client.status()).await.unwrap();
    assert_eq!(status.recorder_dropped, 7);
    dropped.fetch_add(5, std::sync::atomic::Ordering::Relaxed);
    let status = within("status", client.status()).await.unwrap();
    assert_eq!(status.recorder_dropped, 12);
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn liveliness_token_appears_and_disappears() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "alive");
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let watcher = open(zenoh_config("peer", &[], &[endpoint.as_str()])).await;
    let tokens = within(
        "liveliness subscriber",
        watcher.liveliness().declare_subscriber("egomap/*/alive"),
    )
    .await
    .unwrap();
    let server = Running::start(server_session.clone(), server_config("live"), test_mapper());
    let appeared = within("token appears", tokens.recv_async()).await.unwrap();
    assert_eq!(appeared.key_expr().as_str(), "egomap/live/alive");
    assert_eq!(appeared.kind(), zenoh::sample::SampleKind::Put);
    server.stop().await;
    let gone = within("token disappears", tokens.recv_async())
        .await
        .unwrap();
    assert_eq!(gone.key_expr().as_str(), "egomap/live/alive");
    assert_eq!(gone.kind(), zenoh::sample::SampleKind::Delete);
}

#[tokio::test(flavor = "multi_thread")]
async fn deltas_chain_their_states_and_list_the_changed_cells() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "delta");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("d"), test_mapper());
    let (session, _client) = client(&endpoint, "egomap/d").await;
    let deltas = within(
        "subscribe deltas",
        session.declare_subscriber("egomap/d/map/delta"),
    )
    .await
    .unwrap();
    // The server computes deltas only once it sees a subscriber.
    within("server sees the delta subscriber", async {
        let probe = session
            .declare_publisher("egomap/d/map/delta")
            .await
            .unwrap();
        while !probe.matching_status().await.unwrap().matching() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    feed(&session, "egomap/d", &[room_scan(1), room_scan(2)]).await;
    let mut got = Vec::new();
    for _ in 0..2 {
        let sample = within("delta arrives", deltas.recv_async()).await.unwrap();
        got.push(proto::MapDelta::decode(&*sample.payload().to_bytes()).unwrap());
    }
    assert_eq!(got[0].previous.unwrap().scans_integrated, 0);
    assert_eq!(got[0].state.unwrap().scan_seq, 1);
    assert_eq!(got[1].previous, got[0].state);
    assert_eq!(got[1].state.unwrap().scan_seq, 2);
    let mut reference = test_mapper();
    reference.process(&room_scan(1), &[]).unwrap();
    let occupied: usize = (0..reference.map().num_levels())
        .map(|l| reference.map().occupied_cells(l).len())
        .sum();
    let listed: usize = got[0].levels.iter().map(|l| l.changed.len()).sum();
    assert_eq!(
        listed, occupied,
        "the first delta lists every occupied cell"
    );
    drop(session);
    server.stop().await;
}

/// The occupied set of a snapshot: (level, key) of every listed cell.
fn snapshot_cells(snapshot: &proto::MapSnapshot) -> std::collections::BTreeSet<(u32, [i64; 3])> {
    let mut cells = std::collections::BTreeSet::new();
    for level in &snapshot.levels {
        for cell in &level.occupied {
            let i = cell.index.unwrap();
            cells.insert((level.level, [i.x, i.y, i.z]));
        }
    }
    cells
}

#[tokio::test(flavor = "multi_thread")]
async fn a_monitor_copy_from_snapshot_and_deltas_equals_a_fresh_snapshot() {
    use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 3).expect("indoor flight"),
        OdometryModel::default(),
        3,
    );
    let frames: Vec<_> = sim.frames(8.0).collect();
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "monitor");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("m"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/m").await;
    let deltas = within(
        "subscribe deltas",
        session.declare_subscriber("egomap/m/map/delta"),
    )
    .await
    .unwrap();
    let odom = within(
        "odom publisher",
        session
            .declare_publisher("egomap/m/odom")
            .congestion_control(zenoh::qos::CongestionControl::Block),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/m").await;
    within("server sees the delta subscriber", async {
        let probe = session
            .declare_publisher("egomap/m/map/delta")
            .await
            .unwrap();
        while !probe.matching_status().await.unwrap().matching() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    let all = proto::MapSnapshotRequest {
        content: proto::SnapshotContent::OccupiedCells as u32,
        ..Default::default()
    };
    let mut copy: Option<egomap::server::replica::MapReplica> = None;
    let (mut applied, mut stale) = (0, 0);
    let (mut freed, mut removed) = (0, 0);
    for (i, frame) in frames.iter().enumerate() {
        for sample in &frame.odom {
            let msg = proto::OdometrySample::from(sample);
            within("put odom", odom.put(msg.encode_to_vec()))
                .await
                .unwrap();
        }
        within("put scan", scans.scan(&frame.scan, "sensor"))
            .await
            .unwrap();
        let sample = within("delta arrives", deltas.recv_async()).await.unwrap();
        let delta = proto::MapDelta::decode(&*sample.payload().to_bytes()).unwrap();
        if i == 2 {
            // The monitor joins: a snapshot; this delta (already in it) is stale, as are any
            // the snapshot holds, and every later one follows it.
            let snapshot = within("snapshot", client.snapshot(&all)).await.unwrap();
            let mut joined = egomap::server::replica::MapReplica::from_snapshot(&snapshot).unwrap();
            assert_eq!(
                joined.apply(&delta).unwrap(),
                egomap::server::replica::Applied::Stale
            );
            copy = Some(joined);
            continue;
        }
        let Some(copy) = copy.as_mut() else {
            continue;
        };
        for level in &delta.levels {
            freed += level.freed.len();
            removed += level.removed.len();
        }
        match copy.apply(&delta).expect("every delta follows the copy") {
            egomap::server::replica::Applied::Applied => applied += 1,
            egomap::server::replica::Applied::Stale => stale += 1,
        }
    }
    let fresh = within("fresh snapshot", client.snapshot(&all))
        .await
        .unwrap();
    assert!(
        applied + 3 >= frames.len(),
        "{applied} deltas applied, {stale} stale"
    );
    println!("{applied} deltas applied: {freed} cells freed, {removed} removed");
    assert!(freed + removed > 0, "cells left the occupied set");
    let copy = copy.expect("the monitor joined");
    let copied: std::collections::BTreeSet<(u32, [i64; 3])> = copy
        .occupied()
        .into_iter()
        .map(|(l, k)| (l as u32, k.map(i64::from)))
        .collect();
    assert_eq!(copied.len(), snapshot_cells(&fresh).len());
    assert_eq!(copied, snapshot_cells(&fresh));
    assert_eq!(copy.state(), fresh.state.unwrap());
    drop(session);
    server.stop().await;
}
