//! Where the scans of an offline run come from: a folder of frames, a dataset written by
//! `egomap sim`, or an MCAP file; each scan with the odometry and IMU samples that came before
//! it, the ground truth to evaluate against, and the IMU's mount when the input says it.

mod frames;
#[cfg(feature = "mcap")]
mod mcap;

use std::path::{Path, PathBuf};

pub use frames::{DEFAULT_FRAME_PERIOD_SECS, FrameScans};
#[cfg(feature = "mcap")]
pub use mcap::McapScans;

use super::RunError;
use crate::assembler::AssemblerConfig;
use crate::io::IoError;
use crate::io::poses::{PoseFormat, read_poses};
use crate::pipeline::ImuMount;
use crate::scan::{ImuSample, OdomSample, Scan};
use crate::trajectory::StampedPose;

/// One pipeline input: a scan and the odometry and IMU samples received since the previous scan.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanInput {
    /// The scan.
    pub scan: Scan,
    /// Odometry samples, oldest first (may be empty).
    pub odom: Vec<OdomSample>,
    /// IMU samples, oldest first (may be empty): hand them to the mapper before the scan.
    pub imu: Vec<ImuSample>,
    /// What the summary calls it (the frame's file, or the topic and sequence number).
    pub name: String,
}

/// The ground truth of a run, and what of it could not be used.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundTruth {
    /// The true `world_from_sensor` poses, in time order.
    pub poses: Vec<StampedPose>,
    /// Why part of it could not be used (malformed poses, a damaged file), for `gt_reason`.
    pub notes: Vec<String>,
}

impl From<Vec<StampedPose>> for GroundTruth {
    fn from(poses: Vec<StampedPose>) -> Self {
        Self {
            poses,
            notes: Vec::new(),
        }
    }
}

/// What to read from an input besides its scans.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceOptions {
    /// A ground-truth file (KITTI, TUM or BALM); default: a sim dataset's `gt.tum`, an MCAP
    /// file's own ground-truth channel.
    pub ground_truth: Option<PathBuf>,
    /// Its format; default: detected from the content.
    pub ground_truth_format: Option<PoseFormat>,
    /// MCAP input: read scans only from this topic (default: every scan channel).
    pub scan_topic: Option<String>,
    /// A folder of frames: the time between two frames (s), for frames without stamps; default:
    /// the ground truth's or BALM's times where known, else 0.1 s.
    pub frame_period_secs: Option<f64>,
    /// A folder of frames: a file with one time (s) per frame, in frame order (the first number
    /// of each line; `#` lines skipped); wins over every other source of frame times.
    pub frame_times: Option<PathBuf>,
    /// Inputs to skip at the start.
    pub skip: usize,
    /// Process at most this many inputs (after `skip`).
    pub max_scans: Option<usize>,
}

/// The scans of an input, in order; an input that cannot be read as a scan is an `Err` item
/// and reading goes on.
pub enum ScanSource {
    /// A folder of frames or a sim dataset.
    Frames(FrameScans),
    /// An MCAP file (its reader holds a 1 MiB buffer: boxed).
    #[cfg(feature = "mcap")]
    Mcap(Box<McapScans>),
}

impl ScanSource {
    /// Opens `input` (an MCAP file by its `.mcap` extension, else a folder) and its ground truth.
    pub fn open(
        input: &Path,
        options: &SourceOptions,
        assembler: &AssemblerConfig,
    ) -> Result<(Self, Option<GroundTruth>), RunError> {
        let file = options
            .ground_truth
            .as_deref()
            .map(|p| pose_file(p, options.ground_truth_format))
            .transpose()?;
        if is_mcap(input) {
            return open_mcap(input, options, assembler, file);
        }
        if input.is_file() {
            return Err(RunError::NotASequence(input.to_owned()));
        }
        let gt = file.as_ref().map(|(p, f, _)| (p.as_path(), *f));
        let timing = FrameTiming::of(options)?;
        let (frames, truth) = FrameScans::open(input, gt, &timing)?;
        Ok((Self::Frames(frames), truth))
    }

    /// The scans of `options`' `skip` and `max_scans`.
    pub fn window(self, options: &SourceOptions) -> Windowed {
        let len = self.len_hint();
        let max = options.max_scans.unwrap_or(usize::MAX);
        Windowed {
            len: len.map(|n| n.saturating_sub(options.skip).min(max)),
            skip: options.skip,
            left: max,
            source: self,
        }
    }

    /// How many inputs there are, when known before reading (for a progress bar).
    pub fn len_hint(&self) -> Option<usize> {
        match self {
            Self::Frames(frames) => Some(frames.len()),
            #[cfg(feature = "mcap")]
            Self::Mcap(_) => None,
        }
    }

    /// The mount of the input's IMU when the input says it (a sim dataset's `dataset.json`,
    /// an MCAP file's `egomap.imu` metadata record).
    pub fn imu_mount(&self) -> Option<ImuMount> {
        match self {
            Self::Frames(frames) => frames.imu_mount(),
            #[cfg(feature = "mcap")]
            Self::Mcap(scans) => scans.imu_mount(),
        }
    }

    /// Why reading stopped before the end of a damaged input, once the iteration is over.
    pub fn take_warning(&mut self) -> Option<RunError> {
        match self {
            Self::Frames(_) => None,
            #[cfg(feature = "mcap")]
            Self::Mcap(scans) => scans.take_warning().map(RunError::from),
        }
    }
}

impl Iterator for ScanSource {
    type Item = Result<ScanInput, RunError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Self::Frames(frames) => frames.next(),
            #[cfg(feature = "mcap")]
            Self::Mcap(scans) => scans.next().map(|r| r.map_err(RunError::from)),
        }
    }
}

/// A [`ScanSource`] from its `skip`-th input, at most `left` more.
pub struct Windowed {
    source: ScanSource,
    skip: usize,
    left: usize,
    len: Option<usize>,
}

impl Windowed {
    /// See [`ScanSource::imu_mount`].
    pub fn imu_mount(&self) -> Option<ImuMount> {
        self.source.imu_mount()
    }

    /// Inputs it will give, when known.
    pub fn len_hint(&self) -> Option<usize> {
        self.len
    }

    /// See [`ScanSource::take_warning`].
    pub fn take_warning(&mut self) -> Option<RunError> {
        self.source.take_warning()
    }
}

impl Iterator for Windowed {
    type Item = Result<ScanInput, RunError>;

    fn next(&mut self) -> Option<Self::Item> {
        while self.skip > 0 {
            self.skip -= 1;
            let _skipped = self.source.next()?;
        }
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        self.source.next()
    }
}

/// Where the times of a folder's frames come from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum FrameTiming {
    /// The ground truth's (sim dataset, BALM) where known, else [`DEFAULT_FRAME_PERIOD_SECS`].
    #[default]
    Default,
    /// Frame i at `i · period` (s).
    Period(f64),
    /// One time per frame (s).
    Times(Vec<f64>),
}

impl FrameTiming {
    /// The timing `options` ask for: `frame_times` read, else `frame_period_secs`.
    pub fn of(options: &SourceOptions) -> Result<Self, RunError> {
        if let Some(path) = &options.frame_times {
            let text = std::fs::read_to_string(path).map_err(|e| RunError::io(path, e))?;
            let mut times = Vec::new();
            for (n, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') {
                    continue;
                }
                let first = line.split([' ', ',', '\t']).next().unwrap_or_default();
                match first.parse::<f64>() {
                    Ok(t) if t.is_finite() => times.push(t),
                    _ => {
                        return Err(RunError::BadInput(format!(
                            "{} line {}: {first:?} is not a time in seconds",
                            path.display(),
                            n + 1
                        )));
                    }
                }
            }
            return Ok(Self::Times(times));
        }
        match options.frame_period_secs {
            Some(p) if p.is_finite() && p > 0.0 => Ok(Self::Period(p)),
            Some(p) => Err(RunError::BadInput(format!(
                "--frame-period {p}: must be a positive number of seconds"
            ))),
            None => Ok(Self::Default),
        }
    }
}

/// `true` for a path named `*.mcap`.
pub fn is_mcap(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// A ground-truth file with its format (`format`, else detected) and its poses.
fn pose_file(
    path: &Path,
    format: Option<PoseFormat>,
) -> Result<(PathBuf, PoseFormat, Vec<StampedPose>), RunError> {
    let format = match format {
        Some(format) => format,
        None => {
            let text = std::fs::read_to_string(path).map_err(|source| IoError::Read {
                path: path.to_owned(),
                source,
            })?;
            PoseFormat::detect(&text).ok_or_else(|| RunError::UnknownPoseFormat(path.to_owned()))?
        }
    };
    let poses = read_poses(path, format)?;
    Ok((path.to_owned(), format, poses))
}

#[cfg(feature = "mcap")]
fn open_mcap(
    input: &Path,
    options: &SourceOptions,
    assembler: &AssemblerConfig,
    file: Option<(PathBuf, PoseFormat, Vec<StampedPose>)>,
) -> Result<(ScanSource, Option<GroundTruth>), RunError> {
    use crate::io::mcap::read::ReadOptions;
    let read = ReadOptions {
        scan_topic: options.scan_topic.clone(),
        ..ReadOptions::default()
    };
    let scans = McapScans::open(input, read)?.assembling_with(assembler.clone())?;
    let truth = match file {
        Some((_, _, poses)) => Some(GroundTruth::from(poses)),
        None => recorded_truth(input)?,
    };
    Ok((ScanSource::Mcap(Box::new(scans)), truth))
}

#[cfg(not(feature = "mcap"))]
fn open_mcap(
    input: &Path,
    _: &SourceOptions,
    _: &AssemblerConfig,
    _: Option<(PathBuf, PoseFormat, Vec<StampedPose>)>,
) -> Result<(ScanSource, Option<GroundTruth>), RunError> {
    Err(RunError::McapDisabled(input.to_owned()))
}

/// The ground truth an MCAP file holds itself, `None` when it has none.
#[cfg(feature = "mcap")]
fn recorded_truth(input: &Path) -> Result<Option<GroundTruth>, RunError> {
    let read = crate::io::mcap::read_ground_truth(input)?;
    let mut notes = Vec::new();
    if read.malformed > 0 {
        notes.push(format!(
            "{} malformed ground-truth poses skipped",
            read.malformed
        ));
    }
    if let Some(warning) = &read.warning {
        notes.push(format!("ground truth read up to the damage: {warning}"));
    }
    let none = read.poses.is_empty() && notes.is_empty();
    Ok((!none).then_some(GroundTruth {
        poses: read.poses,
        notes,
    }))
}
