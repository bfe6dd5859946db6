//! The ROS 2 messages egomap writes, as serde structs in the field order of their `.msg`
//! definitions, encoded by the `cdr` crate (little-endian XCDR1 with its 4-byte encapsulation
//! header, as rmw_zenoh sends them); and the ones it reads besides PointCloud2,
//! `nav_msgs/msg/Odometry` and `sensor_msgs/msg/Imu`, decoded by a bounds-checked reader (the
//! `cdr` crate allocates a string's claimed length before checking it, so it never sees bytes
//! from the network).

use serde::ser::{Serialize, SerializeTuple, Serializer};

use crate::io::cdr::{CdrError, CdrReader};
use crate::math::Pose;

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds in the second.
    pub nanosec: u32,
}

impl Time {
    /// A time in seconds (negative or beyond 2038 saturates at the i32 range).
    pub fn from_secs(secs: f64) -> Self {
        let whole = secs.floor();
        let nanosec = ((secs - whole) * 1e9).round().min(999_999_999.0) as u32;
        Self {
            sec: whole.clamp(i32::MIN as f64, i32::MAX as f64) as i32,
            nanosec,
        }
    }

    /// The time in seconds.
    pub fn secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Header {
    /// The stamp.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

/// `geometry_msgs/Vector3` (also `Point`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/Pose` and `geometry_msgs/Transform` (the same layout).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PoseMsg {
    /// Position / translation.
    pub position: Vector3,
    /// Orientation / rotation.
    pub orientation: Quaternion,
}

impl From<&Pose> for PoseMsg {
    fn from(pose: &Pose) -> Self {
        let t = &pose.translation.vector;
        let q = pose.rotation.quaternion();
        Self {
            position: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

/// A 6×6 covariance, row-major, a fixed array in CDR (no length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance(pub [f64; 36]);

/// A fixed-length array of `float64` as CDR writes it: the values, no length.
fn serialize_fixed<S: Serializer>(values: &[f64], s: S) -> Result<S::Ok, S::Error> {
    let mut t = s.serialize_tuple(values.len())?;
    for v in values {
        t.serialize_element(v)?;
    }
    t.end()
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize_fixed(&self.0, s)
    }
}

/// A 3×3 covariance, row-major, a fixed array in CDR (no length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance3(pub [f64; 9]);

impl Serialize for Covariance3 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize_fixed(&self.0, s)
    }
}

/// `sensor_msgs/msg/Imu` (egomap reads it with [`decode_imu`]; this encodes one, for tests and
/// drivers written against egomap).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Imu {
    /// Stamp and the IMU's frame.
    pub header: Header,
    /// An orientation estimate (not used by egomap).
    pub orientation: Quaternion,
    /// Its covariance; `[-1, ...]`: no estimate.
    pub orientation_covariance: Covariance3,
    /// rad/s.
    pub angular_velocity: Vector3,
    /// Its covariance (all 0: unknown).
    pub angular_velocity_covariance: Covariance3,
    /// m/s², gravity included.
    pub linear_acceleration: Vector3,
    /// Its covariance (all 0: unknown).
    pub linear_acceleration_covariance: Covariance3,
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: PoseMsg,
    /// Over (x, y, z, rotation about x, y, z), row-major.
    pub covariance: Covariance,
}

/// `geometry_msgs/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Twist {
    /// m/s.
    pub linear: Vector3,
    /// rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major.
    pub covariance: Covariance,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Odometry {
    /// Stamp and the pose's frame (`odom`).
    pub header: Header,
    /// The moving frame (`base_link`), also the twist's frame.
    pub child_frame_id: String,
    /// `header.frame_id ← child_frame_id`.
    pub pose: PoseWithCovariance,
    /// In `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TransformStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: PoseMsg,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/PointField`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PointField {
    /// Field name.
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// `7` = FLOAT32.
    pub datatype: u8,
    /// Elements.
    pub count: u32,
}

/// A byte sequence (`uint8[]`), written in one piece.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bytes(pub Vec<u8>);

impl Serialize for Bytes {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(&self.0)
    }
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PointCloud2Msg {
    /// Stamp and frame.
    pub header: Header,
    /// Rows (1: unorganised).
    pub height: u32,
    /// Points a row.
    pub width: u32,
    /// The layout.
    pub fields: Vec<PointField>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes a point.
    pub point_step: u32,
    /// Bytes a row.
    pub row_step: u32,
    /// The points.
    pub data: Bytes,
    /// No invalid points.
    pub is_dense: bool,
}

impl PointCloud2Msg {
    /// An unorganised little-endian cloud of `x y z` float32 points.
    pub fn xyz(header: Header, points: impl IntoIterator<Item = [f32; 3]>) -> Self {
        let mut data = Vec::new();
        for p in points {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
        }
        let width = (data.len() / 12) as u32;
        let field = |name: &str, offset| PointField {
            name: name.into(),
            offset,
            datatype: 7,
            count: 1,
        };
        Self {
            header,
            height: 1,
            width,
            fields: vec![field("x", 0), field("y", 4), field("z", 8)],
            is_bigendian: false,
            point_step: 12,
            row_step: 12 * width,
            data: Bytes(data),
            is_dense: true,
        }
    }
}

/// CDR, little-endian, with the encapsulation header `00 01 00 00`.
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(message, cdr::Infinite)
}

/// Why a received message was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Ros2MsgError {
    /// The CDR encoding is broken (truncated, bad header or string).
    #[error(transparent)]
    Cdr(#[from] CdrError),
    /// A number is NaN or infinite.
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// The orientation is no rotation.
    #[error("the orientation quaternion has norm {0}")]
    BadQuaternion(f64),
}

/// A received `nav_msgs/msg/Odometry`, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceivedOdometry {
    /// `header.stamp` in seconds.
    pub stamp_secs: f64,
    /// `header.frame_id`.
    pub frame_id: String,
    /// `child_frame_id`.
    pub child_frame_id: String,
    /// `frame_id ← child_frame_id`.
    pub parent_from_child: Pose,
}

/// A `float64` that must be finite.
fn finite(r: &mut CdrReader<'_>, what: &'static str) -> Result<f64, Ros2MsgError> {
    let v = r.f64(what)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Ros2MsgError::NonFinite(what))
    }
}

/// A received `sensor_msgs/msg/Imu`, checked; its orientation (an estimate egomap does not
/// use) is skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceivedImu {
    /// `header.frame_id`.
    pub frame_id: String,
    /// The sample (stamp, angular velocity, linear acceleration).
    pub sample: crate::scan::ImuSample,
    /// The covariances as sent: angular velocity, linear acceleration, orientation (9
    /// row-major values each).
    pub covariances: [[f64; 9]; 3],
}

/// Decodes an Imu in CDR (either byte order). Every number but the orientation must be
/// finite; the orientation is read and skipped (`orientation_covariance[0] = -1` says it is
/// not estimated, and egomap integrates the gyro itself).
pub fn decode_imu(bytes: &[u8]) -> Result<ReceivedImu, Ros2MsgError> {
    let mut r = CdrReader::new(bytes)?;
    let stamp_secs = r.time_secs("header.stamp")?;
    let frame_id = r.string("header.frame_id")?;
    for _ in 0..4 {
        r.f64("orientation")?;
    }
    let covariance = |r: &mut CdrReader<'_>, what| -> Result<[f64; 9], Ros2MsgError> {
        let mut c = [0.0; 9];
        for v in &mut c {
            *v = finite(r, what)?;
        }
        Ok(c)
    };
    let orientation = covariance(&mut r, "orientation_covariance")?;
    let vector = |r: &mut CdrReader<'_>, what| -> Result<nalgebra::Vector3<f64>, Ros2MsgError> {
        Ok(nalgebra::Vector3::new(
            finite(r, what)?,
            finite(r, what)?,
            finite(r, what)?,
        ))
    };
    let angular_velocity = vector(&mut r, "angular_velocity")?;
    let gyro = covariance(&mut r, "angular_velocity_covariance")?;
    let linear_acceleration = vector(&mut r, "linear_acceleration")?;
    let accel = covariance(&mut r, "linear_acceleration_covariance")?;
    Ok(ReceivedImu {
        frame_id,
        sample: crate::scan::ImuSample {
            stamp_secs,
            angular_velocity,
            linear_acceleration,
        },
        covariances: [gyro, accel, orientation],
    })
}

/// Decodes an Odometry in CDR (either byte order); its twist and covariances are skipped
/// (checked present, not used: the prior is the pose).
pub fn decode_odometry(bytes: &[u8]) -> Result<ReceivedOdometry, Ros2MsgError> {
    let mut r = CdrReader::new(bytes)?;
    let stamp_secs = r.time_secs("header.stamp")?;
    let frame_id = r.string("header.frame_id")?;
    let child_frame_id = r.string("child_frame_id")?;
    let mut p = [0.0; 7];
    let names = [
        "pose.position.x",
        "pose.position.y",
        "pose.position.z",
        "pose.orientation.x",
        "pose.orientation.y",
        "pose.orientation.z",
        "pose.orientation.w",
    ];
    for (v, name) in p.iter_mut().zip(names) {
        *v = finite(&mut r, name)?;
    }
    // pose.covariance (36), twist (6), twist.covariance (36): present and finite.
    for _ in 0..78 {
        finite(&mut r, "covariance or twist")?;
    }
    let q = nalgebra::Quaternion::new(p[6], p[3], p[4], p[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(Ros2MsgError::BadQuaternion(norm));
    }
    Ok(ReceivedOdometry {
        stamp_secs,
        frame_id,
        child_frame_id,
        parent_from_child: Pose::from_parts(
            nalgebra::Translation3::new(p[0], p[1], p[2]),
            nalgebra::UnitQuaternion::new_normalize(q),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odometry(x: f64) -> Odometry {
        let pose = Pose::translation(x, 2.0, 3.0);
        Odometry {
            header: Header {
                stamp: Time::from_secs(12.25),
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: (&pose).into(),
                covariance: Covariance([0.0; 36]),
            },
            twist: TwistWithCovariance {
                twist: Twist::default(),
                covariance: Covariance([0.0; 36]),
            },
        }
    }

    #[test]
    fn an_encoded_odometry_decodes_back() {
        let bytes = encode(&odometry(1.5)).unwrap();
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        let back = decode_odometry(&bytes).unwrap();
        assert_eq!(back.stamp_secs, 12.25);
        assert_eq!(back.frame_id, "odom");
        assert_eq!(back.child_frame_id, "base_link");
        assert_eq!(back.parent_from_child.translation.vector.x, 1.5);
    }

    fn imu(wz: f64) -> Imu {
        let none = Covariance3([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let diag = Covariance3([1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4]);
        Imu {
            header: Header {
                stamp: Time::from_secs(3.5),
                frame_id: "imu_link".into(),
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0,
            },
            orientation_covariance: none,
            angular_velocity: Vector3 {
                x: 0.1,
                y: 0.2,
                z: wz,
            },
            angular_velocity_covariance: diag,
            linear_acceleration: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 9.81,
            },
            linear_acceleration_covariance: diag,
        }
    }

    #[test]
    fn an_encoded_imu_decodes_back_and_every_truncation_and_nan_is_refused() {
        let bytes = encode(&imu(0.3)).unwrap();
        let back = decode_imu(&bytes).unwrap();
        assert_eq!(back.frame_id, "imu_link");
        assert_eq!(back.sample.stamp_secs, 3.5);
        assert_eq!(
            back.sample.angular_velocity,
            nalgebra::Vector3::new(0.1, 0.2, 0.3)
        );
        assert_eq!(back.sample.linear_acceleration.z, 9.81);
        assert_eq!(back.covariances[2][0], -1.0);
        for len in 0..bytes.len() {
            assert!(decode_imu(&bytes[..len]).is_err(), "length {len}");
        }
        let nan = encode(&imu(f64::NAN)).unwrap();
        assert_eq!(
            decode_imu(&nan),
            Err(Ros2MsgError::NonFinite("angular_velocity"))
        );
    }

    #[test]
    fn every_truncation_and_a_nan_are_refused() {
        let bytes = encode(&odometry(1.5)).unwrap();
        for len in 0..bytes.len() {
            assert!(decode_odometry(&bytes[..len]).is_err(), "length {len}");
        }
        let nan = encode(&odometry(f64::NAN)).unwrap();
        assert_eq!(
            decode_odometry(&nan),
            Err(Ros2MsgError::NonFinite("pose.position.x"))
        );
        let mut huge = bytes.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_odometry(&huge).is_err());
    }
}
