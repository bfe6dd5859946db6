//! The writer thread's side of a recording: channels, sequence numbers, chunk flushing.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::entry::{EncodedMessage, Entry, RecordError, RecorderConfig, RecorderStats, encode};

/// An open MCAP file with one protobuf channel per topic, added on first use.
pub(crate) struct ChannelWriter {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    /// Topic → (channel id, next sequence number).
    channels: BTreeMap<String, (u16, u32)>,
    stats: RecorderStats,
    /// A message was written since the last flush.
    dirty: bool,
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
        let mut writer = writer;
        for (name, metadata) in &config.metadata {
            let record = mcap::records::Metadata {
                name: name.clone(),
                metadata: metadata.clone(),
            };
            writer
                .write_metadata(&record)
                .map_err(|source| RecordError::Mcap {
                    path: path.to_owned(),
                    source,
                })?;
        }
        Ok(Self {
            writer,
            path: path.to_owned(),
            channels: BTreeMap::new(),
            stats: RecorderStats::default(),
            dirty: false,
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

    /// The channel of `m.topic` and its next sequence number, adding schema and channel if new.
    fn channel(&mut self, m: &EncodedMessage) -> Result<(u16, u32), RecordError> {
        if let Some(entry) = self.channels.get_mut(&m.topic) {
            entry.1 = entry.1.wrapping_add(1);
            return Ok((entry.0, entry.1 - 1));
        }
        let added = self
            .writer
            .add_schema(&m.schema_name, &m.schema_encoding, &m.schema_data)
            .and_then(|schema_id| {
                self.writer
                    .add_channel(schema_id, &m.topic, &m.message_encoding, &BTreeMap::new())
            });
        let id = added.map_err(|e| self.mcap_error(e))?;
        self.channels.insert(m.topic.clone(), (id, 1));
        Ok((id, 0))
    }

    /// Encodes and writes one message.
    pub(crate) fn write(&mut self, entry: Entry) -> Result<(), RecordError> {
        let m = encode(entry);
        let (channel_id, sequence) = self.channel(&m)?;
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: m.log_time_ns,
            publish_time: m.log_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, &m.data)
            .map_err(|e| self.mcap_error(e))?;
        *self.stats.messages.entry(m.topic).or_insert(0) += 1;
        self.dirty = true;
        Ok(())
    }

    /// Closes the open chunk (if any) and hands it to the OS: from now on it survives a crash.
    pub(crate) fn flush_chunk(&mut self) -> Result<(), RecordError> {
        if self.dirty {
            self.writer.flush().map_err(|e| self.mcap_error(e))?;
            self.stats.interval_flushes += 1;
            self.dirty = false;
        }
        Ok(())
    }

    /// Writes the summary and footer and closes the file.
    pub(crate) fn finish(mut self) -> Result<RecorderStats, RecordError> {
        self.writer.finish().map_err(|e| self.mcap_error(e))?;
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
