//! The `egomap` binary as separate processes: `egomap serve` answering `egomap query`.

use std::process::{Child, Command, Stdio};

use super::*;

pub(super) const EGOMAP: &str = env!("CARGO_BIN_EXE_egomap");

/// Kills the child when the test ends, whatever happens.
pub(super) struct Reaper(pub(super) Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn query(endpoint: &str, args: &[&str]) -> std::process::Output {
    Command::new(EGOMAP)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "query",
            "--prefix",
            "egomap/proc",
            "--connect",
            endpoint,
            "--timeout",
            "20",
        ])
        .args(args)
        .output()
        .expect("run egomap query")
}

#[tokio::test(flavor = "multi_thread")]
async fn serve_and_query_as_separate_processes() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "proc");
    let child = Command::new(EGOMAP)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["serve", "--robot", "proc", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start egomap serve");
    let mut server = Reaper(child);

    let status = within(
        "egomap query status",
        tokio::task::spawn_blocking({
            let endpoint = endpoint.clone();
            move || query(&endpoint, &["status", "--json"])
        }),
    )
    .await
    .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&status.stdout).expect("JSON status");
    assert_eq!(json["robot"], "proc");
    assert_eq!(json["scans_processed"], 0);

    let bad = within(
        "egomap query with a bad box",
        tokio::task::spawn_blocking({
            let endpoint = endpoint.clone();
            move || query(&endpoint, &["box", "1", "0", "0", "0", "1", "1"])
        }),
    )
    .await
    .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("exceeds max"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );

    let nearest = within(
        "egomap query nearest",
        tokio::task::spawn_blocking({
            let endpoint = endpoint.clone();
            move || query(&endpoint, &["nearest", "1", "2", "-0.5"])
        }),
    )
    .await
    .unwrap();
    assert!(
        nearest.status.success(),
        "{}",
        String::from_utf8_lossy(&nearest.stderr)
    );
    assert!(String::from_utf8_lossy(&nearest.stdout).contains("no obstacle"));

    // SIGINT stops the server cleanly.
    let pid = server.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let exit = within(
        "server exits",
        tokio::task::spawn_blocking(move || {
            let code = server.0.wait();
            (code, server)
        }),
    )
    .await
    .unwrap();
    assert!(exit.0.unwrap().success());
}

/// Issue 18 items 7-8: `replay --publish` takes `--connect` like every other Zenoh verb, and
/// every scan it says it published reaches the server and is mapped or counted as dropped.
#[tokio::test(flavor = "multi_thread")]
async fn replay_publish_connects_where_it_is_told_and_every_scan_arrives() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("flight.mcap");
    let flight = egomap::sim::DatasetOptions {
        seconds: 3.0,
        ..egomap::sim::DatasetOptions::default()
    };
    egomap::app::write_sim_mcap(&recording, &flight, &Default::default()).unwrap();
    let endpoint = socket(dir.path(), "replay");
    let child = Command::new(EGOMAP)
        .current_dir(dir.path())
        .args(["serve", "--robot", "replay", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start egomap serve");
    let _server = Reaper(child);

    let published = within(
        "egomap replay --publish --connect",
        tokio::task::spawn_blocking({
            let endpoint = endpoint.clone();
            let recording = recording.clone();
            move || {
                Command::new(EGOMAP)
                    .args(["replay", "--publish", "--max-speed", "--prefix"])
                    .args(["egomap/replay", "--connect", &endpoint])
                    .arg(&recording)
                    .output()
                    .expect("run egomap replay")
            }
        }),
    )
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&published.stdout).into_owned();
    assert!(
        published.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&published.stderr)
    );
    let scans: u64 = (stdout.split_whitespace())
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("published N scans: {stdout}"));
    assert!(scans >= 5, "{stdout}");

    let (_session, client) = client(&endpoint, "egomap/replay").await;
    let mut status = client.status().await.expect("status");
    for _ in 0..200 {
        if status.scans_processed + status.scans_dropped >= scans {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
        status = client.status().await.expect("status");
    }
    // At full speed the server's scan queue (4) may overflow: then the oldest waiting scans are
    // dropped and counted, never lost silently.
    assert_eq!(status.scans_received, scans, "{stdout}{status:?}");
    assert_eq!(
        status.scans_processed + status.scans_dropped,
        scans,
        "{stdout}{status:?}"
    );
    assert!(status.scans_processed >= 2, "{status:?}");
}
