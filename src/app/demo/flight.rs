//! The demo's flight: loopback server, publisher, pose subscriber, query client, recording.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use prost::Message;
use tokio::sync::mpsc::{Receiver, channel};
use zenoh::Session;

use super::queries::ask_while_flying;
use super::{DemoError, DemoInput, DemoOptions, DemoSummary, MapTap, TappedMapper};
use crate::app::{GroundTruth, RunError, RunLog, gt_entry, write_outputs};
use crate::assembler::LaserInput;
use crate::io::mcap::foxglove;
use crate::io::mcap::record::{Entry, Recorder, RecorderConfig};
use crate::math::Pose;
use crate::scan::OdomSample;
use crate::server::client::{Client, LaserPublisher, ScanPublisher, loopback_config};
use crate::server::{Keys, PipelineMapper, ServerOptions};
use crate::sim::{DatasetOptions, LaserOptions, SimFrame, Simulation};
use crate::trajectory::StampedPose;
use crate::wire::{self, proto};

/// Longest wait for one scan's pose when the server gives no news at all.
const POSE_TIMEOUT: Duration = Duration::from_secs(60);
/// Time for a subscriber declaration to reach the server.
const ROUTE_SETTLE: Duration = Duration::from_millis(500);
/// Longest wait for the server to come up.
const START_TIMEOUT: Duration = Duration::from_secs(10);
/// Name of the sensor frame.
const SENSOR: &str = "sensor";
/// Name of the 2D laser's frame.
const LASER: &str = "laser";

fn transport(what: &str) -> impl FnOnce(zenoh::Error) -> DemoError + '_ {
    move |e| DemoError::Transport(format!("{what}: {e}"))
}

/// A peer session on `listen` / `connect` endpoints, multicast scouting off.
async fn open(listen: &[String], connect: &[String]) -> Result<Session, DemoError> {
    zenoh::open(loopback_config("peer", listen, connect)?)
        .await
        .map_err(transport("zenoh session"))
}

/// Everything the flight loop talks to.
struct Link {
    publisher: ScanPublisher,
    laser: LaserPublisher,
    poses: Receiver<proto::PoseEstimate>,
    /// Scans the server has finished with (processed, failed, dropped), from its status.
    handled: tokio::sync::watch::Receiver<u64>,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
}

async fn link(session: &Session, keys: &Keys) -> Result<Link, DemoError> {
    // The flight waits for each pose before it sends the next scan: a few slots are plenty, and
    // a pose that found them full (a server answering scans nobody sent) is not ours to wait for.
    let (tx, poses) = channel(16);
    let pose_subscriber = session
        .declare_subscriber(keys.pose())
        .callback(move |sample| {
            if let Ok(pose) = proto::PoseEstimate::decode(&*sample.payload().to_bytes()) {
                let _ = tx.try_send(pose);
            }
        })
        .await
        .map_err(transport("pose subscriber"))?;
    let (handled_tx, handled) = tokio::sync::watch::channel(0u64);
    let status_subscriber = session
        .declare_subscriber(keys.status())
        .callback(move |sample| {
            if let Ok(s) = proto::Status::decode(&*sample.payload().to_bytes()) {
                let _ = handled_tx.send(s.scans_processed + s.scans_failed + s.scans_dropped);
            }
        })
        .await
        .map_err(transport("status subscriber"))?;
    let publisher = ScanPublisher::declare(session, keys, START_TIMEOUT).await?;
    let laser = LaserPublisher::declare(session, keys, START_TIMEOUT).await?;
    // The server's pose publisher learns of this subscriber asynchronously (no matching status
    // on that side): give the declaration time to reach it before the first scan.
    tokio::time::sleep(ROUTE_SETTLE).await;
    Ok(Link {
        publisher,
        laser,
        poses,
        handled,
        _subscribers: [pose_subscriber, status_subscriber],
    })
}

/// The pose of the `count`-th scan `seq`, skipping older ones; `None` once the server's status
/// says it finished that scan without a pose (or after [`POSE_TIMEOUT`] without news).
async fn pose_of(link: &mut Link, seq: u64, count: u64) -> Option<proto::PoseEstimate> {
    let deadline = tokio::time::Instant::now() + POSE_TIMEOUT;
    loop {
        let wait = tokio::time::timeout(Duration::from_millis(50), link.poses.recv());
        match wait.await {
            Ok(Some(p)) if p.scan_seq == seq => return Some(p),
            Ok(Some(_)) => {}
            Ok(None) => return None,
            Err(_) if *link.handled.borrow() >= count => {
                // Finished without a pose: give a pose in flight one last chance.
                let last = tokio::time::timeout(Duration::from_millis(200), link.poses.recv());
                return last.await.ok().flatten().filter(|p| p.scan_seq == seq);
            }
            Err(_) if tokio::time::Instant::now() > deadline => return None,
            Err(_) => {}
        }
    }
}

/// The flight's running state.
struct Flight {
    recorder: Arc<Recorder>,
    log: RunLog,
    gt: Vec<StampedPose>,
    first: Option<(Pose, Pose)>,
    last_error_m: f64,
    last_odom: f64,
    without_pose: usize,
    published: u64,
    current: Arc<Mutex<Option<Pose>>>,
}

/// A scan sent whose pose the flight still waits for.
struct Sent {
    seq: u64,
    points: usize,
    gt: Pose,
}

impl Flight {
    /// Publishes (and records) the samples of `odom` not sent yet.
    async fn send_odometry(
        &mut self,
        link: &mut Link,
        odom: &[OdomSample],
    ) -> Result<(), DemoError> {
        let last = self.last_odom;
        for sample in odom.iter().filter(|s| s.stamp_secs > last) {
            let wire = proto::OdometrySample::from(sample);
            link.publisher.put_odom(wire.encode_to_vec()).await?;
            self.recorder
                .record_blocking(Entry::Odometry(Box::new(wire)));
            self.last_odom = sample.stamp_secs;
        }
        Ok(())
    }

    /// Publishes the frame (its lines and readings, or the scan) and records it; returns what
    /// to wait for. A `closing` frame (lines only) is sent and only its rotator readings are
    /// recorded: its first line closes the scan before it; it stays open on the server.
    async fn send(
        &mut self,
        link: &mut Link,
        sim: &Simulation,
        input: DemoInput,
        frame: SimFrame,
        closing: bool,
    ) -> Result<Sent, DemoError> {
        if closing {
            let inputs =
                sim.laser_inputs(frame.start_secs, frame.scan.seq, &LaserOptions::default())?;
            for (_, input) in inputs {
                link.laser.input(&input, LASER).await?;
                // Its readings are recorded: they cover the last lines of the scan before.
                if let LaserInput::Angle(angle) = input {
                    self.recorder
                        .record_blocking(Entry::Rotator(Box::new((&angle).into())));
                }
            }
            self.published += 1;
            return Ok(Sent {
                seq: frame.scan.seq,
                points: 0,
                gt: frame.gt_world_from_sensor,
            });
        }
        let (seq, stamp, points) = (
            frame.scan.seq,
            frame.scan.stamp_secs,
            frame.scan.points.len(),
        );
        self.gt.push(StampedPose {
            stamp_secs: Some(stamp),
            world_from_sensor: frame.gt_world_from_sensor,
        });
        self.recorder
            .record_blocking(gt_entry(stamp, &frame.gt_world_from_sensor));
        match input {
            DemoInput::Scans => {
                let wire_scan = wire::scan_to_proto(&frame.scan, SENSOR);
                link.publisher.put(wire_scan.encode_to_vec()).await?;
                self.recorder
                    .record_blocking(Entry::WireScan(Box::new(wire_scan)));
            }
            DemoInput::Lines => {
                let inputs = sim.laser_inputs(frame.start_secs, seq, &LaserOptions::default())?;
                for (_, input) in inputs {
                    link.laser.input(&input, LASER).await?;
                    self.recorder.record_blocking(match input {
                        LaserInput::Line(line) => {
                            Entry::Line(Box::new(wire::line_to_proto(&line, LASER)))
                        }
                        LaserInput::Angle(angle) => Entry::Rotator(Box::new((&angle).into())),
                    });
                }
            }
        }
        self.published += 1;
        Ok(Sent {
            seq,
            points,
            gt: frame.gt_world_from_sensor,
        })
    }

    /// Waits for the pose of `sent`, the `count`-th scan the server handles.
    async fn wait(&mut self, link: &mut Link, sent: Sent, count: u64) {
        match pose_of(link, sent.seq, count).await {
            Some(estimate) => self.accept(estimate, sent.points, &sent.gt),
            None => {
                let seq = sent.seq;
                let why = RunError::NoPose(format!("scan {seq}: no pose from the server"));
                self.log.failed(sent.points, why);
                self.without_pose += 1;
            }
        }
    }

    fn accept(&mut self, estimate: proto::PoseEstimate, points: usize, gt: &Pose) {
        let Some(pose) = estimate
            .world_from_sensor
            .as_ref()
            .and_then(|p| Pose::try_from(p).ok())
        else {
            let seq = estimate.scan_seq;
            let why = RunError::NoPose(format!("scan {seq}: the server's pose is no rigid motion"));
            self.log.failed(points, why);
            return;
        };
        let t = estimate.timings.unwrap_or_default();
        let timings = crate::pipeline::StageTimings {
            preprocess_secs: t.preprocess_ms * 1e-3,
            predict_secs: t.predict_ms * 1e-3,
            deskew_secs: t.deskew_ms * 1e-3,
            register_secs: t.registration_ms * 1e-3,
            update_map_secs: t.map_update_ms * 1e-3,
            recentre_secs: t.recentre_ms * 1e-3,
            total_secs: t.total_ms * 1e-3,
        };
        let termination = (estimate.registration.as_ref())
            .and_then(|r| proto::Termination::try_from(r.termination).ok())
            .map_or("unknown", |t| t.as_str_name());
        self.log
            .accepted(points, estimate.stamp_secs, pose, &timings, termination);
        let (gt0, est0) = *self.first.get_or_insert((*gt, pose));
        let truth = (gt0.inverse() * gt).translation.vector;
        let est = (est0.inverse() * pose).translation.vector;
        self.last_error_m = (truth - est).norm();
        *self.current.lock().unwrap_or_else(|p| p.into_inner()) = Some(pose);
        for entry in foxglove::pose_entries(estimate.stamp_secs, &pose, SENSOR) {
            self.recorder.record_blocking(entry);
        }
        self.recorder
            .record_blocking(Entry::Pose(Box::new(estimate)));
    }
}

fn progress_bar(options: &DemoOptions, scans: u64) -> indicatif::ProgressBar {
    if !options.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(scans);
    let style = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} scans  {msg}",
    )
    .map(|s| s.progress_chars("=> "));
    if let Ok(style) = style {
        bar.set_style(style);
    }
    bar
}

/// A fresh folder for the loopback socket.
fn socket_dir() -> Result<PathBuf, DemoError> {
    let dir = std::env::temp_dir().join(format!(
        "egomap-demo-{}-{:?}",
        std::process::id(),
        Instant::now()
    ));
    let dir = PathBuf::from(dir.to_string_lossy().replace([' ', '{', '}', ':', ','], ""));
    std::fs::create_dir_all(&dir).map_err(|e| RunError::Io {
        path: dir.clone(),
        source: e,
    })?;
    Ok(dir)
}

fn sim_options(options: &DemoOptions) -> DatasetOptions {
    DatasetOptions {
        seconds: options.seconds,
        seed: options.seed,
        world: options.world.clone(),
        ..DatasetOptions::default()
    }
}

/// Flies the demo.
pub(super) async fn fly(options: &DemoOptions) -> Result<DemoSummary, DemoError> {
    let sim = sim_options(options).simulation()?;
    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|e| RunError::Io {
        path: out.clone(),
        source: e,
    })?;
    let recording = out.join("recording.mcap");
    let recorder =
        Arc::new(Recorder::create(&recording, &RecorderConfig::default()).map_err(RunError::from)?);
    let tap = MapTap::new(Some(recorder.clone()), 1.0);
    let cells = tap.cells.clone();
    let mapper = TappedMapper::new(PipelineMapper::new(&options.config)?, tap);
    let dir = socket_dir()?;
    let endpoint = format!("unixsock-stream/{}", dir.join("server.sock").display());
    let server_session = open(std::slice::from_ref(&endpoint), &[]).await?;
    let client_session = open(&[], std::slice::from_ref(&endpoint)).await?;
    let mut server_config = options.config.server.clone();
    server_config.robot = "demo".into();
    server_config.prefix = None;
    let keys = Keys::new(server_config.key_prefix());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(crate::server::run(
        server_session.clone(),
        server_config,
        mapper,
        async move {
            let _ = stopped.await;
        },
        ServerOptions::default(),
    ));
    let client = Client::new(&client_session, &keys.prefix, POSE_TIMEOUT).await?;
    client.wait_for_server(START_TIMEOUT).await?;
    let mut link = link(&client_session, &keys).await?;
    let current = Arc::new(Mutex::new(None));
    let stop_queries = Arc::new(AtomicBool::new(false));
    let queries = tokio::spawn(ask_while_flying(
        client,
        current.clone(),
        stop_queries.clone(),
    ));
    let mut flight = Flight {
        recorder,
        log: RunLog::default(),
        gt: Vec::new(),
        first: None,
        last_error_m: 0.0,
        last_odom: f64::NEG_INFINITY,
        without_pose: 0,
        published: 0,
        current,
    };
    let total = ((options.seconds - sim.scan_duration_secs()) / sim.scanner().scan_period_secs()
        + 1.0)
        .max(0.0) as u64;
    let bar = progress_bar(options, total);
    let started = Instant::now();
    let mut published = 0;
    // Lines: the server closes a scan when the next scan's first line arrives, so the flight
    // sends one scan more than it maps (only to close the last) and waits for each scan's pose
    // after sending the next scan's lines.
    let lines = options.input == DemoInput::Lines;
    let extra = u64::from(lines);
    let period = sim.scanner().scan_period_secs();
    let frames = sim.frames(options.seconds + extra as f64 * period);
    let mut waiting: Option<Sent> = None;
    for (k, frame) in frames.take((total + extra) as usize).enumerate() {
        let closing = k as u64 >= total;
        if !lines {
            flight.send_odometry(&mut link, &frame.odom).await?;
        }
        // Lines: a scan's odometry goes out once the pose before it is back, so that each
        // scan is registered with the odometry an offline run of the recording gives it.
        let odometry_later = (lines && !closing).then(|| frame.odom.clone());
        let sent = (flight.send(&mut link, &sim, options.input, frame, closing)).await?;
        let done = if lines {
            let previous = waiting.take().map(|p| (p, flight.published - 1));
            // The extra scan only closes the last one.
            if !closing {
                waiting = Some(sent);
            }
            previous
        } else {
            Some((sent, flight.published))
        };
        if let Some((scan, count)) = done {
            flight.wait(&mut link, scan, count).await;
            published += 1;
            let ms = flight.log.times_ms.last().copied().unwrap_or(0.0);
            bar.set_message(format!(
                "pose error {:.3} m  {:.1} ms/scan",
                flight.last_error_m, ms
            ));
            bar.inc(1);
        }
        if let Some(odom) = odometry_later {
            flight.send_odometry(&mut link, &odom).await?;
        }
    }
    if let Some(last) = waiting {
        let why = RunError::NoPose(format!(
            "scan {}: the flight ended before it closed",
            last.seq
        ));
        flight.log.failed(last.points, why);
        flight.without_pose += 1;
    }
    let wall_secs = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    stop_queries.store(true, Ordering::Relaxed);
    let queries = queries
        .await
        .map_err(|e| DemoError::Transport(format!("query client: {e}")))?;
    let _ = stop.send(());
    let report = server
        .await
        .map_err(|e| DemoError::Transport(format!("server task: {e}")))??;
    drop(link);
    let _ = client_session.close().await;
    let _ = server_session.close().await;
    let _ = std::fs::remove_dir_all(&dir);
    let Flight {
        recorder,
        log,
        gt,
        without_pose,
        ..
    } = flight;
    let recorder = Arc::try_unwrap(recorder)
        .map_err(|_| DemoError::Transport("the recorder is still in use".into()))?
        .finish()
        .map_err(RunError::from)?;
    let cells = cells.lock().unwrap_or_else(|p| p.into_inner()).resolved();
    let outputs = write_outputs(out, &log, Some(&GroundTruth::from(gt)), &cells)?;
    Ok(DemoSummary {
        outputs,
        recording,
        recorder,
        queries,
        scans_published: published,
        scans_without_pose: without_pose,
        flight_secs: log.sensor_secs(),
        wall_secs,
        server: report.status,
    })
}
