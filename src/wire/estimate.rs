//! Pose estimates of the pipeline on the wire.

use super::proto;
use crate::pipeline::{PoseEstimate, PoseSource};
use crate::registration::{Neighbourhoods, Termination};

fn termination(t: Termination) -> proto::Termination {
    match t {
        Termination::Converged => proto::Termination::Converged,
        Termination::MaxIterations => proto::Termination::MaxIterations,
        Termination::Degenerate | Termination::TooFewPoints => proto::Termination::Degenerate,
        Termination::EmptyMap => proto::Termination::EmptyMap,
        Termination::NoOverlap => proto::Termination::Failed,
    }
}

fn neighbourhoods(n: Neighbourhoods) -> proto::Neighbourhoods {
    match n {
        Neighbourhoods::NotUsed => proto::Neighbourhoods::NotUsed,
        Neighbourhoods::Topology => proto::Neighbourhoods::Topology,
        Neighbourhoods::KnnFallback => proto::Neighbourhoods::KnnFallback,
    }
}

/// The wire form of a pose estimate (an infinite covariance, the first scan's, is sent empty:
/// unknown). `queue_wait_ms` is the server's to fill in.
pub fn pose_to_proto(estimate: &PoseEstimate) -> proto::PoseEstimate {
    let t = &estimate.timings;
    let finite = estimate.covariance.iter().all(|v| v.is_finite());
    proto::PoseEstimate {
        scan_seq: estimate.seq,
        stamp_secs: estimate.stamp_secs,
        world_from_sensor: Some((&estimate.world_from_sensor).into()),
        covariance: if finite {
            super::covariance_to_proto(&estimate.covariance)
        } else {
            Vec::new()
        },
        timings: Some(proto::StageTimings {
            preprocess_ms: t.preprocess_secs * 1e3,
            predict_ms: t.predict_secs * 1e3,
            deskew_ms: t.deskew_secs * 1e3,
            registration_ms: t.register_secs * 1e3,
            map_update_ms: t.update_map_secs * 1e3,
            recentre_ms: t.recentre_secs * 1e3,
            total_ms: t.total_secs * 1e3,
            queue_wait_ms: 0.0,
        }),
        registration: estimate.registration.map(|r| proto::RegistrationSummary {
            scan_seq: estimate.seq,
            iterations: r.iterations as u32,
            termination: match estimate.source {
                PoseSource::OdometryGate => proto::Termination::OdometryGate,
                PoseSource::Relocalised => proto::Termination::Relocalised,
                _ => termination(r.termination),
            } as i32,
            inliers: r.inliers as u32,
            residual: r.residual,
            candidates: r.candidates as u32,
            neighbourhoods: neighbourhoods(r.neighbourhoods) as i32,
        }),
        frame_id: "world".into(),
        child_frame_id: "sensor".into(),
        // Without an extrinsic the base is the sensor; the server sets `[frames]`' own.
        world_from_base: Some((&estimate.world_from_sensor).into()),
    }
}
