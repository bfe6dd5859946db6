//! The Zenoh side of the ROS 2 node: the inputs (PointCloud2 into `scan`, Odometry into
//! `odom`, Imu into `imu`, LaserScan or MultiEchoLaserScan into `line`, the rotator's JointState into
//! `rotator`), the outputs ([`super::outputs`]) and the liveliness tokens.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use prost::Message;
use zenoh::Session;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use super::Ros2Config;
use super::convert::odometry_prior;
use super::msgs::{decode_imu, decode_odometry};
use super::names::{
    Distro, EndpointKind, IMU, JOINT_STATE, LASER_SCAN, MULTI_ECHO_LASER_SCAN, MsgType, NodeName,
    ODOMETRY, POINT_CLOUD2,
};
use super::outputs::{self, OutputPlan};
use crate::frames::FramesConfig;
use crate::io::laser_scan::{
    LineSequencer, decode_laser_scan, decode_multi_echo_laser_scan, rotator_from_joint_state,
};
use crate::io::pointcloud2::{ScanConversion, scan_from_cdr};
use crate::server::telemetry::Ros2Counters;
use crate::server::{Keys, encoding_of};
use crate::wire::{self, proto};

/// A running ROS 2 node; dropping it stops it and withdraws its tokens.
pub struct Ros2Bridge {
    _subscribers: Vec<Subscriber<()>>,
    _tokens: Vec<LivelinessToken>,
    /// What it counted.
    pub counters: Arc<Ros2Counters>,
}

/// What a node serves: its configuration, frames, the server's prefix and the map's levels.
pub struct Ros2Setup<'a> {
    /// `[ros2]`.
    pub config: &'a Ros2Config,
    /// `[frames]`.
    pub frames: &'a FramesConfig,
    /// The server's key prefix (`egomap/<robot>`).
    pub prefix: &'a str,
    /// The map's levels (one occupied-cells cloud each).
    pub levels: usize,
}

/// Starts the ROS 2 node of `setup` next to the server under its prefix; `None` when `[ros2]`
/// is not active ([`Ros2Config::is_active`]).
pub async fn start(session: &Session, setup: Ros2Setup<'_>) -> zenoh::Result<Option<Ros2Bridge>> {
    let config = setup.config;
    if !config.is_active() {
        return Ok(None);
    }
    let counters = Arc::new(Ros2Counters::default());
    let keys = Keys::new(setup.prefix);
    let mut subscribers = Vec::new();
    let mut endpoints = Vec::new();
    if let Some(topic) = &config.pointcloud_topic {
        subscribers.push(cloud_input(session, config, &keys, &counters).await?);
        endpoints.push((EndpointKind::Subscription, topic.clone(), POINT_CLOUD2));
    }
    if let Some(topic) = &config.odometry_topic {
        let input = odometry_input(session, config, setup.frames, &keys, &counters).await?;
        subscribers.push(input);
        endpoints.push((EndpointKind::Subscription, topic.clone(), ODOMETRY));
    }
    if let Some(topic) = &config.imu_topic {
        subscribers.push(imu_input(session, config, &keys, &counters, topic).await?);
        endpoints.push((EndpointKind::Subscription, topic.clone(), IMU));
    }
    let laser = (config.laser_topic.clone().map(|t| (t, LASER_SCAN)))
        .or_else(|| (config.multi_echo_laser_topic.clone()).map(|t| (t, MULTI_ECHO_LASER_SCAN)));
    if let Some((topic, ty)) = laser {
        subscribers.push(line_input(session, config, &keys, &counters, &topic, ty).await?);
        endpoints.push((EndpointKind::Subscription, topic, ty));
        subscribers.push(rotator_input(session, config, &keys, &counters).await?);
        let joint_states = config.joint_states_topic.clone();
        endpoints.push((EndpointKind::Subscription, joint_states, JOINT_STATE));
    }
    let plan = OutputPlan {
        config,
        frames: setup.frames,
        prefix: setup.prefix,
        levels: setup.levels,
        counters: &counters,
        first_id: endpoints.len() as u32 + 1,
    };
    let (outputs, published) = outputs::start(session, plan).await?;
    subscribers.extend(outputs);
    endpoints
        .extend((published.into_iter()).map(|(topic, ty)| (EndpointKind::Publisher, topic, ty)));
    let tokens = declare_tokens(session, config, &endpoints).await?;
    tracing::info!(
        "ROS 2 node /{} on domain {} ({} endpoints)",
        config.node_name,
        config.domain,
        endpoints.len()
    );
    Ok(Some(Ros2Bridge {
        _subscribers: subscribers,
        _tokens: tokens,
        counters,
    }))
}

/// The node's token and one per endpoint (entity ids 1, 2, … in `endpoints`' order).
async fn declare_tokens(
    session: &Session,
    config: &Ros2Config,
    endpoints: &[(EndpointKind, String, MsgType)],
) -> zenoh::Result<Vec<LivelinessToken>> {
    let node = NodeName {
        domain: config.domain,
        zid: session.zid().to_string(),
        node_id: 0,
        namespace: String::new(),
        name: config.node_name.clone(),
    };
    let mut keys = vec![node.node_token()];
    for (i, (kind, topic, ty)) in endpoints.iter().enumerate() {
        keys.push(node.endpoint_token(i as u32 + 1, *kind, topic, ty, config.distro));
    }
    let mut tokens = Vec::with_capacity(keys.len());
    for key in keys {
        tokens.push(session.liveliness().declare_token(key).await?);
    }
    Ok(tokens)
}

/// Refuses (counts, logs) a sample whose key carries another type hash than `distro`'s.
fn type_hash_ok(sample: &Sample, ty: &MsgType, distro: Distro, counters: &Ros2Counters) -> bool {
    let key = sample.key_expr().as_str();
    if ty.hash_matches(key, distro) {
        return true;
    }
    counters.rejected_type_hash.fetch_add(1, Ordering::Relaxed);
    tracing::warn!(
        "ROS 2: {} refused on {key}: the type hash is not {}'s {}",
        ty.name,
        match distro {
            Distro::Jazzy => "Jazzy",
            Distro::Humble => "Humble",
        },
        ty.hash(distro)
    );
    false
}

/// The publisher that forwards a converted ROS 2 message to the server's `key`: blocking, as
/// every input of the server is published (nothing is dropped between the bridge and it).
async fn forwarder<M: prost::Name>(
    session: &Session,
    key: String,
) -> zenoh::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key)
        .encoding(encoding_of::<M>())
        .congestion_control(CongestionControl::Block)
        .await
}

/// PointCloud2 → the server's `scan` key.
async fn cloud_input(
    session: &Session,
    config: &Ros2Config,
    keys: &Keys,
    counters: &Arc<Ros2Counters>,
) -> zenoh::Result<Subscriber<()>> {
    let publisher = forwarder::<proto::Scan>(session, keys.scan()).await?;
    let (counters, frame, distro) = (counters.clone(), config.frame_id.clone(), config.distro);
    let conversion = ScanConversion::default();
    let key = config.key().unwrap_or_default();
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            if !type_hash_ok(&sample, &POINT_CLOUD2, distro, &counters) {
                return;
            }
            let seq = counters.forwarded.load(Ordering::Relaxed) + counters.rejected();
            match scan_from_cdr(&sample.payload().to_bytes(), seq, &conversion) {
                Ok(scan) => {
                    let bytes = wire::scan_to_proto(&scan, &frame).encode_to_vec();
                    if let Err(e) = publisher.put(bytes).wait() {
                        tracing::warn!("ROS 2 bridge: cannot forward a scan: {e}");
                    }
                    counters.forwarded.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    counters.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: PointCloud2 rejected: {e}");
                }
            }
        })
        .await
}

/// Odometry (base frame) → the server's `odom` key (sensor frame).
async fn odometry_input(
    session: &Session,
    config: &Ros2Config,
    frames: &FramesConfig,
    keys: &Keys,
    counters: &Arc<Ros2Counters>,
) -> zenoh::Result<Subscriber<()>> {
    let publisher = forwarder::<proto::OdometrySample>(session, keys.odom()).await?;
    let (counters, frames, distro) = (counters.clone(), frames.clone(), config.distro);
    let topic = config.odometry_topic.as_deref().unwrap_or_default();
    session
        .declare_subscriber(ODOMETRY.any_hash_key(config.domain, topic))
        .callback(move |sample| {
            if !type_hash_ok(&sample, &ODOMETRY, distro, &counters) {
                return;
            }
            let received = match decode_odometry(&sample.payload().to_bytes()) {
                Ok(received) => received,
                Err(e) => {
                    counters.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: Odometry rejected: {e}");
                    return;
                }
            };
            match odometry_prior(&received, &frames) {
                Ok(prior) => {
                    if let Err(e) = publisher.put(prior.encode_to_vec()).wait() {
                        tracing::warn!("ROS 2 bridge: cannot forward an odometry sample: {e}");
                    }
                    counters.forwarded.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    counters.rejected_frame.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: Odometry rejected: {e}");
                }
            }
        })
        .await
}

/// Imu on `topic` → the server's `imu` key (the IMU's own frame; the server's `[pipeline.imu]`
/// mounts it).
async fn imu_input(
    session: &Session,
    config: &Ros2Config,
    keys: &Keys,
    counters: &Arc<Ros2Counters>,
    topic: &str,
) -> zenoh::Result<Subscriber<()>> {
    let publisher = forwarder::<proto::ImuSample>(session, keys.imu()).await?;
    let (counters, distro) = (counters.clone(), config.distro);
    session
        .declare_subscriber(IMU.any_hash_key(config.domain, topic))
        .callback(move |sample| {
            if !type_hash_ok(&sample, &IMU, distro, &counters) {
                return;
            }
            match decode_imu(&sample.payload().to_bytes()) {
                Ok(received) => {
                    let mut message = wire::imu_to_proto(&received.sample, &received.frame_id);
                    let [gyro, accel, orientation] = received.covariances.map(Vec::from);
                    message.angular_velocity_covariance = gyro;
                    message.linear_acceleration_covariance = accel;
                    message.orientation_covariance = orientation;
                    if let Err(e) = publisher.put(message.encode_to_vec()).wait() {
                        tracing::warn!("ROS 2 bridge: cannot forward an IMU sample: {e}");
                    }
                    counters.forwarded.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    counters.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: Imu rejected: {e}");
                }
            }
        })
        .await
}

/// LaserScan or MultiEchoLaserScan (`ty`) on `topic` → the server's `line` key, numbered by
/// their stamps ([`LineSequencer`]).
async fn line_input(
    session: &Session,
    config: &Ros2Config,
    keys: &Keys,
    counters: &Arc<Ros2Counters>,
    topic: &str,
    ty: MsgType,
) -> zenoh::Result<Subscriber<()>> {
    let publisher = forwarder::<proto::LaserLine>(session, keys.line()).await?;
    let (counters, distro) = (counters.clone(), config.distro);
    let sequencer = std::sync::Mutex::new(LineSequencer::default());
    let decode = if ty == LASER_SCAN {
        decode_laser_scan
    } else {
        decode_multi_echo_laser_scan
    };
    session
        .declare_subscriber(ty.any_hash_key(config.domain, topic))
        .callback(move |sample| {
            if !type_hash_ok(&sample, &ty, distro, &counters) {
                return;
            }
            let mut received = match decode(&sample.payload().to_bytes()) {
                Ok(received) => received,
                Err(e) => {
                    counters.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: {} rejected: {e}", ty.name);
                    return;
                }
            };
            let mut sequencer = sequencer.lock().unwrap_or_else(|e| e.into_inner());
            let (stamp, period) = (received.line.stamp_secs, received.scan_time_secs);
            received.line.seq = sequencer.number(stamp, period);
            drop(sequencer);
            let message = wire::line_to_proto(&received.line, &received.frame_id);
            if let Err(e) = publisher.put(message.encode_to_vec()).wait() {
                tracing::warn!("ROS 2 bridge: cannot forward a line: {e}");
            }
            counters.forwarded.fetch_add(1, Ordering::Relaxed);
        })
        .await
}

/// The rotator's joint of JointState → the server's `rotator` key (messages without the joint
/// are other joints' and ignored).
async fn rotator_input(
    session: &Session,
    config: &Ros2Config,
    keys: &Keys,
    counters: &Arc<Ros2Counters>,
) -> zenoh::Result<Subscriber<()>> {
    let publisher = forwarder::<proto::RotatorAngle>(session, keys.rotator()).await?;
    let (counters, distro) = (counters.clone(), config.distro);
    let joint = config.rotator_joint.clone();
    let key = JOINT_STATE.any_hash_key(config.domain, &config.joint_states_topic);
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            if !type_hash_ok(&sample, &JOINT_STATE, distro, &counters) {
                return;
            }
            match rotator_from_joint_state(&sample.payload().to_bytes(), &joint) {
                Ok(Some(angle)) => {
                    let message = proto::RotatorAngle::from(&angle);
                    if let Err(e) = publisher.put(message.encode_to_vec()).wait() {
                        tracing::warn!("ROS 2 bridge: cannot forward a rotator angle: {e}");
                    }
                    counters.forwarded.fetch_add(1, Ordering::Relaxed);
                }
                Ok(None) => {}
                Err(e) => {
                    counters.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: JointState rejected: {e}");
                }
            }
        })
        .await
}
