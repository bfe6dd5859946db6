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

/// Issue 16: `query snapshot --out map.ply` writes the snapshot's occupied cells; `plyfile`
/// (not ours) reads every one of them back, at its centre, with its level and log-odds.
#[tokio::test(flavor = "multi_thread")]
async fn a_snapshot_exported_to_ply_reads_back_with_plyfile() {
    use egomap::io::map_export::{MapFormat, snapshot_points, write_map};
    use egomap::wire::proto;
    let Some(python) = std::env::var_os("EGOMAP_PYTHON") else {
        eprintln!("SKIPPED: set EGOMAP_PYTHON to a Python with plyfile");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "ply");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let server = Running::start(session, server_config("ply"), test_mapper());
    let (session, client) = client(&endpoint, "egomap/ply").await;
    let publisher = scan_publisher(&session, "egomap/ply").await;
    for seq in 1..=2 {
        within("put scan", publisher.scan(&room_scan(seq), "sensor"))
            .await
            .unwrap();
    }
    wait_for_status(&client, |s| s.scans_processed == 2).await;
    let request = proto::MapSnapshotRequest {
        content: proto::SnapshotContent::OccupiedCells as u32,
        ..Default::default()
    };
    let snapshot = within("snapshot", client.snapshot(&request)).await.unwrap();
    let path = dir.path().join("map.ply");
    let points = snapshot_points(&snapshot, false);
    write_map(&path, &points, MapFormat::Ply, "occupied cells").unwrap();
    let output = Command::new(python)
        .args([
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/read_ply.py"),
            path.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut read: Vec<[String; 5]> = stdout
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            [0, 1, 2, 3, 4].map(|i| v[i].to_owned())
        })
        .collect();
    let mut expected: Vec<[String; 5]> = Vec::new();
    for level in &snapshot.levels {
        for c in &level.occupied {
            let centre = c.center.unwrap();
            let f = |v: f64| format!("{:?}", f64::from(v as f32));
            expected.push([
                f(centre.x),
                f(centre.y),
                f(centre.z),
                format!("{:?}", f64::from(level.level)),
                format!("{:?}", f64::from(c.log_odds)),
            ]);
        }
    }
    assert!(expected.len() > 100, "{} cells", expected.len());
    read.sort();
    expected.sort();
    assert_eq!(read, expected);
    drop(session);
    server.stop().await;
}
