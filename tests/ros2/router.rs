//! The acceptance test of the ROS 2 node: a Zenoh router on 127.0.0.1 (a router-mode session of
//! this test, like `rmw_zenohd`), `egomap serve` (the binary, from an empty folder, no config
//! file but its `[ros2]` one, so it picks the built-in `ros2.json5`) joins it, and an
//! independent ROS 2 client (`tests/python/ros2_client.py`: eclipse-zenoh + rosbags) sees its
//! liveliness tokens, publishes PointCloud2 through the router and receives Odometry and TF for
//! every scan, with the pose equal to egomap's own `pose` message.

use std::collections::HashMap;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use egomap::wire::proto;
use prost::Message;

use crate::server::open;

/// Kills the child when the test ends, whatever happens.
struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A free TCP port on 127.0.0.1 (bound and released; the router takes it at once).
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

fn router_config(endpoint: &str) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).unwrap();
    set(&mut config, "mode", r#""router""#);
    set(
        &mut config,
        "listen/endpoints",
        &format!(r#"["{endpoint}"]"#),
    );
    set(&mut config, "scouting/multicast/enabled", "false");
    config
}

fn peer_of(endpoint: &str) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).unwrap();
    set(&mut config, "mode", r#""client""#);
    set(
        &mut config,
        "connect/endpoints",
        &format!(r#"["{endpoint}"]"#),
    );
    set(&mut config, "scouting/multicast/enabled", "false");
    config
}

const SCANS: usize = 10;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_joins_a_router_and_a_ros2_client_gets_odometry_and_tf_per_scan() {
    let Some(python) = std::env::var_os("EGOMAP_PYTHON") else {
        eprintln!("SKIPPED: set EGOMAP_PYTHON to a Python with eclipse-zenoh and rosbags");
        return;
    };
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let _router = open(router_config(&endpoint)).await;
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("robot.toml"),
        "[server]\nrobot = \"rosbot\"\n\n[ros2]\npointcloud_topic = \"/ouster/points\"\n",
    )
    .unwrap();
    let log = std::fs::File::create(dir.path().join("serve.log")).unwrap();
    let _serve = Reaper(
        Command::new(env!("CARGO_BIN_EXE_egomap"))
            .current_dir(dir.path())
            .env_remove("ZENOH_CONFIG")
            .args(["serve", "--config", "robot.toml", "--connect", &endpoint])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start egomap serve"),
    );
    // egomap's own poses, seen through the router.
    let watcher = open(peer_of(&endpoint)).await;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _poses = watcher
        .declare_subscriber("egomap/rosbot/pose")
        .callback(move |s| {
            let _ = tx.send(proto::PoseEstimate::decode(&*s.payload().to_bytes()).unwrap());
        })
        .await
        .unwrap();
    let out = dir.path().join("client.json");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/ros2_client.py");
    let args = [
        script.to_string(),
        "--connect".into(),
        endpoint.clone(),
        "--scans".into(),
        SCANS.to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    // The client bounds its own waits (20 s for the tokens, 20 s for the replies).
    let client = tokio::task::spawn_blocking(move || Command::new(python).args(args).output());
    let output = tokio::time::timeout(Duration::from_secs(120), client)
        .await
        .expect("the ROS 2 client ends within its own limits")
        .unwrap()
        .expect("run python");
    let log = std::fs::read_to_string(dir.path().join("serve.log")).unwrap_or_default();
    assert!(
        output.status.success(),
        "{}\n{}\nserve: {log}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(result["errors"], serde_json::json!([]), "serve: {log}");
    // The real Jazzy hashes, as rosbags computes them, are egomap's.
    for ty in egomap::server::ros2::names::ALL_TYPES {
        let hash = ty.hash(egomap::server::ros2::names::Distro::Jazzy);
        assert_eq!(result["hashes"][ty.name], hash, "{}", ty.name);
    }
    let mut poses = HashMap::new();
    tokio::time::sleep(Duration::from_millis(200)).await;
    while let Ok(pose) = rx.try_recv() {
        poses.insert((pose.stamp_secs * 1e6).round() as i64, pose);
    }
    let odometry = result["odometry"].as_array().unwrap();
    let tf = result["tf"].as_array().unwrap();
    println!(
        "{SCANS} scans: {} poses, {} Odometry, {} TF received; tokens {:?}",
        poses.len(),
        odometry.len(),
        tf.len(),
        result["tokens"]
    );
    // Scans the server drops (full queue) or refuses get no pose: every pose, and only a pose,
    // gets an Odometry and a TF.
    assert!(!poses.is_empty(), "serve: {log}");
    assert_eq!(
        odometry.len(),
        poses.len(),
        "one Odometry per pose; serve: {log}"
    );
    assert_eq!(tf.len(), poses.len(), "one TF per pose");
    for (i, odom) in odometry.iter().enumerate() {
        assert_eq!(odom["seq"], (i + 1) as u64, "sequence numbers count from 1");
        // The room scans were taken 5 cm apart, 0.1 s apart from t = 100 s.
        let stamp = odom["stamp"].as_f64().unwrap();
        let x = odom["pose"][0].as_f64().unwrap();
        assert!((x - (stamp - 100.0) * 0.5).abs() < 0.05, "x {x} at {stamp}");
        assert_eq!(odom["frame_id"], "odom");
        assert_eq!(odom["child_frame_id"], "base_link");
        let stamp = odom["stamp"].as_f64().unwrap();
        let pose = &poses[&((stamp * 1e6).round() as i64)];
        let p = pose.world_from_sensor.as_ref().unwrap();
        let (t, q) = (p.translation.unwrap(), p.rotation.unwrap());
        let expected = [t.x, t.y, t.z, q.x, q.y, q.z, q.w];
        let got: Vec<f64> = (odom["pose"].as_array().unwrap().iter())
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 1e-9, "scan {i}: {got:?} vs {expected:?}");
        }
    }
    assert_eq!(
        tf[0],
        serde_json::json!([["odom", "base_link"], ["base_link", "sensor"]])
    );
    assert!(result["tokens"].as_array().unwrap().len() >= 4);
}
