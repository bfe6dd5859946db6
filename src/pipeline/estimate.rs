//! What one processed scan yields, and why a scan was refused.

use nalgebra::Matrix6;

use crate::map::{IntegrateReport, ScanRejection};
use crate::math::Pose;
use crate::registration::{RegistrationResult, Termination};

/// Seconds spent in each stage of one scan.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// Range crop and NaN removal.
    pub preprocess_secs: f64,
    /// Prediction and deskew.
    pub deskew_secs: f64,
    /// Scan surfels (or subsampling) and registration.
    pub register_secs: f64,
    /// Insertion with occupancy ray casting.
    pub update_map_secs: f64,
    /// Recentring the map.
    pub recenter_secs: f64,
    /// The whole call.
    pub total_secs: f64,
}

/// The outcome of one accepted scan.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseEstimate {
    /// The scan's sequence number.
    pub seq: u64,
    /// The scan's stamp (time of its first point).
    pub stamp_secs: f64,
    /// `world_from_sensor` at the stamp.
    pub world_from_sensor: Pose,
    /// Covariance over the left twist (infinite for the first scan, which defines the world).
    pub covariance: Matrix6<f64>,
    /// The registration behind it (`EmptyMap` for the first scan).
    pub registration: RegistrationResult,
    /// Seconds per stage.
    pub timings: StageTimings,
    /// Points in the input scan.
    pub input_points: usize,
    /// Points dropped for NaN / infinite values.
    pub dropped_non_finite: usize,
    /// Points dropped by the range crop.
    pub dropped_range: usize,
    /// Points registration used (after optional subsampling).
    pub registration_points: usize,
    /// What the map did with the scan.
    pub map_update: IntegrateReport,
}

/// Why a scan was not used. The map and the motion history are unchanged by it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ProcessError {
    /// The scan stamp is NaN or infinite.
    #[error("scan {seq}: stamp is not finite")]
    NonFiniteStamp {
        /// Sequence number.
        seq: u64,
    },
    /// The stamp is not after the last accepted scan's.
    #[error("scan {seq}: stamp {stamp} s is not after the last accepted {last} s")]
    OutOfOrder {
        /// Sequence number.
        seq: u64,
        /// This stamp.
        stamp: f64,
        /// The last accepted stamp.
        last: f64,
    },
    /// An odometry sample has a non-finite stamp or pose.
    #[error("scan {seq}: the odometry prior holds a non-finite value")]
    BadPrior {
        /// Sequence number.
        seq: u64,
    },
    /// Too few usable points (empty, tiny, or all at one spot).
    #[error("scan {seq}: {usable} usable points, {required} required (or all at one spot)")]
    TooFewPoints {
        /// Sequence number.
        seq: u64,
        /// Points left after preprocessing.
        usable: usize,
        /// The configured minimum.
        required: usize,
    },
    /// Registration ended without a usable pose.
    #[error("scan {seq}: registration failed ({}), residual {:.3e}, {} of {} features matched",
        .result.termination.name(), .result.residual, .result.inliers, .result.features)]
    Registration {
        /// Sequence number.
        seq: u64,
        /// The full result.
        result: Box<RegistrationResult>,
    },
    /// The map refused the scan.
    #[error("scan {seq}: map refused the scan: {reason}")]
    MapRejected {
        /// Sequence number.
        seq: u64,
        /// Why.
        reason: ScanRejection,
    },
}

impl ProcessError {
    /// The registration termination, when registration ran.
    pub fn termination(&self) -> Option<Termination> {
        match self {
            Self::Registration { result, .. } => Some(result.termination),
            _ => None,
        }
    }
}
