//! A rotating 2D laser's lines and rotator readings published to a server running the
//! registration pipeline give the very poses the offline run computes from the same lines
//! (issue 14).

use egomap::app::McapScans;
use egomap::assembler::{Assembler, AssemblerConfig, LaserInput};
use egomap::io::mcap::read::{ReadOptions, Record, RecordingReader};
use egomap::pipeline::LocalMapper;
use egomap::server::client::LaserPublisher;
use egomap::server::{Keys, pose_to_proto};
use egomap::sim::{DatasetOptions, LaserOptions};
use egomap::wire::proto;
use prost::Message;

use super::*;

fn without_timings(mut pose: proto::PoseEstimate) -> proto::PoseEstimate {
    pose.timings = None;
    pose
}

#[tokio::test(flavor = "multi_thread")]
async fn served_lines_give_the_offline_runs_poses_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("lines.mcap");
    let options = DatasetOptions {
        seconds: 3.0,
        seed: 7,
        ..DatasetOptions::default()
    };
    let rotator = LaserOptions {
        angle_jitter_secs: 0.005,
        ..LaserOptions::default()
    };
    egomap::app::write_sim_lines_mcap(&input, &options, &rotator, &Default::default()).unwrap();
    let config = egomap::Config::default();
    let mut offline = LocalMapper::new(&config);
    let expected: Vec<proto::PoseEstimate> = McapScans::open(&input, ReadOptions::default())
        .unwrap()
        .map(|i| {
            let i = i.unwrap();
            pose_to_proto(&offline.process(&i.scan, &i.odom).unwrap())
        })
        .collect();
    assert_eq!(expected.len(), 6);

    let (server, session, client, poses) =
        served_pipeline(dir.path(), "lines", "mav", &config).await;
    let keys = Keys::new("egomap/mav");
    let odom = scan_publisher(&session, "egomap/mav").await;
    let laser = within(
        "laser publisher",
        LaserPublisher::declare(&session, &keys, TIMEOUT),
    )
    .await
    .unwrap();
    // A mirror of the server's assembler says when a scan was closed; no odometry goes out
    // before its pose is back, so each scan gets the same odometry as offline.
    let mut mirror = Assembler::new(AssemblerConfig::default()).unwrap();
    let (mut closed, mut served, mut lines) = (0, Vec::new(), 0);
    for record in RecordingReader::open(&input, ReadOptions::default()).unwrap() {
        let input = match record.unwrap() {
            Record::Odometry { sample, .. } => {
                while served.len() < closed {
                    let sample = within("pose arrives", poses.recv_async()).await.unwrap();
                    served
                        .push(proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap());
                }
                within("put odom", odom.odom(&sample)).await.unwrap();
                continue;
            }
            Record::Line { line, .. } => LaserInput::Line(*line),
            Record::Rotator { angle, .. } => LaserInput::Angle(angle),
            _ => continue,
        };
        lines += u64::from(matches!(input, LaserInput::Line(_)));
        within("put input", laser.input(&input, "laser"))
            .await
            .unwrap();
        mirror.push(input).unwrap();
        closed += std::iter::from_fn(|| mirror.pop_scan()).count();
    }
    while served.len() < closed {
        let sample = within("pose arrives", poses.recv_async()).await.unwrap();
        served.push(proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap());
    }
    // The server closes the last scan only when a line of the next arrives; offline it is
    // closed at the end of the file.
    assert_eq!(closed, expected.len() - 1);
    for (i, (s, e)) in served.into_iter().zip(expected).enumerate() {
        let (s, e) = (without_timings(s), without_timings(e));
        assert_eq!(
            s.encode_to_vec(),
            e.encode_to_vec(),
            "scan {i}: {s:?} vs {e:?}"
        );
    }
    let status = wait_for_status(&client, |s| s.lines_received == lines).await;
    assert_eq!(status.lines_dropped, 0);
    assert_eq!(status.angle_gaps, 0);
    assert_eq!(status.scans_processed, closed as u64);
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_lines_over_zenoh_are_counted_and_the_server_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "bad-lines");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("bad"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/bad").await;
    let keys = Keys::new("egomap/bad");
    let laser = within(
        "laser publisher",
        LaserPublisher::declare(&session, &keys, TIMEOUT),
    )
    .await
    .unwrap();
    // Not protobuf; an empty line; a line whose echoes disagree in length; a NaN reading.
    within("garbage", laser.put_line(vec![0xff; 7]))
        .await
        .unwrap();
    let empty = proto::LaserLine {
        stamp_secs: 1.0,
        ..Default::default()
    };
    within("empty", laser.put_line(empty.encode_to_vec()))
        .await
        .unwrap();
    let uneven = proto::LaserLine {
        stamp_secs: 1.0,
        angle_increment: 0.01,
        range_max: 30.0,
        echoes: vec![
            proto::LaserEcho {
                ranges: vec![1.0; 10],
                intensities: Vec::new(),
            },
            proto::LaserEcho {
                ranges: vec![1.0; 9],
                intensities: Vec::new(),
            },
        ],
        ..Default::default()
    };
    within("uneven", laser.put_line(uneven.encode_to_vec()))
        .await
        .unwrap();
    let nan = proto::RotatorAngle {
        stamp_secs: 1.0,
        angle: f64::NAN,
        ..Default::default()
    };
    within("nan", laser.put_rotator(nan.encode_to_vec()))
        .await
        .unwrap();
    let status = wait_for_status(&client, |s| s.messages_malformed == 4).await;
    assert_eq!(status.lines_received, 3);
    assert_eq!(status.lines_dropped, 3);
    assert_eq!(status.scans_received, 0);
    drop(session);
    server.stop().await;
}
