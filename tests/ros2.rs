//! ROS 2 over Zenoh: a PointCloud2 in CDR on the key rmw_zenoh uses reaches the server through
//! the `[ros2]` bridge, and the server publishes a pose for it.

use std::time::Duration;

use egomap::frames::FramesConfig;
use egomap::server::ros2::names::{Distro, ODOMETRY, POINT_CLOUD2};
use egomap::server::ros2::{Ros2Config, Ros2Setup};
use egomap::wire::proto;
use prost::Message;

use crate::server::{
    Running, client, open, server_config, socket, test_mapper, wait_for_status, within,
    zenoh_config,
};

/// A 200-point Ouster-style cloud in CDR (the independent encoder of the PointCloud2 tests).
fn cloud_cdr() -> Vec<u8> {
    let points: Vec<[f32; 3]> = (0..200)
        .map(|i| {
            let a = i as f32 * 0.0314;
            [4.0 * a.cos(), 4.0 * a.sin(), 0.1 * (i % 7) as f32]
        })
        .collect();
    let times: Vec<u32> = (0..200).map(|i| i * 100_000).collect();
    crate::pointcloud2::encode(
        &crate::pointcloud2::ouster(&points, &times, false),
        true,
        12,
        5,
    )
}

/// Publishes the cloud on the ROS 2 key of `/ouster/points` until `prefix` publishes a pose for
/// it (a pose subscriber may still be routing); returns the pose and the cloud's publisher.
async fn publish_until_pose(
    session: &zenoh::Session,
    prefix: &str,
) -> (proto::PoseEstimate, zenoh::pubsub::Publisher<'static>) {
    let (tx, mut poses) = tokio::sync::mpsc::unbounded_channel();
    let _poses = session
        .declare_subscriber(format!("{prefix}/pose"))
        .callback(move |s| {
            let _ = tx.send(proto::PoseEstimate::decode(&*s.payload().to_bytes()));
        })
        .await
        .unwrap();
    let key = POINT_CLOUD2.data_key(0, "/ouster/points", Distro::Jazzy);
    let publisher = session.declare_publisher(key).await.unwrap();
    while !publisher.matching_status().await.unwrap().matching() {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let pose = within("a pose for the ROS 2 cloud", async {
        loop {
            publisher.put(cloud_cdr()).await.unwrap();
            if let Ok(Some(pose)) =
                tokio::time::timeout(Duration::from_millis(300), poses.recv()).await
            {
                return pose;
            }
        }
    })
    .await
    .expect("a valid PoseEstimate");
    (pose, publisher)
}

/// Starts the ROS 2 node of `ros2` (with an input configured) next to the server under
/// `prefix`, with the default frames and a 3-level map.
pub(crate) async fn start_bridge(
    session: &zenoh::Session,
    ros2: &Ros2Config,
    prefix: &str,
) -> egomap::server::ros2::Ros2Bridge {
    let frames = FramesConfig::default();
    let setup = Ros2Setup {
        config: ros2,
        frames: &frames,
        prefix,
        levels: 3,
    };
    within("bridge", egomap::server::ros2::start(session, setup))
        .await
        .unwrap()
        .expect("an input topic is configured")
}

/// Polls `done` every 10 ms for up to 10 s.
async fn wait_until(what: &str, done: impl Fn() -> bool) {
    within(what, async {
        while !done() {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ros2_pointcloud2_over_zenoh_reaches_the_server_and_gets_a_pose() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "server");
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let config = server_config("ros");
    let prefix = config.key_prefix();
    let running = Running::start(server_session.clone(), config, test_mapper());
    let ros2 = Ros2Config {
        pointcloud_topic: Some("/ouster/points".into()),
        ..Ros2Config::default()
    };
    ros2.validate().unwrap();
    let bridge = start_bridge(&server_session, &ros2, &prefix).await;
    let (session, _client) = client(&endpoint, &prefix).await;
    let (pose, publisher) = publish_until_pose(&session, &prefix).await;
    assert!(
        (pose.stamp_secs - 12.000_000_005).abs() < 1e-6,
        "stamp {}",
        pose.stamp_secs
    );
    let counters = bridge.counters.clone();
    let read = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    publisher.put(vec![0u8, 1, 0, 0, 7]).await.unwrap();
    wait_until("the truncated cloud is refused", || {
        read(&counters.rejected_cdr) == 1
    })
    .await;
    // A cloud on the same topic with a made-up type hash: refused before it is decoded.
    let wrong = "0/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9a2f5d1e";
    session.put(wrong, cloud_cdr()).await.unwrap();
    wait_until("the wrong hash is refused", || {
        read(&counters.rejected_type_hash) == 1
    })
    .await;
    assert!(read(&counters.forwarded) >= 1);
    assert_eq!(read(&counters.rejected_frame), 0);
    drop(bridge);
    running.stop().await;
}

/// `egomap serve` as the binary runs it (`app::serve`): with a ROS 2 topic and a recording
/// configured, a PointCloud2 published the rmw_zenoh way is mapped, its pose published, and the
/// recording holds that pose.
#[cfg(feature = "mcap")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_with_a_ros2_topic_and_a_recording_maps_the_cloud_and_records_its_pose() {
    use egomap::io::mcap::read::{ReadOptions, read_recording};
    use egomap::io::mcap::record::TOPIC_POSE;

    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "serve");
    let recording = dir.path().join("serve.mcap");
    let mut config = egomap::Config {
        server: server_config("serve"),
        ..egomap::Config::default()
    };
    config.ros2.pointcloud_topic = Some("/ouster/points".into());
    config.recording.path = Some(recording.display().to_string());
    let prefix = config.server.key_prefix();
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let (stop, served) = crate::server::spawn_serve(server_session, config);
    let (session, _client) = client(&endpoint, &prefix).await;
    let (pose, _publisher) = publish_until_pose(&session, &prefix).await;
    // The recorder subscribes on its own session callbacks: give the last pose time to arrive.
    tokio::time::sleep(Duration::from_millis(300)).await;
    stop.send(()).unwrap();
    let report = within("serve stops", served)
        .await
        .expect("serve task")
        .expect("serve result");
    let ros2 = report.ros2.expect("the ROS 2 input ran");
    assert!(ros2.forwarded >= 1 && ros2.malformed == 0, "{ros2:?}");
    assert!(report.server.status.scans_processed >= 1);
    let live = report.recording.expect("the recording ran");
    assert!(live.stats.messages.get(TOPIC_POSE).copied().unwrap_or(0) >= 1);
    let read = read_recording(&recording, ReadOptions::default()).expect("a readable recording");
    assert!(
        read.poses.iter().any(|p| p.scan_seq == pose.scan_seq),
        "the recording holds the pose of scan {}",
        pose.scan_seq
    );
    session.close().await.unwrap();
}

/// A server (the [`test_mapper`]) with a ROS 2 node, a client of it, and a publisher on a ROS 2
/// key the node listens to.
struct Bridged {
    bridge: egomap::server::ros2::Ros2Bridge,
    running: Running,
    session: zenoh::Session,
    client: egomap::server::client::Client,
    publisher: zenoh::pubsub::Publisher<'static>,
}

/// The server of `robot` on a unix socket in `dir` with the ROS 2 node of `ros2`, and a
/// publisher on `key` once the node subscribes it.
async fn bridged(dir: &std::path::Path, robot: &str, ros2: &Ros2Config, key: String) -> Bridged {
    let endpoint = socket(dir, robot);
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let config = server_config(robot);
    let prefix = config.key_prefix();
    let bridge = start_bridge(&server_session, ros2, &prefix).await;
    let options = egomap::server::ServerOptions {
        ros2: Some(bridge.counters.clone()),
        ..Default::default()
    };
    let running = Running::start_with(server_session.clone(), config, test_mapper(), options);
    let (session, client) = client(&endpoint, &prefix).await;
    let publisher = session.declare_publisher(key).await.unwrap();
    while !publisher.matching_status().await.unwrap().matching() {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    Bridged {
        bridge,
        running,
        session,
        client,
        publisher,
    }
}

/// A `nav_msgs/Odometry` of `child` at x = `x`, in CDR.
fn odometry_cdr(x: f64, child: &str) -> Vec<u8> {
    use egomap::server::ros2::msgs::*;
    let pose = egomap::math::Pose::translation(x, 0.0, 0.0);
    let odometry = Odometry {
        header: Header {
            stamp: Time::from_secs(12.0),
            frame_id: "wheel_odom".into(),
        },
        child_frame_id: child.into(),
        pose: PoseWithCovariance {
            pose: (&pose).into(),
            covariance: Covariance([0.0; 36]),
        },
        twist: TwistWithCovariance {
            twist: Twist::default(),
            covariance: Covariance([0.0; 36]),
        },
    };
    encode(&odometry).unwrap()
}

/// Bad ROS input: a wrong type hash, a truncated CDR body, an Odometry with NaN and one of a
/// frame that `[frames]` does not name are each refused and counted in `status.ros2_*`; a good
/// Odometry reaches the server's `odom` input; nothing panics.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_ros2_odometry_is_refused_and_counted_in_status() {
    let dir = tempfile::tempdir().unwrap();
    let ros2 = Ros2Config {
        odometry_topic: Some("/wheel/odom".into()),
        ..Ros2Config::default()
    };
    let key = ODOMETRY.data_key(0, "/wheel/odom", Distro::Jazzy);
    let b = bridged(dir.path(), "rosodom", &ros2, key).await;
    let good = odometry_cdr(1.0, "base_link");
    b.publisher.put(good.clone()).await.unwrap();
    b.publisher
        .put(good[..good.len() - 3].to_vec())
        .await
        .unwrap();
    b.publisher
        .put(odometry_cdr(f64::NAN, "base_link"))
        .await
        .unwrap();
    b.publisher
        .put(odometry_cdr(1.0, "camera_link"))
        .await
        .unwrap();
    let humble = ODOMETRY.data_key(0, "/wheel/odom", Distro::Humble);
    b.session.put(humble, good).await.unwrap();
    let counters = b.bridge.counters.clone();
    let read = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    wait_until("every odometry is counted", || {
        read(&counters.forwarded) + counters.rejected() == 5
    })
    .await;
    assert_eq!(read(&counters.forwarded), 1);
    let status = wait_for_status(&b.client, |s| s.odom_received == 1).await;
    assert_eq!(status.ros2_rejected_cdr, 2, "{status:?}");
    assert_eq!(status.ros2_rejected_frame, 1);
    assert_eq!(status.ros2_rejected_type_hash, 1);
    assert_eq!(status.odom_received, 1);
    drop(b.bridge);
    b.running.stop().await;
}

/// A `sensor_msgs/Imu` turning at `wz` rad/s, stamped `stamp`, in CDR.
fn imu_cdr(stamp: f64, wz: f64) -> Vec<u8> {
    use egomap::server::ros2::msgs::*;
    let unknown = Covariance3([0.0; 9]);
    let imu = Imu {
        header: Header {
            stamp: Time::from_secs(stamp),
            frame_id: "imu_link".into(),
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
        orientation_covariance: Covariance3([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        angular_velocity: Vector3 {
            x: 0.0,
            y: 0.0,
            z: wz,
        },
        angular_velocity_covariance: unknown,
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.81,
        },
        linear_acceleration_covariance: unknown,
    };
    encode(&imu).unwrap()
}

/// `sensor_msgs/Imu` on `[ros2] imu_topic` reaches the server's `imu` key (and, with a scan,
/// the mapper's gyro track); a wrong type hash, a cut body and a NaN rate are refused and
/// counted; nothing panics.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ros2_imu_reaches_the_imu_key_and_bad_ones_are_counted() {
    use egomap::server::ros2::names::IMU;
    let dir = tempfile::tempdir().unwrap();
    let ros2 = Ros2Config {
        imu_topic: Some("/imu/data".into()),
        ..Ros2Config::default()
    };
    let key = IMU.data_key(0, "/imu/data", Distro::Jazzy);
    assert!(key.ends_with(IMU.hash(Distro::Jazzy)), "{key}");
    let prefix = server_config("rosimu").key_prefix();
    let b = bridged(dir.path(), "rosimu", &ros2, key).await;
    for k in 0..10 {
        b.publisher
            .put(imu_cdr(0.005 * k as f64, 0.2))
            .await
            .unwrap();
    }
    let good = imu_cdr(1.0, 0.2);
    b.publisher
        .put(good[..good.len() - 5].to_vec())
        .await
        .unwrap();
    b.publisher.put(imu_cdr(1.0, f64::NAN)).await.unwrap();
    let humble = IMU.data_key(0, "/imu/data", Distro::Humble);
    b.session.put(humble, good).await.unwrap();
    let counters = b.bridge.counters.clone();
    let read = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    wait_until("every IMU sample is counted", || {
        read(&counters.forwarded) + counters.rejected() == 13
    })
    .await;
    assert_eq!(read(&counters.forwarded), 10);
    let status = wait_for_status(&b.client, |s| s.imu_received == 10).await;
    assert_eq!(status.ros2_rejected_cdr, 2, "{status:?}");
    assert_eq!(status.ros2_rejected_type_hash, 1);
    assert_eq!(status.imu_rejected, 0);
    // A scan takes the buffered samples to the mapper's gyro track.
    let scans = crate::server::scan_publisher(&b.session, &prefix).await;
    within(
        "put scan",
        scans.scan(&crate::server::room_scan(1), "sensor"),
    )
    .await
    .unwrap();
    let status = wait_for_status(&b.client, |s| s.scans_processed == 1).await;
    assert_eq!(status.imu_accepted, 10, "{status:?}");
    drop(b.bridge);
    b.running.stop().await;
}

mod laser;
mod router;
