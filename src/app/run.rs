//! The offline runner (`egomap run`, offline `egomap replay`): the scans of any source (a
//! folder of frames, a sim dataset, an MCAP file) through a fresh pipeline, at full speed or
//! paced at a rate, into `trajectory.tum`, `metrics.json`, `trajectory.png`, `map.png` (with
//! `--slam` also `trajectory_slam.tum` and `map_global.png`), a summary and, with the `mcap`
//! feature, a recording with the map and trajectory for Foxglove.

#[cfg(feature = "mcap")]
mod recording;
mod slam;

pub use slam::SlamMetrics;

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::RunError;
use super::outputs::{Outputs, RunLog, map_cells_in, write_outputs};
use super::source::{GroundTruth, ScanInput, ScanSource, SourceOptions};
use crate::Config;
use crate::eval::MAX_DT_SECS;
#[cfg(feature = "mcap")]
use crate::io::mcap::record::{RecorderConfig, RecorderStats};
use crate::pipeline::{ImuMount, ImuReport, LocalMapper};
use crate::trajectory::StampedPose;

/// Failures and skipped inputs the summary lists one by one (the rest are counted).
const LISTED: usize = 10;

/// How an offline run goes.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Also write `out_dir/recording.mcap` (scans, poses, Foxglove map and trajectory).
    #[cfg(feature = "mcap")]
    pub record: bool,
    /// How the recording is written.
    #[cfg(feature = "mcap")]
    pub recorder: RecorderConfig,
    /// Period of the Foxglove map clouds in the recording (s of sensor time).
    pub map_period_secs: f64,
    /// Name of the sensor frame.
    pub sensor_frame: String,
    /// Playback rate (1 = recorded speed); `None`: as fast as the pipeline goes.
    pub rate: Option<f64>,
    /// Also write the final map to this folder: `map.ply` and `map.pcd` (`egomap run
    /// --save-map DIR`, see [`crate::io::map_export`]).
    pub save_map: Option<PathBuf>,
    /// Draw `map.png` (and `map_global.png`) from this height slice only (`[z_min, z_max]`, m,
    /// world frame): walls under a ceiling show from above. `None`: every height.
    pub map_slice: Option<(f64, f64)>,
    /// Run the allocentric layer too (`--slam`, or `slam.enabled` in the config): writes
    /// `trajectory_slam.tum`, `map_global.png` and the `slam` section of `metrics.json`.
    pub slam: bool,
    /// Insert scans at the odometry prior's poses without registration (`--no-registration`,
    /// as `egomap serve`).
    pub no_registration: bool,
}

impl RunOptions {
    /// Full speed into `out_dir`, with a recording when the `mcap` feature is built.
    pub fn new(out_dir: &Path) -> Self {
        Self {
            out_dir: out_dir.to_owned(),
            #[cfg(feature = "mcap")]
            record: true,
            #[cfg(feature = "mcap")]
            recorder: RecorderConfig::default(),
            map_period_secs: 1.0,
            sensor_frame: "sensor".into(),
            rate: None,
            save_map: None,
            map_slice: None,
            slam: false,
            no_registration: false,
        }
    }
}

/// What a run produced; its [`fmt::Display`] is the summary `egomap run` prints.
#[derive(Debug)]
pub struct RunSummary {
    /// The estimated `world_from_sensor` of every accepted scan, stamped.
    pub trajectory: Vec<StampedPose>,
    /// The files written.
    pub outputs: Outputs,
    /// The recording's statistics, when one was written.
    #[cfg(feature = "mcap")]
    pub recording: Option<RecorderStats>,
    /// Wall-clock time of the processing (s), outputs excluded.
    pub wall_secs: f64,
    /// Sensor time covered by the accepted scans (s).
    pub sensor_secs: f64,
    /// Median stage times over the accepted scans (ms): preprocess, predict, deskew, register,
    /// map update, recentre.
    pub stage_medians_ms: [f64; 6],
    /// How registration ended (or where the pose came from when registration did not give it),
    /// with counts, in order of first appearance.
    pub registration: Vec<(String, usize)>,
    /// Why each scan that got no pose got none.
    pub failures: Vec<RunError>,
    /// Inputs that could not be read as scans (bad frames or messages), with why.
    pub skipped: Vec<RunError>,
    /// Why reading stopped before the end of a damaged input.
    pub warning: Option<RunError>,
    /// The allocentric layer's section of `metrics.json`, when it ran.
    pub slam: Option<SlamMetrics>,
    /// The allocentric layer at the end of the run (keyframes, graph, loop attempts), when it
    /// ran.
    pub slam_layer: Option<crate::slam::Slam>,
    /// What became of the IMU samples (all 0 without an IMU).
    pub imu: ImuReport,
    /// Where the IMU mount the run used came from, when the input has an IMU and says its
    /// mount (see [`run`]).
    pub imu_mount: Option<String>,
}

impl RunSummary {
    /// Scans that got a pose.
    pub fn accepted(&self) -> usize {
        self.trajectory.len()
    }
}

/// Runs the input at `input` (see [`ScanSource::open`]) through a fresh pipeline of `config`
/// and writes the outputs into `options.out_dir`; `on_scan` is called after each input.
///
/// An input that says where its IMU sits (a sim dataset's `dataset.json`, an MCAP file's
/// `egomap.imu` record) gives the mount when `config` leaves `pipeline.imu.sensor_from_imu_*`
/// at its default; a mount set in `config` wins (and the summary says so).
pub fn run(
    config: &Config,
    input: &Path,
    source: &SourceOptions,
    options: &RunOptions,
    on_scan: impl FnMut(Option<usize>),
) -> Result<RunSummary, RunError> {
    let (scans, ground_truth) = ScanSource::open(input, source, &config.assembler)?;
    let mut scans = scans.window(source);
    let mut config = config.clone();
    let imu_mount = scans
        .imu_mount()
        .map(|mount| apply_imu_mount(&mut config, &mount));
    let config = &config;
    let total = scans.len_hint();
    tracing::debug!(
        "run: {} ({} inputs, ground truth: {} poses)",
        input.display(),
        total.map_or("unknown".into(), |n| n.to_string()),
        ground_truth.as_ref().map_or(0, |g| g.poses.len())
    );
    let mut on_scan = on_scan;
    let result = run_offline(
        config,
        scans.by_ref(),
        ground_truth.as_ref(),
        options,
        |_| on_scan(total),
    );
    let warning = scans.take_warning();
    match result {
        Ok(mut summary) => {
            summary.warning = warning;
            summary.imu_mount = imu_mount;
            Ok(summary)
        }
        Err(RunError::NoScans { .. }) => Err(RunError::NoScans {
            input: input.to_owned(),
            warning: warning.map(Box::new),
            topics: topics(input),
        }),
        Err(e) => Err(e),
    }
}

/// Applies the input's IMU `mount` to `config` unless it sets its own; says which one is used.
fn apply_imu_mount(config: &mut Config, mount: &ImuMount) -> String {
    let imu = &mut config.pipeline.imu;
    let said = format!(
        "xyz {:?} m, rpy {:?}°",
        mount.sensor_from_imu_xyz_m, mount.sensor_from_imu_rpy_deg
    );
    if imu.mount_is_default() {
        imu.set_mount(mount);
        return format!("from the input: {said}");
    }
    if imu.mount() == *mount {
        return format!("configured, as the input says: {said}");
    }
    let configured = imu.mount();
    format!(
        "configured: xyz {:?} m, rpy {:?}° (the input says {said})",
        configured.sensor_from_imu_xyz_m, configured.sensor_from_imu_rpy_deg
    )
}

/// The channels of an MCAP input, for a run that found no scans in it.
fn topics(input: &Path) -> Option<Vec<String>> {
    #[cfg(feature = "mcap")]
    if super::source::is_mcap(input) {
        let (topics, _) = crate::io::mcap::read::list_topics(input).ok()?;
        return Some(
            topics
                .iter()
                .map(|t| format!("{} [{}]", t.topic, t.schema_name))
                .collect(),
        );
    }
    let _ = input;
    None
}

/// Waits until `stamp` is due at `rate` (sensor seconds per wall second) since `start`.
fn pace(rate: Option<f64>, start: Instant, first_stamp: f64, stamp: f64) {
    let Some(rate) = rate else { return };
    let due = (stamp - first_stamp) / rate;
    let now = start.elapsed().as_secs_f64();
    if due > now {
        std::thread::sleep(std::time::Duration::from_secs_f64(due - now));
    }
}

/// Runs `inputs` through a fresh pipeline of `config` and writes the outputs into
/// `options.out_dir`; `ground_truth` (when known) is evaluated against. `on_scan(i)` is called
/// after input `i`. An input that yields nothing at all (no scan, no unreadable one) is
/// [`RunError::NoScans`].
pub fn run_offline<E: Into<RunError>>(
    config: &Config,
    inputs: impl Iterator<Item = Result<ScanInput, E>>,
    ground_truth: Option<&GroundTruth>,
    options: &RunOptions,
    mut on_scan: impl FnMut(usize),
) -> Result<RunSummary, RunError> {
    std::fs::create_dir_all(&options.out_dir).map_err(|e| RunError::io(&options.out_dir, e))?;
    // The recording starts with the first scan: an input without any leaves none behind.
    #[cfg(feature = "mcap")]
    let mut recorder: Option<recording::RunRecorder> = None;
    let mut mapper = if options.no_registration {
        LocalMapper::odometry_only(config)
    } else {
        LocalMapper::new(config)
    };
    let mut slam = (options.slam || config.slam.enabled)
        .then(|| slam::RunSlam::new(config))
        .transpose()?;
    let mut log = RunLog::default();
    let start = Instant::now();
    let mut first_input_stamp = None;
    for (i, input) in inputs.enumerate() {
        match input {
            Ok(input) => {
                let first = *first_input_stamp.get_or_insert(input.scan.stamp_secs);
                pace(options.rate, start, first, input.scan.stamp_secs);
                mapper.add_imu(&input.imu);
                let result = mapper.process(&input.scan, &input.odom);
                log.add(&input.name, input.scan.points.len(), result.as_ref());
                let optimised = match (slam.as_mut(), result.as_ref()) {
                    (Some(s), Ok(estimate)) => s.scan(&mapper, estimate),
                    _ => None,
                };
                #[cfg(feature = "mcap")]
                if recorder.is_none() {
                    recorder = recording::RunRecorder::create(options, config)?;
                }
                #[cfg(feature = "mcap")]
                if let Some(r) = recorder.as_mut() {
                    r.scan(&mapper, &input, result.as_ref().ok());
                    if let (Some(trajectory), Some(s)) = (&optimised, &slam) {
                        r.global(trajectory, s.slam(), false);
                    }
                }
                #[cfg(not(feature = "mcap"))]
                drop(optimised);
            }
            Err(e) => log.skipped.push(e.into()),
        }
        on_scan(i);
    }
    let wall_secs = start.elapsed().as_secs_f64();
    if log.scans == 0 && log.skipped.is_empty() {
        return Err(RunError::NoScans {
            input: PathBuf::new(),
            warning: None,
            topics: None,
        });
    }
    let settled = slam.as_mut().and_then(slam::RunSlam::settle);
    #[cfg(feature = "mcap")]
    if let (Some(r), Some(trajectory), Some(s)) = (recorder.as_mut(), &settled, &slam) {
        r.global(trajectory, s.slam(), true);
    }
    #[cfg(not(feature = "mcap"))]
    drop(settled);
    #[cfg(feature = "mcap")]
    let recording = match recorder {
        Some(r) => Some(r.finish(&mapper, log.last_stamp)?),
        None => None,
    };
    let outputs = write_outputs(
        &options.out_dir,
        &log,
        ground_truth,
        &map_cells_in(mapper.map(), options.map_slice),
    )?;
    super::outputs::write_run_files(&options.out_dir, &log, config)?;
    let (slam, slam_layer) = match slam {
        Some(s) => {
            let (metrics, layer) =
                s.finish(&options.out_dir, &log, ground_truth, options.map_slice)?;
            (Some(metrics), Some(layer))
        }
        None => (None, None),
    };
    if let Some(dir) = &options.save_map {
        save_map(dir, mapper.map())?;
    }
    Ok(RunSummary {
        sensor_secs: log.sensor_secs(),
        stage_medians_ms: [
            log.stage_median_ms(|t| t.preprocess_secs),
            log.stage_median_ms(|t| t.predict_secs),
            log.stage_median_ms(|t| t.deskew_secs),
            log.stage_median_ms(|t| t.register_secs),
            log.stage_median_ms(|t| t.update_map_secs),
            log.stage_median_ms(|t| t.recentre_secs),
        ],
        trajectory: log.trajectory,
        outputs,
        #[cfg(feature = "mcap")]
        recording,
        wall_secs,
        registration: log.terminations,
        failures: log.failures,
        skipped: log.skipped,
        warning: None,
        slam,
        slam_layer,
        imu: mapper.imu_report(),
        imu_mount: None,
    })
}

/// Writes `dir/map.ply` and `dir/map.pcd`: the occupied cells each level answers for, with the
/// normals of their surfels.
fn save_map(dir: &Path, map: &crate::map::MultiResMap) -> Result<(), RunError> {
    use crate::io::map_export::{MapFormat, map_points, write_map};
    std::fs::create_dir_all(dir).map_err(|e| RunError::io(dir, e))?;
    let points = map_points(map);
    for (name, format) in [("map.ply", MapFormat::Ply), ("map.pcd", MapFormat::Pcd)] {
        let path = dir.join(name);
        write_map(&path, &points, format, "occupied cells").map_err(|e| RunError::io(&path, e))?;
    }
    Ok(())
}

/// Lists up to [`LISTED`] errors under `label`, and how many more there are.
fn list(f: &mut fmt::Formatter<'_>, label: &str, errors: &[RunError]) -> fmt::Result {
    for e in errors.iter().take(LISTED) {
        writeln!(f, "  {label}: {e}")?;
    }
    if errors.len() > LISTED {
        writeln!(f, "  ... and {} more {label}", errors.len() - LISTED)?;
    }
    Ok(())
}

/// The summary: the same lines for every input. Lines with times start with `time/scan`,
/// `stage medians` or `wall`.
impl fmt::Display for RunSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.outputs.metrics;
        writeln!(
            f,
            "  scans {}  failed {}  unreadable {}  points/scan (median) {:.0}",
            m.scans,
            m.failed_scans,
            self.skipped.len(),
            m.points_per_scan_median
        )?;
        let (t, r) = (&m.time_per_scan_ms, &m.register_and_update_ms);
        writeln!(
            f,
            "  time/scan ms: median {:.1}  p95 {:.1}  max {:.1}   (register + map update: median {:.1})",
            t.median, t.p95, t.max, r.median
        )?;
        let [pre, predict, deskew, register, update, recentre] = self.stage_medians_ms;
        writeln!(
            f,
            "  stage medians ms: preprocess {pre:.1}  predict {predict:.1}  deskew {deskew:.1}  register {register:.1}  map update {update:.1}  recentre {recentre:.1}"
        )?;
        writeln!(
            f,
            "  wall {:.2} s for {:.1} s of sensor time ({:.1}x real time)",
            self.wall_secs,
            self.sensor_secs,
            self.sensor_secs / self.wall_secs.max(1e-9)
        )?;
        let listed: Vec<String> = (self.registration.iter())
            .map(|(n, c)| format!("{n} {c}"))
            .collect();
        writeln!(f, "  registration: {}", listed.join("  "))?;
        match m.gt_matched_poses {
            None => writeln!(f, "  ground truth: none")?,
            Some(n) => writeln!(
                f,
                "  ground truth: {n} of {} poses matched (within {MAX_DT_SECS} s){}",
                self.accepted(),
                m.gt_reason
                    .as_ref()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            )?,
        }
        if let (Some(ate), Some(rt), Some(rr)) =
            (m.ate_rmse_m, m.rpe_trans_median_m, m.rpe_rot_median_deg)
        {
            writeln!(
                f,
                "  ATE (aligned) {ate:.4} m   RPE median {rt:.4} m {rr:.3}°"
            )?;
        }
        if let Some(s) = &self.slam {
            writeln!(
                f,
                "  slam: {} keyframes, {} edges, loops {} accepted {} rejected {} switched off, optimisation {:.1} ms total{}",
                s.stats.keyframes,
                s.stats.edges,
                s.stats.loop_closures_accepted,
                s.stats.loop_closures_rejected,
                s.stats.loop_closures_switched_off,
                s.stats.optimisation_ms_total,
                s.accuracy
                    .ate_rmse_m
                    .map(|a| format!(", ATE (aligned) {a:.4} m"))
                    .unwrap_or_default()
            )?;
        }
        let imu = &self.imu;
        if imu.samples() > 0 {
            writeln!(
                f,
                "  imu: {} samples integrated, skipped {} non-finite {} out of order {} stuck, {} gaps{}",
                imu.accepted,
                imu.non_finite,
                imu.out_of_order,
                imu.stuck,
                imu.gaps,
                self.imu_mount
                    .as_ref()
                    .map(|m| format!("; mount {m}"))
                    .unwrap_or_default()
            )?;
        }
        list(f, "failed", &self.failures)?;
        list(f, "unreadable", &self.skipped)?;
        if let Some(w) = &self.warning {
            writeln!(f, "  warning: {w}")?;
        }
        let pictures = match (self.accepted() > 0, self.slam.is_some()) {
            (true, true) => ", trajectory.png, map.png, map_global.png",
            (true, false) => ", trajectory.png, map.png",
            (false, _) => " (no pictures: no scan got a pose)",
        };
        let slam = if self.slam.is_some() {
            ", trajectory_slam.tum"
        } else {
            ""
        };
        write!(f, "  wrote trajectory.tum{slam}, metrics.json{pictures}")?;
        #[cfg(feature = "mcap")]
        if let Some(r) = &self.recording {
            write!(f, ", recording.mcap ({:.1} MB)", r.file_bytes as f64 / 1e6)?;
        }
        Ok(())
    }
}
