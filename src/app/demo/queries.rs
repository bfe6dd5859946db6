//! The demo's query client: while the robot flies it asks the server for the nearest obstacle
//! to the sensor and for the first hit of a ray along the sensor's x axis, and times each answer.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::eval::{TimeStats, percentile};
use crate::math::Pose;
use crate::server::client::Client;

/// How often the client asks (s).
const PERIOD: Duration = Duration::from_millis(50);
/// Range of the ray query (m).
const RAY_RANGE_M: f64 = 20.0;

/// What the query client saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QueryStats {
    /// Queries answered (nearest and ray).
    pub answered: u64,
    /// Queries that got an error or no reply.
    pub failed: u64,
    /// Round-trip latency of the answered ones (ms).
    pub latency_ms: TimeStats,
    /// The last nearest-obstacle distance (m), if any obstacle was within range.
    pub last_nearest_m: Option<f64>,
}

/// Asks queries at the latest pose until `stop` is set.
pub(crate) async fn ask_while_flying(
    client: Client,
    pose: Arc<Mutex<Option<Pose>>>,
    stop: Arc<AtomicBool>,
) -> QueryStats {
    let mut stats = QueryStats::default();
    let mut latencies = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        tokio::time::sleep(PERIOD).await;
        let Some(p) = *pose.lock().unwrap_or_else(|p| p.into_inner()) else {
            continue;
        };
        let origin: [f64; 3] = p.translation.vector.into();
        let dir: [f64; 3] = (p.rotation * nalgebra::Vector3::x()).into();
        let started = Instant::now();
        match client.nearest(origin, None).await {
            Ok(reply) => {
                latencies.push(started.elapsed().as_secs_f64() * 1e3);
                stats.answered += 1;
                stats.last_nearest_m = reply.result.filter(|r| r.found).map(|r| r.distance_m);
            }
            Err(_) => stats.failed += 1,
        }
        let started = Instant::now();
        match client.ray(origin, dir, RAY_RANGE_M, false).await {
            Ok(_) => {
                latencies.push(started.elapsed().as_secs_f64() * 1e3);
                stats.answered += 1;
            }
            Err(_) => stats.failed += 1,
        }
    }
    let p = |q| percentile(&latencies, q).unwrap_or(0.0);
    stats.latency_ms = TimeStats {
        median: p(50.0),
        p95: p(95.0),
        max: p(100.0),
    };
    stats
}
