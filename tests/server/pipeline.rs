//! Simulated scans and odometry published to a server running the registration pipeline give
//! the very poses the offline pipeline computes from the same input (to the bit).

use egomap::pipeline::LocalMapper;
use egomap::wire::{self, proto};
use prost::Message;

use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn served_poses_equal_the_offline_pipeline_to_the_bit() {
    let sim = indoor_flight(7);
    let frames: Vec<_> = sim.frames(2.0).collect();
    assert!(frames.len() >= 3, "{} frames", frames.len());
    let config = egomap::Config::default();

    let dir = tempfile::tempdir().unwrap();
    let (server, session, client, poses) =
        served_pipeline(dir.path(), "pipeline", "sim", &config).await;
    let odom = within(
        "odom publisher",
        session
            .declare_publisher("egomap/sim/odom")
            .congestion_control(zenoh::qos::CongestionControl::Block),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/sim").await;

    let mut offline = LocalMapper::new(&config);
    for frame in &frames {
        for sample in &frame.odom {
            let msg = proto::OdometrySample::from(sample);
            within("put odom", odom.put(msg.encode_to_vec()))
                .await
                .unwrap();
        }
        let msg = wire::scan_to_proto(&frame.scan, "sensor");
        within("put scan", scans.put(msg.encode_to_vec()))
            .await
            .unwrap();
        let sample = within("pose arrives", poses.recv_async()).await.unwrap();
        let served = proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap();
        let expected = offline
            .process(&frame.scan, &frame.odom)
            .expect("offline pipeline");
        assert_served_pose(served, &expected, &format!("scan {}", frame.scan.seq));
    }
    let status = within("status", client.status()).await.unwrap();
    assert_eq!(status.scans_processed, frames.len() as u64);
    assert_eq!(
        status.odom_received,
        frames.iter().map(|f| f.odom.len() as u64).sum::<u64>()
    );
    drop(session);
    server.stop().await;
}
