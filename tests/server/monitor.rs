//! `egomap view` (the real binary) following two robots behind a router-mode Zenoh session, seen
//! by the same independent Foxglove client as the live view's test: each robot's map and pose on
//! its own channels and frames, equal to what that robot's own server answers.

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::Instant;

use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use egomap::wire::proto;
use prost::Message as _;
use prost_reflect::{DynamicMessage, ReflectMessage, Value};

use super::foxglove::{Viewer, field, free_addr, number};
use super::process::{EGOMAP, Reaper};
use super::slam_view::{viewed_points, viewed_positions};
use super::*;

const ROBOTS: [&str; 2] = ["alpha", "bravo"];

/// The keys of the opaque (occupied) cells of a decoded `foxglove.VoxelGrid`.
fn grid_keys(grid: &DynamicMessage) -> BTreeSet<[i64; 3]> {
    let size = number(grid, &["cell_size", "x"]);
    let corner = ["x", "y", "z"].map(|a| (number(grid, &["pose", "position", a]) / size).round());
    let [cell, row, slice] = [
        number(grid, &["cell_stride"]),
        number(grid, &["row_stride"]),
        number(grid, &["slice_stride"]),
    ]
    .map(|v| v as usize);
    let Value::Bytes(data) = field(grid, &["data"]).into_owned() else {
        panic!("data is bytes");
    };
    let mut keys = BTreeSet::new();
    for at in (0..data.len()).step_by(cell) {
        if data[at + 3] == 255 {
            let offset = [(at % row) / cell, (at % slice) / row, at / slice];
            keys.insert([0, 1, 2].map(|a| corner[a] as i64 + offset[a] as i64));
        }
    }
    keys
}

/// Level 0's occupied cells in a snapshot.
fn level0_keys(snapshot: &proto::MapSnapshot) -> BTreeSet<[i64; 3]> {
    let level = snapshot.levels.iter().find(|l| l.level == 0).unwrap();
    level
        .occupied
        .iter()
        .map(|c| {
            let i = c.index.unwrap();
            [i.x, i.y, i.z]
        })
        .collect()
}

/// A robot's short simulated flight (different seeds: different paths and maps).
fn flight(seed: u64, seconds: f64) -> Vec<egomap::sim::SimFrame> {
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", seed).expect("indoor flight"),
        OdometryModel::default(),
        seed,
    );
    sim.frames(seconds).collect()
}

/// The monitor's status as last sent on `/egomap/monitor`, per robot.
fn robots_of(status: &DynamicMessage) -> Vec<proto::MonitorRobot> {
    let bytes = status.encode_to_vec();
    proto::MonitorStatus::decode(bytes.as_slice())
        .unwrap()
        .robots
}

/// `egomap view` (the binary, the shipped client config) as a client of the router at
/// `router_endpoint`, with `args`, and an independent Foxglove client connected to it.
async fn start_view(router_endpoint: &str, args: &[&str]) -> (Reaper, Viewer) {
    let view_addr = free_addr();
    let child = Command::new(EGOMAP)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["view", "--zenoh", "config/zenoh/client-of-router.json5"])
        .args(["--connect", router_endpoint])
        .args(["--foxglove", &view_addr.to_string()])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start egomap view");
    let view = Reaper(child);
    let viewer = within("the view listens", async {
        loop {
            if let Ok(viewer) = Viewer::try_handshake(view_addr).await {
                return viewer;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    (view, viewer)
}

#[tokio::test(flavor = "multi_thread")]
async fn one_view_shows_two_robots_behind_a_router_each_under_its_own_prefix() {
    // The router, and the two robots' servers as its clients (multicast scouting off in all).
    let router_port = free_addr().port();
    let router_endpoint = format!("tcp/127.0.0.1:{router_port}");
    let _router = open(zenoh_config("router", &[router_endpoint.as_str()], &[])).await;
    let as_client = || zenoh_config("client", &[], &[router_endpoint.as_str()]);
    let alpha = Running::start(
        open(as_client()).await,
        server_config("alpha"),
        test_mapper(),
    );

    // The monitor, a client of the router through the shipped config; alpha runs already,
    // bravo appears after it.
    let (_view, mut viewer) = start_view(&router_endpoint, &[]).await;
    let bravo = Running::start(
        open(as_client()).await,
        server_config("bravo"),
        test_mapper(),
    );

    // Every robot's channels are advertised once the view has its snapshot.
    let topics: Vec<String> = ROBOTS
        .iter()
        .flat_map(|r| {
            [
                format!("/{r}/foxglove/map/level0"),
                format!("/{r}/foxglove/pose"),
            ]
        })
        .chain(["/egomap/monitor".to_owned()])
        .collect();
    let topics: Vec<&str> = topics.iter().map(String::as_str).collect();
    within(
        "both robots' channels and services",
        viewer.read_until(|v| {
            topics.iter().all(|t| v.has(t))
                && ROBOTS
                    .iter()
                    .all(|r| v.services.contains_key(&format!("{r}/control/reset")))
        }),
    )
    .await;
    assert!(!viewer.has("/foxglove/pose"), "no unprefixed channel");
    viewer.subscribe(&topics).await;
    // A reader stamps each message as it arrives, so that the scans are fed meanwhile; it gives
    // the viewer back when told to stop.
    let (messages_in, mut messages) = tokio::sync::mpsc::unbounded_channel();
    let (stop_reader, mut stopped) = tokio::sync::oneshot::channel::<()>();
    let reader = {
        let topics: Vec<String> = topics.iter().map(|t| t.to_string()).collect();
        tokio::spawn(async move {
            let topics: Vec<&str> = topics.iter().map(String::as_str).collect();
            loop {
                tokio::select! {
                    (sub, msg) = viewer.message(&topics) => {
                        let _ = messages_in.send((Instant::now(), sub, msg));
                    }
                    _ = &mut stopped => return viewer,
                }
            }
        })
    };

    // The test's own session, a client of the router too: scans in, snapshots to compare.
    let session = open(as_client()).await;
    let mut clients = Vec::new();
    for robot in ROBOTS {
        let prefix = format!("egomap/{robot}");
        let client = within("client", Client::new(&session, &prefix, TIMEOUT))
            .await
            .unwrap();
        within("server appears", client.wait_for_server(TIMEOUT))
            .await
            .unwrap();
        clients.push((client, scan_publisher(&session, &prefix).await));
    }

    // A malformed delta from the network is counted, not fatal.
    session
        .put("egomap/alpha/map/delta", vec![0xff, 0xff, 0xff])
        .await
        .unwrap();

    // When the first delta with cells reaches a plain subscriber: the monitor's own latency is
    // from there to the grid in the viewer.
    let first_delta = std::sync::Arc::new(std::sync::OnceLock::<Instant>::new());
    let last_delta = std::sync::Arc::new(std::sync::Mutex::new(None::<Instant>));
    let _deltas = {
        let (first_delta, last_delta) = (first_delta.clone(), last_delta.clone());
        session
            .declare_subscriber("egomap/*/map/delta")
            .callback(move |sample| {
                let delta = proto::MapDelta::decode(&*sample.payload().to_bytes());
                if delta.is_ok_and(|d| !d.levels.is_empty()) {
                    let _ = first_delta.set(Instant::now());
                    *last_delta.lock().unwrap() = Some(Instant::now());
                }
            })
            .await
            .unwrap()
    };

    // alpha's last frame is kept for after its reset.
    let mut alpha_flight = flight(3, 3.5);
    let after_reset = alpha_flight.pop().expect("frames");
    let flights = [alpha_flight, flight(11, 3.0)];
    let started = Instant::now();
    let mut first_map_ms = None;
    for i in 0..flights[0].len().max(flights[1].len()) {
        for (r, frames) in flights.iter().enumerate() {
            let Some(frame) = frames.get(i) else { continue };
            let publisher = &clients[r].1;
            for sample in &frame.odom {
                within("put odom", publisher.odom(sample)).await.unwrap();
            }
            within("put scan", publisher.scan(&frame.scan, "sensor"))
                .await
                .unwrap();
        }
    }
    for (r, (client, _)) in clients.iter().enumerate() {
        let n = flights[r].len() as u64;
        wait_for_status(client, |s| s.scans_processed >= n).await;
    }
    let all = proto::MapSnapshotRequest {
        content: proto::SnapshotContent::OccupiedCells as u32,
        ..Default::default()
    };
    let mut snapshots = Vec::new();
    for (client, _) in &clients {
        snapshots.push(within("snapshot", client.snapshot(&all)).await.unwrap());
    }

    // Each robot's level 0 in the view becomes exactly that robot's own; its pose is its own.
    let mut matched = [false; 2];
    let mut poses: [Option<DynamicMessage>; 2] = [None, None];
    let mut monitor = None;
    let mut matched_at = None;
    within("the view holds both robots' maps and poses", async {
        while !(matched == [true; 2] && poses.iter().all(Option::is_some) && monitor.is_some()) {
            let (arrived, sub, msg) = messages.recv().await.expect("the reader runs");
            let robot = sub / 2;
            match topics[sub] {
                "/egomap/monitor" => {
                    let done = robots_of(&msg).iter().all(|r| {
                        r.deltas_applied as usize + 1 >= flights[0].len().min(flights[1].len())
                    });
                    if done && robots_of(&msg).len() == 2 {
                        monitor = Some(msg);
                    }
                }
                t if t.ends_with("level0") => {
                    assert_eq!(
                        field(&msg, &["frame_id"]).as_str(),
                        Some(format!("{}/world", ROBOTS[robot]).as_str())
                    );
                    let keys = grid_keys(&msg);
                    if first_map_ms.is_none() && !keys.is_empty() {
                        let delta = first_delta.get().copied().expect("a delta came first");
                        first_map_ms = Some((
                            (arrived - started).as_secs_f64() * 1e3,
                            (arrived - delta).as_secs_f64() * 1e3,
                        ));
                    }
                    matched[robot] = keys == level0_keys(&snapshots[robot]);
                    if matched == [true; 2] && matched_at.is_none() {
                        matched_at = Some(arrived);
                    }
                }
                _ => {
                    let stamp = number(&msg, &["timestamp", "seconds"])
                        + number(&msg, &["timestamp", "nanos"]) * 1e-9;
                    let last = snapshots[robot].state.unwrap().stamp_secs;
                    if (stamp - last).abs() < 1e-6 {
                        poses[robot] = Some(msg);
                    }
                }
            }
        }
    })
    .await;
    let last_delta = last_delta.lock().unwrap().expect("deltas came");
    let caught_up_ms = matched_at
        .unwrap()
        .saturating_duration_since(last_delta)
        .as_secs_f64()
        * 1e3;
    let [a, b] = [0, 1].map(|r| level0_keys(&snapshots[r]));
    assert!(
        a.len() > 50 && b.len() > 50,
        "{} and {} cells",
        a.len(),
        b.len()
    );
    assert_ne!(a, b, "two robots, two maps");
    for (r, pose) in poses.iter().enumerate() {
        let pose = pose.as_ref().unwrap();
        assert_eq!(
            field(pose, &["frame_id"]).as_str(),
            Some(format!("{}/world", ROBOTS[r]).as_str())
        );
        let expected = snapshots[r].world_from_sensor.unwrap().translation.unwrap();
        let got = ["x", "y", "z"].map(|a| number(pose, &["pose", "position", a]));
        assert!(
            (got[0] - expected.x).abs() < 1e-9
                && (got[1] - expected.y).abs() < 1e-9
                && (got[2] - expected.z).abs() < 1e-9,
            "{}: {got:?} vs {expected:?}",
            ROBOTS[r]
        );
    }
    let position = |p: &DynamicMessage| number(p, &["pose", "position", "x"]);
    assert_ne!(
        position(poses[0].as_ref().unwrap()),
        position(poses[1].as_ref().unwrap()),
        "two robots, two poses"
    );
    let robots = robots_of(monitor.as_ref().unwrap());
    for (r, robot) in robots.iter().enumerate() {
        assert_eq!(robot.robot, ROBOTS[r]);
        assert!(robot.alive && robot.snapshots >= 1, "{robot:?}");
        assert_eq!(robot.snapshot_failures, 0, "{robot:?}");
    }
    assert_eq!(
        robots[0].malformed, 1,
        "the malformed delta: {:?}",
        robots[0]
    );
    assert_eq!(robots[1].malformed, 0, "{:?}", robots[1]);
    println!(
        "egomap view: first scan put -> first map in the viewer {:.0} ms (first delta on Zenoh -> \
         that map in the viewer {:.1} ms); last delta on Zenoh -> both maps equal in \
         the viewer {:.1} ms; (robot, snapshots, deltas applied, stale, gaps) {:?}",
        first_map_ms.unwrap().0,
        first_map_ms.unwrap().1,
        caught_up_ms,
        robots
            .iter()
            .map(|r| (
                r.robot.as_str(),
                r.snapshots,
                r.deltas_applied,
                r.deltas_stale,
                r.gaps
            ))
            .collect::<Vec<_>>()
    );

    // alpha's reset service goes to alpha's server, and to alpha's only.
    let _ = stop_reader.send(());
    let mut viewer = within("the reader stops", reader).await.unwrap();
    let reply = within("reset service", viewer.call("alpha/control/reset", 7))
        .await
        .expect("reset succeeds");
    assert_eq!(reply.descriptor().full_name(), "egomap.v1.ControlReply");
    assert_eq!(number(&reply, &["state", "scans_integrated"]), 0.0);
    let alpha_state = clients[0].0.status().await.unwrap().state.unwrap();
    let bravo_state = clients[1].0.status().await.unwrap().state.unwrap();
    assert_eq!(alpha_state.scans_integrated, 0);
    assert_eq!(bravo_state.scans_integrated, flights[1].len() as u64);

    // alpha's next delta follows the reset (empty) map, not the view's copy: a gap, counted,
    // and a new snapshot; the view then holds alpha's new map.
    let (alpha_client, alpha_scans) = &clients[0];
    for sample in &after_reset.odom {
        within("put odom", alpha_scans.odom(sample)).await.unwrap();
    }
    within("put scan", alpha_scans.scan(&after_reset.scan, "sensor"))
        .await
        .unwrap();
    let n = flights[0].len() as u64 + 1;
    wait_for_status(alpha_client, |s| s.scans_processed >= n).await;
    let fresh = within("snapshot", alpha_client.snapshot(&all))
        .await
        .unwrap();
    assert_eq!(fresh.state.unwrap().scans_integrated, 1);
    let fresh_keys = level0_keys(&fresh);
    assert!(!fresh_keys.is_empty() && fresh_keys != a);
    let (mut again, mut counted) = (false, None);
    within("alpha's map after the reset in the view", async {
        while !(again && counted.is_some()) {
            let (sub, msg) = viewer.message(&topics).await;
            match topics[sub] {
                "/alpha/foxglove/map/level0" => again = grid_keys(&msg) == fresh_keys,
                "/egomap/monitor" => {
                    let alpha = robots_of(&msg).remove(0);
                    if alpha.snapshots >= 2 {
                        counted = Some(alpha);
                    }
                }
                _ => {}
            }
        }
    })
    .await;
    let alpha_after = counted.unwrap();
    assert_eq!(
        (alpha_after.gaps, alpha_after.snapshots),
        (1, 2),
        "{alpha_after:?}"
    );
    println!("after alpha's reset: {alpha_after:?}");

    // bravo goes away: it is marked, and its last map stays in the view.
    bravo.stop().await;
    let gone = within("bravo marked gone", async {
        loop {
            let (sub, msg) = viewer.message(&topics).await;
            if topics[sub] == "/egomap/monitor" {
                let robots = robots_of(&msg);
                if !robots[1].alive {
                    return robots;
                }
            }
        }
    })
    .await;
    assert!(gone[0].alive, "alpha still runs: {gone:?}");
    assert_eq!(
        gone[1].cells, robots[1].cells,
        "bravo's last map stays: {gone:?}"
    );

    drop(clients);
    drop(session);
    alpha.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_robot_that_never_answers_its_snapshot_holds_up_no_other_robot() {
    let router_port = free_addr().port();
    let router_endpoint = format!("tcp/127.0.0.1:{router_port}");
    let _router = open(zenoh_config("router", &[router_endpoint.as_str()], &[])).await;
    let as_client = || zenoh_config("client", &[], &[router_endpoint.as_str()]);

    // "stuck" is alive and has a snapshot queryable that keeps every query unanswered.
    let stuck = open(as_client()).await;
    let _token = stuck
        .liveliness()
        .declare_token("egomap/stuck/alive")
        .await
        .unwrap();
    let held = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let _queryable = {
        let held = held.clone();
        stuck
            .declare_queryable("egomap/stuck/map/snapshot")
            .callback(move |query| held.lock().unwrap().push(query))
            .await
            .unwrap()
    };

    // The view gives a snapshot two minutes: far beyond this test's own timeouts.
    let (_view, mut viewer) = start_view(&router_endpoint, &["--snapshot-timeout", "120"]).await;
    within("the view asks stuck's snapshot", async {
        while held.lock().unwrap().is_empty() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;

    // alpha appears while stuck's query is outstanding, and flies.
    let alpha = Running::start(
        open(as_client()).await,
        server_config("alpha"),
        test_mapper(),
    );
    let session = open(as_client()).await;
    let client = within("client", Client::new(&session, "egomap/alpha", TIMEOUT))
        .await
        .unwrap();
    within("alpha appears", client.wait_for_server(TIMEOUT))
        .await
        .unwrap();
    let publisher = scan_publisher(&session, "egomap/alpha").await;
    let frames = flight(5, 2.0);
    for frame in &frames {
        for sample in &frame.odom {
            within("put odom", publisher.odom(sample)).await.unwrap();
        }
        within("put scan", publisher.scan(&frame.scan, "sensor"))
            .await
            .unwrap();
    }
    let n = frames.len() as u64;
    wait_for_status(&client, |s| s.scans_processed >= n).await;

    // alpha's map and pose reach the viewer, and the monitor says stuck's snapshot is still
    // pending, never failed: the view was not waiting for it.
    within(
        "alpha's channels",
        viewer.read_until(|v| v.has("/alpha/foxglove/map/level0") && v.has("/egomap/monitor")),
    )
    .await;
    let topics = [
        "/alpha/foxglove/map/level0",
        "/alpha/foxglove/pose",
        "/egomap/monitor",
    ];
    viewer.subscribe(&topics).await;
    let (mut map, mut pose, mut both) = (false, false, None);
    within("alpha in the view while stuck is pending", async {
        while !(map && pose && both.is_some()) {
            let (sub, msg) = viewer.message(&topics).await;
            match sub {
                0 => map |= !grid_keys(&msg).is_empty(),
                1 => pose = true,
                _ => {
                    let robots = robots_of(&msg);
                    let get = |name: &str| robots.iter().find(|r| r.robot == name).cloned();
                    if let (Some(a), Some(s)) = (get("alpha"), get("stuck"))
                        && a.snapshots >= 1
                        && a.deltas_applied >= 1
                    {
                        both = Some((a, s));
                    }
                }
            }
        }
    })
    .await;
    let (a, s) = both.unwrap();
    assert!(
        s.snapshot_pending && s.snapshots == 0 && s.snapshot_failures == 0,
        "stuck: {s:?}"
    );
    assert!(
        !a.snapshot_pending && a.snapshot_failures == 0,
        "alpha: {a:?}"
    );
    assert_eq!(held.lock().unwrap().len(), 1, "stuck was asked once");
    println!(
        "egomap view with a robot that never answers: alpha {} deltas applied, stuck pending",
        a.deltas_applied
    );
    alpha.stop().await;
}

/// The allocentric layer in `egomap view` (issue 17): a robot served with `--slam` (`app::serve`,
/// mapping at the drifting prior) flies the returning flight of `server::slam` behind the
/// router; the view draws its optimised trajectory and its global map under the robot's
/// prefix. After the flight the view's last cloud is the robot's own `global/map` answer point
/// for point, and its last trajectory is the last `global/trajectory` extended by the
/// keyframes `global/keyframes` announced after it. A malformed trajectory put on the robot's
/// key is counted, not drawn.
#[tokio::test(flavor = "multi_thread")]
async fn the_view_shows_the_optimised_trajectory_and_global_map_of_a_robot_with_slam() {
    const MAP: &str = "/gamma/foxglove/global/map";
    const TRAJECTORY: &str = "/gamma/foxglove/global/trajectory";
    const MONITOR: &str = "/egomap/monitor";
    let started = Instant::now();
    let router_port = free_addr().port();
    let router_endpoint = format!("tcp/127.0.0.1:{router_port}");
    let _router = open(zenoh_config("router", &[router_endpoint.as_str()], &[])).await;
    let as_client = || zenoh_config("client", &[], &[router_endpoint.as_str()]);
    let config = egomap::Config {
        server: server_config("gamma"),
        ..Default::default()
    };
    let options = egomap::app::serve::ServeOptions {
        no_registration: true,
        slam: true,
        ..Default::default()
    };
    let (stop, served) = spawn_serve_with(open(as_client()).await, config, options);
    let (_view, mut viewer) = start_view(&router_endpoint, &["--global-map-period", "0.5"]).await;

    let session = open(as_client()).await;
    let client = within("client", Client::new(&session, "egomap/gamma", TIMEOUT))
        .await
        .unwrap();
    within("gamma appears", client.wait_for_server(TIMEOUT))
        .await
        .unwrap();
    let subscribe = |key: &'static str| session.declare_subscriber(key);
    let poses = within("subscribe pose", subscribe("egomap/gamma/pose"))
        .await
        .unwrap();
    let trajectories = within(
        "subscribe trajectory",
        subscribe("egomap/gamma/global/trajectory"),
    )
    .await
    .unwrap();
    let keyframes = within(
        "subscribe keyframes",
        subscribe("egomap/gamma/global/keyframes"),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/gamma").await;

    // The reader subscribes the global channels once the first keyframe advertised them, and
    // hands every message over while the robot flies.
    let (messages_in, mut messages) = tokio::sync::mpsc::unbounded_channel();
    let reader = tokio::spawn(async move {
        viewer
            .read_until(|v| v.has(MAP) && v.has(TRAJECTORY) && v.has(MONITOR))
            .await;
        let topics = [MAP, TRAJECTORY, MONITOR];
        viewer.subscribe(&topics).await;
        loop {
            let message = viewer.message(&topics).await;
            if messages_in.send(message).is_err() {
                break;
            }
        }
    });
    let (sim, seconds) = super::slam::returning_flight();
    let sent = super::slam::fly(sim.frames(seconds), &scans, &poses, &client).await;
    let status = wait_for_status(&client, |s| {
        s.scans_processed == sent && s.slam_queue_depth == 0
    })
    .await;
    assert!(status.slam_loops_accepted >= 1, "{status:?}");

    // What the robot says: its global map now, its last trajectory and the keyframes after it.
    let answer = within(
        "global map",
        client.global_map(&proto::GlobalMapRequest::default()),
    )
    .await
    .unwrap();
    let expected_map = super::slam_view::sorted(super::slam::points_of(&answer));
    assert!(expected_map.len() > 1000, "{} points", expected_map.len());
    let decode = |sample: zenoh::sample::Sample| sample.payload().to_bytes().into_owned();
    let mut expected_path: Vec<[f64; 3]> = Vec::new();
    let position = |pose: Option<&proto::Pose>| {
        let t = super::slam::decoded_pose(pose).translation.vector;
        [t.x, t.y, t.z]
    };
    let mut last = None;
    while let Ok(Some(sample)) = trajectories.try_recv() {
        last = Some(proto::GlobalTrajectory::decode(decode(sample).as_slice()).unwrap());
    }
    let last = last.expect("an optimisation was published");
    let mut announced = Vec::new();
    while let Ok(Some(sample)) = keyframes.try_recv() {
        announced.push(proto::KeyframeAdded::decode(decode(sample).as_slice()).unwrap());
    }
    for k in &last.keyframes {
        expected_path.push(position(k.world_from_keyframe_optimised.as_ref()));
    }
    for added in &announced {
        let k = added.keyframe.as_ref().unwrap();
        if k.id as usize >= expected_path.len() {
            expected_path.push(position(k.world_from_keyframe_optimised.as_ref()));
        }
    }
    assert_eq!(expected_path.len(), status.slam_keyframes as usize);
    // Put after the test's own subscribers were drained (they receive it too).
    session
        .put("egomap/gamma/global/trajectory", vec![0xff, 0xff, 0xff])
        .await
        .unwrap();

    // The view gets there: its newest cloud and trajectory equal them, and the monitor counted
    // the malformed trajectory for gamma.
    let (mut maps, mut paths) = (0, 0);
    let (mut map_equal, mut path_equal, mut counted) = (false, false, None);
    within("the view shows gamma's final global layer", async {
        while !(map_equal && path_equal && counted.is_some()) {
            let (subscription, message) = messages.recv().await.expect("the reader runs");
            match subscription {
                0 => {
                    maps += 1;
                    map_equal = viewed_points(&message, "gamma/world") == expected_map;
                }
                1 => {
                    paths += 1;
                    path_equal = viewed_positions(&message, "gamma/world") == expected_path;
                }
                _ => {
                    let robots = robots_of(&message);
                    counted = robots.into_iter().find(|r| {
                        r.robot == "gamma"
                            && r.malformed >= 1
                            && r.global_keyframes == status.slam_keyframes
                    });
                }
            }
        }
    })
    .await;
    reader.abort();
    let gamma = counted.unwrap();
    assert_eq!(gamma.malformed, 1, "{gamma:?}");
    assert!(
        gamma.global_maps >= 1 && gamma.global_trajectories >= 1,
        "{gamma:?}"
    );
    println!(
        "egomap view, gamma with --slam: {} keyframes, {} optimisations; the view drew {} \
         global maps and {} trajectories seen by the viewer ({} trajectories, {} maps, {} \
         map requests failed in the monitor); final cloud {} points; test {:.1} s",
        status.slam_keyframes,
        status.slam_optimisations,
        maps,
        paths,
        gamma.global_trajectories,
        gamma.global_maps,
        gamma.global_map_failures,
        expected_map.len(),
        started.elapsed().as_secs_f64()
    );
    stop.send(()).unwrap();
    within("serve stops", served).await.unwrap().unwrap();
}
