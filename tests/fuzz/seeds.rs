//! Valid inputs of every format, the fuzzer's starting points.

use egomap::io::PointCloud;
use egomap::io::pcd::{self, lzf};
use egomap::math::Pose;
use egomap::server::handlers::Request;
use egomap::wire::{self, proto};
use egomap::{NoReturn, OdomSample, Scan, ScanPoint};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use prost::Message;

use super::targets::request_to_bytes;

/// A scan of a 12 m × 10 m × 3 m room from its middle: floor, walls and ceiling, 0.25 m apart.
pub fn room_scan(seq: u64) -> Scan {
    let mut points = Vec::new();
    let mut k = 0;
    let mut push = |x: f32, y: f32, z: f32| {
        let mut p = ScanPoint::at(x, y, z);
        p.time_offset_secs = (k % 100) as f32 * 1e-3;
        p.intensity = (k % 7) as f32;
        p.ring = (k % 16) as u16;
        k += 1;
        points.push(p);
    };
    let steps =
        |lo: f32, hi: f32| (0..=((hi - lo) / 0.25) as i32).map(move |i| lo + 0.25 * i as f32);
    for x in steps(-6.0, 6.0) {
        for y in steps(-5.0, 5.0) {
            push(x, y, -1.0);
            push(x, y, 2.0);
        }
        for z in steps(-1.0, 2.0) {
            push(x, -5.0, z);
            push(x, 5.0, z);
        }
    }
    for y in steps(-5.0, 5.0) {
        for z in steps(-1.0, 2.0) {
            push(-6.0, y, z);
            push(6.0, y, z);
        }
    }
    Scan {
        seq,
        stamp_secs: 10.0 + seq as f64 * 0.1,
        points,
        no_returns: vec![NoReturn {
            direction: Vector3::new(0.0, 0.0, 1.0),
            time_offset_secs: 0.05,
        }],
    }
}

fn small_scan() -> Scan {
    let mut scan = room_scan(3);
    scan.points.truncate(40);
    scan
}

pub fn scans() -> Vec<Vec<u8>> {
    let scan = small_scan();
    let mut bare = wire::scan_to_proto(&scan, "lidar");
    bare.time_offsets_secs.clear();
    bare.rings.clear();
    vec![
        wire::scan_to_proto(&scan, "lidar").encode_to_vec(),
        bare.encode_to_vec(),
    ]
}

fn odom_sample() -> proto::OdometrySample {
    let pose = Pose::from_parts(
        Translation3::new(1.0, -2.0, 0.5),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
    );
    let sample = OdomSample {
        stamp_secs: 12.5,
        odom_from_sensor: pose,
    };
    proto::OdometrySample::from(&sample)
}

pub fn odometry() -> Vec<Vec<u8>> {
    vec![odom_sample().encode_to_vec()]
}

/// An IMU sample with its covariances, and one without.
pub fn imu() -> Vec<Vec<u8>> {
    let sample = egomap::ImuSample {
        stamp_secs: 2.5,
        angular_velocity: Vector3::new(0.1, -0.2, 0.3),
        linear_acceleration: Vector3::new(0.0, 0.1, 9.81),
    };
    let bare = wire::imu_to_proto(&sample, "imu");
    let full = proto::ImuSample {
        angular_velocity_covariance: vec![1e-6; 9],
        linear_acceleration_covariance: vec![1e-4; 9],
        orientation_covariance: vec![0.0; 9],
        ..bare.clone()
    };
    vec![bare.encode_to_vec(), full.encode_to_vec()]
}

pub fn poses() -> Vec<Vec<u8>> {
    let pose = proto::PoseEstimate {
        scan_seq: 4,
        stamp_secs: 1.5,
        world_from_sensor: odom_sample().odom_from_sensor,
        covariance: (0..36)
            .map(|i| if i % 7 == 0 { 1e-3 } else { 0.0 })
            .collect(),
        ..Default::default()
    };
    vec![pose.encode_to_vec()]
}

fn xyz(points: &[[f64; 3]]) -> Vec<f64> {
    points.iter().flatten().copied().collect()
}

fn boxed(min: [f64; 3], max: [f64; 3]) -> Option<proto::Box3> {
    let v = |p: [f64; 3]| {
        Some(proto::Vec3 {
            x: p[0],
            y: p[1],
            z: p[2],
        })
    };
    Some(proto::Box3 {
        min: v(min),
        max: v(max),
    })
}

pub fn requests() -> Vec<Vec<u8>> {
    let pts = xyz(&[[0.0, 0.0, 0.0], [5.5, 4.0, 1.0], [-5.9, 0.0, 0.0]]);
    let params = [
        (0, "x=1;y=2;z=0.5;radius=3"),
        (1, "x=5.9;y=0;z=0"),
        (2, "min_x=-7;min_y=-6;min_z=-2;max_x=7;max_y=6;max_z=3"),
        (
            3,
            "ox=0;oy=0;oz=0;dx=1;dy=0.2;dz=0;max_range=50;unknown=free",
        ),
        (5, "level=1;content=3"),
        (5, "min_x=-1;min_y=-1;min_z=-1;max_x=1;max_y=1;max_z=1"),
    ];
    let mut out: Vec<Vec<u8>> = params
        .iter()
        .map(|(e, p)| request_to_bytes(*e, &Request::params(*p)))
        .collect();
    let messages = [
        (
            0,
            Request::message(&proto::NearestBatchRequest {
                points_xyz: pts.clone(),
                max_distance_m: Some(4.0),
            }),
        ),
        (
            1,
            Request::message(&proto::OccupancyBatchRequest {
                points_xyz: pts.clone(),
                level: None,
            }),
        ),
        (
            2,
            Request::message(&proto::BoxRequest {
                r#box: boxed([-7.0, -6.0, -2.0], [7.0, 6.0, 3.0]),
                level: Some(0),
            }),
        ),
        (
            3,
            Request::message(&proto::RayBatchRequest {
                origins_xyz: pts.clone(),
                directions_xyz: xyz(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]),
                max_range_m: 30.0,
                unknown: 0,
            }),
        ),
        (
            4,
            Request::message(&proto::PathRequest {
                waypoints_xyz: xyz(&[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 4.9, 0.0]]),
                radius_m: 0.3,
                unknown: 0,
            }),
        ),
        (
            5,
            Request::message(&proto::MapSnapshotRequest {
                level: Some(2),
                r#box: boxed([-3.0, -3.0, -2.0], [3.0, 3.0, 3.0]),
                content: 7,
            }),
        ),
    ];
    out.extend(messages.iter().map(|(e, r)| request_to_bytes(*e, r)));
    out
}

pub fn controls() -> Vec<Vec<u8>> {
    vec![
        request_to_bytes(0, &Request::params("")),
        request_to_bytes(
            1,
            &Request::params("min_x=-1;min_y=-1;min_z=-2;max_x=7;max_y=6;max_z=3"),
        ),
        request_to_bytes(
            1,
            &Request::message(&proto::ClearRequest {
                r#box: boxed([5.0, -6.0, -2.0], [7.0, 6.0, 3.0]),
                level: None,
            }),
        ),
    ]
}

/// A CDR (little-endian) `sensor_msgs/msg/PointCloud2` of `x y z intensity` f32 and `t` f64.
pub fn point_cloud2_cdr(points: &[[f32; 3]]) -> Vec<u8> {
    let mut w = Cdr { body: Vec::new() };
    w.u32(1_700_000_000);
    w.u32(250_000_000);
    w.string("lidar");
    w.u32(1);
    w.u32(points.len() as u32);
    let fields = [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
        ("intensity", 12, 7),
        ("t", 16, 8),
    ];
    w.u32(fields.len() as u32);
    for (name, offset, datatype) in fields {
        w.string(name);
        w.u32(offset);
        w.body.push(datatype);
        w.u32(1);
    }
    w.body.push(0);
    w.u32(24);
    w.u32(24 * points.len() as u32);
    w.u32(24 * points.len() as u32);
    for (i, p) in points.iter().enumerate() {
        for c in p {
            w.body.extend_from_slice(&c.to_le_bytes());
        }
        w.body.extend_from_slice(&(i as f32).to_le_bytes());
        w.body.extend_from_slice(&(i as f64 * 1e-4).to_le_bytes());
    }
    w.body.push(1);
    let mut out = vec![0, 1, 0, 0];
    out.extend(w.body);
    out
}

struct Cdr {
    body: Vec<u8>,
}

impl Cdr {
    fn u32(&mut self, v: u32) {
        while !self.body.len().is_multiple_of(4) {
            self.body.push(0);
        }
        self.body.extend_from_slice(&v.to_le_bytes());
    }

    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.body.extend_from_slice(s.as_bytes());
        self.body.push(0);
    }
}

fn positions(n: usize) -> Vec<[f32; 3]> {
    small_scan()
        .points
        .iter()
        .take(n)
        .map(|p| [p.position.x, p.position.y, p.position.z])
        .collect()
}

pub fn pointcloud2() -> Vec<Vec<u8>> {
    vec![point_cloud2_cdr(&positions(20))]
}

fn cloud() -> PointCloud {
    let n = 20;
    PointCloud {
        positions: positions(n).iter().map(|p| Vector3::from(*p)).collect(),
        intensity: Some((0..n).map(|i| i as f32).collect()),
        time: Some((0..n).map(|i| i as f32 * 1e-3).collect()),
        ring: Some((0..n).map(|i| (i % 4) as u16).collect()),
    }
}

pub fn pcd() -> Vec<Vec<u8>> {
    [
        pcd::Encoding::Ascii,
        pcd::Encoding::Binary,
        pcd::Encoding::BinaryCompressed,
    ]
    .into_iter()
    .map(|e| pcd::to_pcd_bytes(&cloud(), e))
    .collect()
}

pub fn lzf() -> Vec<Vec<u8>> {
    let raw: Vec<u8> = pcd::to_pcd_bytes(&cloud(), pcd::Encoding::Binary);
    let mut out = (raw.len() as u16).to_le_bytes().to_vec();
    out.extend(lzf::compress(&raw));
    vec![out]
}

pub fn kitti() -> Vec<Vec<u8>> {
    let four: Vec<u8> = positions(20)
        .iter()
        .flat_map(|p| [p[0], p[1], p[2], 0.5])
        .flat_map(f32::to_le_bytes)
        .collect();
    vec![four]
}

#[cfg(feature = "mcap")]
pub fn mcap() -> Vec<Vec<u8>> {
    use egomap::io::mcap::record::{Entry, Recorder, RecorderConfig};
    use std::sync::Arc;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("seed.mcap");
    let recorder = Recorder::create(&path, &RecorderConfig::default()).expect("recorder");
    recorder.record_scan(Arc::new(small_scan()), "lidar");
    recorder.record(Entry::Odometry(Box::new(odom_sample())));
    let pose = proto::PoseEstimate::decode(poses()[0].as_slice()).expect("pose seed");
    recorder.record(Entry::Pose(Box::new(pose)));
    recorder.finish().expect("finish the seed recording");
    vec![std::fs::read(&path).expect("read the seed recording")]
}
