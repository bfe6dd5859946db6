//! `egomap replay --publish`: a recording's scans and odometry sent to a running server.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use egomap::app::McapScans;
use egomap::io::mcap::read::ReadOptions;
use egomap::server::{Keys, encoding_of};
use egomap::wire::{self, proto};
use prost::Message;

use crate::common::{ZenohArgs, ZenohDefault, runtime};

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
    let zenoh = ZenohArgs {
        zenoh: args.zenoh.clone(),
        ..ZenohArgs::default()
    };
    runtime()?.block_on(async {
        let session = zenoh.open(ZenohDefault::Client).await?;
        let keys = Keys::new(args.prefix.clone());
        // Blocking, not Zenoh's default drop: a replay at full speed must not lose scans.
        let declare = |key: String, encoding| {
            session
                .declare_publisher(key)
                .encoding(encoding)
                .congestion_control(zenoh::qos::CongestionControl::Block)
        };
        let scan_pub = declare(keys.scan(), encoding_of::<proto::Scan>())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let odom_pub = declare(keys.odom(), encoding_of::<proto::OdometrySample>())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let deadline = Instant::now() + Duration::from_secs(10);
        while !scan_pub
            .matching_status()
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .matching()
        {
            if Instant::now() > deadline {
                bail!(
                    "no server subscribes to {} (is `egomap serve` running?)",
                    keys.scan()
                );
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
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
                let wire = proto::OdometrySample::from(sample);
                odom_pub
                    .put(wire.encode_to_vec())
                    .await
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            let bytes = wire::scan_to_proto(&input.scan, "sensor").encode_to_vec();
            scan_pub
                .put(bytes)
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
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
