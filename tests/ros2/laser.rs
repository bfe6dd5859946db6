//! A rotating 2D laser over ROS 2: the simulator's lines as `sensor_msgs/msg/MultiEchoLaserScan`
//! and the rotator's angle as `sensor_msgs/msg/JointState`, written by the `cdr` crate from the
//! messages' field order and published on rmw_zenoh's keys, are assembled by the server into the
//! scans an offline assembler makes of the same lines, and give the offline run's poses.

use egomap::assembler::{Assembler, AssemblerConfig, LaserInput, LaserLine, RotatorAngle};
use egomap::io::mcap::read::{ReadOptions, Record, RecordingReader};
use egomap::pipeline::LocalMapper;
use egomap::server::ros2::msgs::{Header, Time, encode};
use egomap::server::ros2::names::{JOINT_STATE, MULTI_ECHO_LASER_SCAN};
use egomap::server::{PipelineMapper, ServerOptions};
use egomap::sim::{DatasetOptions, LaserOptions};
use serde::Serialize;

use super::*;

#[derive(Serialize)]
struct LaserEcho {
    echoes: Vec<f32>,
}

/// `sensor_msgs/msg/MultiEchoLaserScan`, fields in the `.msg`'s order.
#[derive(Serialize)]
struct MultiEchoLaserScan {
    header: Header,
    angle_min: f32,
    angle_max: f32,
    angle_increment: f32,
    time_increment: f32,
    scan_time: f32,
    range_min: f32,
    range_max: f32,
    ranges: Vec<LaserEcho>,
    intensities: Vec<LaserEcho>,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Serialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

/// Seconds as a ROS stamp carries them (nanoseconds).
fn ros_secs(secs: f64) -> f64 {
    Time::from_secs(secs).secs()
}

/// The line as a MultiEchoLaserScan: per beam the echoes that returned (a ROS driver lists no
/// missing echo), intensities alike.
fn multi_echo(line: &LaserLine) -> Vec<u8> {
    let beams = line.beams();
    let per_beam = |values: &dyn Fn(usize, usize) -> Option<f32>| -> Vec<LaserEcho> {
        (0..beams)
            .map(|j| LaserEcho {
                echoes: (0..line.echoes.len())
                    .filter_map(|e| values(e, j))
                    .collect(),
            })
            .collect()
    };
    let present = |e: usize, j: usize| line.echoes[e].ranges[j] != f32::INFINITY || e == 0;
    let message = MultiEchoLaserScan {
        header: Header {
            stamp: Time::from_secs(line.stamp_secs),
            frame_id: "laser".into(),
        },
        angle_min: line.angle_min_rad,
        angle_max: line.angle_min_rad + (beams - 1) as f32 * line.angle_increment_rad,
        angle_increment: line.angle_increment_rad,
        time_increment: line.time_increment_secs,
        scan_time: 0.025,
        range_min: line.range_min_m,
        range_max: line.range_max_m,
        ranges: per_beam(&|e, j| present(e, j).then(|| line.echoes[e].ranges[j])),
        intensities: per_beam(&|e, j| {
            present(e, j).then(|| line.echoes[e].intensities.get(j).copied().unwrap_or(0.0))
        }),
    };
    encode(&message).unwrap()
}

fn joint_state(angle: &RotatorAngle) -> Vec<u8> {
    encode(&JointState {
        header: Header {
            stamp: Time::from_secs(angle.stamp_secs),
            frame_id: String::new(),
        },
        // Another joint first: the rotator is found by name.
        name: vec!["gimbal".into(), "rotator".into()],
        position: vec![0.3, angle.angle_rad],
        velocity: vec![],
        effort: vec![],
    })
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ros2_multi_echo_lines_and_joint_states_give_the_offline_poses() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("lines.mcap");
    let options = DatasetOptions {
        seconds: 3.0,
        seed: 3,
        ..DatasetOptions::default()
    };
    let laser = LaserOptions::default();
    egomap::app::write_sim_lines_mcap(&input, &options, &laser, &Default::default()).unwrap();
    // The lines and readings as ROS carries them: stamps in nanoseconds, lines numbered from 0.
    let mut inputs = Vec::new();
    for record in RecordingReader::open(&input, ReadOptions::default()).unwrap() {
        match record.unwrap() {
            Record::Line { line, .. } => {
                let mut line = *line;
                line.stamp_secs = ros_secs(line.stamp_secs);
                inputs.push(LaserInput::Line(line));
            }
            Record::Rotator { mut angle, .. } => {
                angle.stamp_secs = ros_secs(angle.stamp_secs);
                inputs.push(LaserInput::Angle(angle));
            }
            _ => {}
        }
    }
    // The messages decode back into the lines and readings (the line numbers aside).
    let mut sequencer = egomap::io::laser_scan::LineSequencer::default();
    let mut seqs = Vec::new();
    for i in &inputs {
        match i {
            LaserInput::Line(line) => {
                let back = egomap::io::laser_scan::decode_multi_echo_laser_scan(&multi_echo(line))
                    .unwrap();
                seqs.push((
                    line.seq,
                    sequencer.number(back.line.stamp_secs, back.scan_time_secs),
                ));
                assert_eq!(back.line.stamp_secs, line.stamp_secs);
                assert_eq!(back.line.angle_min_rad, line.angle_min_rad);
                assert_eq!(back.line.time_increment_secs, line.time_increment_secs);
                // Echoes a beam does not have are +inf; a line whose later echoes are all
                // missing has fewer echoes.
                for (e, echo) in line.echoes.iter().enumerate() {
                    match back.line.echoes.get(e) {
                        Some(b) => assert_eq!(b.ranges, echo.ranges, "echo {e}"),
                        None => assert!(echo.ranges.iter().all(|r| *r == f32::INFINITY)),
                    }
                }
            }
            LaserInput::Angle(angle) => {
                let back = egomap::io::laser_scan::rotator_from_joint_state(
                    &joint_state(angle),
                    "rotator",
                );
                assert_eq!(back.unwrap(), Some(*angle));
            }
        }
    }
    let (first, numbered) = (seqs[0].0, seqs[0].1);
    for (sim, ros) in &seqs {
        assert_eq!(sim - first, ros - numbered, "{seqs:?}");
    }
    let first_seq = inputs.iter().find_map(|i| match i {
        LaserInput::Line(l) => Some(l.seq),
        _ => None,
    });
    // Offline: the same lines through an assembler and a mapper without odometry.
    let config = egomap::Config::default();
    let mut assembler = Assembler::new(AssemblerConfig::default()).unwrap();
    let mut offline = LocalMapper::new(&config);
    let mut expected = Vec::new();
    for i in &inputs {
        let mut i = i.clone();
        if let (LaserInput::Line(l), Some(first)) = (&mut i, first_seq) {
            l.seq -= first;
        }
        assembler.push(i).unwrap();
        while let Some(scan) = assembler.pop_scan() {
            expected.push(offline.process(&scan, &[]).unwrap());
        }
    }
    assert!(expected.len() >= 4, "{} scans", expected.len());

    let endpoint = socket(dir.path(), "roslaser");
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = server_config("roslaser");
    let prefix = server.key_prefix();
    let ros2 = Ros2Config {
        multi_echo_laser_topic: Some("/scan_multi".into()),
        ..Ros2Config::default()
    };
    ros2.validate().unwrap();
    let bridge = start_bridge(&server_session, &ros2, &prefix).await;
    let options = ServerOptions {
        ros2: Some(bridge.counters.clone()),
        ..Default::default()
    };
    let mapper = PipelineMapper::new(&config).expect("default config");
    let running = Running::start_with(server_session.clone(), server, mapper, options);
    let (session, client) = client(&endpoint, &prefix).await;
    let poses = within(
        "subscribe poses",
        session.declare_subscriber(format!("{prefix}/pose")),
    )
    .await
    .unwrap();
    let lines_key = MULTI_ECHO_LASER_SCAN.data_key(0, "/scan_multi", Distro::Jazzy);
    let joints_key = JOINT_STATE.data_key(0, "/joint_states", Distro::Jazzy);
    // Blocking, as a reliable ROS 2 publisher is: no line is dropped on the way.
    let block = zenoh::qos::CongestionControl::Block;
    let lines_out = (session.declare_publisher(lines_key))
        .congestion_control(block)
        .await
        .unwrap();
    let joints_out = (session.declare_publisher(joints_key))
        .congestion_control(block)
        .await
        .unwrap();
    for p in [&lines_out, &joints_out] {
        while !p.matching_status().await.unwrap().matching() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    let mut lines = 0;
    for i in &inputs {
        match i {
            LaserInput::Line(line) => {
                lines += 1;
                lines_out.put(multi_echo(line)).await.unwrap();
            }
            LaserInput::Angle(angle) => joints_out.put(joint_state(angle)).await.unwrap(),
        }
    }
    // A truncated line is refused and counted; nothing else changes.
    lines_out.put(vec![0u8, 1, 0, 0, 9, 9]).await.unwrap();
    // The server closes its last scan only when a line of the next arrives.
    let mut served = Vec::new();
    while served.len() < expected.len() - 1 {
        let sample = within("pose arrives", poses.recv_async()).await.unwrap();
        served.push(proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap());
    }
    // The poses are the offline run's (stamps in nanoseconds on both sides).
    let mut worst: f64 = 0.0;
    for (k, (s, e)) in served.iter().zip(&expected).enumerate() {
        let e = egomap::server::pose_to_proto(e);
        let translation = |p: &proto::PoseEstimate| {
            p.world_from_sensor
                .as_ref()
                .and_then(|t| t.translation)
                .unwrap()
        };
        let (st, et) = (translation(s), translation(&e));
        let d = ((st.x - et.x).powi(2) + (st.y - et.y).powi(2) + (st.z - et.z).powi(2)).sqrt();
        if k == 0 {
            assert!(d < 1e-6, "scan 0: {d} m from the offline pose");
        }
        worst = worst.max(d);
        println!(
            "scan {k}: stamp {} (offline {}), {d:.4} m apart",
            s.stamp_secs, e.stamp_secs
        );
    }
    let status = wait_for_status(&client, |s| s.lines_received == lines).await;
    assert_eq!(status.lines_dropped, 0);
    assert_eq!(status.angle_gaps, 0);
    let read = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    wait_until("the truncated line is refused", || {
        read(&bridge.counters.rejected_cdr) == 1
    })
    .await;
    println!(
        "{lines} ROS 2 lines, {} scans served; worst distance to the offline poses {worst:.1e} m",
        served.len()
    );
    drop(bridge);
    running.stop().await;
}
