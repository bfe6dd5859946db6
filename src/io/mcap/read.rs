//! Reading MCAP files: scans and poses from our recordings (`egomap.v1.*` protobuf channels) and
//! scans from foreign ROS 2 files (`sensor_msgs/msg/PointCloud2`, `ros2msg` schema, `cdr`).
//!
//! Reading is streaming and tolerant: a message that cannot be decoded is an `Err` item and
//! reading goes on; a file that ends early or is corrupt ends the iteration after its last good
//! chunk, and [`RecordingReader::warning`] says why, so nothing before the damage is lost.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use mcap::sans_io::LinearReaderOptions;
use prost::{Message, Name};

use super::stream::{Messages, RawMessage, StreamError};
pub use super::stream::{MetadataRecord, RecordLengthError};

use crate::assembler::{LaserInput, LaserLine, RotatorAngle};
use crate::io::pointcloud2::{self, PointCloud2Error, ScanConversion};
use crate::wire::{self, ScanLimits, WireError, proto};
use crate::{ImuSample, OdomSample, Scan};

/// The MCAP magic at the start of every file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Schema name of ROS 2 point clouds.
pub const POINTCLOUD2_SCHEMA: &str = "sensor_msgs/msg/PointCloud2";
/// No record or chunk may exceed this (bytes): a corrupt length is an error, not an allocation.
const RECORD_LENGTH_LIMIT: usize = 1 << 30;
/// A chunk may decompress to at most this many times the size of the whole source (zstd on point
/// clouds reaches 3-10x): a lying `uncompressed_size` in a small file must not allocate a GiB.
const MAX_EXPANSION: usize = 64;

/// The record (and decompressed chunk) length limit for a source of `len` bytes, if known.
pub(super) fn record_limit(len: Option<u64>) -> usize {
    match len {
        Some(len) => usize::try_from(len)
            .unwrap_or(usize::MAX)
            .saturating_mul(MAX_EXPANSION)
            .clamp(1 << 20, RECORD_LENGTH_LIMIT),
        None => RECORD_LENGTH_LIMIT,
    }
}

/// Why a file or a message could not be read.
#[derive(Debug, thiserror::Error)]
pub enum McapReadError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{0}: not an MCAP file")]
    NotMcap(PathBuf),
    /// The file is truncated or corrupt after the messages read so far.
    #[error("{path}: stopped after {messages} messages: {}", damage(source))]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        messages: u64,
        /// What the MCAP reader found.
        source: mcap::McapError,
    },
    /// A record or chunk claims more bytes than the whole file holds: the file was cut (or the
    /// length is corrupt) after the messages read so far.
    #[error(
        "{path}: truncated after {messages} messages: a record claims {claimed} bytes, the whole \
         file has {len}"
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Messages read before the cut.
        messages: u64,
        /// The length the record or chunk claims (bytes).
        claimed: u64,
        /// The file's length (bytes).
        len: u64,
    },
    /// A record of the file claims a string or byte length past its own end: the file is corrupt
    /// after the messages read so far (checked before parsing, so nothing is allocated for it).
    #[error("{path}: stopped after {messages} messages: {source}")]
    BadLength {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        messages: u64,
        /// The record and field.
        source: RecordLengthError,
    },
    /// An `egomap.v1` message failed to decode or validate.
    #[error("{topic} message {index}: {source}")]
    Wire {
        /// Its topic.
        topic: String,
        /// Its index on that topic (0-based).
        index: u64,
        /// What is wrong.
        source: WireError,
    },
    /// A PointCloud2 message failed to decode or convert.
    #[error("{topic} message {index}: {source}")]
    PointCloud2 {
        /// Its topic.
        topic: String,
        /// Its index on that topic (0-based).
        index: u64,
        /// What is wrong.
        source: PointCloud2Error,
    },
    /// A line or rotator reading was refused, or lines were dropped, by the assembler.
    #[error("rotating 2D laser: {0}")]
    Assembly(#[from] crate::assembler::AssemblyError),
    /// The reader's settings are invalid.
    #[error("invalid reader settings: {0}")]
    Config(String),
    /// The requested scan topic has a schema this reader does not understand.
    #[error("{topic}: unsupported schema `{schema}` (encoding `{encoding}`) for scans")]
    UnsupportedSchema {
        /// The topic.
        topic: String,
        /// Its schema name.
        schema: String,
        /// Its schema encoding.
        encoding: String,
    },
}

/// What the MCAP reader found, in words: an end in the middle of a record is a truncation.
fn damage(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::UnexpectedEof => {
            "truncated: the file ends in the middle of a record".into()
        }
        other => other.to_string(),
    }
}

/// One thing read from a file.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// A scan (ours or a converted PointCloud2).
    Scan {
        /// Its topic.
        topic: String,
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The scan.
        scan: Scan,
    },
    /// A pose estimate from one of our recordings.
    Pose {
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The pose message.
        pose: Box<proto::PoseEstimate>,
    },
    /// A line of a rotating 2D laser (`egomap.v1.LaserLine`), unchecked: the assembler checks it.
    Line {
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The line.
        line: Box<LaserLine>,
    },
    /// A reading of the rotator (`egomap.v1.RotatorAngle`).
    Rotator {
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The reading.
        angle: RotatorAngle,
    },
    /// An IMU sample (`egomap.v1.ImuSample`).
    Imu {
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The sample.
        sample: ImuSample,
    },
    /// An odometry sample from one of our recordings.
    Odometry {
        /// MCAP log time (ns).
        log_time_ns: u64,
        /// The sample.
        sample: OdomSample,
    },
}

/// What to read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Read scans only from this topic; `None`: from every scan channel.
    pub scan_topic: Option<String>,
    /// Limits for our scans.
    pub limits: ScanLimits,
    /// How PointCloud2 messages become scans.
    pub conversion: ScanConversion,
}

/// What a channel carries, by schema.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Scan,
    Pose,
    Odometry,
    Imu,
    Line,
    Rotator,
    PointCloud2,
    Other,
}

fn kind(channel: &mcap::Channel<'_>) -> Kind {
    let Some(schema) = &channel.schema else {
        return Kind::Other;
    };
    match (schema.encoding.as_str(), channel.message_encoding.as_str()) {
        ("protobuf", "protobuf") if schema.name == proto::Scan::full_name() => Kind::Scan,
        ("protobuf", "protobuf") if schema.name == proto::PoseEstimate::full_name() => Kind::Pose,
        ("protobuf", "protobuf") if schema.name == proto::OdometrySample::full_name() => {
            Kind::Odometry
        }
        ("protobuf", "protobuf") if schema.name == proto::ImuSample::full_name() => Kind::Imu,
        ("protobuf", "protobuf") if schema.name == proto::LaserLine::full_name() => Kind::Line,
        ("protobuf", "protobuf") if schema.name == proto::RotatorAngle::full_name() => {
            Kind::Rotator
        }
        ("ros2msg", "cdr") if schema.name == POINTCLOUD2_SCHEMA => Kind::PointCloud2,
        _ => Kind::Other,
    }
}

/// The file, checked for the MCAP magic, and its length.
pub(super) fn open(path: &Path) -> Result<(BufReader<File>, u64), McapReadError> {
    let io = |source| McapReadError::Io {
        path: path.to_owned(),
        source,
    };
    let mut file = File::open(path).map_err(io)?;
    let mut magic = [0u8; 8];
    if file.read_exact(&mut magic).is_err() || &magic != MAGIC {
        return Err(McapReadError::NotMcap(path.to_owned()));
    }
    file.rewind().map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    Ok((BufReader::with_capacity(1 << 20, file), len))
}

/// The hardened message stream of a source, no record longer than `limit` bytes.
pub(super) fn message_reader<R: Read>(source: R, limit: usize) -> Messages<R> {
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(limit);
    Messages::new(source, options)
}

/// The warning for a stream of `source_len` bytes (when known) that stopped after `messages`
/// messages: a record or chunk claiming more bytes than the whole source is a truncation.
pub(super) fn stopped(
    path: &Path,
    source_len: Option<u64>,
    messages: u64,
    error: StreamError,
) -> McapReadError {
    let path = path.to_owned();
    let claimed = match &error {
        StreamError::Mcap(mcap::McapError::ChunkTooLarge(len)) => Some(*len),
        StreamError::Mcap(mcap::McapError::RecordTooLarge { len, .. }) => Some(*len),
        _ => None,
    };
    if let (Some(claimed), Some(len)) = (claimed, source_len)
        && claimed > len
    {
        return McapReadError::Truncated {
            path,
            messages,
            claimed,
            len,
        };
    }
    match error {
        StreamError::Mcap(source) => McapReadError::Damaged {
            path,
            messages,
            source,
        },
        StreamError::Length(source) => McapReadError::BadLength {
            path,
            messages,
            source,
        },
    }
}

/// Scans, poses and odometry of an MCAP file, in file order.
pub struct RecordingReader<R: Read> {
    messages: Messages<R>,
    decoder: Decoder,
    path: PathBuf,
    source_len: Option<u64>,
    read: u64,
    warning: Option<McapReadError>,
}

/// What decodes messages: the options and a message counter per topic.
struct Decoder {
    options: ReadOptions,
    per_topic: BTreeMap<String, u64>,
}

impl RecordingReader<BufReader<File>> {
    /// Opens a file.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, McapReadError> {
        let (file, len) = open(path)?;
        Ok(Self::with_source_len(file, path, options, len))
    }
}

impl<R: Read> RecordingReader<R> {
    /// Reads from any source; `name` names it in errors.
    pub fn new(source: R, name: &Path, options: ReadOptions) -> Self {
        Self::with_len(source, name, options, None)
    }

    /// Reads from a source of `len` bytes: no chunk may decompress to more than 64 times that
    /// (a small corrupt input cannot make the reader allocate gigabytes).
    pub fn with_source_len(source: R, name: &Path, options: ReadOptions, len: u64) -> Self {
        Self::with_len(source, name, options, Some(len))
    }

    fn with_len(source: R, name: &Path, options: ReadOptions, source_len: Option<u64>) -> Self {
        Self {
            messages: message_reader(source, record_limit(source_len)),
            source_len,
            decoder: Decoder {
                options,
                per_topic: BTreeMap::new(),
            },
            path: name.to_owned(),
            read: 0,
            warning: None,
        }
    }

    /// Why reading stopped before the end of a complete file, once the iteration is over:
    /// truncation or corruption ([`McapReadError::Damaged`], [`McapReadError::Truncated`],
    /// [`McapReadError::BadLength`]).
    /// `None` for an intact file.
    pub fn warning(&self) -> Option<&McapReadError> {
        self.warning.as_ref()
    }

    /// [`Self::warning`], taken out.
    pub fn take_warning(&mut self) -> Option<McapReadError> {
        self.warning.take()
    }
}

impl Decoder {
    /// Decodes one message, `None` for channels it does not read.
    fn decode(&mut self, message: &RawMessage<'_>) -> Option<Result<Record, McapReadError>> {
        let topic = &message.channel.topic;
        let kind = kind(&message.channel);
        let wanted_scan_topic = self
            .options
            .scan_topic
            .as_deref()
            .is_none_or(|t| t == topic);
        let is_scan = matches!(kind, Kind::Scan | Kind::PointCloud2);
        if is_scan && !wanted_scan_topic {
            return None;
        }
        if kind == Kind::Other {
            return self.unsupported(message);
        }
        let counter = self.per_topic.entry(topic.clone()).or_insert(0);
        let index = *counter;
        *counter += 1;
        let log_time_ns = message.log_time;
        let wire_error = |source| McapReadError::Wire {
            topic: topic.clone(),
            index,
            source,
        };
        let data = message.data;
        Some(match kind {
            Kind::Scan => proto::Scan::decode(data)
                .map_err(WireError::from)
                .and_then(|m| wire::scan_from_proto(&m, &self.options.limits))
                .map(|scan| Record::Scan {
                    topic: topic.clone(),
                    log_time_ns,
                    scan,
                })
                .map_err(wire_error),
            Kind::PointCloud2 => pointcloud2::scan_from_cdr(data, index, &self.options.conversion)
                .map(|scan| Record::Scan {
                    topic: topic.clone(),
                    log_time_ns,
                    scan,
                })
                .map_err(|source| McapReadError::PointCloud2 {
                    topic: topic.clone(),
                    index,
                    source,
                }),
            Kind::Pose => proto::PoseEstimate::decode(data)
                .map(|pose| Record::Pose {
                    log_time_ns,
                    pose: Box::new(pose),
                })
                .map_err(|e| wire_error(e.into())),
            Kind::Line => wire::decode_line(data)
                .map(|line| Record::Line {
                    log_time_ns,
                    line: Box::new(line),
                })
                .map_err(wire_error),
            Kind::Rotator => wire::decode_rotator(data)
                .map(|angle| Record::Rotator { log_time_ns, angle })
                .map_err(wire_error),
            Kind::Odometry => proto::OdometrySample::decode(data)
                .map_err(WireError::from)
                .and_then(OdomSample::try_from)
                .map(|sample| Record::Odometry {
                    log_time_ns,
                    sample,
                })
                .map_err(wire_error),
            Kind::Imu => wire::decode_imu(data)
                .map(|sample| Record::Imu {
                    log_time_ns,
                    sample,
                })
                .map_err(wire_error),
            Kind::Other => unreachable!("handled above"),
        })
    }

    /// An error for a message on the requested scan topic that is no scan; `None` otherwise.
    fn unsupported(&self, message: &RawMessage<'_>) -> Option<Result<Record, McapReadError>> {
        let topic = &message.channel.topic;
        if self.options.scan_topic.as_deref() != Some(topic.as_str()) {
            return None;
        }
        let (schema, encoding) = message.channel.schema.as_ref().map_or_else(
            || (String::new(), String::new()),
            |s| (s.name.clone(), s.encoding.clone()),
        );
        Some(Err(McapReadError::UnsupportedSchema {
            topic: topic.clone(),
            schema,
            encoding,
        }))
    }
}

impl<R: Read> Iterator for RecordingReader<R> {
    type Item = Result<Record, McapReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.messages.next_message()? {
                Ok(message) => {
                    self.read += 1;
                    if let Some(item) = self.decoder.decode(&message) {
                        return Some(item);
                    }
                }
                Err(error) => {
                    self.warning = Some(stopped(&self.path, self.source_len, self.read, error));
                    return None;
                }
            }
        }
    }
}

/// The metadata records (name, map) before the first message of the file at `path`, where
/// egomap writes its own (`egomap`: version and configuration; `egomap.imu`: the IMU's mount).
/// Reading stops at the first message, the end or the first damage.
pub fn leading_metadata(path: &Path) -> Result<Vec<MetadataRecord>, McapReadError> {
    let (file, len) = open(path)?;
    let mut messages = message_reader(file, record_limit(Some(len)));
    let _first = messages.next_message().is_some();
    Ok(messages.take_metadata())
}

/// Everything [`read_recording`] found.
#[derive(Debug, Default)]
pub struct Recording {
    /// Scans in file order, with their topic and log time (ns).
    pub scans: Vec<Record>,
    /// Pose estimates in file order.
    pub poses: Vec<proto::PoseEstimate>,
    /// Odometry samples in file order.
    pub odometry: Vec<OdomSample>,
    /// IMU samples in file order.
    pub imu: Vec<ImuSample>,
    /// Lines and rotator readings in file order.
    pub laser: Vec<LaserInput>,
    /// Messages that failed to decode (reading went on).
    pub errors: Vec<McapReadError>,
    /// Why reading stopped early (truncated or corrupt file), if it did.
    pub warning: Option<McapReadError>,
}

impl Recording {
    /// The scans alone, in file order.
    pub fn scans(&self) -> impl Iterator<Item = &Scan> {
        self.scans.iter().filter_map(|r| match r {
            Record::Scan { scan, .. } => Some(scan),
            _ => None,
        })
    }
}

/// Reads a whole file into memory (for tests and small files; stream with [`RecordingReader`]).
pub fn read_recording(path: &Path, options: ReadOptions) -> Result<Recording, McapReadError> {
    let mut reader = RecordingReader::open(path, options)?;
    let mut out = Recording::default();
    for item in reader.by_ref() {
        match item {
            Ok(scan @ Record::Scan { .. }) => out.scans.push(scan),
            Ok(Record::Pose { pose, .. }) => out.poses.push(*pose),
            Ok(Record::Odometry { sample, .. }) => out.odometry.push(sample),
            Ok(Record::Imu { sample, .. }) => out.imu.push(sample),
            Ok(Record::Line { line, .. }) => out.laser.push(LaserInput::Line(*line)),
            Ok(Record::Rotator { angle, .. }) => out.laser.push(LaserInput::Angle(angle)),
            Err(e) => out.errors.push(e),
        }
    }
    out.warning = reader.warning.take();
    Ok(out)
}

/// One channel of an MCAP file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty without a schema).
    pub schema_name: String,
    /// Schema encoding (`protobuf`, `ros2msg`, ...; empty without a schema).
    pub schema_encoding: String,
    /// Message encoding (`protobuf`, `cdr`, ...).
    pub message_encoding: String,
    /// Messages read on it.
    pub messages: u64,
}

/// The topics of any MCAP file, sorted by name, and why reading stopped early if it did.
/// Counts every message by streaming through the file (works on truncated files too); a
/// channel without messages is not listed.
pub fn list_topics(path: &Path) -> Result<(Vec<TopicInfo>, Option<McapReadError>), McapReadError> {
    let (file, len) = open(path)?;
    Ok(list_topics_from(file, path, len))
}

/// [`list_topics`] of a source of `len` bytes (`name` names it in the warning).
pub fn list_topics_from<R: Read>(
    source: R,
    name: &Path,
    len: u64,
) -> (Vec<TopicInfo>, Option<McapReadError>) {
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    let mut messages = message_reader(source, record_limit(Some(len)));
    let mut read = 0;
    while let Some(message) = messages.next_message() {
        let message = match message {
            Ok(m) => m,
            Err(error) => {
                let warning = stopped(name, Some(len), read, error);
                return (topics.into_values().collect(), Some(warning));
            }
        };
        read += 1;
        let c = &message.channel;
        topics
            .entry(c.topic.clone())
            .or_insert_with(|| TopicInfo {
                topic: c.topic.clone(),
                schema_name: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                schema_encoding: c
                    .schema
                    .as_ref()
                    .map(|s| s.encoding.clone())
                    .unwrap_or_default(),
                message_encoding: c.message_encoding.clone(),
                messages: 0,
            })
            .messages += 1;
    }
    (topics.into_values().collect(), None)
}
