//! IMU samples: `egomap.v1.ImuSample` to and from [`ImuSample`]. The covariances are checked
//! (9 finite values or none) and not kept: the gyro track weighs every sample alike.

use super::{WireError, proto, vec3_from_proto};
use crate::scan::ImuSample;

/// Most bytes an IMU sample may take: three 9-value covariances, two vectors, a stamp and a
/// frame id of up to 4 KiB. A larger payload is refused before it is decoded.
pub const MAX_IMU_BYTES: usize = 3 * (9 * 8 + 4) + 2 * 32 + 16 + 4096;

/// The covariance fields and their names.
const COVARIANCES: [&str; 3] = [
    "angular_velocity_covariance",
    "linear_acceleration_covariance",
    "orientation_covariance",
];

/// The wire form of a sample (covariances unknown) in the IMU frame `frame_id`.
pub fn imu_to_proto(sample: &ImuSample, frame_id: &str) -> proto::ImuSample {
    proto::ImuSample {
        stamp_secs: sample.stamp_secs,
        frame_id: frame_id.to_owned(),
        angular_velocity: Some((&sample.angular_velocity).into()),
        linear_acceleration: Some((&sample.linear_acceleration).into()),
        angular_velocity_covariance: Vec::new(),
        linear_acceleration_covariance: Vec::new(),
        orientation_covariance: Vec::new(),
    }
}

impl From<&ImuSample> for proto::ImuSample {
    /// The wire form with an empty `frame_id`.
    fn from(sample: &ImuSample) -> Self {
        imu_to_proto(sample, "")
    }
}

impl TryFrom<&proto::ImuSample> for ImuSample {
    type Error = WireError;

    /// Requires a finite stamp, both vectors finite, and each covariance empty or 9 finite
    /// values (3x3 row-major).
    fn try_from(msg: &proto::ImuSample) -> Result<Self, WireError> {
        if !msg.stamp_secs.is_finite() {
            return Err(WireError::NonFinite {
                field: "stamp_secs",
                index: 0,
            });
        }
        let vector = |v: &Option<proto::Vec3>, field| {
            vec3_from_proto(v.as_ref().ok_or(WireError::Missing(field))?, field)
        };
        let angular_velocity = vector(&msg.angular_velocity, "angular_velocity")?;
        let linear_acceleration = vector(&msg.linear_acceleration, "linear_acceleration")?;
        let covariances = [
            &msg.angular_velocity_covariance,
            &msg.linear_acceleration_covariance,
            &msg.orientation_covariance,
        ];
        for (field, values) in COVARIANCES.into_iter().zip(covariances) {
            check_covariance(field, values)?;
        }
        Ok(Self {
            stamp_secs: msg.stamp_secs,
            angular_velocity,
            linear_acceleration,
        })
    }
}

impl TryFrom<proto::ImuSample> for ImuSample {
    type Error = WireError;

    fn try_from(msg: proto::ImuSample) -> Result<Self, WireError> {
        (&msg).try_into()
    }
}

/// A 3x3 covariance: 9 finite values, or none (unknown).
fn check_covariance(field: &'static str, values: &[f64]) -> Result<(), WireError> {
    if !(values.is_empty() || values.len() == 9) {
        return Err(WireError::Length {
            field,
            len: values.len(),
            expected: "9 (3x3 row-major) or 0".into(),
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(WireError::NonFinite { field, index }),
        None => Ok(()),
    }
}

/// Decodes and validates an `egomap.v1.ImuSample`; an empty payload (no vectors) and one over
/// [`MAX_IMU_BYTES`] are refused (the latter before decoding).
pub fn decode_imu(payload: &[u8]) -> Result<ImuSample, WireError> {
    if payload.len() > MAX_IMU_BYTES {
        return Err(WireError::TooLarge {
            field: "imu",
            bytes: payload.len(),
            max: MAX_IMU_BYTES,
        });
    }
    if payload.is_empty() {
        return Err(WireError::Empty);
    }
    let msg = <proto::ImuSample as prost::Message>::decode(payload)?;
    ImuSample::try_from(&msg)
}
