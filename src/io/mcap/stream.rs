//! The message stream under [`super::read`]: `mcap::sans_io::LinearReader` records (chunks
//! decompressed), each record's length prefixes checked against its remaining bytes BEFORE the
//! crate parses it, schemas and channels linked as `mcap::io::MessageReader` does.
//!
//! Why not `MessageReader`: the crate (0.26) reads a string as `count = len` with
//! `reserve_exact(len)`, so a corrupt `u32` length in a 300-byte file reserves up to 4 GiB before
//! it finds the record short; on a small robot that allocation aborts the process.

use std::io::{ErrorKind, Read};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Channel, McapError};

/// One MCAP metadata record: its name and its map.
pub type MetadataRecord = (String, std::collections::BTreeMap<String, String>);

/// A length prefix (or fixed field) of a record that does not fit in the record's bytes.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "record {record} (opcode {opcode:#04x}): {field} length {length} exceeds the record's \
     {remaining} remaining bytes"
)]
pub struct RecordLengthError {
    /// The record's index in the stream (0-based, records inside chunks counted too).
    pub record: u64,
    /// Its opcode.
    pub opcode: u8,
    /// The field whose length is wrong.
    pub field: &'static str,
    /// The length the record claims (or a fixed field needs).
    pub length: u64,
    /// The record's bytes left at that field.
    pub remaining: usize,
}

/// Why the stream stopped.
#[derive(Debug)]
pub(crate) enum StreamError {
    /// Reported by the `mcap` crate.
    Mcap(McapError),
    /// Found by our own length check.
    Length(RecordLengthError),
}

/// A field of a record, as the crate's parser reads it.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size fields (bytes).
    Fixed(&'static str, u64),
    /// A `u32` byte length and that many bytes (a string or the schema data).
    Bytes32(&'static str),
    /// A `u64` byte length, that many bytes and a `u32` CRC (attachment data).
    Bytes64Crc(&'static str),
    /// A `u32` byte length of string pairs.
    StrMap(&'static str),
    /// A `u32` byte length of fixed-size entries of this many bytes (int maps, index vectors).
    Entries(&'static str, u64),
}

use Field::{Bytes32, Bytes64Crc, Entries, Fixed, StrMap};

/// The fields `mcap::parse_record` reads for `opcode` (MCAP spec, crate `records.rs`).
fn layout(opcode: u8) -> &'static [Field] {
    match opcode {
        op::HEADER => &[Bytes32("profile"), Bytes32("library")],
        op::FOOTER => &[Fixed("footer", 8 + 8 + 4)],
        op::SCHEMA => &[
            Fixed("schema id", 2),
            Bytes32("Schema name"),
            Bytes32("Schema encoding"),
            Bytes32("Schema data"),
        ],
        op::CHANNEL => &[
            Fixed("channel and schema ids", 2 + 2),
            Bytes32("Channel topic"),
            Bytes32("Channel message encoding"),
            StrMap("Channel metadata"),
        ],
        op::MESSAGE => &[Fixed("message header", 2 + 4 + 8 + 8)],
        op::CHUNK => &[
            Fixed("chunk header", 8 + 8 + 8 + 4),
            Bytes32("Chunk compression"),
            Fixed("chunk compressed size", 8),
        ],
        op::MESSAGE_INDEX => &[Fixed("channel id", 2), Entries("MessageIndex records", 16)],
        op::CHUNK_INDEX => &[
            Fixed("chunk index times and offsets", 8 * 4),
            Entries("ChunkIndex message index offsets", 2 + 8),
            Fixed("message index length", 8),
            Bytes32("ChunkIndex compression"),
            Fixed("chunk sizes", 8 + 8),
        ],
        op::ATTACHMENT => &[
            Fixed("attachment times", 8 + 8),
            Bytes32("Attachment name"),
            Bytes32("Attachment media type"),
            Bytes64Crc("Attachment data"),
        ],
        op::ATTACHMENT_INDEX => &[
            Fixed("attachment index fields", 8 * 5),
            Bytes32("AttachmentIndex name"),
            Bytes32("AttachmentIndex media type"),
        ],
        op::STATISTICS => &[
            Fixed("statistics counts and times", 8 + 2 + 4 * 4 + 8 + 8),
            Entries("Statistics channel message counts", 2 + 8),
        ],
        op::METADATA => &[Bytes32("Metadata name"), StrMap("Metadata map")],
        op::METADATA_INDEX => &[
            Fixed("metadata index offsets", 8 + 8),
            Bytes32("MetadataIndex name"),
        ],
        op::SUMMARY_OFFSET => &[Fixed("summary offset", 1 + 8 + 8)],
        op::DATA_END => &[Fixed("data end", 4)],
        _ => &[],
    }
}

/// The unread bytes of a record body being checked.
struct Walk<'a> {
    rest: &'a [u8],
    opcode: u8,
}

impl Walk<'_> {
    fn take(&mut self, field: &'static str, length: u64) -> Result<(), RecordLengthError> {
        match usize::try_from(length) {
            Ok(n) if n <= self.rest.len() => {
                self.rest = &self.rest[n..];
                Ok(())
            }
            _ => Err(RecordLengthError {
                record: 0,
                opcode: self.opcode,
                field,
                length,
                remaining: self.rest.len(),
            }),
        }
    }

    fn le<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], RecordLengthError> {
        let bytes = self.rest.get(..N).and_then(|b| <[u8; N]>::try_from(b).ok());
        self.take(field, N as u64)?;
        Ok(bytes.unwrap_or([0; N]))
    }

    fn u32(&mut self, field: &'static str) -> Result<u64, RecordLengthError> {
        self.le::<4>(field)
            .map(|b| u64::from(u32::from_le_bytes(b)))
    }

    fn u64(&mut self, field: &'static str) -> Result<u64, RecordLengthError> {
        self.le::<8>(field).map(u64::from_le_bytes)
    }

    fn field(&mut self, field: Field) -> Result<(), RecordLengthError> {
        match field {
            Fixed(name, n) => self.take(name, n),
            Bytes32(name) => {
                let len = self.u32(name)?;
                self.take(name, len)
            }
            Bytes64Crc(name) => {
                let len = self.u64(name)?;
                self.take(name, len.saturating_add(4))
            }
            StrMap(name) => {
                // As the crate: pairs of strings while fewer than `len` bytes are consumed.
                let len = self.u32(name)?;
                let start = self.rest.len();
                while ((start - self.rest.len()) as u64) < len {
                    self.field(Bytes32(name))?;
                    self.field(Bytes32(name))?;
                }
                Ok(())
            }
            Entries(name, size) => {
                let len = self.u32(name)?;
                self.take(name, len.div_ceil(size) * size)
            }
        }
    }
}

/// Checks every length prefix `mcap::parse_record` would trust in a record body.
pub(crate) fn check_record(opcode: u8, body: &[u8]) -> Result<(), RecordLengthError> {
    let mut walk = Walk { rest: body, opcode };
    layout(opcode).iter().try_for_each(|&f| walk.field(f))
}

/// A message linked to its channel; its data borrows the stream's buffer.
pub(crate) struct RawMessage<'a> {
    /// Its channel (and schema).
    pub channel: Arc<Channel<'static>>,
    /// MCAP log time (ns).
    pub log_time: u64,
    /// The payload.
    pub data: &'a [u8],
}

/// Linked messages of an MCAP source, in file order; nothing after the first error.
pub(crate) struct Messages<R> {
    source: R,
    reader: LinearReader,
    channels: ChannelAccumulator<'static>,
    records: u64,
    past_data_end: bool,
    done: bool,
    data: Vec<u8>,
    /// The metadata records passed so far (name, map).
    metadata: Vec<MetadataRecord>,
}

impl<R: Read> Messages<R> {
    /// Reads `source` with `options` (chunks are always opened).
    pub(crate) fn new(source: R, options: LinearReaderOptions) -> Self {
        Self {
            source,
            reader: LinearReader::new_with_options(options.with_emit_chunks(false)),
            channels: ChannelAccumulator::default(),
            records: 0,
            past_data_end: false,
            done: false,
            data: Vec::new(),
            metadata: Vec::new(),
        }
    }

    /// The next message, `None` at the end or after an error.
    pub(crate) fn next_message(&mut self) -> Option<Result<RawMessage<'_>, StreamError>> {
        while !self.done {
            let event = match self.reader.next_event() {
                None => break,
                Some(Ok(event)) => event,
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(StreamError::Mcap(e)));
                }
            };
            let (opcode, body) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    if let Err(e) = fill(&mut self.source, &mut self.reader, need) {
                        self.done = true;
                        return Some(Err(StreamError::Mcap(e.into())));
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = self.records;
            self.records += 1;
            let linked = link(
                &mut self.channels,
                &mut self.past_data_end,
                (record, opcode, body),
                &mut self.data,
                &mut self.metadata,
            );
            match linked {
                Ok(None) => {}
                Ok(Some((channel, log_time))) => {
                    return Some(Ok(RawMessage {
                        channel,
                        log_time,
                        data: &self.data,
                    }));
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        self.done = true;
        None
    }

    /// The metadata records passed so far, taken out.
    pub(crate) fn take_metadata(&mut self) -> Vec<MetadataRecord> {
        std::mem::take(&mut self.metadata)
    }
}

/// Reads up to `need` bytes into the reader (zero at the end of the source).
fn fill<R: Read>(source: &mut R, reader: &mut LinearReader, need: usize) -> std::io::Result<()> {
    let read = loop {
        match source.read(reader.insert(need)) {
            Ok(n) => break n,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
    };
    reader.notify_read(read);
    Ok(())
}

/// Checks and parses one record; a message comes back as its channel and log time, its payload
/// copied to `data`. After a data end record (the summary repeats schemas and channels) a
/// schema or channel that conflicts with an earlier one is not an error, as in the crate. Unlike
/// the crate, which cannot be asked whether a record came from a chunk, messages after it are
/// still read: a stray data end record inside a chunk must not silently drop the rest.
fn link(
    channels: &mut ChannelAccumulator<'static>,
    past_data_end: &mut bool,
    (index, opcode, body): (u64, u8, &[u8]),
    data: &mut Vec<u8>,
    metadata: &mut Vec<MetadataRecord>,
) -> Result<Option<(Arc<Channel<'static>>, u64)>, StreamError> {
    check_record(opcode, body)
        .map_err(|e| StreamError::Length(RecordLengthError { record: index, ..e }))?;
    let record = mcap::parse_record(opcode, body).map_err(StreamError::Mcap)?;
    let added = match record {
        Record::Schema { header, data } => channels.add_schema_from_slice(header, &data),
        Record::Channel(channel) => channels.add_channel(channel),
        Record::Message {
            header,
            data: payload,
        } => {
            let Some(channel) = channels.get(header.channel_id) else {
                return Err(StreamError::Mcap(McapError::UnknownChannel(
                    header.sequence,
                    header.channel_id,
                )));
            };
            data.clear();
            data.extend_from_slice(&payload);
            return Ok(Some((channel, header.log_time)));
        }
        Record::DataEnd(_) => {
            *past_data_end = true;
            Ok(())
        }
        Record::Metadata(m) => {
            metadata.push((m.name, m.metadata));
            Ok(())
        }
        _ => Ok(()),
    };
    match added {
        Err(e) if !*past_data_end => Err(StreamError::Mcap(e)),
        _ => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Schema record body: id, name, encoding, data, each length as given.
    fn schema(name_len: u32, name: &[u8]) -> Vec<u8> {
        let mut body = 1u16.to_le_bytes().to_vec();
        body.extend(name_len.to_le_bytes());
        body.extend(name);
        for field in [&b"protobuf"[..], b"data"] {
            body.extend((field.len() as u32).to_le_bytes());
            body.extend(field);
        }
        body
    }

    #[test]
    fn a_valid_schema_passes_and_parses() {
        let body = schema(4, b"Scan");
        assert_eq!(check_record(op::SCHEMA, &body), Ok(()));
        assert!(mcap::parse_record(op::SCHEMA, &body).is_ok());
    }

    #[test]
    fn a_huge_schema_name_length_is_rejected() {
        let body = schema(4_294_967_000, b"Scan");
        let err = check_record(op::SCHEMA, &body).unwrap_err();
        assert_eq!(err.field, "Schema name");
        assert_eq!(err.length, 4_294_967_000);
        assert_eq!(err.remaining, body.len() - 6);
        assert!(err.to_string().contains("exceeds the record's"), "{err}");
    }

    #[test]
    fn a_string_one_byte_past_the_end_is_rejected() {
        let mut body = 1u16.to_le_bytes().to_vec();
        body.extend(5u32.to_le_bytes());
        body.extend(b"Scan");
        assert_eq!(check_record(op::SCHEMA, &body).unwrap_err().length, 5);
    }

    #[test]
    fn channel_metadata_strings_are_checked() {
        let mut body = [1u16.to_le_bytes(), 1u16.to_le_bytes()].concat();
        for field in [&b"/scan"[..], b"protobuf"] {
            body.extend((field.len() as u32).to_le_bytes());
            body.extend(field);
        }
        let good = body.clone();
        body.extend(12u32.to_le_bytes());
        body.extend(1u32.to_le_bytes());
        body.extend(b"k");
        body.extend(3_000_000_000u32.to_le_bytes());
        let err = check_record(op::CHANNEL, &body).unwrap_err();
        assert_eq!(err.field, "Channel metadata");
        assert_eq!(err.length, 3_000_000_000);
        let mut good = good;
        good.extend(10u32.to_le_bytes());
        good.extend([1, 0, 0, 0, b'k', 1, 0, 0, 0, b'v']);
        assert_eq!(check_record(op::CHANNEL, &good), Ok(()));
        assert!(mcap::parse_record(op::CHANNEL, &good).is_ok());
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_rejected() {
        let mut body = vec![0u8; 16];
        body.extend([0u8; 8]);
        body.extend(2u64.to_le_bytes());
        body.extend([7, 7]);
        let err = check_record(op::ATTACHMENT, &body).unwrap_err();
        assert_eq!(err.field, "Attachment data");
        body.extend([0u8; 4]);
        assert_eq!(check_record(op::ATTACHMENT, &body), Ok(()));
    }

    /// Two channels, six messages, in uncompressed chunks of about 64 bytes.
    fn small_file() -> Vec<u8> {
        let mut out = Vec::new();
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(64))
            .create(std::io::Cursor::new(&mut out))
            .unwrap();
        let schema = writer.add_schema("S", "jsonschema", b"{}").unwrap();
        let a = writer
            .add_channel(schema, "/a", "json", &Default::default())
            .unwrap();
        let b = writer
            .add_channel(0, "/b", "raw", &Default::default())
            .unwrap();
        for sequence in 0..6u32 {
            let header = mcap::records::MessageHeader {
                channel_id: if sequence % 2 == 0 { a } else { b },
                sequence,
                log_time: u64::from(sequence) * 10,
                publish_time: 0,
            };
            writer
                .write_to_known_channel(&header, &[sequence as u8; 20])
                .unwrap();
        }
        writer.finish().unwrap();
        drop(writer);
        out
    }

    /// Topic, log time and payload of a message.
    type Received = (String, u64, Vec<u8>);

    fn read_all(bytes: &[u8]) -> (Vec<Received>, Option<StreamError>) {
        let mut messages = Messages::new(bytes, LinearReaderOptions::default());
        let mut out = Vec::new();
        while let Some(m) = messages.next_message() {
            match m {
                Ok(m) => out.push((m.channel.topic.clone(), m.log_time, m.data.to_vec())),
                Err(e) => return (out, Some(e)),
            }
        }
        (out, None)
    }

    #[test]
    fn reads_what_the_crate_reads() {
        let file = small_file();
        let (ours, error) = read_all(&file);
        assert!(error.is_none(), "{error:?}");
        let theirs: Vec<_> = mcap::io::MessageReader::new(&file[..])
            .map(|m| m.map(|m| (m.channel.topic.clone(), m.log_time, m.data.to_vec())))
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(ours.len(), 6);
        assert_eq!(ours, theirs);
    }

    #[test]
    fn a_stray_data_end_in_a_chunk_loses_no_message() {
        let file = small_file();
        let chunk = 8 + 1 + 8 + u64::from_le_bytes(file[9..17].try_into().unwrap()) as usize;
        assert_eq!(file[chunk], op::CHUNK, "the header is followed by a chunk");
        let body = chunk + 9;
        // Fixed fields (28 bytes), the compression string (length 0), then the records length.
        let records_len_at = body + 28 + 4;
        let data_end = [op::DATA_END, 4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        let mut spliced = file.clone();
        for at in [chunk + 1, body + 16, records_len_at] {
            let old = u64::from_le_bytes(spliced[at..at + 8].try_into().unwrap());
            spliced[at..at + 8].copy_from_slice(&(old + data_end.len() as u64).to_le_bytes());
        }
        spliced[body + 24..body + 28].fill(0);
        let records_at = records_len_at + 8;
        spliced.splice(records_at..records_at, data_end);
        let (ours, error) = read_all(&spliced);
        assert!(error.is_none(), "{error:?}");
        assert_eq!(ours, read_all(&file).0);
    }
}
