//! How `egomap query` prints replies: a line or two for a person, or JSON with `--json`.

use egomap::wire::proto;
use serde_json::{Value, json};

fn state(s: &Option<proto::MapState>) -> Value {
    let s = s.unwrap_or_default();
    json!({"scan_seq": s.scan_seq, "stamp_secs": s.stamp_secs, "scans_integrated": s.scans_integrated})
}

fn state_line(s: &Option<proto::MapState>) -> String {
    let s = s.unwrap_or_default();
    format!(
        "map state: scan {} at {:.3} s ({} scans integrated)",
        s.scan_seq, s.stamp_secs, s.scans_integrated
    )
}

fn v3(v: &Option<proto::Vec3>) -> [f64; 3] {
    let v = v.unwrap_or_default();
    [v.x, v.y, v.z]
}

fn fmt3(v: &Option<proto::Vec3>) -> String {
    let [x, y, z] = v3(v);
    format!("({x:.3}, {y:.3}, {z:.3})")
}

fn render(value: Value, text: String, as_json: bool) -> String {
    if as_json { value.to_string() } else { text }
}

/// `query nearest`.
pub fn nearest(reply: &proto::NearestReply, as_json: bool) -> String {
    let r = reply.result.unwrap_or_default();
    let text = if r.found {
        format!(
            "nearest obstacle {} at {:.3} m (level {})",
            fmt3(&r.point),
            r.distance_m,
            r.level
        )
    } else {
        "no obstacle within the radius".to_owned()
    };
    let value = json!({"state": state(&reply.state), "found": r.found, "point": v3(&r.point),
        "distance_m": r.distance_m, "level": r.level});
    render(
        value,
        format!("{text}\n{}", state_line(&reply.state)),
        as_json,
    )
}

/// `query occupancy`.
pub fn occupancy(reply: &proto::OccupancyReply, as_json: bool) -> String {
    let r = reply.result.unwrap_or_default();
    let cell_state = r.state().as_str_name();
    let i = r.index.unwrap_or_default();
    let text = format!(
        "{cell_state} (log-odds {:.2}, level {}, cell [{}, {}, {}], inside map: {})",
        r.log_odds, r.level, i.x, i.y, i.z, r.inside_map
    );
    let value = json!({"state": state(&reply.state), "cell_state": cell_state, "log_odds": r.log_odds,
        "level": r.level, "index": [i.x, i.y, i.z], "inside_map": r.inside_map});
    render(
        value,
        format!("{text}\n{}", state_line(&reply.state)),
        as_json,
    )
}

/// `query box`.
pub fn boxed(reply: &proto::BoxReply, as_json: bool) -> String {
    let cells: Vec<Value> = reply
        .occupied
        .iter()
        .zip(&reply.levels)
        .map(|(c, level)| json!({"level": level, "center": v3(&c.center), "log_odds": c.log_odds}))
        .collect();
    let mut text = format!(
        "{} occupied cells{}",
        reply.occupied.len(),
        if reply.truncated {
            " (truncated at the server's limit)"
        } else {
            ""
        }
    );
    for (c, level) in reply.occupied.iter().zip(&reply.levels).take(20) {
        text.push_str(&format!(
            "\n  level {level} centre {} log-odds {:.2}",
            fmt3(&c.center),
            c.log_odds
        ));
    }
    if reply.occupied.len() > 20 {
        text.push_str("\n  ...");
    }
    let value = json!({"state": state(&reply.state), "any_occupied": reply.any_occupied,
        "truncated": reply.truncated, "occupied": cells});
    render(
        value,
        format!("{text}\n{}", state_line(&reply.state)),
        as_json,
    )
}

/// `query ray`.
pub fn ray(reply: &proto::RayReply, as_json: bool) -> String {
    let r = reply.result.unwrap_or_default();
    let stopped_by = if r.state == proto::CellState::Occupied as i32 {
        "occupied cell"
    } else {
        "unknown space"
    };
    let text = if r.hit {
        format!(
            "hit at {:.3} m, point {} (level {}, {stopped_by})",
            r.distance_m,
            fmt3(&r.point),
            r.level
        )
    } else {
        "no obstacle within the range".to_owned()
    };
    let value = json!({"state": state(&reply.state), "hit": r.hit, "distance_m": r.distance_m,
        "point": v3(&r.point), "level": r.level, "stopped_by": r.hit.then_some(stopped_by)});
    render(
        value,
        format!("{text}\n{}", state_line(&reply.state)),
        as_json,
    )
}

/// `query path`.
pub fn path(reply: &proto::PathReply, as_json: bool) -> String {
    let text = if reply.free {
        "path is free".to_owned()
    } else {
        let obstacle = match &reply.obstacle {
            Some(_) => format!("obstacle {}", fmt3(&reply.obstacle)),
            None => "unknown space or the map's edge".to_owned(),
        };
        format!(
            "collision on segment {} after {:.3} m at {} ({obstacle})",
            reply.segment,
            reply.distance_along_m,
            fmt3(&reply.path_point),
        )
    };
    let value = json!({"state": state(&reply.state), "free": reply.free, "segment": reply.segment,
        "distance_along_m": reply.distance_along_m, "path_point": v3(&reply.path_point),
        "obstacle": v3(&reply.obstacle)});
    render(
        value,
        format!("{text}\n{}", state_line(&reply.state)),
        as_json,
    )
}

/// `query snapshot`.
pub fn snapshot(snap: &proto::MapSnapshot, as_json: bool) -> String {
    let levels: Vec<Value> = snap
        .levels
        .iter()
        .map(|l| {
            json!({"level": l.level, "cell_size_m": l.cell_size_m, "points": l.points_xyz.len() / 3,
            "surfels": l.surfels.len(), "occupied": l.occupied.len()})
        })
        .collect();
    let mut text = String::new();
    for l in &snap.levels {
        text.push_str(&format!(
            "level {}: cell {} m, {} points, {} surfels, {} occupied cells\n",
            l.level,
            l.cell_size_m,
            l.points_xyz.len() / 3,
            l.surfels.len(),
            l.occupied.len()
        ));
    }
    render(
        json!({"state": state(&snap.state), "levels": levels}),
        format!("{text}{}", state_line(&snap.state)),
        as_json,
    )
}

/// `query global-map`.
pub fn global_map(map: &proto::GlobalMap, as_json: bool) -> String {
    let points = map.points_xyz.len() / 3;
    render(
        json!({"epoch": map.epoch, "optimisations": map.optimisations, "keyframes": map.keyframes,
        "stamp_secs": map.stamp_secs, "voxel_m": map.voxel_m, "points": points}),
        format!(
            "global map: {points} points in {} m voxels from {} keyframes (epoch {}, {} optimisations, newest keyframe at {:.3} s)",
            map.voxel_m, map.keyframes, map.epoch, map.optimisations, map.stamp_secs
        ),
        as_json,
    )
}

/// `query status`.
pub fn status(s: &proto::Status, as_json: bool) -> String {
    let t = s.scan_time.unwrap_or_default();
    let value = json!({"robot": s.robot, "state": state(&s.state), "scans_received": s.scans_received,
        "scans_processed": s.scans_processed, "scans_dropped": s.scans_dropped,
        "messages_malformed": s.messages_malformed, "scans_failed": s.scans_failed,
        "queue_depth": s.queue_depth, "queue_capacity": s.queue_capacity,
        "scan_time_median_ms": t.median_ms, "scan_time_p95_ms": t.p95_ms,
        "queries_answered": s.queries_answered, "queries_failed": s.queries_failed,
        "map_bytes": s.map_bytes, "rss_bytes": s.rss_bytes, "uptime_secs": s.uptime_secs});
    let text = format!(
        "robot {}: scans received {} processed {} dropped {} malformed {} failed {}; queue {}/{}\n\
         scan time median {:.2} ms p95 {:.2} ms; queries {} ({} failed); map {:.1} MB, rss {:.1} MB, up {:.0} s\n{}",
        s.robot,
        s.scans_received,
        s.scans_processed,
        s.scans_dropped,
        s.messages_malformed,
        s.scans_failed,
        s.queue_depth,
        s.queue_capacity,
        t.median_ms,
        t.p95_ms,
        s.queries_answered,
        s.queries_failed,
        s.map_bytes as f64 / 1e6,
        s.rss_bytes as f64 / 1e6,
        s.uptime_secs,
        state_line(&s.state)
    );
    render(value, text, as_json)
}

/// `query reset`, `query clear`.
pub fn control(reply: &proto::ControlReply, as_json: bool) -> String {
    let value = json!({"state": state(&reply.state), "cells_cleared": reply.cells_cleared,
        "message": reply.message});
    let text = format!(
        "{} ({} cells cleared)\n{}",
        reply.message,
        reply.cells_cleared,
        state_line(&reply.state)
    );
    render(value, text, as_json)
}
