//! The live view (`serve --foxglove`) seen by an independent Foxglove WebSocket client: plain
//! `tokio-tungstenite` speaking the `foxglove.sdk.v1` subprotocol, parsed from the
//! protocol's specification (JSON control messages, binary opcodes), with every payload decoded
//! by `prost-reflect` from the schema the server advertises, not with egomap's or the crate's
//! Rust types.

use std::collections::HashMap;
use std::net::SocketAddr;

use base64::Engine;
use egomap::server::foxglove::{LiveViewOptions, TOPIC_STATUS};
use futures_util::{SinkExt, StreamExt};
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage, Value};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

use super::*;

pub(super) type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A free loopback port (bound and released: the server binds it right after).
pub(super) fn free_addr() -> SocketAddr {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap()
}

/// An advertised channel: its topic and the message descriptor of its schema.
pub(super) struct Advertised {
    pub(super) topic: String,
    pub(super) schema: MessageDescriptor,
}

/// A protobuf schema as advertised: the base64 FileDescriptorSet and the type name.
fn descriptor(schema_b64: &str, name: &str) -> MessageDescriptor {
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(schema_b64)
        .expect("schema is base64");
    let pool = DescriptorPool::decode(bytes.as_slice()).expect("schema is a FileDescriptorSet");
    pool.get_message_by_name(name)
        .unwrap_or_else(|| panic!("{name} in its advertised schema"))
}

/// The client's view of the server after the handshake.
pub(super) struct Viewer {
    pub(super) socket: Socket,
    pub(super) channels: HashMap<u64, Advertised>,
    pub(super) services: HashMap<String, (u64, MessageDescriptor)>,
}

impl Viewer {
    /// Connects with the Foxglove subprotocol and reads the live view's advertisements.
    async fn connect(addr: SocketAddr) -> Self {
        let mut viewer = Self::handshake(addr).await;
        within(
            "advertisements",
            viewer.read_until(|v| v.channels.len() >= 9 && v.services.len() >= 2),
        )
        .await;
        viewer
    }

    /// Connects with the Foxglove subprotocol.
    pub(super) async fn handshake(addr: SocketAddr) -> Self {
        within("websocket connects", Self::try_handshake(addr))
            .await
            .expect("websocket handshake")
    }

    /// Connects with the Foxglove subprotocol, or the error (nobody listens yet).
    pub(super) async fn try_handshake(
        addr: SocketAddr,
    ) -> Result<Self, tokio_tungstenite::tungstenite::Error> {
        let mut request = format!("ws://{addr}").into_client_request().unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (socket, response) = tokio_tungstenite::connect_async(request).await?;
        assert_eq!(
            response.headers().get("sec-websocket-protocol").unwrap(),
            "foxglove.sdk.v1"
        );
        Ok(Self {
            socket,
            channels: HashMap::new(),
            services: HashMap::new(),
        })
    }

    /// Reads control messages (advertisements; data messages are skipped) until `done` holds.
    pub(super) async fn read_until(&mut self, done: impl Fn(&Self) -> bool) {
        while !done(self) {
            if let Message::Text(text) = self.next().await {
                self.advertised(&serde_json::from_str(&text).expect("JSON control message"));
            }
        }
    }

    /// `topic` is advertised.
    pub(super) fn has(&self, topic: &str) -> bool {
        self.channels.values().any(|c| c.topic == topic)
    }

    pub(super) async fn next(&mut self) -> Message {
        self.socket
            .next()
            .await
            .expect("the server keeps the connection")
            .expect("a websocket message")
    }

    pub(super) fn advertised(&mut self, msg: &serde_json::Value) {
        match msg["op"].as_str() {
            Some("advertise") => {
                for c in msg["channels"].as_array().unwrap() {
                    assert_eq!(c["encoding"], "protobuf", "{c}");
                    assert_eq!(c["schemaEncoding"], "protobuf", "{c}");
                    let name = c["schemaName"].as_str().unwrap();
                    let schema = descriptor(c["schema"].as_str().unwrap(), name);
                    let topic = c["topic"].as_str().unwrap().to_owned();
                    self.channels
                        .insert(c["id"].as_u64().unwrap(), Advertised { topic, schema });
                }
            }
            Some("advertiseServices") => {
                for s in msg["services"].as_array().unwrap() {
                    let response = &s["response"];
                    assert_eq!(response["encoding"], "protobuf", "{s}");
                    let schema = descriptor(
                        response["schema"].as_str().unwrap(),
                        response["schemaName"].as_str().unwrap(),
                    );
                    let name = s["name"].as_str().unwrap().to_owned();
                    self.services
                        .insert(name, (s["id"].as_u64().unwrap(), schema));
                }
            }
            _ => {}
        }
    }

    pub(super) fn channel_id(&self, topic: &str) -> u64 {
        let found = self.channels.iter().find(|(_, c)| c.topic == topic);
        *found.unwrap_or_else(|| panic!("{topic} advertised")).0
    }

    /// Subscribes to `topics`; subscription i is topic i.
    pub(super) async fn subscribe(&mut self, topics: &[&str]) {
        let subscriptions: Vec<_> = topics
            .iter()
            .enumerate()
            .map(|(i, t)| serde_json::json!({"id": i, "channelId": self.channel_id(t)}))
            .collect();
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
        self.socket
            .send(Message::Text(msg.to_string().into()))
            .await
            .unwrap();
    }

    /// The next message data (opcode 1): its subscription and its payload decoded with the
    /// schema of `topics[subscription]`.
    pub(super) async fn message(&mut self, topics: &[&str]) -> (usize, DynamicMessage) {
        loop {
            let Message::Binary(bytes) = self.next().await else {
                continue;
            };
            if bytes[0] != 0x01 {
                continue;
            }
            let subscription = u32::from_le_bytes(bytes[1..5].try_into().unwrap()) as usize;
            let schema = self.channels[&self.channel_id(topics[subscription])]
                .schema
                .clone();
            let decoded = DynamicMessage::decode(schema, &bytes[13..]).expect("payload decodes");
            return (subscription, decoded);
        }
    }

    /// Calls `service` with an empty protobuf request; the response decoded, or the failure.
    pub(super) async fn call(
        &mut self,
        service: &str,
        call_id: u32,
    ) -> Result<DynamicMessage, String> {
        let (id, schema) = self.services[service].clone();
        let mut request = vec![0x02];
        request.extend_from_slice(&(id as u32).to_le_bytes());
        request.extend_from_slice(&call_id.to_le_bytes());
        request.extend_from_slice(&8u32.to_le_bytes());
        request.extend_from_slice(b"protobuf");
        self.socket
            .send(Message::Binary(request.into()))
            .await
            .unwrap();
        loop {
            match self.next().await {
                Message::Binary(bytes) if bytes[0] == 0x03 => {
                    assert_eq!(u32::from_le_bytes(bytes[5..9].try_into().unwrap()), call_id);
                    let len = u32::from_le_bytes(bytes[9..13].try_into().unwrap()) as usize;
                    assert_eq!(&bytes[13..13 + len], b"protobuf");
                    let payload = &bytes[13 + len..];
                    return Ok(DynamicMessage::decode(schema, payload).expect("reply decodes"));
                }
                Message::Text(text) => {
                    let msg: serde_json::Value = serde_json::from_str(&text).unwrap();
                    if msg["op"] == "serviceCallFailure" && msg["callId"] == call_id {
                        return Err(msg["message"].to_string());
                    }
                }
                _ => {}
            }
        }
    }
}

pub(super) fn field<'a>(msg: &'a DynamicMessage, path: &[&str]) -> std::borrow::Cow<'a, Value> {
    let (first, rest) = path.split_first().unwrap();
    let value = msg
        .get_field_by_name(first)
        .unwrap_or_else(|| panic!("{} has {first}", msg.descriptor().full_name()));
    if rest.is_empty() {
        return value;
    }
    match value.as_ref() {
        Value::Message(inner) => std::borrow::Cow::Owned(field(inner, rest).into_owned()),
        other => panic!("{first} is not a message: {other:?}"),
    }
}

pub(super) fn number(msg: &DynamicMessage, path: &[&str]) -> f64 {
    match field(msg, path).as_ref() {
        Value::F64(v) => *v,
        Value::F32(v) => f64::from(*v),
        Value::U32(v) => f64::from(*v),
        Value::U64(v) => *v as f64,
        Value::I32(v) => f64::from(*v),
        Value::I64(v) => *v as f64,
        other => panic!("{path:?} is not a number: {other:?}"),
    }
}

/// Opaque cells of a decoded `foxglove.VoxelGrid` (alpha is the byte at offset 3 of a cell).
pub(super) fn opaque_cells(grid: &DynamicMessage) -> usize {
    let stride = number(grid, &["cell_stride"]) as usize;
    let Value::Bytes(data) = field(grid, &["data"]).into_owned() else {
        panic!("data is bytes");
    };
    data.chunks_exact(stride).filter(|c| c[3] == 255).count()
}

/// The shipped Foxglove layout, `config/foxglove/egomap.json`.
pub(super) fn layout() -> serde_json::Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/foxglove/egomap.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).expect("the layout is JSON")
}

/// A server with the live view on a free port, `scans` room scans processed.
async fn served_room(
    dir: &Path,
    scans: u64,
) -> (Running, zenoh::Session, Client, SocketAddr, ScanPublisher) {
    let endpoint = socket(dir, "foxglove");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let addr = free_addr();
    let options = ServerOptions {
        foxglove: Some(LiveViewOptions {
            addr,
            ..LiveViewOptions::default()
        }),
        ..ServerOptions::default()
    };
    let server = Running::start_with(session, server_config("fox"), test_mapper(), options);
    let (session, client) = client(&endpoint, "egomap/fox").await;
    let scans_out = scan_publisher(&session, "egomap/fox").await;
    for seq in 1..=scans {
        within("put scan", scans_out.scan(&room_scan(seq), "sensor"))
            .await
            .unwrap();
    }
    wait_for_status(&client, |s| s.scans_processed >= scans).await;
    (server, session, client, addr, scans_out)
}

#[tokio::test(flavor = "multi_thread")]
async fn an_independent_foxglove_client_sees_the_map_and_the_pose_and_resets_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let (server, _session, client, addr, scans) = served_room(dir.path(), 3).await;

    // A viewer that connects after the scans still gets the map at once (late joiner).
    let mut viewer = Viewer::connect(addr).await;
    let topics = ["/foxglove/map/level0", "/foxglove/pose", TOPIC_STATUS];
    for topic in [
        "/tf",
        "/foxglove/scan",
        "/foxglove/path",
        "/foxglove/odometry",
    ] {
        viewer.channel_id(topic);
    }
    // The shipped layout shows only what the live view advertises.
    let layout = layout();
    let panel = &layout["configById"]["3D!egomap"];
    // The allocentric layer's topics are advertised with `--slam` (`server::slam_view`).
    let topics_of_layout = panel["topics"].as_object().unwrap().keys();
    for topic in topics_of_layout.filter(|t| !t.starts_with("/foxglove/global/")) {
        viewer.channel_id(topic);
    }
    let service = &layout["configById"]["CallService!reset"]["serviceName"];
    assert!(viewer.services.contains_key(service.as_str().unwrap()));
    viewer.subscribe(&topics).await;
    let mut seen = HashMap::new();
    within("the newest message of each channel", async {
        while seen.len() < topics.len() {
            let (sub, msg) = viewer.message(&topics).await;
            seen.insert(sub, msg);
        }
    })
    .await;
    let grid = &seen[&0];
    assert_eq!(grid.descriptor().full_name(), "foxglove.VoxelGrid");
    assert_eq!(number(grid, &["cell_size", "x"]), 0.5);
    let occupied = opaque_cells(grid);
    assert!(occupied > 50, "{occupied} occupied cells on level 0");
    let pose = &seen[&1];
    assert_eq!(pose.descriptor().full_name(), "foxglove.PoseInFrame");
    assert!(number(pose, &["pose", "orientation", "w"]).abs() > 0.99);
    let status = &seen[&2];
    assert_eq!(status.descriptor().full_name(), "egomap.v1.Status");
    assert_eq!(number(status, &["scans_processed"]), 3.0);

    // A new scan arrives on the subscribed channels as it is mapped.
    within("put scan", scans.scan(&room_scan(4), "sensor"))
        .await
        .unwrap();
    within("the pose of scan 4", async {
        loop {
            // Scan 4 is stamped 0.4 s; the replayed pose was scan 3's (0.3 s).
            if let (1, pose) = viewer.message(&topics).await
                && number(&pose, &["timestamp", "nanos"]) > 3.5e8
            {
                return;
            }
        }
    })
    .await;

    // The reset service empties the map through the server's own control/reset.
    let reply = within("reset service", viewer.call("control/reset", 7))
        .await
        .expect("reset succeeds");
    assert_eq!(reply.descriptor().full_name(), "egomap.v1.ControlReply");
    assert_eq!(number(&reply, &["state", "scans_integrated"]), 0.0);
    let after = client.status().await.unwrap();
    assert_eq!(after.state.unwrap().scans_integrated, 0);
    assert_eq!(after.viewers_connected, 1);
    // Scans that came faster than the view drew them are counted, not lost silently.
    assert_eq!(
        after.viewer_frames_sent + after.viewer_frames_dropped,
        4,
        "{after:?}"
    );

    // clear without a box is refused with the server's own message.
    let refused = within("clear service", viewer.call("control/clear", 8)).await;
    assert!(refused.is_err(), "{refused:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_viewer_that_stops_reading_never_holds_up_the_poses() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = socket(dir.path(), "stuck");
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let addr = free_addr();
    let options = ServerOptions {
        foxglove: Some(LiveViewOptions {
            addr,
            message_backlog: 8,
            ..LiveViewOptions::default()
        }),
        ..ServerOptions::default()
    };
    let server = Running::start_with(session, server_config("stuck"), test_mapper(), options);
    let (session, client) = client(&endpoint, "egomap/stuck").await;
    let poses = within(
        "subscribe poses",
        session.declare_subscriber("egomap/stuck/pose"),
    )
    .await
    .unwrap();
    let scans = scan_publisher(&session, "egomap/stuck").await;

    // A viewer with a 4 KiB receive buffer subscribes to everything, then reads nothing.
    let tcp = tokio::net::TcpSocket::new_v4().unwrap();
    tcp.set_recv_buffer_size(4096).unwrap();
    let stream = within("tcp connect", tcp.connect(addr)).await.unwrap();
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = tokio_tungstenite::MaybeTlsStream::Plain(stream);
    let (socket, _) = within(
        "handshake",
        tokio_tungstenite::client_async(request, stream),
    )
    .await
    .unwrap();
    let mut viewer = Viewer {
        socket,
        channels: HashMap::new(),
        services: HashMap::new(),
    };
    within("advertisements", async {
        while viewer.channels.len() < 9 {
            if let Message::Text(text) = viewer.next().await {
                viewer.advertised(&serde_json::from_str(&text).unwrap());
            }
        }
    })
    .await;
    let mut topics: Vec<String> = viewer.channels.values().map(|c| c.topic.clone()).collect();
    topics.sort();
    let topic_refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    viewer.subscribe(&topic_refs).await;

    // Scans at 10 Hz for 3 s while the viewer reads nothing: every pose still comes out.
    const SCANS: u64 = 30;
    let mut latencies_ms = Vec::new();
    for seq in 1..=SCANS {
        let sent = std::time::Instant::now();
        within("put scan", scans.scan(&room_scan(seq), "sensor"))
            .await
            .unwrap();
        within("pose while the viewer is stuck", poses.recv_async())
            .await
            .unwrap();
        latencies_ms.push(sent.elapsed().as_secs_f64() * 1e3);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    latencies_ms.sort_by(f64::total_cmp);
    println!(
        "scan put -> pose with a stuck viewer: median {:.1} ms, max {:.1} ms over {SCANS} scans",
        latencies_ms[latencies_ms.len() / 2],
        latencies_ms[latencies_ms.len() - 1]
    );
    let status = client.status().await.unwrap();
    assert_eq!(status.scans_processed, SCANS);
    assert_eq!(status.viewers_connected, 1);
    assert_eq!(
        status.viewer_frames_sent + status.viewer_frames_dropped,
        SCANS,
        "every frame drawn or counted as dropped: {status:?}"
    );

    // The viewer reads again: its backlog was bounded, and it catches up to the newest pose.
    let pose_sub = topic_refs
        .iter()
        .position(|t| *t == "/foxglove/pose")
        .unwrap();
    let mut received = 0;
    within("the newest pose after the stall", async {
        loop {
            let (sub, msg) = viewer.message(&topic_refs).await;
            received += 1;
            if sub == pose_sub && number(&msg, &["timestamp", "seconds"]) >= 3.0 {
                return;
            }
        }
    })
    .await;
    let logged = 9 * SCANS;
    println!("the stuck viewer received {received} of {logged} messages logged");
    assert!(
        received < logged,
        "{received} of {logged}: nothing was dropped"
    );
    server.stop().await;
}
