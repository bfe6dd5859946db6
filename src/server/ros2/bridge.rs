//! The Zenoh side of the bridge.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use prost::Message;
use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;

use super::Ros2Config;
use crate::io::pointcloud2::{ScanConversion, scan_from_cdr};
use crate::server::{Keys, encoding_of};
use crate::wire::{self, proto};

/// A running bridge; dropping it stops it.
pub struct Ros2Bridge {
    _subscriber: Subscriber<()>,
    /// Clouds forwarded to the server.
    pub forwarded: Arc<AtomicU64>,
    /// Clouds that failed to decode (counted, not forwarded).
    pub malformed: Arc<AtomicU64>,
}

/// Starts the bridge of `config` into the server under `prefix`; `None` without a topic.
pub async fn start(
    session: &Session,
    config: &Ros2Config,
    prefix: &str,
) -> zenoh::Result<Option<Ros2Bridge>> {
    let Some(key) = config.key() else {
        return Ok(None);
    };
    let publisher = session
        .declare_publisher(Keys::new(prefix).scan())
        .encoding(encoding_of::<proto::Scan>())
        .congestion_control(CongestionControl::Block)
        .await?;
    let (forwarded, malformed) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let (fwd, bad, frame) = (
        forwarded.clone(),
        malformed.clone(),
        config.frame_id.clone(),
    );
    let conversion = ScanConversion::default();
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let seq = fwd.load(Ordering::Relaxed) + bad.load(Ordering::Relaxed);
            match scan_from_cdr(&sample.payload().to_bytes(), seq, &conversion) {
                Ok(scan) => {
                    let bytes = wire::scan_to_proto(&scan, &frame).encode_to_vec();
                    if let Err(e) = publisher.put(bytes).wait() {
                        tracing::warn!("ROS 2 bridge: cannot forward a scan: {e}");
                    }
                    fwd.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    bad.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("ROS 2 bridge: PointCloud2 rejected: {e}");
                }
            }
        })
        .await?;
    Ok(Some(Ros2Bridge {
        _subscriber: subscriber,
        forwarded,
        malformed,
    }))
}
