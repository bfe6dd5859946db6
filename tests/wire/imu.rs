//! `egomap.v1.ImuSample` (issue 12 item 4): round trips, and malformed samples refused with the
//! field that is wrong, never a panic.

use egomap::scan::ImuSample;
use egomap::wire::{self, WireError, proto};
use nalgebra::Vector3;
use prost::Message;

fn sample() -> ImuSample {
    ImuSample {
        stamp_secs: 12.345,
        angular_velocity: Vector3::new(0.1, -0.2, 0.3),
        linear_acceleration: Vector3::new(0.01, 0.02, 9.81),
    }
}

fn encoded(msg: &proto::ImuSample) -> Vec<u8> {
    msg.encode_to_vec()
}

#[test]
fn imu_sample_round_trips_through_bytes_with_its_covariances() {
    let s = sample();
    let msg = wire::imu_to_proto(&s, "imu");
    assert_eq!(msg.frame_id, "imu");
    assert_eq!(wire::decode_imu(&encoded(&msg)).unwrap(), s);
    // Covariances as sensor_msgs/Imu sends them (9 row-major values; -1 first: no orientation).
    let with = proto::ImuSample {
        angular_velocity_covariance: vec![1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6],
        linear_acceleration_covariance: vec![0.0; 9],
        orientation_covariance: [vec![-1.0], vec![0.0; 8]].concat(),
        ..msg
    };
    assert_eq!(wire::decode_imu(&encoded(&with)).unwrap(), s);
    assert_eq!(
        ImuSample::try_from(proto::ImuSample::from(&s)).unwrap(),
        s,
        "From / TryFrom"
    );
}

#[test]
fn malformed_imu_samples_are_refused_with_the_field() {
    let good = wire::imu_to_proto(&sample(), "imu");
    let refuse = |msg: proto::ImuSample| wire::decode_imu(&encoded(&msg)).unwrap_err();
    let nan_stamp = proto::ImuSample {
        stamp_secs: f64::NAN,
        ..good.clone()
    };
    assert!(matches!(
        refuse(nan_stamp),
        WireError::NonFinite {
            field: "stamp_secs",
            ..
        }
    ));
    let mut nan_gyro = good.clone();
    nan_gyro.angular_velocity.as_mut().unwrap().y = f64::NAN;
    assert_eq!(
        refuse(nan_gyro),
        WireError::NonFinite {
            field: "angular_velocity",
            index: 1
        }
    );
    let mut inf_accel = good.clone();
    inf_accel.linear_acceleration.as_mut().unwrap().z = f64::INFINITY;
    assert_eq!(
        refuse(inf_accel),
        WireError::NonFinite {
            field: "linear_acceleration",
            index: 2
        }
    );
    let no_gyro = proto::ImuSample {
        angular_velocity: None,
        ..good.clone()
    };
    assert_eq!(refuse(no_gyro), WireError::Missing("angular_velocity"));
    let short = proto::ImuSample {
        linear_acceleration_covariance: vec![0.0; 6],
        ..good.clone()
    };
    let e = refuse(short);
    assert!(
        matches!(
            e,
            WireError::Length {
                field: "linear_acceleration_covariance",
                len: 6,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("9 (3x3 row-major) or 0"), "{e}");
    let nan_covariance = proto::ImuSample {
        orientation_covariance: [vec![0.0; 4], vec![f64::NAN], vec![0.0; 4]].concat(),
        ..good.clone()
    };
    assert_eq!(
        refuse(nan_covariance),
        WireError::NonFinite {
            field: "orientation_covariance",
            index: 4
        }
    );
    assert_eq!(wire::decode_imu(&[]), Err(WireError::Empty));
    let huge = vec![0u8; wire::MAX_IMU_BYTES + 1];
    assert!(matches!(
        wire::decode_imu(&huge),
        Err(WireError::TooLarge { .. })
    ));
}

#[test]
fn truncated_or_random_imu_bytes_are_errors_not_panics() {
    let bytes = encoded(&wire::imu_to_proto(&sample(), "imu"));
    for cut in 1..bytes.len() {
        // Every prefix is refused (truncated field) or decodes to a sample missing a vector.
        if let Ok(s) = wire::decode_imu(&bytes[..cut]) {
            panic!("a cut at {cut} of {} decoded: {s:?}", bytes.len());
        }
    }
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for len in 0..400 {
        let garbage: Vec<u8> = (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        let _ = wire::decode_imu(&garbage);
    }
}
