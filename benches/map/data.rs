//! Bench inputs: the real scans (read with a few lines each) and a synthetic rotating-2D scan.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The shared data folder (`EGOMAP_TEST_DATA`, default `../shared/data`).
pub fn data_dir(sub: &str) -> PathBuf {
    let root = std::env::var_os("EGOMAP_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")));
    root.join(sub)
}

/// Raw little-endian float32 x, y, z triples (12 bytes a point); empty if unreadable.
pub fn read_xyz_bin(path: &Path) -> Vec<Vector3<f32>> {
    let bytes = std::fs::read(path).unwrap_or_default();
    bytes
        .chunks_exact(12)
        .map(|c| Vector3::new(f(&c[0..4]), f(&c[4..8]), f(&c[8..12])))
        .collect()
}

fn f(c: &[u8]) -> f32 {
    f32::from_le_bytes([c[0], c[1], c[2], c[3]])
}

/// x, y, z of a binary PCD whose first three fields are float x y z; empty if unreadable.
pub fn read_pcd_binary(path: &Path) -> Vec<Vector3<f32>> {
    let bytes = std::fs::read(path).unwrap_or_default();
    let Some(end) = bytes.windows(12).position(|w| w == b"DATA binary\n") else {
        return Vec::new();
    };
    let header = String::from_utf8_lossy(&bytes[..end]);
    let stride: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("SIZE "))
        .map(|s| {
            s.split_whitespace()
                .filter_map(|v| v.parse::<usize>().ok())
                .sum()
        })
        .unwrap_or(16);
    bytes[end + 12..]
        .chunks_exact(stride)
        .map(|c| Vector3::new(f(&c[0..4]), f(&c[4..8]), f(&c[8..12])))
        .collect()
}

/// BALM's `alidarPose.csv`: 4 lines of 4 comma-separated numbers per pose (T_world_lidar).
pub fn read_balm_poses(path: &Path) -> Vec<Isometry3<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let nums: Vec<f64> = text
        .split([',', '\n'])
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    nums.chunks_exact(16)
        .map(|m| {
            let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
            Isometry3::from_parts(Translation3::new(m[3], m[7], m[11]), q)
        })
        .collect()
}

/// A rotating 2D scanner (270° plane turning about the forward axis, half a turn a scan)
/// in a 24 × 16 × 6 m hall with pillars: 20 lines × 1080 beams = 21,600 returns.
pub fn rotating_2d_scan(origin: &Vector3<f64>) -> Vec<Vector3<f32>> {
    let (lines, beams) = (20, 1080);
    let mut out = Vec::with_capacity(lines * beams);
    for i in 0..lines {
        let phi = std::f64::consts::PI * i as f64 / lines as f64;
        for j in 0..beams {
            let theta = (-135.0 + 270.0 * j as f64 / beams as f64).to_radians();
            let d = Vector3::new(
                theta.cos(),
                -phi.sin() * theta.sin(),
                phi.cos() * theta.sin(),
            );
            let t = hall_range(origin, &d);
            out.push((origin + d * t).cast::<f32>());
        }
    }
    out
}

/// Distance along `d` from `o` (inside the hall) to the first wall or pillar.
fn hall_range(o: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    let (lo, hi) = (
        Vector3::new(-12.0, -8.0, -1.5),
        Vector3::new(12.0, 8.0, 4.5),
    );
    let mut t = f64::INFINITY;
    for a in 0..3 {
        if d[a] > 0.0 {
            t = t.min((hi[a] - o[a]) / d[a]);
        } else if d[a] < 0.0 {
            t = t.min((lo[a] - o[a]) / d[a]);
        }
    }
    for (x, y) in [
        (-6.0, -3.0),
        (-6.0, 3.0),
        (0.0, -4.0),
        (5.0, 3.0),
        (8.0, -2.0),
    ] {
        let (plo, phi) = (
            Vector3::new(x - 0.3, y - 0.3, -1.5),
            Vector3::new(x + 0.3, y + 0.3, 4.5),
        );
        if let Some(tp) = ray_box(o, d, &plo, &phi) {
            t = t.min(tp);
        }
    }
    t
}

fn ray_box(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}
