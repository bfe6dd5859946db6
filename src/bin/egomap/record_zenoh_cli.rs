//! `egomap demo`, `egomap record` and `egomap replay --publish`: the commands that talk Zenoh.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use egomap::app::{McapScans, record_server};
use egomap::io::mcap::read::ReadOptions;
use egomap::io::mcap::record::Recorder;
use egomap::server::Keys;
use egomap::server::client::ScanPublisher;

/// `egomap demo`.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Seconds of flight.
    #[arg(long, default_value_t = 40.0)]
    pub seconds: f64,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Configuration file (default: the built-in MAV defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// `egomap record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Robot id: records `egomap/<robot>/...`.
    #[arg(long, default_value = "robot")]
    pub robot: String,
    /// Key prefix instead of `egomap/<robot>`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Zenoh configuration file.
    #[arg(long, default_value = "config/zenoh/query.json5")]
    pub zenoh: PathBuf,
    /// Endpoints to connect to (e.g. `tcp/127.0.0.1:7447`).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Seconds between two `map/snapshot` queries; 0: none.
    #[arg(long, default_value_t = 5.0)]
    pub snapshot_period: f64,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

/// `egomap demo`.
pub fn demo(args: DemoArgs) -> Result<()> {
    if !(args.seconds > 1.0 && args.seconds <= 600.0) {
        bail!("--seconds must be in (1, 600], got {}", args.seconds);
    }
    let options = egomap::app::demo::DemoOptions {
        out_dir: args.out,
        seconds: args.seconds,
        seed: args.seed,
        config: match &args.config {
            Some(path) => egomap::Config::from_path(path)?,
            None => egomap::Config::default(),
        },
        ..Default::default()
    };
    eprintln!(
        "egomap demo: {:.0} s MAV flight, rotating 2D scanner, {} world; server on loopback",
        options.seconds, options.world
    );
    let summary = egomap::app::demo::run_demo(&options)?;
    print!("{}", egomap::app::demo::report(&summary));
    Ok(())
}

/// `egomap record`.
pub fn record(args: RecordArgs) -> Result<()> {
    let prefix = args
        .prefix
        .unwrap_or_else(|| format!("egomap/{}", args.robot));
    let config = egomap::io::mcap::record::RecorderConfig::default();
    let recorder = Recorder::create(&args.out, &config)?;
    let snapshots = (args.snapshot_period > 0.0).then_some(args.snapshot_period);
    runtime()?.block_on(async {
        let session = crate::server_cli::open_session(&args.zenoh, &[], &args.connect).await?;
        eprintln!(
            "egomap record: {prefix}/** into {} (Ctrl-C to stop)",
            args.out.display()
        );
        let seconds = args.seconds;
        let shutdown = async move {
            match seconds {
                Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
                None => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        };
        let report = record_server(&session, &prefix, recorder, snapshots, shutdown).await?;
        let _ = session.close().await;
        let messages: Vec<_> = report
            .stats
            .messages
            .iter()
            .map(|(t, n)| format!("{t} {n}"))
            .collect();
        println!(
            "wrote {} ({:.1} MB): {}; {} dropped, {} malformed, {} snapshots ({} failed)",
            args.out.display(),
            report.stats.file_bytes as f64 / 1e6,
            messages.join(", "),
            report.stats.dropped,
            report.malformed,
            report.snapshots,
            report.snapshot_failures
        );
        Ok(())
    })
}

/// `egomap replay --publish`: the recording's scans and odometry over Zenoh.
pub fn publish(args: &crate::record_cli::ReplayArgs) -> Result<()> {
    let rate = if args.max_speed {
        None
    } else {
        Some(args.rate.unwrap_or(1.0))
    };
    let read = ReadOptions {
        scan_topic: args.topic.clone(),
        ..ReadOptions::default()
    };
    let mut scans = McapScans::open(&args.input, read)?;
    let zenoh = args
        .zenoh
        .clone()
        .unwrap_or_else(|| PathBuf::from("config/zenoh/query.json5"));
    runtime()?.block_on(async {
        let session = crate::server_cli::open_session(&zenoh, &[], &[]).await?;
        let keys = Keys::new(args.prefix.clone());
        let publisher = ScanPublisher::declare(&session, &keys, Duration::from_secs(10)).await?;
        let started = Instant::now();
        let (mut first, mut sent, mut bad) = (None, 0usize, 0usize);
        for input in scans.by_ref() {
            let Ok(input) = input else {
                bad += 1;
                continue;
            };
            let t0 = *first.get_or_insert(input.scan.stamp_secs);
            if let Some(rate) = rate {
                let due = Duration::from_secs_f64(((input.scan.stamp_secs - t0) / rate).max(0.0));
                tokio::time::sleep(due.saturating_sub(started.elapsed())).await;
            }
            for sample in &input.odom {
                publisher.odom(sample).await?;
            }
            publisher.scan(&input.scan, "sensor").await?;
            sent += 1;
        }
        if let Some(w) = scans.warning() {
            eprintln!("warning: {w}");
        }
        println!(
            "published {sent} scans ({bad} unreadable) on {} in {:.1} s",
            keys.scan(),
            started.elapsed().as_secs_f64()
        );
        let _ = session.close().await;
        Ok(())
    })
}

/// The server's own recording (`[recording]` with a path): a task and its stop signal.
pub type ServeRecording = Option<(
    tokio::task::JoinHandle<Result<egomap::app::LiveReport, egomap::app::RunError>>,
    tokio::sync::oneshot::Sender<()>,
    std::sync::Arc<std::sync::atomic::AtomicU64>,
)>;

/// Starts recording the server's key space on `session` when `[recording]` names a file.
pub fn start_recording(
    session: &zenoh::Session,
    config: &egomap::Config,
) -> Result<ServeRecording> {
    let Some(path) = &config.recording.path else {
        return Ok(None);
    };
    let recorder = Recorder::create(std::path::Path::new(path), &config.recording.recorder())?;
    let dropped = recorder.dropped_counter();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let (session, prefix) = (session.clone(), config.server.key_prefix());
    let period = config.recording.snapshot_period_secs;
    eprintln!("egomap serve: recording into {path}");
    let task = tokio::spawn(async move {
        let shutdown = async move {
            let _ = stopped.await;
        };
        record_server(&session, &prefix, recorder, period, shutdown).await
    });
    Ok(Some((task, stop, dropped)))
}

/// Stops the server's recording and reports it.
pub async fn stop_recording(recording: ServeRecording) -> Result<()> {
    let Some((task, stop, _)) = recording else {
        return Ok(());
    };
    let _ = stop.send(());
    let report = task.await??;
    eprintln!(
        "egomap serve: recording {:.1} MB, {} dropped, {} malformed, {} snapshots",
        report.stats.file_bytes as f64 / 1e6,
        report.stats.dropped,
        report.malformed,
        report.snapshots
    );
    Ok(())
}
