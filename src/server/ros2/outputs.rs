//! The ROS 2 publishers: one rmw_zenoh-style publisher per topic (its key, sequence numbers,
//! attachment), and the subscribers on the server's own `pose` and `map/delta` that feed them.

use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};

use prost::Message;
use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::{Publisher, Subscriber};

use super::Ros2Config;
use super::attachment::{Attachment, gid};
use super::convert::{OccupiedCells, Previous, pose_outputs};
use super::msgs::{Header, Time, encode};
use super::names::{MsgType, ODOMETRY, POINT_CLOUD2, TF_MESSAGE};
use crate::frames::FramesConfig;
use crate::server::Keys;
use crate::server::telemetry::Ros2Counters;
use crate::wire::proto;

/// One ROS 2 publisher.
pub(super) struct RosPublisher {
    publisher: Publisher<'static>,
    sequence: AtomicI64,
    gid: [u8; 16],
    counters: Arc<Ros2Counters>,
    topic: String,
}

impl RosPublisher {
    /// Declares the publisher of `ty` on `topic` as entity `entity_id` of this session.
    pub(super) async fn declare(
        session: &Session,
        config: &Ros2Config,
        topic: &str,
        ty: &MsgType,
        entity_id: u32,
        counters: Arc<Ros2Counters>,
    ) -> zenoh::Result<Self> {
        let key = ty.data_key(config.domain, topic, config.distro);
        let publisher = session.declare_publisher(key).await?;
        Ok(Self {
            publisher,
            sequence: AtomicI64::new(0),
            gid: gid(&session.zid().to_le_bytes(), entity_id),
            counters,
            topic: topic.to_string(),
        })
    }

    /// Encodes and sends `message` with its attachment.
    pub(super) fn send<T: serde::Serialize>(&self, message: &T) {
        let bytes = match encode(message) {
            Ok(bytes) => bytes,
            Err(e) => {
                tracing::warn!("ROS 2: cannot encode a message for {}: {e}", self.topic);
                return;
            }
        };
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let attachment = Attachment {
            sequence_number: self.sequence.fetch_add(1, Ordering::Relaxed) + 1,
            source_timestamp: now,
            source_gid: self.gid,
        };
        match self
            .publisher
            .put(bytes)
            .attachment(attachment.encode())
            .wait()
        {
            Ok(()) => {
                self.counters.published.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => tracing::warn!("ROS 2: cannot publish on {}: {e}", self.topic),
        }
    }
}

/// Where the outputs come from and go.
pub(super) struct OutputPlan<'a> {
    pub config: &'a Ros2Config,
    pub frames: &'a FramesConfig,
    /// The server's key prefix.
    pub prefix: &'a str,
    /// The map's levels (one cloud each).
    pub levels: usize,
    pub counters: &'a Arc<Ros2Counters>,
    /// The entity id of the first publisher.
    pub first_id: u32,
}

/// The output publishers, declared with consecutive entity ids; returns the subscribers that
/// drive them and the (topic, type) of each publisher, for the tokens.
pub(super) async fn start(
    session: &Session,
    plan: OutputPlan<'_>,
) -> zenoh::Result<(Vec<Subscriber<()>>, Vec<(String, MsgType)>)> {
    let OutputPlan {
        config,
        frames,
        prefix,
        levels: num_levels,
        counters,
        first_id,
    } = plan;
    let mut declared = Vec::new();
    let mut next_id = first_id;
    let mut declare = async |topic: &str, ty: MsgType| -> zenoh::Result<RosPublisher> {
        let p = RosPublisher::declare(session, config, topic, &ty, next_id, counters.clone());
        next_id += 1;
        declared.push((topic.to_string(), ty));
        p.await
    };
    let odometry = declare(&config.odometry_out_topic, ODOMETRY).await?;
    let tf = match config.publish_tf {
        true => Some(declare("/tf", TF_MESSAGE).await?),
        false => None,
    };
    let mut levels = Vec::new();
    if let Some(topic) = &config.map_topic {
        // One publisher per level of the configured map (declared lazily would hide them
        // from `ros2 topic list` until the first scan).
        for level in 0..num_levels {
            levels.push(declare(&format!("{topic}/level_{level}"), POINT_CLOUD2).await?);
        }
    }
    let keys = Keys::new(prefix);
    let world = frames.world_frame.clone();
    let frames = frames.clone();
    let previous: Mutex<Option<Previous>> = Mutex::new(None);
    let bad = counters.clone();
    let pose_subscriber = session
        .declare_subscriber(keys.pose())
        .callback(move |sample| {
            let Ok(estimate) = proto::PoseEstimate::decode(&*sample.payload().to_bytes()) else {
                tracing::warn!("ROS 2: a pose message of the server did not decode");
                return;
            };
            let Ok(mut last) = previous.lock() else {
                return;
            };
            match pose_outputs(&estimate, *last, &frames) {
                Ok(out) => {
                    odometry.send(&out.odometry);
                    if let Some(tf) = &tf {
                        tf.send(&out.tf);
                    }
                    *last = Some(out.previous);
                }
                Err(e) => {
                    bad.rejected_cdr.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(
                        "ROS 2: pose of scan {} not published: {e}",
                        estimate.scan_seq
                    );
                }
            }
        })
        .await?;
    let mut subscribers = vec![pose_subscriber];
    if !levels.is_empty() {
        let cells = Mutex::new(OccupiedCells::default());
        let delta_subscriber = session
            .declare_subscriber(keys.delta())
            .callback(move |sample| {
                let Ok(delta) = proto::MapDelta::decode(&*sample.payload().to_bytes()) else {
                    tracing::warn!("ROS 2: a map delta of the server did not decode");
                    return;
                };
                let Ok(mut cells) = cells.lock() else {
                    return;
                };
                cells.apply(&delta);
                let stamp = Time::from_secs(delta.state.map_or(0.0, |s| s.stamp_secs));
                for (level, publisher) in levels.iter().enumerate() {
                    let header = Header {
                        stamp,
                        frame_id: world.clone(),
                    };
                    publisher.send(&cells.cloud(level, header));
                }
            })
            .await?;
        subscribers.push(delta_subscriber);
    }
    Ok((subscribers, declared))
}
