//! The allocentric layer in the server (issue 17): a simulated flight that returns through its
//! rooms, sent to a server with SLAM on; `global/keyframes` and `global/trajectory` arrive,
//! `global/map` answers, bad requests get error replies, `control/reset` starts a new graph.

use std::f64::consts::PI;

use egomap::math::Pose;
use egomap::server::client::{Client, ScanPublisher};
use egomap::server::handlers::Request;
use egomap::server::query::global_map::{self, GraphState};
use egomap::server::{Endpoint, QueryLimits, ServerOptions, SlamSetup};
use egomap::sim::{
    OdometryModel, ScannerKind, ScannerModel, SimFrame, Simulation, Trajectory, World,
};
use egomap::slam::Slam;
use egomap::wire::proto;
use prost::Message;

use super::bad_input::assert_error;
use super::*;

fn setup(config: &egomap::Config) -> SlamSetup {
    SlamSetup {
        slam: config.slam.clone(),
        map: config.map.clone(),
        registration: config.registration.clone(),
    }
}

/// The packed points of a global map, checked: whole points, all finite.
pub(super) fn points_of(map: &proto::GlobalMap) -> Vec<[f32; 3]> {
    assert_eq!(map.points_xyz.len() % 3, 0, "packed xyz");
    assert!(map.points_xyz.iter().all(|v| v.is_finite()));
    (map.points_xyz.chunks_exact(3))
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

/// The next `count` messages of `subscriber`, decoded, and then nothing more queued.
async fn receive<M: Message + Default>(subscriber: &Received, count: usize) -> Vec<M> {
    let mut out = Vec::new();
    for _ in 0..count {
        let sample = within("a global message", subscriber.recv_async())
            .await
            .unwrap();
        out.push(M::decode(&*sample.payload().to_bytes()).expect("decodes"));
    }
    assert!(
        subscriber.try_recv().unwrap().is_none(),
        "more than {count} messages"
    );
    out
}

/// A subscriber with its queue of samples.
pub(super) type Received =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Sends each frame's odometry and scan, waits for its pose and paces itself on the SLAM
/// thread so that no keyframe is dropped (the server never waits for it; a robot faster than
/// the graph loses keyframes, counted); the scans sent.
pub(super) async fn fly(
    frames: impl Iterator<Item = SimFrame>,
    sensor: &ScanPublisher,
    poses: &Received,
    client: &Client,
) -> u64 {
    let mut sent = 0;
    for frame in frames {
        for sample in &frame.odom {
            within("put odom", sensor.odom(sample)).await.unwrap();
        }
        within("put scan", sensor.scan(&frame.scan, "sensor"))
            .await
            .unwrap();
        within("pose arrives", poses.recv_async()).await.unwrap();
        sent += 1;
        wait_for_status(client, |s| s.slam_queue_depth <= 2).await;
    }
    sent
}

/// The indoor flight of `tests/slam.rs` (1.3 periods, a drifting odometry prior) and its
/// length (s): it returns through its first rooms.
pub(super) fn returning_flight() -> (Simulation, f64) {
    let trajectory = Trajectory::mav_flight("indoor", 3).unwrap();
    let seconds = trajectory.period_secs().unwrap() * 1.3;
    let odometry = OdometryModel {
        yaw_drift_rad_per_s: 0.1 * PI / 180.0,
        ..OdometryModel::default()
    };
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        trajectory,
        odometry,
        3,
    );
    (sim, seconds)
}

pub(super) fn decoded_pose(pose: Option<&proto::Pose>) -> Pose {
    Pose::try_from(pose.expect("pose present")).expect("valid pose")
}

/// The indoor flight of `tests/slam.rs` (1.3 periods, a drifting odometry prior) mapped at the
/// odometry's poses by a server with SLAM on: the loop back into the first rooms closes, the
/// optimised trajectory is published, and the global map is a non-empty decodable answer. Then
/// `control/reset`: the graph's figures in `status` restart, the refusals keep counting, and
/// `global/map` and `global/keyframes` carry the next epoch.
#[tokio::test(flavor = "multi_thread")]
async fn a_returning_flight_served_with_slam_publishes_the_optimised_trajectory_and_map() {
    let (sim, seconds) = returning_flight();
    let config = egomap::Config::default();
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "slam");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let mapper = egomap::server::PipelineMapper::odometry_only(&config).unwrap();
    let options = ServerOptions {
        slam: Some(setup(&config)),
        ..ServerOptions::default()
    };
    let server_config = egomap::server::ServerConfig {
        allow_control: true,
        ..server_config("slam")
    };
    let server = Running::start_with(session, server_config, mapper, options);
    let (session, client) = client(&endpoint, "egomap/slam").await;
    let subscribe = |key: &'static str| session.declare_subscriber(key);
    let poses = within("subscribe pose", subscribe("egomap/slam/pose"))
        .await
        .unwrap();
    let trajectories = within(
        "subscribe trajectory",
        subscribe("egomap/slam/global/trajectory"),
    )
    .await
    .unwrap();
    let keyframes = within(
        "subscribe keyframes",
        subscribe("egomap/slam/global/keyframes"),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/slam").await;

    let sent = fly(sim.frames(seconds), &scans, &poses, &client).await;
    let status = wait_for_status(&client, |s| {
        s.scans_processed == sent && s.slam_queue_depth == 0
    })
    .await;
    println!("status after the flight: {status:?}");
    assert!(status.slam_keyframes >= 10, "{status:?}");
    assert!(status.slam_loops_accepted >= 1, "{status:?}");
    assert!(status.slam_optimisations >= 1, "{status:?}");
    assert!(status.slam_last_optimisation_ms > 0.0, "{status:?}");
    assert_eq!(status.slam_keyframes_dropped, 0);
    assert!(status.slam_edges > status.slam_keyframes - 1, "a loop edge");

    // Every keyframe was announced, in order, ids from 0.
    let announced: Vec<proto::KeyframeAdded> =
        receive(&keyframes, status.slam_keyframes as usize).await;
    for (i, added) in announced.iter().enumerate() {
        let keyframe = added.keyframe.as_ref().unwrap();
        assert_eq!((keyframe.id as usize, added.keyframes as usize), (i, i + 1));
        assert!(keyframe.points >= config.slam.min_keyframe_points as u32);
    }

    // One trajectory per optimisation; the last holds the keyframes known then and its loops.
    let published: Vec<proto::GlobalTrajectory> =
        receive(&trajectories, status.slam_optimisations as usize).await;
    let last = published.last().unwrap();
    assert_eq!(last.optimisations, status.slam_optimisations);
    assert!(!last.loops.is_empty() && last.loops.iter().any(|l| l.active));
    for (i, keyframe) in last.keyframes.iter().enumerate() {
        assert_eq!(keyframe.id as usize, i);
        let optimised = decoded_pose(keyframe.world_from_keyframe_optimised.as_ref());
        let odometry = decoded_pose(keyframe.world_from_keyframe_odometry.as_ref());
        let announced = &announced[i].keyframe.as_ref().unwrap();
        assert_eq!(
            announced.world_from_keyframe_odometry,
            keyframe.world_from_keyframe_odometry
        );
        // The first keyframe anchors the graph; later ones were moved by the optimisation.
        if i == 0 {
            let moved = (optimised.inverse() * odometry).translation.vector.norm();
            assert!(moved < 1e-6, "the anchor moved by {moved} m");
        }
    }
    let moved = last.keyframes.iter().any(|k| {
        let o = decoded_pose(k.world_from_keyframe_optimised.as_ref());
        let e = decoded_pose(k.world_from_keyframe_odometry.as_ref());
        (o.inverse() * e).translation.vector.norm() > 0.01
    });
    assert!(moved, "no keyframe moved by the loop closure");

    // The global map: every keyframe, fused; a box gives the subset inside it.
    let map = within(
        "global map",
        client.global_map(&proto::GlobalMapRequest::default()),
    )
    .await
    .unwrap();
    let points = points_of(&map);
    assert!(points.len() > 1000, "{} points", points.len());
    assert_eq!(map.keyframes, status.slam_keyframes);
    assert_eq!(map.voxel_m, global_map::DEFAULT_VOXEL_M);
    let coarse = proto::GlobalMapRequest {
        voxel_m: 1.0,
        ..Default::default()
    };
    let coarse = within("coarse global map", client.global_map(&coarse))
        .await
        .unwrap();
    assert!(points_of(&coarse).len() < points.len());
    let boxed = Request::params("min_x=-2;min_y=-2;min_z=-1;max_x=2;max_y=2;max_z=3");
    let boxed: proto::GlobalMap = within("boxed", client.ask(Endpoint::GlobalMap, &boxed))
        .await
        .unwrap();
    let inside = points_of(&boxed);
    assert!(!inside.is_empty() && inside.len() < points.len());
    assert!(
        inside
            .iter()
            .all(|p| p[0].abs() <= 2.0 && p[1].abs() <= 2.0)
    );

    // The same from the command line: `egomap query global-map`, its summary and its file.
    let query = |args: Vec<String>| {
        tokio::task::spawn_blocking(move || {
            std::process::Command::new(super::process::EGOMAP)
                .args(["query", "--prefix", "egomap/slam", "--connect"])
                .args(args)
                .output()
                .expect("run egomap query")
        })
    };
    let at = |extra: &[&str]| {
        let mut args = vec![endpoint.clone(), "global-map".to_string()];
        args.extend(extra.iter().map(|a| a.to_string()));
        args
    };
    let output = within("query global-map --json", query(at(&["--json"])))
        .await
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["points"], points.len());
    assert_eq!(summary["keyframes"], map.keyframes);
    let file = dir.path().join("global.pcd");
    let written = file.to_str().unwrap();
    let output = within("query global-map --out", query(at(&["--out", written])))
        .await
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let cloud = egomap::io::pcd::read_pcd(&file).unwrap();
    assert_eq!(cloud.positions.len(), points.len());
    let output = within(
        "query global-map --out x.txt",
        query(at(&["--out", "x.txt"])),
    )
    .await
    .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains(".ply or .pcd"));

    // Bad requests: an error reply that names the problem; the layer keeps serving.
    use proto::ErrorCode::*;
    for (params, code, needle) in [
        ("voxel=abc", InvalidArgument, "`voxel`"),
        ("voxel=0.001", InvalidArgument, "0.05 to 100 m"),
        ("voxel=1;level=2", InvalidArgument, "`level`"),
        (
            "min_x=0;min_y=0;min_z=0;max_x=1e9;max_y=1;max_z=1",
            TooLarge,
            "max_box_edge_m",
        ),
    ] {
        let request = Request::params(params);
        let reply = client.ask::<proto::GlobalMap>(Endpoint::GlobalMap, &request);
        assert_error(within(params, reply).await, code, needle);
    }
    let garbage = Request {
        payload: Some(vec![0xff, 0xff, 0xff, 0x01]),
        ..Request::default()
    };
    let reply = client.ask::<proto::GlobalMap>(Endpoint::GlobalMap, &garbage);
    assert_error(
        within("garbage", reply).await,
        Malformed,
        "GlobalMapRequest",
    );
    let nan = proto::GlobalMapRequest {
        voxel_m: f64::NAN,
        ..Default::default()
    };
    let reply = client.global_map(&nan);
    assert_error(within("NaN voxel", reply).await, InvalidArgument, "voxel_m");
    let again = within("global map again", client.global_map(&Default::default()))
        .await
        .unwrap();
    assert_eq!(again.points_xyz, map.points_xyz);

    // control/reset: a new graph at once (before its first keyframe).
    within("reset", client.reset()).await.unwrap();
    let reset = within("status after the reset", client.status())
        .await
        .unwrap();
    let graph = |s: &proto::Status| {
        (
            s.slam_keyframes,
            s.slam_edges,
            s.slam_loops_accepted,
            s.slam_loops_switched_off,
            s.slam_optimisations,
            s.slam_last_optimisation_ms,
        )
    };
    let refusals = |s: &proto::Status| {
        (
            s.slam_loops_rejected,
            s.slam_keyframes_rejected,
            s.slam_keyframes_dropped,
        )
    };
    assert_eq!(graph(&reset), (0, 0, 0, 0, 0, 0.0), "{reset:?}");
    assert_eq!(refusals(&reset), refusals(&status), "{reset:?}");
    let empty = within(
        "global map after the reset",
        client.global_map(&Default::default()),
    )
    .await
    .unwrap();
    assert_eq!((empty.epoch, empty.keyframes), (map.epoch + 1, 0));
    assert!(empty.points_xyz.is_empty());
    // The flight goes on in the new odometry frame: a new graph grows, ids from 0 again.
    let more = sim.frames(seconds + 8.0).skip(sent as usize);
    let sent = sent + fly(more, &scans, &poses, &client).await;
    let after = wait_for_status(&client, |s| {
        s.scans_processed == sent && s.slam_queue_depth == 0
    })
    .await;
    println!("status after the reset and 8 s more: {after:?}");
    assert!(
        (1..status.slam_keyframes).contains(&after.slam_keyframes),
        "{after:?}"
    );
    let edges = after.slam_keyframes as u64 - 1 + after.slam_loops_accepted;
    assert_eq!(
        after.slam_edges as u64, edges,
        "the new graph's edges: {after:?}"
    );
    let (was, now) = (refusals(&status), refusals(&after));
    assert!(
        now.0 >= was.0 && now.1 >= was.1 && now.2 >= was.2,
        "{after:?}"
    );
    let announced: Vec<proto::KeyframeAdded> =
        receive(&keyframes, after.slam_keyframes as usize).await;
    for (i, added) in announced.iter().enumerate() {
        let keyframe = added.keyframe.as_ref().unwrap();
        assert_eq!((added.epoch, keyframe.id as usize), (map.epoch + 1, i));
    }
    let grown = within(
        "global map of the new graph",
        client.global_map(&Default::default()),
    )
    .await
    .unwrap();
    assert_eq!(
        (grown.epoch, grown.keyframes),
        (map.epoch + 1, after.slam_keyframes)
    );
    assert!(!grown.points_xyz.is_empty());

    drop(session);
    let report = server.stop().await;
    assert_eq!(report.status.slam_keyframes, after.slam_keyframes);
}

/// Without the layer `global/map` says so; the status counts nothing of it.
#[tokio::test(flavor = "multi_thread")]
async fn global_map_without_slam_is_an_error_reply() {
    use proto::ErrorCode::{InvalidArgument, NotReady};
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "noslam");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("noslam"), test_mapper());
    let (_session, client) = client(&endpoint, "egomap/noslam").await;
    let request = proto::GlobalMapRequest::default();
    let reply = client.global_map(&request);
    assert_error(within("global map", reply).await, NotReady, "--slam");
    // Bad input is still judged first.
    let request = Request::params("voxel=-1");
    let reply = client.ask::<proto::GlobalMap>(Endpoint::GlobalMap, &request);
    assert_error(within("bad voxel", reply).await, InvalidArgument, "voxel");
    let status = within("status", client.status()).await.unwrap();
    assert_eq!((status.slam_keyframes, status.slam_optimisations), (0, 0));
    server.stop().await;
}

/// A box room's walls every 5 cm, 4 × 3 × 2.5 m.
fn room() -> Vec<nalgebra::Vector3<f32>> {
    let mut points = Vec::new();
    for i in 0..=80 {
        for j in 0..=50 {
            let (u, v) = (i as f32 * 0.05, j as f32 * 0.05);
            points.extend([
                nalgebra::Vector3::new(u, 0.0, v),
                nalgebra::Vector3::new(u, 3.0, v),
                nalgebra::Vector3::new(0.0, u.min(3.0), v),
                nalgebra::Vector3::new(4.0, u.min(3.0), v),
            ]);
        }
    }
    points
}

/// The answer without the transport: a global map over the limit is refused with a message
/// that says how to ask for less, and within it the points are every keyframe's.
#[test]
fn an_oversized_global_map_is_refused_with_a_message() {
    let config = egomap::Config::default();
    let mut slam = Slam::new(&config.slam, &config.map, &config.registration).unwrap();
    let keyframe = egomap::slam::Keyframe::from_points(
        0.0,
        Pose::identity(),
        nalgebra::Matrix6::identity() * 1e-4,
        room(),
        config.slam.min_keyframe_points,
    )
    .unwrap();
    slam.add_keyframe(keyframe).unwrap();
    let state = GraphState {
        slam: Some(&slam),
        epoch: 3,
    };
    let query = global_map::parse(&Request::params("voxel=0.1"), &QueryLimits::default()).unwrap();
    let answer = global_map::answer(state, &QueryLimits::default(), &query).unwrap();
    let map = proto::GlobalMap::decode(answer.bytes.as_slice()).unwrap();
    assert_eq!((map.epoch, map.keyframes, map.voxel_m), (3, 1, 0.1));
    let points = points_of(&map);
    assert!(points.len() > 500, "{}", points.len());
    let small = QueryLimits {
        max_snapshot_bytes: points.len() * 12 - 1,
        ..QueryLimits::default()
    };
    let refused = global_map::answer(state, &small, &query).unwrap_err();
    assert_eq!(refused.kind, egomap::server::ErrorKind::TooLarge);
    assert!(
        refused.message.contains("coarser `voxel`"),
        "{}",
        refused.message
    );
    let coarse = global_map::parse(&Request::params("voxel=1"), &small).unwrap();
    assert!(global_map::answer(state, &small, &coarse).is_ok());
}
