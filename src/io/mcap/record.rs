//! Recording to MCAP: protobuf channels (schema: the `egomap.v1` FileDescriptorSet), zstd chunks.
//!
//! The [`Recorder`] owns a named writer thread fed by a bounded queue. Sending never blocks: when
//! the queue is full the message is dropped and counted ([`Recorder::dropped`]). The writer closes
//! the open chunk at least every [`RecorderConfig::chunk_interval_secs`] (and whenever it exceeds
//! [`RecorderConfig::chunk_bytes`]) and flushes it to the OS, so a process killed with SIGKILL
//! loses at most that interval; [`super::read`] recovers everything before it.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use super::entry::{
    EncodedMessage, Entry, RecordError, RecorderConfig, RecorderStats, TOPIC_IMU, TOPIC_LINE,
    TOPIC_MAP_DELTA, TOPIC_MAP_SNAPSHOT, TOPIC_ODOM, TOPIC_POSE, TOPIC_ROTATOR, TOPIC_SCAN,
    TOPIC_STATUS, nanos,
};
use crate::Scan;

/// An MCAP recording being written on its own thread.
pub struct Recorder {
    sender: Option<SyncSender<Entry>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<RecorderStats, RecordError>>>,
    path: PathBuf,
}

impl Recorder {
    /// Creates (truncates) `path` and starts the writer thread `egomap-recorder`.
    pub fn create(path: &Path, config: &RecorderConfig) -> Result<Self, RecordError> {
        let writer = super::writer::ChannelWriter::create(path, config)?;
        let (sender, receiver) = std::sync::mpsc::sync_channel(config.queue_len);
        let interval = Duration::from_secs_f64(config.chunk_interval_secs);
        let thread = std::thread::Builder::new()
            .name("egomap-recorder".into())
            .spawn(move || run_writer(writer, &receiver, interval))
            .map_err(|source| RecordError::Io {
                path: path.to_owned(),
                source,
            })?;
        Ok(Self {
            sender: Some(sender),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
            path: path.to_owned(),
        })
    }

    /// Queues a message without blocking; `false` (and counted) when it was dropped.
    pub fn record(&self, entry: Entry) -> bool {
        let Some(sender) = &self.sender else {
            return false;
        };
        match sender.try_send(entry) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queues a message, waiting while the queue is full (for offline writers, which must not
    /// drop); `false` (and counted as dropped) only when the writer thread has stopped.
    pub fn record_blocking(&self, entry: Entry) -> bool {
        let sent = self.sender.as_ref().is_some_and(|s| s.send(entry).is_ok());
        if !sent {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        sent
    }

    /// Queues a domain scan (converted to `egomap.v1.Scan` on the writer thread).
    pub fn record_scan(&self, scan: Arc<Scan>, frame_id: &str) -> bool {
        self.record(Entry::Scan {
            scan,
            frame_id: frame_id.to_owned(),
        })
    }

    /// The live drop counter (for a status report elsewhere).
    pub fn dropped_counter(&self) -> Arc<AtomicU64> {
        self.dropped.clone()
    }

    /// Messages dropped so far because the queue was full (or the writer had failed).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes what is queued, closes the file (summary, index, footer) and reports.
    pub fn finish(mut self) -> Result<RecorderStats, RecordError> {
        self.sender = None;
        let thread = self.thread.take().expect("finish runs once");
        let mut stats = thread
            .join()
            .map_err(|_| RecordError::Panicked(self.path.clone()))??;
        stats.dropped = self.dropped();
        Ok(stats)
    }
}

impl Drop for Recorder {
    /// Finishes the file when the recorder goes out of scope without [`Recorder::finish`].
    fn drop(&mut self) {
        self.sender = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The writer loop: write what arrives, close the chunk when the interval is over, finish when
/// every sender is gone.
fn run_writer(
    mut writer: super::writer::ChannelWriter,
    receiver: &Receiver<Entry>,
    interval: Duration,
) -> Result<RecorderStats, RecordError> {
    let mut deadline = Instant::now() + interval;
    loop {
        let timeout = deadline.saturating_duration_since(Instant::now());
        match receiver.recv_timeout(timeout) {
            Ok(entry) => writer.write(entry)?,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= deadline {
            writer.flush_chunk()?;
            deadline = Instant::now() + interval;
        }
    }
    writer.finish()
}
