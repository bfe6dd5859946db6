//! A folder of frames as scans: a PCD/KITTI folder in file-name order, or a dataset written by
//! `egomap sim` (`frames/`, `gt.tum`, `odom.tum`, `imu.csv`), each frame with its time, the
//! odometry and IMU samples up to the next frame and its ground-truth pose when known. A sim
//! dataset's `dataset.json` gives the IMU's mount (`imu_mount`).

use std::path::{Path, PathBuf};

use super::{FrameTiming, GroundTruth, ScanInput};
use crate::app::RunError;
use crate::io::frames::{frame_index, list_frames, read_frame};
use crate::io::imu_csv::read_imu_csv;
use crate::io::poses::{PoseFormat, read_poses};
use crate::pipeline::ImuMount;
use crate::scan::{ImuSample, OdomSample};
use crate::trajectory::StampedPose;

/// Frame spacing assumed when neither the folder nor the ground truth gives times (s).
pub const DEFAULT_FRAME_PERIOD_SECS: f64 = 0.1;

/// The frames of a folder, read one at a time; a frame that cannot be read is an `Err` item and
/// reading goes on.
#[derive(Clone, Debug, Default)]
pub struct FrameScans {
    /// Frame files in order.
    frames: Vec<PathBuf>,
    /// Stamp of each frame (s).
    stamps: Vec<f64>,
    /// Odometry prior samples, oldest first (may be empty).
    odom: Vec<OdomSample>,
    /// IMU samples in file order (may be empty).
    imu: Vec<ImuSample>,
    /// The IMU's mount from `dataset.json`.
    imu_mount: Option<ImuMount>,
    next: usize,
    odom_from: usize,
    imu_from: usize,
}

/// Whether `input` is a dataset written by `egomap sim` (`frames/` and `gt.tum`).
fn is_sim_dataset(input: &Path) -> bool {
    input.join("frames").is_dir() && input.join("gt.tum").is_file()
}

impl FrameScans {
    /// Opens the folder `input` with optional ground truth `gt` (a sim dataset's `gt.tum` when
    /// none is given); returns the frames and the ground truth of the frames that have one.
    pub fn open(
        input: &Path,
        gt: Option<(&Path, PoseFormat)>,
        timing: &FrameTiming,
    ) -> Result<(Self, Option<GroundTruth>), RunError> {
        let is_sim = is_sim_dataset(input);
        let frames = list_frames(&if is_sim {
            input.join("frames")
        } else {
            input.to_owned()
        })?;
        let sim_gt = input.join("gt.tum");
        let gt = gt.or(is_sim.then_some((sim_gt.as_path(), PoseFormat::Tum)));
        let truth = gt
            .map(|(p, f)| read_poses(p, f).map(|v| (v, f)))
            .transpose()?;
        let stamps = match timing {
            FrameTiming::Default => frame_stamps(&frames, truth.as_ref(), is_sim),
            FrameTiming::Period(period) => (0..frames.len()).map(|i| i as f64 * period).collect(),
            FrameTiming::Times(times) if times.len() == frames.len() => times.clone(),
            FrameTiming::Times(times) => {
                return Err(RunError::BadInput(format!(
                    "--frame-times gives {} times for {} frames",
                    times.len(),
                    frames.len()
                )));
            }
        };
        let ground_truth = truth.map(|(poses, format)| GroundTruth {
            poses: frame_truth(&frames, &stamps, poses, format),
            notes: Vec::new(),
        });
        let odom_path = input.join("odom.tum");
        let odom = if is_sim && odom_path.is_file() {
            read_poses(&odom_path, PoseFormat::Tum)?
                .into_iter()
                .filter_map(|p| {
                    Some(OdomSample {
                        stamp_secs: p.stamp_secs?,
                        odom_from_sensor: p.world_from_sensor,
                    })
                })
                .collect()
        } else {
            Vec::new()
        };
        let imu_path = input.join("imu.csv");
        let (imu, imu_mount) = if is_sim && imu_path.is_file() {
            (read_imu_csv(&imu_path)?, dataset_imu_mount(input)?)
        } else {
            (Vec::new(), None)
        };
        let scans = Self {
            frames,
            stamps,
            odom,
            imu,
            imu_mount,
            next: 0,
            odom_from: 0,
            imu_from: 0,
        };
        Ok((scans, ground_truth))
    }

    /// The IMU's mount from the dataset's `dataset.json`, when it has an IMU.
    pub fn imu_mount(&self) -> Option<ImuMount> {
        self.imu_mount
    }

    /// Frames in the folder.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// `true` for a folder without frames (never: opening refuses one).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

impl Iterator for FrameScans {
    type Item = Result<ScanInput, RunError>;

    fn next(&mut self) -> Option<Self::Item> {
        let i = self.next;
        let path = self.frames.get(i)?;
        self.next += 1;
        let until = self.stamps.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let rest = &self.odom[self.odom_from..];
        let odom_to = self.odom_from + rest.partition_point(|s| s.stamp_secs <= until);
        let odom = self.odom[self.odom_from..odom_to].to_vec();
        self.odom_from = odom_to;
        let rest = &self.imu[self.imu_from..];
        let imu_to = self.imu_from + rest.partition_point(|s| s.stamp_secs <= until);
        let imu = self.imu[self.imu_from..imu_to].to_vec();
        self.imu_from = imu_to;
        let name = path.display().to_string();
        Some(match read_frame(path) {
            Ok(cloud) => Ok(ScanInput {
                scan: cloud.into_scan(i as u64, self.stamps[i]),
                odom,
                imu,
                name,
            }),
            Err(e) => Err(e.into()),
        })
    }
}

/// The `imu_mount` of a sim dataset's `dataset.json`; `None` when it has none (an IMU at the
/// sensor's origin, or one the configuration places).
fn dataset_imu_mount(input: &Path) -> Result<Option<ImuMount>, RunError> {
    let path = input.join("dataset.json");
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| RunError::io(&path, e))?;
    let bad =
        |e: serde_json::Error| RunError::BadInput(format!("{}: `imu_mount`: {e}", path.display()));
    let json: serde_json::Value = serde_json::from_str(&text).map_err(bad)?;
    json.get("imu_mount")
        .map(|m| serde_json::from_value::<ImuMount>(m.clone()).map_err(bad))
        .transpose()
}

/// Frame times: the sim dataset's ground truth in order, BALM's per pose index, else a period.
fn frame_stamps(
    frames: &[PathBuf],
    truth: Option<&(Vec<StampedPose>, PoseFormat)>,
    is_sim: bool,
) -> Vec<f64> {
    let fallback = |i: usize| i as f64 * DEFAULT_FRAME_PERIOD_SECS;
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let stamp = match truth {
                Some((poses, PoseFormat::Tum)) if is_sim => poses.get(i).and_then(|p| p.stamp_secs),
                Some((poses, PoseFormat::Balm)) => frame_index(f)
                    .and_then(|k| poses.get(k as usize))
                    .and_then(|p| p.stamp_secs),
                _ => None,
            };
            stamp.unwrap_or_else(|| fallback(i))
        })
        .collect()
}

/// The ground truth of the frames that have one, stamped with the frame's time: TUM as it is
/// (matched by time later), KITTI and BALM by the number in the file name (KITTI by order when a
/// name has none).
fn frame_truth(
    frames: &[PathBuf],
    stamps: &[f64],
    poses: Vec<StampedPose>,
    format: PoseFormat,
) -> Vec<StampedPose> {
    match format {
        PoseFormat::Tum => poses,
        PoseFormat::Kitti | PoseFormat::Balm => (frames.iter().zip(stamps).enumerate())
            .filter_map(|(i, (f, &stamp))| {
                let k = frame_index(f).map_or(i, |k| k as usize);
                poses.get(k).map(|p| StampedPose {
                    stamp_secs: Some(stamp),
                    world_from_sensor: p.world_from_sensor,
                })
            })
            .collect(),
    }
}
