//! The live view's Foxglove channels, the newest message of each (sent again to a viewer that
//! subscribes late, so it sees the map at once), and the listener that counts viewers.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use ::foxglove::websocket::{ChannelView, Client, ServerListener};
use ::foxglove::{ChannelBuilder, Context, Encode, RawChannel, Schema};
use prost::Message;

/// One channel and its newest message.
struct Latest {
    channel: Arc<RawChannel>,
    message: Option<Arc<Vec<u8>>>,
}

/// The channels of one live view, by topic.
pub(crate) struct Channels {
    context: Arc<Context>,
    by_topic: Mutex<HashMap<String, Latest>>,
    /// Messages logged (to every subscribed viewer).
    pub(crate) sent: AtomicU64,
}

impl Channels {
    /// No channels yet, in `context`.
    pub(crate) fn new(context: Arc<Context>) -> Self {
        Self {
            context,
            by_topic: Mutex::new(HashMap::new()),
            sent: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Latest>> {
        self.by_topic.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Declares the channel `topic` of Foxglove message type `M` (idempotent).
    pub(crate) fn declare<M: Encode>(&self, topic: &str) -> Result<(), ::foxglove::FoxgloveError> {
        self.declare_raw(topic, &M::get_message_encoding(), M::get_schema())
    }

    /// Declares the channel `topic` with a protobuf message of egomap's own (`egomap.v1.…`).
    pub(crate) fn declare_egomap(
        &self,
        topic: &str,
        type_name: &str,
    ) -> Result<(), ::foxglove::FoxgloveError> {
        let schema = Schema::new(type_name, "protobuf", crate::wire::FILE_DESCRIPTOR_SET);
        self.declare_raw(topic, "protobuf", Some(schema))
    }

    fn declare_raw(
        &self,
        topic: &str,
        encoding: &str,
        schema: Option<Schema>,
    ) -> Result<(), ::foxglove::FoxgloveError> {
        let mut by_topic = self.lock();
        if by_topic.contains_key(topic) {
            return Ok(());
        }
        let channel = ChannelBuilder::new(topic)
            .message_encoding(encoding)
            .schema(schema)
            .context(&self.context)
            .build_raw()?;
        by_topic.insert(
            topic.to_owned(),
            Latest {
                channel,
                message: None,
            },
        );
        Ok(())
    }

    /// Logs `message` on `topic` (declared before) to every subscribed viewer and keeps it as
    /// the newest. The crate's per-viewer queue never blocks: a viewer that does not read loses
    /// its oldest queued messages.
    pub(crate) fn log(&self, topic: &str, message: &impl Message) {
        let bytes = Arc::new(message.encode_to_vec());
        let channel = {
            let mut by_topic = self.lock();
            let Some(latest) = by_topic.get_mut(topic) else {
                tracing::warn!("live view: no channel {topic}");
                return;
            };
            latest.message = Some(bytes.clone());
            latest.channel.clone()
        };
        if channel.has_sinks() {
            channel.log(&bytes);
            self.sent.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Sends the newest message of `topic` to one viewer.
    fn replay(&self, topic: &str, client: &Client) {
        let (channel, message) = {
            let by_topic = self.lock();
            let Some(Latest {
                channel,
                message: Some(message),
            }) = by_topic.get(topic)
            else {
                return;
            };
            (channel.clone(), message.clone())
        };
        channel.log_to_sink(&message, client.sink_id());
        self.sent.fetch_add(1, Ordering::Relaxed);
    }
}

/// The server listener: late subscribers get the newest message; viewers are counted.
pub(crate) struct Listener {
    pub(crate) channels: Arc<Channels>,
    pub(crate) viewers: Arc<AtomicU64>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.channels.replay(channel.topic(), &client);
    }

    fn on_client_connect(&self) {
        self.viewers.fetch_add(1, Ordering::Relaxed);
    }

    fn on_client_disconnect(&self) {
        // Saturating: a disconnect is never reported without its connect.
        let _ = self
            .viewers
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |v| v.checked_sub(1));
    }
}
