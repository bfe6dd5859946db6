//! Bad input: an error reply that names the problem, or a counted drop; the server keeps serving.

use egomap::server::Endpoint;
use egomap::server::client::ClientError;
use egomap::server::handlers::Request;
use egomap::wire::proto;
use prost::Message;

use super::*;

/// Asserts `result` is a server error of `code` whose message contains `needle`.
pub(super) fn assert_error<T: std::fmt::Debug>(
    result: Result<T, ClientError>,
    code: proto::ErrorCode,
    needle: &str,
) {
    match result {
        Err(ClientError::Server { code: got, message }) => {
            assert_eq!(got, code, "{message}");
            assert!(
                message.contains(needle),
                "`{message}` does not mention `{needle}`"
            );
        }
        other => panic!("expected a {code:?} error mentioning `{needle}`, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_scans_are_counted_and_the_server_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "bad-scans");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let config = ServerConfig {
        max_points_per_scan: 1000,
        ..server_config("bad")
    };
    let server = Running::start(session, config, test_mapper());
    let (session, client) = client(&endpoint, "egomap/bad").await;
    let scans = scan_publisher(&session, "egomap/bad").await;

    let nan_scan = proto::Scan {
        seq: 1,
        points_xyz: vec![1.0, f32::NAN, 0.0],
        ..Default::default()
    };
    let huge_scan = proto::Scan {
        seq: 2,
        points_xyz: vec![1.0; 3 * 1_000_001],
        ..Default::default()
    };
    let garbage = vec![0xff_u8, 0xff, 0xff, 0x01, 0x02];
    for payload in [nan_scan.encode_to_vec(), huge_scan.encode_to_vec(), garbage] {
        within("put a bad scan", scans.put(payload)).await.unwrap();
    }
    let status = wait_for_status(&client, |s| s.messages_malformed >= 3).await;
    assert_eq!(status.scans_received, 3);
    assert_eq!(status.scans_processed, 0);
    assert_eq!(status.state.unwrap_or_default().scans_integrated, 0);
    // Still serving.
    within(
        "nearest after bad scans",
        client.nearest([0.0, 0.0, 0.0], None),
    )
    .await
    .unwrap();
    drop(session);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_queries_get_error_replies_that_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "bad-queries");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("badq"), test_mapper());
    let (_session, client) = client(&endpoint, "egomap/badq").await;
    use proto::ErrorCode::*;

    for (params, needle) in [
        ("x=1;y=2", "missing parameter `z`"),
        ("x=1;y=two;z=0", "`y` = `two`"),
        ("x=1;y=2;z=0;radus=1", "`radus`"),
        ("x=1;y=2;z=0;radius=-1", "`radius`"),
    ] {
        let request = Request::params(params);
        let reply = client.ask::<proto::NearestReply>(Endpoint::Nearest, &request);
        assert_error(within(params, reply).await, InvalidArgument, needle);
    }

    let malformed = Request {
        payload: Some(vec![0xff, 0xff, 0xff, 0x01]),
        ..Request::default()
    };
    let reply = client.ask::<proto::NearestBatchReply>(Endpoint::Nearest, &malformed);
    assert_error(
        within("malformed payload", reply).await,
        Malformed,
        "NearestBatchRequest",
    );

    let absurd = client.boxed([-1e9, -1e9, -1e9], [1e9, 1e9, 1e9], None);
    assert_error(
        within("absurd box", absurd).await,
        TooLarge,
        "max_box_edge_m",
    );
    let inverted = client.boxed([1.0, 0.0, 0.0], [0.0, 1.0, 1.0], None);
    assert_error(
        within("inverted box", inverted).await,
        InvalidArgument,
        "exceeds max",
    );

    let million = proto::PathRequest {
        waypoints_xyz: vec![0.5; 3 * 1_000_000],
        radius_m: 0.3,
        unknown: 0,
    };
    assert_error(
        within("10^6 waypoints", client.path(&million)).await,
        TooLarge,
        "waypoints",
    );

    let zero_dir = client.ray([0.0; 3], [0.0; 3], 10.0, false);
    assert_error(
        within("zero ray direction", zero_dir).await,
        InvalidArgument,
        "non-zero",
    );

    // Still serving, and every error was counted.
    within(
        "nearest after bad queries",
        client.nearest([0.0, 0.0, 0.0], None),
    )
    .await
    .unwrap();
    let report = server.stop().await;
    assert!(report.status.queries_failed >= 8, "{:?}", report.status);
}
