//! `egomap eval`: an estimated trajectory against ground truth, from files.

use std::path::{Path, PathBuf};

use crate::eval::{Accuracy, AssociationError, match_poses};
use crate::io::poses::{self, PoseFormat, read_poses};
use crate::io::{FormatError, IoError};
use crate::plot::PlotError;
use crate::trajectory::StampedPose;

/// The files to compare and how.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalOptions {
    /// The estimated trajectory and its format (detected from the content when absent).
    pub est: (PathBuf, Option<PoseFormat>),
    /// The ground truth and its format.
    pub gt: (PathBuf, Option<PoseFormat>),
    /// A KITTI `times.txt` giving the ground-truth poses their times.
    pub gt_times: Option<PathBuf>,
    /// KITTI cam0 ground truth into velodyne poses (`P_i · Tr`): a `calib.txt`, or `00` for
    /// sequence 00's calibration.
    pub kitti_calib: Option<String>,
    /// Largest time difference (s) for pairing poses by time.
    pub max_dt_secs: f64,
    /// Draw `trajectory.png` here.
    pub png: Option<PathBuf>,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// ATE, RPE and drift of the matched poses.
    pub accuracy: Accuracy,
    /// Poses in the estimate.
    pub estimated: usize,
    /// Poses in the ground truth.
    pub ground_truth: usize,
}

/// Why the trajectories could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or parsed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// The format of a file could not be told from its content.
    #[error("{0}: cannot tell the trajectory format (kitti, tum or balm): pass it")]
    UnknownFormat(PathBuf),
    /// The KITTI calibration is malformed.
    #[error("{path}: bad calibration: {source}")]
    Calibration {
        /// The file.
        path: String,
        /// What is wrong.
        #[source]
        source: FormatError,
    },
    /// No poses could be paired.
    #[error(transparent)]
    Association(#[from] AssociationError),
    /// The picture failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Reads a trajectory file in `format`, or the format its content shows.
pub fn read_trajectory(
    path: &Path,
    format: Option<PoseFormat>,
) -> Result<Vec<StampedPose>, EvalError> {
    let format = match format {
        Some(f) => f,
        None => {
            let text = std::fs::read_to_string(path).map_err(|source| IoError::Read {
                path: path.to_owned(),
                source,
            })?;
            PoseFormat::detect(&text).ok_or_else(|| EvalError::UnknownFormat(path.to_owned()))?
        }
    };
    Ok(read_poses(path, format)?)
}

/// Compares the two trajectories of `options`.
pub fn evaluate(options: &EvalOptions) -> Result<Evaluation, EvalError> {
    let est = read_trajectory(&options.est.0, options.est.1)?;
    let mut gt = read_trajectory(&options.gt.0, options.gt.1)?;
    if let Some(times) = &options.gt_times {
        poses::attach_kitti_times(&mut gt, times)?;
    }
    if let Some(calib) = &options.kitti_calib {
        let cam0_from_velo = match calib.as_str() {
            "00" => poses::kitti00_cam0_from_velo(),
            file => {
                let text = std::fs::read_to_string(file).map_err(|source| IoError::Read {
                    path: file.into(),
                    source,
                })?;
                poses::parse_kitti_calib(&text).map_err(|source| EvalError::Calibration {
                    path: file.into(),
                    source,
                })?
            }
        };
        gt = poses::kitti_velodyne_poses(&gt, &cam0_from_velo);
    }
    let matched = match_poses(&est, &gt, options.max_dt_secs)?;
    if let Some(out) = &options.png {
        crate::plot::trajectory_png(out, &est, Some(&gt))?;
    }
    Ok(Evaluation {
        accuracy: Accuracy::of(&matched),
        estimated: est.len(),
        ground_truth: gt.len(),
    })
}
