//! Trajectory files: KITTI (12 numbers a line, row-major `[R|t]`, no times), TUM
//! (`t tx ty tz qx qy qz qw`) and BALM (`alidarPose.csv`: 4 lines of 4 comma-separated numbers a
//! pose, the bottom-right element holding the time).

use super::{FormatError, IoError, read_file};
use crate::math::Pose;
pub use crate::trajectory::StampedPose;
use nalgebra::{Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

/// A quaternion read from a file whose squared norm is this close to 1 is taken as it is.
const UNIT_NORM_SQUARED_TOLERANCE: f64 = 1e-12;

/// The trajectory file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseFormat {
    /// KITTI odometry `poses/NN.txt`: row-major 3×4 `[R|t]` per line, frame i on line i.
    Kitti,
    /// TUM RGB-D: `stamp tx ty tz qx qy qz qw` per line, `#` comments.
    Tum,
    /// BALM `alidarPose.csv`: 4 rows of 4 comma-separated numbers per pose, `0,0,0,stamp` last.
    Balm,
}

impl FromStr for PoseFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "kitti" => Ok(Self::Kitti),
            "tum" => Ok(Self::Tum),
            "balm" => Ok(Self::Balm),
            other => Err(format!("unknown pose format `{other}`: kitti, tum or balm")),
        }
    }
}

impl PoseFormat {
    /// Guesses the format from the first data line: commas mean BALM, 12 numbers KITTI,
    /// 8 numbers TUM.
    pub fn detect(text: &str) -> Option<Self> {
        let line = data_lines(text).next()?.1;
        if line.contains(',') {
            return Some(Self::Balm);
        }
        match line.split_whitespace().count() {
            12 => Some(Self::Kitti),
            8 => Some(Self::Tum),
            _ => None,
        }
    }
}

/// Reads a trajectory file.
pub fn read_poses(path: &Path, format: PoseFormat) -> Result<Vec<StampedPose>, IoError> {
    super::parse_text_file(path, |text| parse_poses(text, format))
}

/// Parses trajectory text.
pub fn parse_poses(text: &str, format: PoseFormat) -> Result<Vec<StampedPose>, FormatError> {
    match format {
        PoseFormat::Kitti => data_lines(text).map(|(n, l)| kitti_line(n, l)).collect(),
        PoseFormat::Tum => data_lines(text).map(|(n, l)| tum_line(n, l)).collect(),
        PoseFormat::Balm => balm(text),
    }
}

/// Non-empty, non-comment lines with their 1-based numbers.
pub(crate) fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

pub(crate) fn numbers(
    line_no: usize,
    line: &str,
    sep: Option<char>,
) -> Result<Vec<f64>, FormatError> {
    let tokens: Vec<&str> = match sep {
        Some(c) => line
            .split(c)
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .collect(),
        None => line.split_whitespace().collect(),
    };
    tokens
        .iter()
        .map(|t| match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(FormatError::NonFinite(format!("line {line_no}"))),
            Err(_) => Err(FormatError::BadLine {
                line: line_no,
                reason: format!("`{t}` is not a number"),
            }),
        })
        .collect()
}

pub(crate) fn expect_len(line_no: usize, values: &[f64], n: usize) -> Result<(), FormatError> {
    if values.len() == n {
        return Ok(());
    }
    Err(FormatError::BadLine {
        line: line_no,
        reason: format!("{} numbers, expected {n}", values.len()),
    })
}

/// A pose from a row-major `[R|t]` (12 numbers); `R` must be a rotation to 1e-3.
pub fn pose_from_rows(rows: &[f64; 12]) -> Result<Pose, String> {
    let r = Matrix3::new(
        rows[0], rows[1], rows[2], rows[4], rows[5], rows[6], rows[8], rows[9], rows[10],
    );
    let error = (r.transpose() * r - Matrix3::identity()).abs().max();
    if error > 1e-3 || r.determinant() < 0.0 {
        return Err(format!("not a rotation matrix (|RᵀR − I| = {error:.2e})"));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    let t = Translation3::new(rows[3], rows[7], rows[11]);
    Ok(Pose::from_parts(t, rotation))
}

fn kitti_line(line_no: usize, line: &str) -> Result<StampedPose, FormatError> {
    let v = numbers(line_no, line, None)?;
    expect_len(line_no, &v, 12)?;
    let rows: [f64; 12] = v.try_into().expect("length checked");
    let pose = pose_from_rows(&rows).map_err(|reason| FormatError::BadLine {
        line: line_no,
        reason,
    })?;
    Ok(StampedPose {
        stamp_secs: None,
        world_from_sensor: pose,
    })
}

fn tum_line(line_no: usize, line: &str) -> Result<StampedPose, FormatError> {
    let v = numbers(line_no, line, None)?;
    expect_len(line_no, &v, 8)?;
    let q = Quaternion::new(v[7], v[4], v[5], v[6]);
    if (q.norm() - 1.0).abs() > 1e-2 {
        return Err(FormatError::BadLine {
            line: line_no,
            reason: format!("quaternion norm {:.4} is not 1", q.norm()),
        });
    }
    // Keep a unit quaternion's bits, as the wire conversion does, so that a trajectory written by
    // [`format_tum`] reads back exactly; normalise the others.
    let rotation = if (q.norm_squared() - 1.0).abs() <= UNIT_NORM_SQUARED_TOLERANCE {
        UnitQuaternion::new_unchecked(q)
    } else {
        UnitQuaternion::from_quaternion(q)
    };
    let pose = Pose::from_parts(Translation3::new(v[1], v[2], v[3]), rotation);
    Ok(StampedPose {
        stamp_secs: Some(v[0]),
        world_from_sensor: pose,
    })
}

fn balm(text: &str) -> Result<Vec<StampedPose>, FormatError> {
    let rows: Vec<(usize, Vec<f64>)> = data_lines(text)
        .map(|(n, l)| numbers(n, l, Some(',')).map(|v| (n, v)))
        .collect::<Result<_, _>>()?;
    if !rows.len().is_multiple_of(4) {
        return Err(FormatError::Truncated {
            what: "rows (4 per BALM pose)".into(),
            needed: rows.len().div_ceil(4) * 4,
            have: rows.len(),
        });
    }
    rows.chunks_exact(4).map(balm_pose).collect()
}

fn balm_pose(rows: &[(usize, Vec<f64>)]) -> Result<StampedPose, FormatError> {
    for (n, v) in rows {
        expect_len(*n, v, 4)?;
    }
    let last = &rows[3];
    if last.1[..3].iter().any(|&v| v != 0.0) {
        return Err(FormatError::BadLine {
            line: last.0,
            reason: "the 4th row of a BALM pose must be 0,0,0,<time>".into(),
        });
    }
    let flat: Vec<f64> = rows[..3]
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .collect();
    let pose = pose_from_rows(&flat.try_into().expect("3 rows of 4")).map_err(|reason| {
        FormatError::BadLine {
            line: rows[0].0,
            reason,
        }
    })?;
    Ok(StampedPose {
        stamp_secs: Some(last.1[3]),
        world_from_sensor: pose,
    })
}

/// The TUM text of a trajectory; a pose without a time is written with its index as time.
/// Every number is written in the shortest form that reads back to the same `f64`, so a
/// trajectory survives a round trip through a file bit for bit (a simulated dataset's odometry
/// prior and ground truth are the same on disk as in a recording).
pub fn format_tum(poses: &[StampedPose]) -> String {
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (i, p) in poses.iter().enumerate() {
        let t: Vector3<f64> = p.world_from_sensor.translation.vector;
        let q = p.world_from_sensor.rotation.quaternion();
        let stamp = p.stamp_secs.unwrap_or(i as f64);
        let _ = writeln!(
            out,
            "{stamp} {} {} {} {} {} {} {}",
            t.x, t.y, t.z, q.i, q.j, q.k, q.w
        );
    }
    out
}

/// Writes a trajectory as a TUM file (see [`format_tum`]).
pub fn write_tum(path: &Path, poses: &[StampedPose]) -> std::io::Result<()> {
    std::fs::write(path, format_tum(poses))
}

/// `Tr` of KITTI odometry sequence 00 (`sequences/00/calib.txt`, also 01 and 02): the
/// row-major 3×4 `cam0_from_velo`.
pub const KITTI_00_TR: [f64; 12] = [
    4.276802385584e-04,
    -9.999672484946e-01,
    -8.084491683471e-03,
    -1.198459927713e-02,
    -7.210626507497e-03,
    8.081198471645e-03,
    -9.999413164504e-01,
    -5.403984729748e-02,
    9.999738645903e-01,
    4.859485810390e-04,
    -7.206933692422e-03,
    -2.921968648686e-01,
];

/// `cam0_from_velo` of KITTI sequence 00 ([`KITTI_00_TR`]).
pub fn kitti00_cam0_from_velo() -> Pose {
    pose_from_rows(&KITTI_00_TR).expect("KITTI's calibration is a rotation")
}

/// `cam0_from_velo` from the `Tr:` line of a KITTI `calib.txt`.
pub fn parse_kitti_calib(text: &str) -> Result<Pose, FormatError> {
    let (line_no, line) = data_lines(text)
        .find(|(_, l)| l.starts_with("Tr:"))
        .ok_or_else(|| FormatError::Inconsistent("no `Tr:` line in the calibration".into()))?;
    let v = numbers(line_no, &line[3..], None)?;
    expect_len(line_no, &v, 12)?;
    let rows: [f64; 12] = v.try_into().expect("length checked");
    pose_from_rows(&rows).map_err(|reason| FormatError::BadLine {
        line: line_no,
        reason,
    })
}

/// Velodyne poses from KITTI cam0 poses: `T_w_velo(i) = P_i · Tr`, the world still being the
/// cam0 frame of frame 0 (y down). Left-multiply by `Tr⁻¹` for the velodyne frame of frame 0
/// (z up): see [`kitti_velodyne_poses_in_velo0`].
pub fn kitti_velodyne_poses(cam0: &[StampedPose], cam0_from_velo: &Pose) -> Vec<StampedPose> {
    cam0.iter()
        .map(|p| StampedPose {
            stamp_secs: p.stamp_secs,
            world_from_sensor: p.world_from_sensor * cam0_from_velo,
        })
        .collect()
}

/// Velodyne poses in the velodyne frame of frame 0: `Tr⁻¹ · P_i · Tr` (z up, x forward).
pub fn kitti_velodyne_poses_in_velo0(
    cam0: &[StampedPose],
    cam0_from_velo: &Pose,
) -> Vec<StampedPose> {
    let velo_from_cam0 = cam0_from_velo.inverse();
    kitti_velodyne_poses(cam0, cam0_from_velo)
        .into_iter()
        .map(|p| StampedPose {
            stamp_secs: p.stamp_secs,
            world_from_sensor: velo_from_cam0 * p.world_from_sensor,
        })
        .collect()
}

/// Reads a KITTI `times.txt` (one time in seconds per line) and gives `poses` those times.
pub fn attach_kitti_times(poses: &mut [StampedPose], times: &Path) -> Result<(), IoError> {
    let bytes = read_file(times)?;
    let text = String::from_utf8_lossy(&bytes);
    let stamps: Vec<f64> = data_lines(&text)
        .map(|(n, l)| numbers(n, l, None).and_then(|v| expect_len(n, &v, 1).map(|_| v[0])))
        .collect::<Result<_, _>>()
        .map_err(|reason| reason.at(times))?;
    if stamps.len() != poses.len() {
        return Err(FormatError::Inconsistent(format!(
            "{} times for {} poses",
            stamps.len(),
            poses.len()
        ))
        .at(times));
    }
    for (p, t) in poses.iter_mut().zip(stamps) {
        p.stamp_secs = Some(t);
    }
    Ok(())
}
