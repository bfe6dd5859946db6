//! `egomap replay --publish`: a recording's scans and odometry sent to a running server.

use std::time::Duration;

use anyhow::Result;
use egomap::app::publish::{PublishOptions, publish_recording};

use crate::common::{ZenohDefault, runtime};

/// `egomap replay --publish`.
pub fn publish(args: &crate::replay::ReplayArgs) -> Result<()> {
    let options = PublishOptions {
        prefix: args.prefix.clone(),
        topic: args.topic.clone(),
        rate: (!args.max_speed).then(|| args.rate.unwrap_or(1.0)),
        wait_for_server: Duration::from_secs(10),
    };
    runtime()?.block_on(async {
        let session = args.zenoh.open(ZenohDefault::Client).await?;
        let report = publish_recording(&session, &args.input, &options).await;
        let _ = session.close().await;
        let report = report?;
        if let Some(w) = &report.warning {
            eprintln!("warning: {w}");
        }
        match report.server_received {
            Some(n) if n as usize >= report.scans => {}
            Some(n) => eprintln!(
                "warning: the server's status counts {n} of the {} scans as received",
                report.scans
            ),
            None => eprintln!("warning: the server's status did not answer: delivery unconfirmed"),
        }
        println!(
            "published {} scans, {} odometry and {} IMU samples ({} unreadable) on {} in {:.1} s",
            report.scans,
            report.odometry,
            report.imu,
            report.unreadable,
            report.key,
            report.wall_secs
        );
        Ok(())
    })
}
