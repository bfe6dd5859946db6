//! Transport security and access control with the shipped `config/zenoh/secure-*.json5`: mutual
//! TLS with certificates made here (rcgen: a CA, the server, one client per role), and the ACL
//! that lets only a `lidar` publish scans, a `viewer` read the map and an `operator` control it.

use std::path::{Path, PathBuf};
use std::time::Duration;

use egomap::server::client::{Client, ClientError};
use egomap::wire::proto;
use prost::Message;
use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};

use crate::server::{Running, TIMEOUT, room_scan, server_config, test_mapper, within};

const PREFIX: &str = "egomap/robot";

/// A CA and the files of the certificates it signed, in a temp dir.
struct Pki {
    dir: tempfile::TempDir,
    issuer: Issuer<'static, KeyPair>,
}

impl Pki {
    fn new() -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let issuer = ca(&dir.path().join("ca.pem"), "egomap test CA");
        Self { dir, issuer }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `<name>.pem` and `<name>-key.pem`, with the common name `cn`, signed by this CA.
    fn issue(&self, name: &str, cn: &str) -> (PathBuf, PathBuf) {
        let mut params = CertificateParams::new(vec!["localhost".into(), "127.0.0.1".into()])
            .expect("certificate params");
        params.distinguished_name.push(DnType::CommonName, cn);
        let key = KeyPair::generate().expect("key");
        let cert = params.signed_by(&key, &self.issuer).expect("sign");
        let (cert_path, key_path) = (
            self.path(&format!("{name}.pem")),
            self.path(&format!("{name}-key.pem")),
        );
        std::fs::write(&cert_path, cert.pem()).expect("write cert");
        std::fs::write(&key_path, key.serialize_pem()).expect("write key");
        (cert_path, key_path)
    }
}

/// A self-signed CA certificate written to `path`, and its issuer.
fn ca(path: &Path, cn: &str) -> Issuer<'static, KeyPair> {
    let mut params = CertificateParams::new(Vec::<String>::new()).expect("ca params");
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.distinguished_name.push(DnType::CommonName, cn);
    let key = KeyPair::generate().expect("ca key");
    let cert = params.self_signed(&key).expect("self-signed ca");
    std::fs::write(path, cert.pem()).expect("write ca");
    Issuer::new(params, key)
}

fn shipped(name: &str) -> zenoh::Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/zenoh")
        .join(name);
    zenoh::Config::from_file(&path).expect("the shipped secure config parses")
}

fn set(config: &mut zenoh::Config, key: &str, value: &serde_json::Value) {
    config
        .insert_json5(key, &value.to_string())
        .unwrap_or_else(|e| panic!("{key}: {e}"));
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    listener.local_addr().expect("addr").port()
}

fn server_zenoh(pki: &Pki, port: u16) -> zenoh::Config {
    let (cert, key) = pki.issue("server", "egomap-server");
    let mut config = shipped("secure-server.json5");
    set(
        &mut config,
        "listen/endpoints",
        &serde_json::json!([format!("tls/127.0.0.1:{port}")]),
    );
    set(
        &mut config,
        "transport/link/tls/root_ca_certificate",
        &pki.path("ca.pem").to_str().into(),
    );
    set(
        &mut config,
        "transport/link/tls/listen_certificate",
        &cert.to_str().into(),
    );
    set(
        &mut config,
        "transport/link/tls/listen_private_key",
        &key.to_str().into(),
    );
    config
}

/// The shipped client config for `port`, trusting `ca`, presenting `identity` (cert, key) if any.
fn client_zenoh(ca: &Path, port: u16, identity: Option<(PathBuf, PathBuf)>) -> zenoh::Config {
    let mut config = shipped("secure-client.json5");
    set(
        &mut config,
        "connect/endpoints",
        &serde_json::json!([format!("tls/localhost:{port}")]),
    );
    set(
        &mut config,
        "transport/link/tls/root_ca_certificate",
        &ca.to_str().into(),
    );
    match identity {
        Some((cert, key)) => {
            set(
                &mut config,
                "transport/link/tls/connect_certificate",
                &cert.to_str().into(),
            );
            set(
                &mut config,
                "transport/link/tls/connect_private_key",
                &key.to_str().into(),
            );
        }
        None => {
            set(
                &mut config,
                "transport/link/tls/connect_certificate",
                &serde_json::Value::Null,
            );
            set(
                &mut config,
                "transport/link/tls/connect_private_key",
                &serde_json::Value::Null,
            );
        }
    }
    config
}

async fn session_as(pki: &Pki, port: u16, role: &str) -> zenoh::Session {
    let identity = pki.issue(role, role);
    let config = client_zenoh(&pki.path("ca.pem"), port, Some(identity));
    within(&format!("open a session as {role}"), zenoh::open(config))
        .await
        .unwrap_or_else(|e| panic!("{role} is refused: {e}"))
}

async fn client_of(session: &zenoh::Session, timeout: Duration) -> Client {
    let client = within("declare queriers", Client::new(session, PREFIX, timeout))
        .await
        .expect("client");
    within("server appears", client.wait_for_server(TIMEOUT))
        .await
        .expect("server found");
    client
}

async fn start_server(pki: &Pki) -> (Running, u16) {
    let port = free_port();
    let session = within(
        "open the server session",
        zenoh::open(server_zenoh(pki, port)),
    )
    .await
    .expect("server session");
    (
        Running::start(session, server_config("robot"), test_mapper()),
        port,
    )
}

#[tokio::test(flavor = "multi_thread")]
async fn a_client_without_a_certificate_of_our_ca_is_refused() {
    let pki = Pki::new();
    let (server, port) = start_server(&pki).await;
    // A trusted server but no client certificate: the mTLS handshake fails, no session.
    let anonymous = client_zenoh(&pki.path("ca.pem"), port, None);
    let refused = within("anonymous open", zenoh::open(anonymous)).await;
    assert!(
        refused.is_err(),
        "a client without a certificate got a session"
    );
    // A certificate from another CA (that also signed a look-alike CA file): refused too.
    let rogue = Pki::new();
    let identity = rogue.issue("operator", "operator");
    let forged = client_zenoh(&pki.path("ca.pem"), port, Some(identity));
    let refused = within("rogue open", zenoh::open(forged)).await;
    assert!(
        refused.is_err(),
        "a certificate of another CA got a session"
    );
    println!("lost: nothing; the refused clients never reached the server");
    server.stop().await;
}

async fn publish_scan(session: &zenoh::Session, seq: u64) {
    let payload = egomap::wire::scan_to_proto(&room_scan(seq), "lidar").encode_to_vec();
    within("put a scan", session.put(format!("{PREFIX}/scan"), payload))
        .await
        .expect("put");
}

async fn status_until(client: &Client, done: impl Fn(&proto::Status) -> bool) -> proto::Status {
    within("status condition", async {
        loop {
            let status = client.status().await.expect("status");
            if done(&status) {
                return status;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
}

#[tokio::test(flavor = "multi_thread")]
async fn only_permitted_clients_publish_scans_and_reset_the_map() {
    let pki = Pki::new();
    let (server, port) = start_server(&pki).await;
    let lidar = session_as(&pki, port, "lidar").await;
    let viewer = session_as(&pki, port, "viewer").await;
    let operator = session_as(&pki, port, "operator").await;
    let short = Duration::from_secs(2);
    let as_operator = client_of(&operator, TIMEOUT).await;
    let as_viewer = client_of(&viewer, short).await;
    let as_lidar = client_of(&lidar, short).await;

    // The lidar may publish: scan 1 is mapped.
    publish_scan(&lidar, 1).await;
    status_until(&as_operator, |s| s.scans_processed == 1).await;
    // A viewer may not: its scan is dropped at the server, before it is even counted. Scan 3 of
    // the lidar, sent after it, is the marker that the viewer's had its chance to arrive.
    publish_scan(&viewer, 2).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    publish_scan(&lidar, 3).await;
    let status = status_until(&as_operator, |s| s.scans_processed == 2).await;
    assert_eq!(
        status.scans_received, 2,
        "the viewer's scan reached the server"
    );
    assert_eq!(status.state.unwrap_or_default().scan_seq, 3);

    // The viewer reads the map, but its reset never reaches the server (no reply at all).
    let nearest = within("viewer nearest", as_viewer.nearest([0.0, 0.0, 0.0], None)).await;
    let nearest = nearest.expect("a viewer may query");
    assert!(
        nearest.result.unwrap_or_default().found,
        "the map has walls"
    );
    for (who, client) in [("viewer", &as_viewer), ("lidar", &as_lidar)] {
        let denied = within("unpermitted reset", client.reset()).await;
        assert!(
            matches!(denied, Err(ClientError::NoReply { .. })),
            "{who} reset the map: {denied:?}"
        );
    }
    let status = as_operator.status().await.expect("status");
    assert_eq!(
        status.state.unwrap_or_default().scans_integrated,
        2,
        "the map changed"
    );
    let still = as_operator
        .nearest([0.0, 0.0, 0.0], None)
        .await
        .expect("nearest");
    assert!(
        still.result.unwrap_or_default().found,
        "the walls are gone after a denied reset"
    );

    // The operator may reset.
    let reply = within("operator reset", as_operator.reset())
        .await
        .expect("reset");
    assert_eq!(reply.state.unwrap_or_default().scans_integrated, 0);
    let empty = as_operator
        .nearest([0.0, 0.0, 0.0], None)
        .await
        .expect("nearest");
    assert!(
        !empty.result.unwrap_or_default().found,
        "the reset did not empty the map"
    );
    // Control is rate-limited to 1 Hz per client: a second reset right after is dropped.
    let hasty = client_of(&operator, short).await;
    let again = within("second reset", hasty.reset()).await;
    assert!(
        matches!(again, Err(ClientError::NoReply { .. })),
        "a second reset within a second was answered: {again:?}"
    );
    println!("lost: the viewer's scan (dropped by the ACL, not counted), by design");
    drop((lidar, viewer, operator));
    server.stop().await;
}

/// Issue 18 item 8: in the secure config every role could declare the `alive` liveliness
/// token, so a client could pretend to be the server. Now only the server's token is seen: a
/// viewer declares one, and an operator's liveliness query finds exactly one (the server's)
/// before and after.
#[tokio::test(flavor = "multi_thread")]
async fn regression_issue18_only_the_server_declares_the_alive_token() {
    let pki = Pki::new();
    let (server, port) = start_server(&pki).await;
    let viewer = session_as(&pki, port, "viewer").await;
    let operator = session_as(&pki, port, "operator").await;
    client_of(&operator, TIMEOUT).await;
    let alive = format!("{PREFIX}/alive");
    let tokens = |session: &zenoh::Session| {
        let (session, alive) = (session.clone(), alive.clone());
        async move {
            let replies = within("liveliness get", session.liveliness().get(&alive))
                .await
                .expect("liveliness get");
            let mut keys = Vec::new();
            while let Ok(reply) = within("liveliness reply", replies.recv_async()).await {
                if let Ok(sample) = reply.result() {
                    keys.push(sample.key_expr().to_string());
                }
            }
            keys
        }
    };
    assert_eq!(
        tokens(&operator).await,
        vec![alive.clone()],
        "the server's token"
    );
    // The viewer may declare a token in its own session; the server does not take it in.
    let _fake = within("declare a token", viewer.liveliness().declare_token(&alive))
        .await
        .expect("a local declaration");
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        tokens(&operator).await,
        vec![alive.clone()],
        "the viewer's token reached the operator"
    );
    server.stop().await;
}
