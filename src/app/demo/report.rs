//! The one-screen summary at the end of `egomap demo`.

use std::fmt::Write;

use super::DemoSummary;

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "n/a".into(), |v| format!("{v:.3} {unit}"))
}

/// The summary as text.
pub fn report(s: &DemoSummary) -> String {
    let m = &s.outputs.metrics;
    let q = &s.queries;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "egomap demo: {:.0} s of flight in {:.1} s ({:.1}x real time), {} scans, {} without pose",
        s.flight_secs,
        s.wall_secs,
        s.flight_secs / s.wall_secs.max(1e-9),
        s.scans_published,
        s.scans_without_pose
    );
    let _ = writeln!(
        out,
        "  accuracy   ATE {} RMSE, RPE {} / {} per scan (median), drift {}",
        opt(m.ate_rmse_m, "m"),
        opt(m.rpe_trans_median_m, "m"),
        opt(m.rpe_rot_median_deg, "deg"),
        opt(m.drift_percent, "%")
    );
    let t = &m.time_per_scan_ms;
    let _ = writeln!(
        out,
        "  time/scan  {:.1} ms median, {:.1} ms p95, {:.1} ms max ({:.0} points a scan)",
        t.median, t.p95, t.max, m.points_per_scan_median
    );
    let _ = writeln!(
        out,
        "  queries    {} answered, {} failed, latency {:.2} ms median, {:.2} ms p95 (nearest + ray)",
        q.answered, q.failed, q.latency_ms.median, q.latency_ms.p95
    );
    let _ = writeln!(
        out,
        "  server     {} received, {} processed, {} dropped, {} failed",
        s.server.scans_received,
        s.server.scans_processed,
        s.server.scans_dropped,
        s.server.scans_failed
    );
    let _ = writeln!(out, "wrote");
    let _ = writeln!(
        out,
        "  {}  ({:.1} MB, {} dropped; open it in Foxglove)",
        s.recording.display(),
        s.recorder.file_bytes as f64 / 1e6,
        s.recorder.dropped
    );
    for path in [
        &s.outputs.trajectory_png,
        &s.outputs.map_png,
        &s.outputs.metrics_path,
        &s.outputs.trajectory,
    ] {
        let _ = writeln!(out, "  {}", path.display());
    }
    out
}
