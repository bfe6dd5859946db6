//! What one processed scan yields, and why a scan was refused.

use std::time::Instant;

use nalgebra::Matrix6;

use crate::map::{IntegrateReport, ScanRejection};
use crate::math::Pose;
use crate::registration::{RegistrationResult, Termination, Verification};

/// Seconds spent in each stage of one scan.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// Range crop and NaN removal.
    pub preprocess_secs: f64,
    /// Prediction of the pose at the stamp (odometry or constant velocity).
    pub predict_secs: f64,
    /// Deskew of the points with the motion over the scan.
    pub deskew_secs: f64,
    /// Scan surfels (or subsampling) and registration.
    pub register_secs: f64,
    /// Insertion with occupancy ray casting.
    pub update_map_secs: f64,
    /// Recentring the map.
    pub recentre_secs: f64,
    /// The whole call.
    pub total_secs: f64,
}

/// Times the stages of one scan into a [`StageTimings`]: one call per stage.
pub(super) struct StageClock {
    start: Instant,
    timings: StageTimings,
}

impl StageClock {
    /// Starts the whole call's clock.
    pub(super) fn start() -> Self {
        Self {
            start: Instant::now(),
            timings: StageTimings::default(),
        }
    }

    /// Runs `f`, adding its time to the `stage` field.
    pub(super) fn time<T>(
        &mut self,
        stage: fn(&mut StageTimings) -> &mut f64,
        f: impl FnOnce() -> T,
    ) -> T {
        let t = Instant::now();
        let out = f();
        *stage(&mut self.timings) += t.elapsed().as_secs_f64();
        out
    }

    /// The stage times and the whole call's.
    pub(super) fn finish(mut self) -> StageTimings {
        self.timings.total_secs = self.start.elapsed().as_secs_f64();
        self.timings
    }
}

/// Where an accepted scan's pose came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseSource {
    /// Registration against the map.
    Registration,
    /// Registration left the odometry prediction by more than the pipeline's gate
    /// ([`PipelineConfig::odometry_gate_m`](super::PipelineConfig::odometry_gate_m)): the pose is
    /// the prediction, the covariance the gate's size.
    OdometryGate,
    /// Registration left the IMU's prediction by more than its gate
    /// ([`ImuGate`](super::ImuGate)) at every attempt, and the prediction verified: the
    /// pose is the prediction.
    ImuGate,
    /// A mapper without registration ([`LocalMapper::odometry_only`](super::LocalMapper::odometry_only)):
    /// the odometry's pose at the stamp.
    Odometry,
    /// The first scan on an empty map: the prediction defines the world.
    FirstScan,
    /// Local registration failed after a refused scan; global registration against the map
    /// found the pose ([`PipelineConfig::relocalise`](super::PipelineConfig::relocalise)).
    Relocalised,
}

impl PoseSource {
    /// Lower-case name, as in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Registration => "registration",
            Self::OdometryGate => "odometry-gate",
            Self::ImuGate => "imu-gate",
            Self::Odometry => "odometry",
            Self::FirstScan => "first-scan",
            Self::Relocalised => "relocalised",
        }
    }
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
    /// The prediction registration started from (odometry or constant velocity).
    pub predicted: Pose,
    /// Covariance over the left twist (infinite for the first scan, which defines the world,
    /// and for odometry poses, whose uncertainty the pipeline does not know).
    pub covariance: Matrix6<f64>,
    /// Where the pose came from.
    pub source: PoseSource,
    /// The registration that ran (`EmptyMap` for the first scan; under the odometry gate the
    /// result registration reached, not the pose taken), `None` without registration.
    pub registration: Option<RegistrationResult>,
    /// Seconds per stage.
    pub timings: StageTimings,
    /// Points in the input scan.
    pub input_points: usize,
    /// Points dropped for NaN / infinite values.
    pub dropped_non_finite: usize,
    /// Points dropped by the range crop.
    pub dropped_range: usize,
    /// Odometry samples of this call refused for an implausible stamp (see
    /// [`LocalMapper::odometry_rejected`](super::LocalMapper::odometry_rejected) for the total).
    pub odometry_rejected: usize,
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
    /// The stamp is finite but implausibly far from the previous stamp (the last accepted scan,
    /// or for the first scan the odometry that came with it): see
    /// [`PipelineConfig::stamp_window_secs`](super::PipelineConfig::stamp_window_secs).
    #[error(
        "scan {seq}: stamp {} s is implausibly far from the previous stamp {} s (window {} s; a \
         second, later scan confirms a jump of the clock)",
        secs(*stamp), secs(*previous), secs(*window_secs)
    )]
    ImplausibleStamp {
        /// Sequence number.
        seq: u64,
        /// This stamp.
        stamp: f64,
        /// The stamp it was judged against.
        previous: f64,
        /// The window that applied (s).
        window_secs: f64,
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
    #[error("scan {seq}: registration failed ({}), residual {:.3e}, {} of {} candidates matched",
        .result.termination.name(), .result.residual, .result.inliers, .result.candidates)]
    Registration {
        /// Sequence number.
        seq: u64,
        /// The full result.
        result: Box<RegistrationResult>,
    },
    /// Registration ended with a usable pose that verification refused: too few of the scan's
    /// points lie on the map's surfels there (a wrong minimum, or a scan from elsewhere), at
    /// every attempt.
    #[error("scan {seq}: registration not verified ({}): {:.2} of the points on the map's \
        surfels, {required:.2} required, {:.2} seen through the map, after {attempts} attempts",
        .result.termination.name(), .verification.inlier_fraction(),
        .verification.seen_through_fraction())]
    Unverified {
        /// Sequence number.
        seq: u64,
        /// The best attempt's registration.
        result: Box<RegistrationResult>,
        /// Its verification.
        verification: Verification,
        /// The configured minimum inlier fraction.
        required: f64,
        /// Registrations run.
        attempts: usize,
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

/// Seconds for a message: plain, or in scientific notation when huge or tiny.
fn secs(v: f64) -> String {
    if v == 0.0 || (1e-3..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

impl ProcessError {
    /// The registration termination, when registration ran.
    pub fn termination(&self) -> Option<Termination> {
        match self {
            Self::Registration { result, .. } | Self::Unverified { result, .. } => {
                Some(result.termination)
            }
            _ => None,
        }
    }
}
