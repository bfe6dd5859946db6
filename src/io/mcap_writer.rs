//! The writer thread's side of a recording: channels, sequence numbers, chunk flushing.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::mcap_record::{Entry, RecordError, RecorderConfig, RecorderStats, encode};
use crate::wire::FILE_DESCRIPTOR_SET;

/// Schema and message encoding of our channels.
pub(crate) const PROTOBUF: &str = "protobuf";

/// An open MCAP file with one protobuf channel per topic, added on first use.
pub(crate) struct ChannelWriter {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    /// Topic → (channel id, next sequence number).
    channels: BTreeMap<&'static str, (u16, u32)>,
    stats: RecorderStats,
}

impl ChannelWriter {
    /// Creates the file and writes the MCAP header.
    pub(crate) fn create(path: &Path, config: &RecorderConfig) -> Result<Self, RecordError> {
        let io_error = |source| RecordError::Io {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(io_error)?;
        let options = mcap::WriteOptions::new()
            .profile("")
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(config.zstd_level)
            .compression_threads(0)
            .chunk_size(Some(config.chunk_bytes));
        let writer = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| RecordError::Mcap {
                path: path.to_owned(),
                source,
            })?;
        Ok(Self {
            writer,
            path: path.to_owned(),
            channels: BTreeMap::new(),
            stats: RecorderStats::default(),
        })
    }

    /// An I/O failure keeps its cause (e.g. "No space left on device"), which the MCAP error's
    /// message leaves out.
    fn mcap_error(&self, source: mcap::McapError) -> RecordError {
        if let mcap::McapError::Io(source) = source {
            return RecordError::Io {
                path: self.path.clone(),
                source,
            };
        }
        RecordError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// The channel of `topic` and its next sequence number, adding schema and channel if new.
    fn channel(&mut self, topic: &'static str, schema: &str) -> Result<(u16, u32), RecordError> {
        if let Some(entry) = self.channels.get_mut(topic) {
            entry.1 = entry.1.wrapping_add(1);
            return Ok((entry.0, entry.1 - 1));
        }
        let added = self
            .writer
            .add_schema(schema, PROTOBUF, FILE_DESCRIPTOR_SET)
            .and_then(|schema_id| {
                self.writer
                    .add_channel(schema_id, topic, PROTOBUF, &BTreeMap::new())
            });
        let id = added.map_err(|e| self.mcap_error(e))?;
        self.channels.insert(topic, (id, 1));
        Ok((id, 0))
    }

    /// Encodes and writes one message.
    pub(crate) fn write(&mut self, entry: Entry) -> Result<(), RecordError> {
        let (topic, schema, log_time, data) = encode(entry);
        let (channel_id, sequence) = self.channel(topic, &schema)?;
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time,
            publish_time: log_time,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| self.mcap_error(e))?;
        *self.stats.messages.entry(topic.to_owned()).or_insert(0) += 1;
        Ok(())
    }

    /// Closes the open chunk (if any) and hands it to the OS: from now on it survives a crash.
    pub(crate) fn flush_chunk(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(|e| self.mcap_error(e))?;
        self.stats.chunks_flushed += 1;
        Ok(())
    }

    /// Writes the summary and footer and closes the file.
    pub(crate) fn finish(mut self) -> Result<RecorderStats, RecordError> {
        self.writer.finish().map_err(|e| self.mcap_error(e))?;
        self.stats.chunks_flushed += 1;
        drop(self.writer);
        self.stats.file_bytes = std::fs::metadata(&self.path)
            .map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?
            .len();
        Ok(self.stats)
    }
}
