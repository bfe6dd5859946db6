//! `examples/python_client.py` against a server in this process, when `EGOMAP_PYTHON` names a
//! Python with `eclipse-zenoh` and `protobuf` (CI sets it; skipped with a notice otherwise).

use std::process::Command;

use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn python_client_example_talks_to_the_server() {
    let Some(python) = std::env::var_os("EGOMAP_PYTHON") else {
        eprintln!("SKIPPED: set EGOMAP_PYTHON to a Python with eclipse-zenoh and protobuf");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "py");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("py"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/py").await;
    let publisher = scan_publisher(&session, "egomap/py").await;
    let scan = egomap::wire::scan_to_proto(&room_scan(1), "sensor");
    within(
        "put scan",
        publisher.put(prost::Message::encode_to_vec(&scan)),
    )
    .await
    .unwrap();
    wait_for_status(&client, |s| s.scans_processed == 1).await;
    let expected = within("nearest", client.nearest([3.5, 0.0, 0.0], None))
        .await
        .unwrap()
        .result
        .unwrap();

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/python_client.py");
    let output = within(
        "python client",
        tokio::task::spawn_blocking(move || {
            Command::new(python)
                .args([
                    script,
                    "--connect",
                    &endpoint,
                    "--prefix",
                    "egomap/py",
                    "--point",
                    "3.5",
                    "0",
                    "0",
                ])
                .output()
                .expect("run python")
        }),
    )
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("robot=py scans_processed=1"), "{stdout}");
    assert!(
        stdout.contains(&format!("distance_m={:.6}", expected.distance_m)),
        "{stdout}"
    );
    assert!(stdout.contains("nearest batch: 2 results"), "{stdout}");
    assert!(stdout.contains("bad request rejected"), "{stdout}");
    drop(session);
    server.stop().await;
}
