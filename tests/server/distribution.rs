//! Distribution: a Zenoh router between two servers of different robots and a monitoring client
//! that subscribes to `egomap/*/pose` and queries each robot.

use std::collections::BTreeSet;

use egomap::wire::{self, proto};
use prost::Message;

use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn a_router_connects_two_robots_and_a_monitor() {
    let dir = tempfile::tempdir().unwrap();
    let router_endpoint = socket(dir.path(), "router");
    let router = open(zenoh_config("router", &[router_endpoint.as_str()], &[])).await;
    let connect = [router_endpoint.as_str()];
    let mut servers = Vec::new();
    for robot in ["alpha", "beta"] {
        let session = open(zenoh_config("client", &[], &connect)).await;
        servers.push(Running::start(session, server_config(robot), test_mapper()));
    }
    let monitor = open(zenoh_config("client", &[], &connect)).await;
    let poses = within(
        "subscribe egomap/*/pose",
        monitor.declare_subscriber("egomap/*/pose"),
    )
    .await
    .unwrap();
    let mut clients = Vec::new();
    for robot in ["alpha", "beta"] {
        let client = within(
            "client",
            Client::new(&monitor, &format!("egomap/{robot}"), TIMEOUT),
        )
        .await
        .unwrap();
        within("robot appears", client.wait_for_server(TIMEOUT))
            .await
            .unwrap();
        clients.push(client);
    }

    // Each robot gets a different scan: alpha one scan, beta two.
    for (robot, count) in [("alpha", 1_u64), ("beta", 2)] {
        let publisher = scan_publisher(&monitor, &format!("egomap/{robot}")).await;
        for seq in 1..=count {
            let msg = wire::scan_to_proto(&room_scan(seq), "sensor");
            within("put scan", publisher.put(msg.encode_to_vec()))
                .await
                .unwrap();
        }
    }
    let mut seen = BTreeSet::new();
    while seen.len() < 3 {
        let sample = within("pose via the router", poses.recv_async())
            .await
            .unwrap();
        let pose = proto::PoseEstimate::decode(&*sample.payload().to_bytes()).unwrap();
        seen.insert((sample.key_expr().as_str().to_owned(), pose.scan_seq));
    }
    let expected: BTreeSet<_> = [
        ("egomap/alpha/pose", 1),
        ("egomap/beta/pose", 1),
        ("egomap/beta/pose", 2),
    ]
    .into_iter()
    .map(|(k, s)| (k.to_owned(), s))
    .collect();
    assert_eq!(seen, expected);

    for (client, (robot, scans)) in clients.iter().zip([("alpha", 1), ("beta", 2)]) {
        let status = within("status via the router", client.status())
            .await
            .unwrap();
        assert_eq!(status.robot, robot);
        assert_eq!(status.state.unwrap().scans_integrated, scans);
        let nearest = within(
            "nearest via the router",
            client.nearest([3.5, 0.0, 0.0], Some(1.0)),
        )
        .await
        .unwrap();
        assert!(nearest.result.unwrap().found);
        assert_eq!(nearest.state.unwrap().scans_integrated, scans);
    }
    drop(clients);
    for server in servers {
        server.stop().await;
    }
    drop(monitor);
    drop(router);
}
