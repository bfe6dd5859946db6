//! `egomap sim`: a simulated dataset on disk, in a form other tools read too.
//!
//! ```text
//! OUT/frames/000000.pcd ...  binary PCD, FIELDS x y z intensity t ring (t: s from scan start)
//! OUT/gt.tum                 t tx ty tz qx qy qz qw: world_from_sensor at every scan stamp
//! OUT/odom.tum               the same for the drifting odometry, at its own rate
//! OUT/imu.csv                a MEMS-like IMU at 200 Hz (unless `imu` is off): stamp_s, wx, wy,
//!                            wz (rad/s), ax, ay, az (m/s²), in the IMU frame
//! OUT/dataset.json           what was simulated (world, scanner, seed, noise, counts, and the
//!                            IMU's mount `imu_mount`, which `egomap run` applies)
//! OUT/README                 the same in two sentences
//! ```

use std::fmt;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde_json::json;

use super::{
    ImuModel, OdometryModel, ScannerKind, ScannerModel, SimError, Simulation, Trajectory, World,
};
use crate::io::PointCloud;
use crate::io::imu_csv::format_imu_csv;
use crate::io::pcd::{Encoding, to_pcd_bytes};
use crate::io::poses::{StampedPose, format_tum};
use crate::pipeline::ImuMount;
use crate::scan::{ImuSample, Scan};

/// File formats `egomap sim` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DatasetFormat {
    /// A folder of binary PCD frames with TUM ground truth and odometry.
    Pcd,
}

impl FromStr for DatasetFormat {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pcd" => Ok(Self::Pcd),
            other => Err(SimError::UnsupportedFormat(other.to_owned())),
        }
    }
}

/// The vehicle that carries the scanner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Platform {
    /// A multicopter flight ([`Trajectory::mav_flight`]); every world.
    #[default]
    Mav,
    /// A car on the road loop ([`Trajectory::ground_vehicle`]); the outdoor world only.
    Car,
}

impl FromStr for Platform {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "mav" => Ok(Self::Mav),
            "car" => Ok(Self::Car),
            other => Err(SimError::UnknownPlatform(other.to_owned())),
        }
    }
}

impl fmt::Display for Platform {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Mav => "mav",
            Self::Car => "car",
        })
    }
}

/// What to simulate and how to write it.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetOptions {
    /// Simulated time (s); the scans that fit entirely in it are written.
    pub seconds: f64,
    /// Seed of the path variation, range noise, dropouts and odometry noise.
    pub seed: u64,
    /// `"indoor"`, `"outdoor"`, `"mixed"` or `"identical_rooms"`.
    pub world: String,
    /// The scanner (with its default model).
    pub scanner: ScannerKind,
    /// The vehicle.
    pub platform: Platform,
    /// The output format.
    pub format: DatasetFormat,
    /// Add people walking through the storey ([`World::with_walking_people`]; indoor, mixed).
    pub walking_people: bool,
    /// Also write the IMU ([`ImuModel::default`], seeded by `seed`): `imu.csv` in a folder,
    /// the `egomap.v1.ImuSample` channel in MCAP.
    pub imu: bool,
}

impl Default for DatasetOptions {
    /// 30 s of the rotating 2D scanner on a MAV in the indoor world, seed 0, PCD, no IMU (the
    /// `egomap sim` command writes one unless `--no-imu`).
    fn default() -> Self {
        Self {
            seconds: 30.0,
            seed: 0,
            world: "indoor".to_owned(),
            scanner: ScannerKind::Rotating2d,
            platform: Platform::Mav,
            format: DatasetFormat::Pcd,
            walking_people: false,
            imu: false,
        }
    }
}

impl DatasetOptions {
    /// The simulation these options describe (default scanner and odometry models).
    pub fn simulation(&self) -> Result<Simulation, SimError> {
        const MAX_SECONDS: f64 = 24.0 * 3600.0;
        if !(self.seconds > 0.0 && self.seconds <= MAX_SECONDS) {
            let reason = format!("must be in (0, {MAX_SECONDS}] s, got {}", self.seconds);
            return Err(SimError::InvalidOption {
                option: "seconds",
                reason,
            });
        }
        let mut world = World::by_name(&self.world)
            .ok_or_else(|| SimError::UnknownWorld(self.world.clone()))?;
        if self.walking_people {
            if !matches!(self.world.as_str(), "indoor" | "mixed") {
                let reason = "people walk only in the storey of the indoor and mixed worlds";
                return Err(SimError::InvalidOption {
                    option: "walking_people",
                    reason: reason.to_owned(),
                });
            }
            world = world.with_walking_people();
        }
        let trajectory = match (self.platform, self.world.as_str()) {
            (Platform::Mav, name) => Trajectory::mav_flight(name, self.seed)?,
            (Platform::Car, "outdoor") => Trajectory::ground_vehicle(self.seed),
            (Platform::Car, other) => {
                let reason = format!("the car drives only in the outdoor world, not in `{other}`");
                return Err(SimError::InvalidOption {
                    option: "platform",
                    reason,
                });
            }
        };
        let scanner = ScannerModel::new(self.scanner);
        Ok(Simulation::new(
            world,
            scanner,
            trajectory,
            OdometryModel::default(),
            self.seed,
        ))
    }
}

/// The IMU of the simulated datasets.
pub fn dataset_imu() -> ImuModel {
    ImuModel::default()
}

impl DatasetOptions {
    /// The IMU samples of the dataset `sim` of these options, over `[0, seconds]` and one
    /// beyond (so that the last scan is covered); none when `imu` is off.
    pub fn imu_samples(&self, sim: &Simulation) -> Vec<ImuSample> {
        if !self.imu {
            return Vec::new();
        }
        let model = dataset_imu();
        let to = self.seconds + 1.5 / model.rate_hz;
        model.samples(sim.trajectory(), 0.0, to, sim.seed())
    }

    /// The mount of the dataset's IMU, when it has one.
    pub fn imu_mount(&self) -> Option<ImuMount> {
        self.imu
            .then(|| ImuMount::of(&dataset_imu().sensor_from_imu))
    }
}

/// What [`write_dataset`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetSummary {
    /// The output folder.
    pub out: PathBuf,
    /// Scans written.
    pub frames: usize,
    /// Returns over all scans.
    pub points: usize,
    /// Beams without a return over all scans (not in the PCD files).
    pub no_returns: usize,
    /// Odometry samples in `odom.tum`.
    pub odom_samples: usize,
    /// IMU samples in `imu.csv` (0: none written).
    pub imu_samples: usize,
}

/// Simulates and writes a dataset into the folder `out` (created if missing; files in it are
/// overwritten).
pub fn write_dataset(out: &Path, options: &DatasetOptions) -> Result<DatasetSummary, SimError> {
    let DatasetFormat::Pcd = options.format;
    let sim = options.simulation()?;
    let frames_dir = out.join("frames");
    fs::create_dir_all(&frames_dir).map_err(|e| SimError::io(&frames_dir, e))?;
    let mut summary = DatasetSummary {
        out: out.to_owned(),
        frames: 0,
        points: 0,
        no_returns: 0,
        odom_samples: 0,
        imu_samples: 0,
    };
    let mut gt: Vec<StampedPose> = Vec::new();
    let mut last_end = 0.0f64;
    for frame in sim.frames(options.seconds) {
        let path = frames_dir.join(format!("{:06}.pcd", frame.scan.seq));
        let bytes = to_pcd_bytes(&scan_cloud(&frame.scan), Encoding::Binary);
        write_file(&path, |w| w.write_all(&bytes))?;
        gt.push(StampedPose {
            stamp_secs: Some(frame.scan.stamp_secs),
            world_from_sensor: frame.gt_world_from_sensor,
        });
        summary.frames += 1;
        summary.points += frame.scan.points.len();
        summary.no_returns += frame.scan.no_returns.len();
        last_end = frame.scan.stamp_secs + sim.scan_duration_secs();
    }
    let odom: Vec<StampedPose> = sim
        .odom_samples(0.0, last_end)
        .into_iter()
        .map(|s| StampedPose {
            stamp_secs: Some(s.stamp_secs),
            world_from_sensor: s.odom_from_sensor,
        })
        .collect();
    summary.odom_samples = odom.len();
    write_file(&out.join("gt.tum"), |w| {
        w.write_all(format_tum(&gt).as_bytes())
    })?;
    write_file(&out.join("odom.tum"), |w| {
        w.write_all(format_tum(&odom).as_bytes())
    })?;
    let imu = options.imu_samples(&sim);
    summary.imu_samples = imu.len();
    let imu_path = out.join("imu.csv");
    if options.imu {
        write_file(&imu_path, |w| w.write_all(format_imu_csv(&imu).as_bytes()))?;
    } else if imu_path.is_file() {
        // A dataset without an IMU must not keep the one of an earlier run in the same folder.
        fs::remove_file(&imu_path).map_err(|e| SimError::io(&imu_path, e))?;
    }
    let description = describe(options, &sim, &summary);
    write_file(&out.join("dataset.json"), |w| {
        writeln!(
            w,
            "{}",
            serde_json::to_string_pretty(&description).unwrap_or_default()
        )
    })?;
    write_file(&out.join("README"), |w| write_readme(w, options, &summary))?;
    Ok(summary)
}

/// The returns of a scan as PCD columns `x y z intensity t ring` (no-returns are not part of
/// PCD), in acquisition order.
fn scan_cloud(scan: &Scan) -> PointCloud {
    let points = &scan.points;
    PointCloud {
        positions: points.iter().map(|p| p.position).collect(),
        intensity: Some(points.iter().map(|p| p.intensity).collect()),
        time: Some(points.iter().map(|p| p.time_offset_secs).collect()),
        ring: Some(points.iter().map(|p| p.ring).collect()),
    }
}

fn write_file(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), SimError> {
    let file = File::create(path).map_err(|e| SimError::io(path, e))?;
    let mut writer = BufWriter::new(file);
    body(&mut writer)
        .and_then(|_| writer.flush())
        .map_err(|e| SimError::io(path, e))
}

fn describe(
    options: &DatasetOptions,
    sim: &Simulation,
    summary: &DatasetSummary,
) -> serde_json::Value {
    let s = sim.scanner();
    let o = sim.odometry();
    let mut description = json!({
        "format": "egomap-sim-pcd",
        "version": 1,
        "world": options.world,
        "scanner": options.scanner.to_string(),
        "platform": options.platform.to_string(),
        "seed": options.seed,
        "walking_people": options.walking_people,
        "seconds": options.seconds,
        "frames": summary.frames,
        "points": summary.points,
        "no_returns": summary.no_returns,
        "scan_period_secs": s.scan_period_secs(),
        "scan_duration_secs": sim.scan_duration_secs(),
        "frame_files": "frames/%06d.pcd",
        "pcd_fields": ["x", "y", "z", "intensity", "t", "ring"],
        "point_frame": "sensor frame at the instant of each point (t seconds after the scan stamp)",
        "gt": "gt.tum",
        "gt_pose": "world_from_sensor at each scan stamp (the first point's time)",
        "odom": "odom.tum",
        "odom_pose": "odom_from_sensor; only its motion is meaningful",
        "range_noise_sigma_m": s.range_noise_sigma_m,
        "dropout_probability": s.dropout_probability,
        "min_range_m": s.min_range_m,
        "max_range_m": s.max_range_m,
        "odom_rate_hz": o.rate_hz,
        "odom_drift_fraction": o.drift_fraction,
        "odom_yaw_drift_rad_per_s": o.yaw_drift_rad_per_s,
    });
    if let (Some(mount), Some(keys)) = (options.imu_mount(), description.as_object_mut()) {
        let m = dataset_imu();
        let imu = json!({
            "imu": "imu.csv",
            "imu_columns": ["stamp_s", "wx", "wy", "wz", "ax", "ay", "az"],
            "imu_frame": "the IMU's own frame; p_sensor = sensor_from_imu * p_imu (imu_mount)",
            "imu_samples": summary.imu_samples,
            "imu_rate_hz": m.rate_hz,
            "imu_mount": mount,
            "imu_gyro_bias_sigma_rad_s": m.gyro_bias_sigma,
            "imu_gyro_noise_density": m.gyro_noise_density,
            "imu_gyro_bias_walk": m.gyro_bias_walk,
            "imu_accel_bias_sigma_m_s2": m.accel_bias_sigma,
            "imu_accel_noise_density": m.accel_noise_density,
            "imu_accel_bias_walk": m.accel_bias_walk,
        });
        keys.extend(
            imu.as_object()
                .into_iter()
                .flatten()
                .map(|(k, v)| (k.clone(), v.clone())),
        );
    }
    description
}

fn write_readme(
    w: &mut impl Write,
    options: &DatasetOptions,
    summary: &DatasetSummary,
) -> std::io::Result<()> {
    writeln!(
        w,
        "Simulated by `egomap sim`: {} s, world {}, scanner {}, platform {}, seed {}: {} scans, {} points.",
        options.seconds,
        options.world,
        options.scanner,
        options.platform,
        options.seed,
        summary.frames,
        summary.points
    )?;
    writeln!(
        w,
        "frames/*.pcd: binary PCD, fields x y z intensity t ring, points in the sensor frame at their own time \
         t (s after the scan stamp). gt.tum: true world_from_sensor at each scan stamp (TUM: t tx ty tz qx qy qz qw). \
         odom.tum: drifting odometry at {} Hz.{} dataset.json: all parameters.",
        OdometryModel::default().rate_hz,
        if options.imu {
            " imu.csv: a MEMS-like IMU at 200 Hz (stamp_s, wx, wy, wz in rad/s, ax, ay, az in m/s², IMU frame; \
             its mount on the sensor is imu_mount in dataset.json)."
        } else {
            ""
        }
    )
}
