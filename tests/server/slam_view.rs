//! The allocentric layer in the live view and in the server's recording (issue 17, deliver 4):
//! `egomap serve --foxglove --slam` with `[recording]` (`app::serve`, as the binary runs it)
//! is sent the returning flight of `server::slam`; an independent Foxglove client (the one of
//! `server::foxglove`) receives the global map as a `foxglove.PointCloud` holding exactly the
//! points `global/map` answers at `slam.view_voxel_m`, and the optimised trajectory as the last
//! `global/trajectory` holds it; the MCAP recording carries the same cloud, read back with the
//! `mcap` crate.

use std::time::{Duration, Instant};

use egomap::server::foxglove::LiveViewOptions;
use egomap::wire::proto;
use prost_reflect::{DynamicMessage, ReflectMessage, Value};

use super::foxglove::{Viewer, field, free_addr, layout, number};
use super::slam::{decoded_pose, fly, points_of, returning_flight};
use super::*;

const MAP: &str = "/foxglove/global/map";
const TRAJECTORY: &str = "/foxglove/global/trajectory";

pub(super) fn sorted(mut points: Vec<[f32; 3]>) -> Vec<[f32; 3]> {
    points.sort_by(|a, b| a.partial_cmp(b).expect("finite points"));
    points
}

/// The x y z (float32 at offsets 0, 4, 8) of a point cloud's packed data, sorted.
fn cloud_points(data: &[u8], stride: usize) -> Vec<[f32; 3]> {
    assert_eq!(data.len() % stride, 0, "whole points");
    let coordinate =
        |p: &[u8], a: usize| f32::from_le_bytes(p[4 * a..4 * a + 4].try_into().unwrap());
    sorted(
        (data.chunks_exact(stride))
            .map(|p| [0, 1, 2].map(|a| coordinate(p, a)))
            .collect(),
    )
}

/// A decoded `foxglove.PointCloud` in the frame `world` with x y z and a colour: its points.
pub(super) fn viewed_points(cloud: &DynamicMessage, world: &str) -> Vec<[f32; 3]> {
    assert_eq!(cloud.descriptor().full_name(), "foxglove.PointCloud");
    assert_eq!(field(cloud, &["frame_id"]).as_str(), Some(world));
    let Value::List(fields) = field(cloud, &["fields"]).into_owned() else {
        panic!("fields is a list");
    };
    let names: Vec<String> = (fields.iter())
        .map(|f| match f {
            Value::Message(m) => field(m, &["name"]).as_str().unwrap().to_owned(),
            other => panic!("a field is a message: {other:?}"),
        })
        .collect();
    assert_eq!(names, ["x", "y", "z", "red", "green", "blue", "alpha"]);
    let Value::Bytes(data) = field(cloud, &["data"]).into_owned() else {
        panic!("data is bytes");
    };
    cloud_points(&data, number(cloud, &["point_stride"]) as usize)
}

/// The positions of a decoded `foxglove.PosesInFrame` in the frame `world`.
pub(super) fn viewed_positions(poses: &DynamicMessage, world: &str) -> Vec<[f64; 3]> {
    assert_eq!(field(poses, &["frame_id"]).as_str(), Some(world));
    let Value::List(list) = field(poses, &["poses"]).into_owned() else {
        panic!("poses is a list");
    };
    (list.iter())
        .map(|p| match p {
            Value::Message(m) => ["x", "y", "z"].map(|a| number(m, &["position", a])),
            other => panic!("a pose is a message: {other:?}"),
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn the_live_view_and_the_recording_show_the_global_map_and_the_optimised_trajectory() {
    let started = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "slamview");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let mut config = egomap::Config {
        server: server_config("sv"),
        ..Default::default()
    };
    // Every change is drawn, so the last cloud is the graph's final state.
    config.slam.view_period_secs = 0.0;
    let recording = dir.path().join("serve.mcap");
    config.recording.path = Some(recording.display().to_string());
    config.recording.snapshot_period_secs = Some(1.0);
    let voxel_m = config.slam.view_voxel_m;
    let addr = free_addr();
    let options = egomap::app::serve::ServeOptions {
        no_registration: true,
        slam: true,
        foxglove: Some(LiveViewOptions {
            addr,
            ..LiveViewOptions::default()
        }),
        ..Default::default()
    };
    let (stop, served) = spawn_serve_with(session, config, options);
    let (session, client) = client(&endpoint, "egomap/sv").await;
    let poses = within(
        "subscribe pose",
        session.declare_subscriber("egomap/sv/pose"),
    )
    .await
    .unwrap();
    let trajectories = within(
        "subscribe trajectory",
        session.declare_subscriber("egomap/sv/global/trajectory"),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/sv").await;

    let mut viewer = within("the live view listens", async {
        loop {
            match Viewer::try_handshake(addr).await {
                Ok(viewer) => return viewer,
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        }
    })
    .await;
    within(
        "the global channels are advertised",
        viewer.read_until(|v| v.has(MAP) && v.has(TRAJECTORY)),
    )
    .await;
    // The shipped layout draws both.
    let layout = layout();
    let panel = &layout["configById"]["3D!egomap"]["topics"];
    assert_eq!(panel[MAP]["colorMode"], "rgba-fields");
    assert_eq!(panel[TRAJECTORY]["visible"], true);
    let topics = [MAP, TRAJECTORY];
    viewer.subscribe(&topics).await;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let reader = tokio::spawn(async move {
        loop {
            let message = viewer.message(&topics).await;
            if tx.send(message).is_err() {
                break;
            }
        }
    });

    let (sim, seconds) = returning_flight();
    let sent = fly(sim.frames(seconds), &scans, &poses, &client).await;
    let status = wait_for_status(&client, |s| {
        s.scans_processed == sent && s.slam_queue_depth == 0
    })
    .await;
    assert!(status.slam_loops_accepted >= 1, "{status:?}");
    assert_eq!(status.slam_keyframes_dropped, 0, "{status:?}");

    // Answered on the SLAM thread after the view's last build: the same graph.
    let asked = Instant::now();
    let request = proto::GlobalMapRequest {
        voxel_m,
        ..Default::default()
    };
    let answer = within("global map", client.global_map(&request))
        .await
        .unwrap();
    let query_ms = asked.elapsed().as_secs_f64() * 1e3;
    let expected = sorted(points_of(&answer));
    assert!(expected.len() > 1000, "{} points", expected.len());
    assert_eq!(answer.keyframes, status.slam_keyframes);

    // Everything the viewer got, until nothing came for 3 s.
    let (mut maps, mut paths) = (Vec::new(), Vec::new());
    while let Ok(Some((subscription, message))) =
        tokio::time::timeout(Duration::from_secs(3), rx.recv()).await
    {
        match subscription {
            0 => maps.push(message),
            _ => paths.push(message),
        }
    }
    reader.abort();
    let last_map = maps.last().expect("a global map in the view");
    let viewed = viewed_points(last_map, "world");
    assert_eq!(
        viewed.len(),
        expected.len(),
        "the view's points vs global/map's"
    );
    assert_eq!(
        viewed, expected,
        "the view's last cloud is the global/map answer"
    );
    let Value::Bytes(data) = field(last_map, &["data"]).into_owned() else {
        panic!("data is bytes");
    };
    let stamp = number(last_map, &["timestamp", "seconds"])
        + number(last_map, &["timestamp", "nanos"]) * 1e-9;
    let newest = answer.stamp_secs;
    assert!((stamp - newest).abs() < 1e-6, "{stamp} vs {newest}");

    // The view's trajectory is the last one published on global/trajectory.
    let mut published = Vec::new();
    while let Ok(Some(sample)) = trajectories.try_recv() {
        published.push(
            <proto::GlobalTrajectory as prost::Message>::decode(&*sample.payload().to_bytes())
                .unwrap(),
        );
    }
    assert_eq!(published.len() as u64, status.slam_optimisations);
    let last = published.last().expect("an optimisation");
    let optimised: Vec<[f64; 3]> = (last.keyframes.iter())
        .map(|k| {
            let t = decoded_pose(k.world_from_keyframe_optimised.as_ref())
                .translation
                .vector;
            [t.x, t.y, t.z]
        })
        .collect();
    let viewed_path = viewed_positions(paths.last().expect("a trajectory in the view"), "world");
    assert_eq!(viewed_path, optimised);
    println!(
        "view: {} global maps, {} trajectories; last cloud {} points, {} bytes; global/map at \
         {voxel_m} m answered in {query_ms:.1} ms; {} keyframes, {} optimisations",
        maps.len(),
        paths.len(),
        viewed.len(),
        data.len(),
        status.slam_keyframes,
        status.slam_optimisations
    );

    // The recorder asks global/map with each snapshot (every second): one after the final state.
    tokio::time::sleep(Duration::from_millis(2500)).await;
    stop.send(()).unwrap();
    let report = within("serve stops", served).await.unwrap().unwrap();
    let live = report.recording.expect("the recording ran");
    // A query the SLAM thread answers later than the recorder's timeout (the snapshot period,
    // here 1 s, while it registers a keyframe) is counted as failed, not recorded.
    assert!(live.global_maps >= 2, "{live:?}");
    let bytes = std::fs::read(&recording).unwrap();
    let recorded: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == MAP)
        .collect();
    assert!(recorded.len() as u64 <= live.global_maps, "{live:?}");
    let last = recorded.last().unwrap();
    let schema = last.channel.schema.as_ref().expect("a schema");
    assert_eq!(
        (schema.name.as_str(), last.channel.message_encoding.as_str()),
        ("foxglove.PointCloud", "protobuf")
    );
    let cloud = <::foxglove::messages::PointCloud as prost::Message>::decode(&*last.data).unwrap();
    assert_eq!(cloud.frame_id, "world");
    assert_eq!(
        cloud_points(&cloud.data, cloud.point_stride as usize),
        expected
    );
    println!(
        "recording: {} global maps ({} queries failed); test {:.1} s",
        recorded.len(),
        live.global_map_failures,
        started.elapsed().as_secs_f64()
    );
}
