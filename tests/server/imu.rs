//! IMU samples on `egomap/<robot>/imu` (issue 12 item 4): scans without odometry and the IMU's
//! samples, published to a server running the registration pipeline, give the very poses the
//! library computes from the same samples; malformed, NaN and out-of-order samples and a gap of
//! the stream are counted in `status`, never reach the map, and the poses stay the same.

use egomap::pipeline::LocalMapper;
use egomap::scan::ImuSample;
use egomap::sim::{ImuModel, dataset_imu};
use egomap::wire::{self, proto};
use prost::Message;

use super::*;

/// The pipeline configured for `model`'s mount.
fn imu_config(model: &ImuModel) -> egomap::Config {
    let mut config = egomap::Config::default();
    let mount = egomap::pipeline::ImuMount::of(&model.sensor_from_imu);
    config.pipeline.imu.set_mount(&mount);
    config
}

#[tokio::test(flavor = "multi_thread")]
async fn served_imu_and_scans_without_odometry_give_the_librarys_poses_and_bad_samples_are_counted()
{
    let sim = indoor_flight(3);
    let frames: Vec<_> = sim.frames(4.0).collect();
    assert!(frames.len() >= 6, "{} frames", frames.len());
    let model = dataset_imu();
    let samples = model.samples(sim.trajectory(), 0.0, 4.5, 3);
    let config = imu_config(&model);

    let dir = tempfile::tempdir().unwrap();
    let (server, session, client, poses) = served_pipeline(dir.path(), "imu", "imu", &config).await;
    let publisher = scan_publisher(&session, "egomap/imu").await;

    let mut offline = LocalMapper::new(&config);
    let (mut fed, mut sent_valid, mut rejected, mut out_of_order) = (0, 0u64, 0u64, 0u64);
    for (k, frame) in frames.iter().enumerate() {
        let until = frames
            .get(k + 1)
            .map_or(f64::INFINITY, |f| f.scan.stamp_secs);
        let upto = fed + samples[fed..].partition_point(|s| s.stamp_secs <= until);
        let mut batch: Vec<ImuSample> = samples[fed..upto].to_vec();
        fed = upto;
        if k == 2 {
            // Bad input before scan 2: bytes that are no message, a NaN rate, a covariance of
            // 4 values, and one sample from the past (valid, so the track refuses it).
            let good = wire::imu_to_proto(&batch[0], "imu");
            let mut nan = good.clone();
            nan.angular_velocity.as_mut().unwrap().x = f64::NAN;
            let short = proto::ImuSample {
                angular_velocity_covariance: vec![0.0; 4],
                ..good
            };
            for payload in [vec![0xff; 9], nan.encode_to_vec(), short.encode_to_vec()] {
                within("put bad imu", publisher.put_imu(payload))
                    .await
                    .unwrap();
                rejected += 1;
            }
            batch.insert(3, samples[0]);
            out_of_order += 1;
        }
        if k == 4 {
            // A gap of the whole scan: the track restarts, the scan is predicted without it.
            batch.clear();
        }
        for sample in &batch {
            within("put imu", publisher.imu(sample, "imu"))
                .await
                .unwrap();
        }
        sent_valid += batch.len() as u64;
        within("put scan", publisher.scan(&frame.scan, "sensor"))
            .await
            .unwrap();
        let sample = within("pose arrives", poses.recv_async()).await.unwrap();
        let served = proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap();
        offline.add_imu(&batch);
        let expected = offline.process(&frame.scan, &[]).expect("offline pipeline");
        assert_served_pose(served, &expected, &format!("scan {k}"));
    }
    let report = offline.imu_report();
    assert_eq!(report.out_of_order, out_of_order);
    assert!(report.gaps >= 1, "{report:?}");
    let status = wait_for_status(&client, |s| s.scans_processed == frames.len() as u64).await;
    assert_eq!(status.imu_received, sent_valid + rejected);
    assert_eq!(status.imu_rejected, rejected);
    assert_eq!(status.messages_malformed, rejected);
    assert_eq!(status.imu_dropped, 0);
    assert_eq!(status.imu_accepted, report.accepted);
    assert_eq!(status.imu_out_of_order, out_of_order);
    assert_eq!(status.imu_gaps, report.gaps);
    assert_eq!(status.scans_failed, 0);
    // The map the server holds is the library's: the same number of scans integrated.
    assert_eq!(
        status.state.as_ref().map(|s| s.scans_integrated),
        Some(frames.len() as u64)
    );
    drop(session);
    server.stop().await;
}

/// `serve` with `[recording]` records the IMU samples it receives (`/egomap/imu`) and the
/// configured mount (the `egomap.imu` metadata record), so `egomap run` on the recording uses
/// the IMU as the server did.
#[cfg(feature = "mcap")]
#[tokio::test(flavor = "multi_thread")]
async fn serve_records_the_imu_samples_it_receives_and_its_mount() {
    use egomap::io::mcap::read::{ReadOptions, leading_metadata, read_recording};

    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "imu-serve");
    let recording = dir.path().join("serve.mcap");
    let mut config = imu_config(&dataset_imu());
    config.server = server_config("imurec");
    config.recording.path = Some(recording.display().to_string());
    let mount = config.pipeline.imu.mount();
    let prefix = config.server.key_prefix();
    let server_session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let (stop, served) = crate::server::spawn_serve(server_session, config);
    let (session, client) = client(&endpoint, &prefix).await;
    let publisher = scan_publisher(&session, &prefix).await;
    // The recorder subscribes on its own task, started with the server: give it time.
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    let sent: Vec<ImuSample> = (0..20)
        .map(|k| ImuSample {
            stamp_secs: 0.005 * f64::from(k),
            angular_velocity: nalgebra::Vector3::new(0.0, 0.0, 0.1 + 1e-3 * f64::from(k)),
            linear_acceleration: nalgebra::Vector3::new(0.0, 0.0, 9.81),
        })
        .collect();
    for s in &sent {
        within("put imu", publisher.imu(s, "imu")).await.unwrap();
    }
    within("put scan", publisher.scan(&room_scan(1), "sensor"))
        .await
        .unwrap();
    let status = wait_for_status(&client, |s| s.scans_processed == 1).await;
    assert_eq!((status.imu_received, status.imu_accepted), (20, 20));
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    stop.send(()).unwrap();
    let report = within("serve stops", served)
        .await
        .expect("serve task")
        .expect("serve result");
    assert!(report.recording.is_some());
    let read = read_recording(&recording, ReadOptions::default()).unwrap();
    assert_eq!(read.imu, sent);
    let metadata = leading_metadata(&recording).unwrap();
    assert_eq!(egomap::app::imu_mount_of(&metadata).unwrap(), Some(mount));
    session.close().await.unwrap();
}
