//! The wire layer: scan and pose conversions, validation, and the embedded schema.

use egomap::wire::{self, ScanLimits, WireError, proto};
use egomap::{NoReturn, OdomSample, Scan, ScanPoint};
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3};
use prost::{Message, Name};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A scan with random points, times, intensities, rings and no-return beams.
pub fn random_scan(seed: u64, n: usize) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points = (0..n)
        .map(|_| ScanPoint {
            position: Vector3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-5.0..5.0),
            ),
            time_offset_secs: rng.random_range(0.0..0.1),
            intensity: rng.random_range(0.0..255.0),
            ring: rng.random_range(0..64),
            beam: rng.random_range(0..1080),
        })
        .collect();
    let no_returns = (0..n / 10)
        .map(|_| NoReturn {
            direction: Vector3::new(rng.random(), rng.random(), 1.0f32).normalize(),
            time_offset_secs: rng.random_range(0.0..0.1),
        })
        .collect();
    Scan {
        seq: rng.random(),
        stamp_secs: rng.random_range(1.7e9..1.8e9),
        points,
        no_returns,
    }
}

#[test]
fn scan_round_trips_through_bytes() {
    let scan = random_scan(1, 1000);
    let bytes = wire::scan_to_proto(&scan, "os_lidar").encode_to_vec();
    let msg = proto::Scan::decode(bytes.as_slice()).unwrap();
    assert_eq!(msg.frame_id, "os_lidar");
    let back = Scan::try_from(msg).unwrap();
    assert_eq!(back, scan);
}

#[test]
fn missing_columns_mean_zero() {
    let msg = proto::Scan {
        points_xyz: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        ..Default::default()
    };
    let scan = Scan::try_from(msg).unwrap();
    assert_eq!(scan.points.len(), 2);
    assert_eq!(scan.points[1], ScanPoint::at(4.0, 5.0, 6.0));
}

fn rejects(msg: proto::Scan, limits: ScanLimits) -> WireError {
    wire::scan_from_proto(&msg, &limits).expect_err("must be rejected")
}

#[test]
fn nan_point_is_rejected_with_its_index() {
    let mut msg = wire::scan_to_proto(&random_scan(2, 10), "");
    msg.points_xyz[7] = f32::NAN;
    let err = rejects(msg, ScanLimits::default());
    assert_eq!(
        err,
        WireError::NonFinite {
            field: "points_xyz",
            index: 7
        }
    );
}

#[test]
fn nan_in_any_column_or_stamp_is_rejected() {
    let base = wire::scan_to_proto(&random_scan(3, 10), "");
    let mut cases = Vec::new();
    let mut m = base.clone();
    m.time_offsets_secs[3] = f32::INFINITY;
    cases.push(m);
    let mut m = base.clone();
    m.intensities[0] = f32::NAN;
    cases.push(m);
    let mut m = base.clone();
    m.no_return_directions_xyz[0] = f32::NAN;
    cases.push(m);
    let mut m = base.clone();
    m.stamp_secs = f64::NAN;
    cases.push(m);
    for msg in cases {
        assert!(matches!(
            rejects(msg, ScanLimits::default()),
            WireError::NonFinite { .. }
        ));
    }
}

#[test]
fn inconsistent_lengths_are_rejected() {
    let base = wire::scan_to_proto(&random_scan(4, 10), "");
    let mut m = base.clone();
    m.points_xyz.pop();
    assert!(matches!(
        rejects(m, ScanLimits::default()),
        WireError::Length {
            field: "points_xyz",
            ..
        }
    ));
    let mut m = base.clone();
    m.rings.push(1);
    let err = rejects(m, ScanLimits::default());
    assert!(err.to_string().contains("rings"), "{err}");
    let mut m = base.clone();
    m.time_offsets_secs.pop();
    assert!(matches!(
        rejects(m, ScanLimits::default()),
        WireError::Length { .. }
    ));
}

#[test]
fn out_of_range_values_are_rejected() {
    let base = wire::scan_to_proto(&random_scan(5, 10), "");
    let mut m = base.clone();
    m.rings[2] = 70_000;
    assert!(matches!(
        rejects(m, ScanLimits::default()),
        WireError::OutOfRange { field: "rings", .. }
    ));
    let mut m = base.clone();
    m.time_offsets_secs[1] = -0.5;
    assert!(matches!(
        rejects(m, ScanLimits::default()),
        WireError::OutOfRange { .. }
    ));
}

#[test]
fn too_many_points_is_rejected_with_the_limit() {
    let msg = wire::scan_to_proto(&random_scan(6, 101), "");
    let err = rejects(msg.clone(), ScanLimits { max_points: 100 });
    assert_eq!(
        err,
        WireError::TooMany {
            field: "points_xyz",
            count: 101,
            max: 100
        }
    );
    assert!(wire::scan_from_proto(&msg, &ScanLimits { max_points: 101 }).is_ok());
}

#[test]
fn garbage_bytes_are_a_decode_error_not_a_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let valid = wire::scan_to_proto(&random_scan(7, 50), "").encode_to_vec();
    let mut decode_errors = 0;
    for _ in 0..2000 {
        let mut bytes = valid.clone();
        let cut = rng.random_range(0..bytes.len());
        bytes.truncate(cut);
        for _ in 0..rng.random_range(0..4) {
            if !bytes.is_empty() {
                let i = rng.random_range(0..bytes.len());
                bytes[i] = rng.random();
            }
        }
        match proto::Scan::decode(bytes.as_slice()) {
            Err(e) => {
                decode_errors += 1;
                let _ = WireError::from(e).to_string();
            }
            Ok(msg) => {
                let _ = Scan::try_from(msg);
            }
        }
    }
    assert!(decode_errors > 0);
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = Vector3::new(rng.random(), rng.random(), rng.random::<f64>()) * 2.0;
    Isometry3::from_parts(
        Translation3::new(rng.random(), rng.random(), rng.random()),
        UnitQuaternion::from_scaled_axis(axis),
    )
}

#[test]
fn pose_and_odometry_round_trip() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..100 {
        let pose = random_pose(&mut rng);
        let back = Isometry3::try_from(&proto::Pose::from(&pose)).unwrap();
        assert_eq!(back, pose);
        let sample = OdomSample {
            stamp_secs: rng.random(),
            odom_from_sensor: pose,
        };
        let msg = proto::OdometrySample::from(&sample);
        let bytes = msg.encode_to_vec();
        let decoded = proto::OdometrySample::decode(bytes.as_slice()).unwrap();
        assert_eq!(OdomSample::try_from(decoded).unwrap(), sample);
    }
}

#[test]
fn bad_poses_are_rejected() {
    let mut msg = proto::Pose::from(&Isometry3::identity());
    msg.rotation = Some(proto::Quaternion::default());
    assert!(Isometry3::try_from(&msg).is_err());
    msg.rotation = None;
    assert_eq!(
        Isometry3::try_from(&msg).unwrap_err(),
        WireError::Missing("rotation")
    );
    let mut msg = proto::Pose::from(&Isometry3::identity());
    msg.translation.as_mut().unwrap().y = f64::NAN;
    assert!(Isometry3::try_from(&msg).is_err());
}

#[test]
fn unnormalised_quaternion_is_normalised() {
    let msg = proto::Pose {
        translation: Some(proto::Vec3::default()),
        rotation: Some(proto::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 2.0,
            w: 2.0,
        }),
    };
    let pose = Isometry3::try_from(&msg).unwrap();
    let angle = pose.rotation.angle();
    assert!(
        (angle - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "{angle}"
    );
}

#[test]
fn covariance_is_row_major() {
    let c = Matrix6::from_fn(|r, c| (10 * r + c) as f64);
    let values = wire::covariance_to_proto(&c);
    assert_eq!(values[1], 1.0);
    assert_eq!(values[6], 10.0);
    assert_eq!(wire::covariance_from_proto(&values).unwrap(), Some(c));
    assert_eq!(wire::covariance_from_proto(&[]).unwrap(), None);
    assert!(wire::covariance_from_proto(&values[..35]).is_err());
}

#[test]
fn descriptor_set_holds_every_message() {
    let fds = prost_types::FileDescriptorSet::decode(wire::FILE_DESCRIPTOR_SET).unwrap();
    let names: Vec<String> = fds
        .file
        .iter()
        .filter(|f| f.package() == "egomap.v1")
        .flat_map(|f| {
            f.message_type
                .iter()
                .map(|m| format!("egomap.v1.{}", m.name()))
        })
        .collect();
    for expected in [
        proto::Scan::full_name(),
        proto::OdometrySample::full_name(),
        proto::PoseEstimate::full_name(),
        proto::MapSnapshot::full_name(),
        proto::MapDelta::full_name(),
        proto::NearestBatchReply::full_name(),
        proto::PathReply::full_name(),
        proto::Status::full_name(),
        proto::ClearRequest::full_name(),
        proto::Error::full_name(),
    ] {
        assert!(
            names.contains(&expected),
            "{expected} missing from {names:?}"
        );
    }
}

#[test]
fn surfels_and_cell_indices_convert() {
    use egomap::surfel::Surfel;
    use nalgebra::Matrix3;
    let s = Surfel {
        mean: Vector3::new(1.0, 2.0, 3.0),
        covariance: Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0),
        normal: Vector3::z(),
        eigenvalues: Vector3::new(0.1, 0.2, 0.3),
        count: 17,
        facing: 0.0,
    };
    let m = proto::Surfel::from(&s);
    assert_eq!(m.covariance_upper, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(m.eigenvalues, vec![0.1, 0.2, 0.3]);
    assert_eq!(m.point_count, 17);
    assert_eq!(m.mean.unwrap().y, 2.0);
    let key = [-5, 0, i32::MAX];
    let index = proto::CellIndex::from(key);
    assert_eq!(<[i32; 3]>::try_from(&index).unwrap(), key);
    let too_big = proto::CellIndex {
        x: 0,
        y: i64::MAX,
        z: 0,
    };
    assert!(<[i32; 3]>::try_from(&too_big).is_err());
}

mod imu;
