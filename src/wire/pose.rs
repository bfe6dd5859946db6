//! Poses, covariances and odometry samples.

use nalgebra::{Matrix6, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::WireError;
use super::proto;
use crate::OdomSample;
use crate::math::Pose;

/// Below this norm a quaternion is rejected as degenerate.
const MIN_QUATERNION_NORM: f64 = 1e-6;
/// A quaternion whose squared norm is this close to 1 is taken as unit, bit for bit.
const UNIT_NORM_SQUARED_TOLERANCE: f64 = 1e-12;

impl From<&Vector3<f64>> for proto::Vec3 {
    fn from(v: &Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// A finite vector, or which field is not.
pub fn vec3_from_proto(v: &proto::Vec3, field: &'static str) -> Result<Vector3<f64>, WireError> {
    let out = Vector3::new(v.x, v.y, v.z);
    match out.iter().position(|c| !c.is_finite()) {
        Some(index) => Err(WireError::NonFinite { field, index }),
        None => Ok(out),
    }
}

impl From<&Pose> for proto::Pose {
    fn from(pose: &Pose) -> Self {
        let q = pose.rotation.quaternion();
        Self {
            translation: Some((&pose.translation.vector).into()),
            rotation: Some(proto::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            }),
        }
    }
}

impl TryFrom<&proto::Pose> for Pose {
    type Error = WireError;

    /// Requires both parts, finite numbers and a quaternion of non-zero norm (normalised here
    /// unless it is unit already, so that a pose round-trips bit for bit).
    fn try_from(msg: &proto::Pose) -> Result<Self, WireError> {
        let t = msg
            .translation
            .as_ref()
            .ok_or(WireError::Missing("translation"))?;
        let translation = vec3_from_proto(t, "translation")?;
        let r = msg
            .rotation
            .as_ref()
            .ok_or(WireError::Missing("rotation"))?;
        let q = Quaternion::new(r.w, r.x, r.y, r.z);
        if let Some(index) = q.coords.iter().position(|c| !c.is_finite()) {
            return Err(WireError::NonFinite {
                field: "rotation",
                index,
            });
        }
        if q.norm() < MIN_QUATERNION_NORM {
            return Err(WireError::OutOfRange {
                field: "rotation",
                index: 0,
                reason: "quaternion norm must be non-zero",
            });
        }
        // Keep a unit quaternion's bits (poses must round-trip exactly); normalise the others.
        let rotation = if (q.norm_squared() - 1.0).abs() <= UNIT_NORM_SQUARED_TOLERANCE {
            UnitQuaternion::new_unchecked(q)
        } else {
            UnitQuaternion::from_quaternion(q)
        };
        Ok(Pose::from_parts(Translation3::from(translation), rotation))
    }
}

/// A 6×6 covariance over the left twist (ρ, φ) as the 36 row-major values of the wire.
pub fn covariance_to_proto(covariance: &Matrix6<f64>) -> Vec<f64> {
    covariance.transpose().iter().copied().collect()
}

/// The 6×6 covariance of 36 row-major finite values; `None` for an empty field (unknown).
pub fn covariance_from_proto(values: &[f64]) -> Result<Option<Matrix6<f64>>, WireError> {
    if values.is_empty() {
        return Ok(None);
    }
    if values.len() != 36 {
        return Err(WireError::Length {
            field: "covariance",
            len: values.len(),
            expected: "36 (6x6 row-major) or 0".into(),
        });
    }
    if let Some(index) = values.iter().position(|c| !c.is_finite()) {
        return Err(WireError::NonFinite {
            field: "covariance",
            index,
        });
    }
    Ok(Some(Matrix6::from_row_slice(values)))
}

impl From<&OdomSample> for proto::OdometrySample {
    fn from(sample: &OdomSample) -> Self {
        Self {
            stamp_secs: sample.stamp_secs,
            odom_from_sensor: Some((&sample.odom_from_sensor).into()),
            frame_id: String::new(),
            child_frame_id: String::new(),
        }
    }
}

impl TryFrom<&proto::OdometrySample> for OdomSample {
    type Error = WireError;

    fn try_from(msg: &proto::OdometrySample) -> Result<Self, WireError> {
        if !msg.stamp_secs.is_finite() {
            return Err(WireError::NonFinite {
                field: "stamp_secs",
                index: 0,
            });
        }
        let pose = msg
            .odom_from_sensor
            .as_ref()
            .ok_or(WireError::Missing("odom_from_sensor"))?;
        Ok(Self {
            stamp_secs: msg.stamp_secs,
            odom_from_sensor: pose.try_into()?,
        })
    }
}

impl TryFrom<proto::OdometrySample> for OdomSample {
    type Error = WireError;

    fn try_from(msg: proto::OdometrySample) -> Result<Self, WireError> {
        (&msg).try_into()
    }
}

/// Decodes and validates an `egomap.v1.OdometrySample`.
pub fn decode_odom(payload: &[u8]) -> Result<OdomSample, WireError> {
    let msg = <proto::OdometrySample as prost::Message>::decode(payload)?;
    OdomSample::try_from(&msg)
}
