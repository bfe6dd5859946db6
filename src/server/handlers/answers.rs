//! Obstacle queries answered from one immutable [`crate::map::MapView`]. Obstacles are the
//! effectively occupied cells, as the view defines them; unknown space counts as free unless the
//! request says otherwise, and every reply states the policy it applied.

use nalgebra::Vector3;

use super::Encoded;
use super::parse::{BoxQuery, NearestQuery, OccupancyQuery, PathQuery, RayQuery, Unknown};
use super::requests::Parsed;
use crate::map::{Nearest, OccupancyState, PathCheck, RayHit};
use crate::server::config::QueryLimits;
use crate::server::params::RequestError;
use crate::server::state::Published;
use crate::wire::proto;

fn vec3(v: &Vector3<f64>) -> Option<proto::Vec3> {
    Some(proto::Vec3::from(v))
}

fn state(s: &Published) -> Option<proto::MapState> {
    Some(s.id.into())
}

fn policy(unknown: Unknown) -> i32 {
    match unknown {
        Unknown::Free => proto::UnknownPolicy::Free as i32,
        Unknown::Occupied => proto::UnknownPolicy::Occupied as i32,
    }
}

fn nearest_result(n: Option<Nearest>) -> proto::NearestResult {
    match n {
        Some(n) => proto::NearestResult {
            found: true,
            point: vec3(&n.point),
            distance_m: n.distance,
            level: n.level as u32,
        },
        None => proto::NearestResult::default(),
    }
}

/// `query/nearest`.
pub fn answer_nearest(s: &Published, q: &Parsed<NearestQuery>) -> Result<Encoded, RequestError> {
    let found = s
        .view
        .nearest_obstacle_batch(&q.query.points, q.query.radius_m);
    let mut results = found.into_iter().map(nearest_result);
    Ok(if q.batch {
        Encoded::of(&proto::NearestBatchReply {
            state: state(s),
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::NearestReply {
            state: state(s),
            result: results.next(),
        })
    })
}

fn check_level(s: &Published, level: Option<usize>) -> Result<(), RequestError> {
    let levels = s.view.num_levels();
    match level {
        Some(l) if l >= levels => Err(RequestError::invalid(format!(
            "level {l} does not exist: the map has levels 0..{levels}"
        ))),
        _ => Ok(()),
    }
}

fn occupancy_result(
    s: &Published,
    p: &Vector3<f64>,
    level: Option<usize>,
) -> proto::OccupancyResult {
    let occupancy = s.view.occupancy(p);
    let (cell_state, inside) = match occupancy.state {
        OccupancyState::Occupied => (proto::CellState::Occupied, true),
        OccupancyState::Free => (proto::CellState::Free, true),
        OccupancyState::Unknown => (proto::CellState::Unknown, true),
        OccupancyState::Outside => (proto::CellState::Unknown, false),
    };
    let level = level.or(occupancy.level).unwrap_or(0);
    let index = s.cell_sizes.get(level).map(|size| {
        let k = (p / *size).map(f64::floor);
        proto::CellIndex {
            x: k.x as i64,
            y: k.y as i64,
            z: k.z as i64,
        }
    });
    proto::OccupancyResult {
        state: cell_state as i32,
        log_odds: occupancy.log_odds.unwrap_or(0.0),
        level: level as u32,
        index,
        inside_map: inside,
    }
}

/// `query/occupancy`: the finest level containing the point answers.
pub fn answer_occupancy(
    s: &Published,
    q: &Parsed<OccupancyQuery>,
) -> Result<Encoded, RequestError> {
    check_level(s, q.query.level)?;
    if q.query.level.is_some() {
        return Err(RequestError::invalid(
            "`level` is not supported by query/occupancy yet: the finest level containing the \
             point answers (the reply names it)",
        ));
    }
    let mut results = q
        .query
        .points
        .iter()
        .map(|p| occupancy_result(s, p, q.query.level));
    Ok(if q.batch {
        Encoded::of(&proto::OccupancyBatchReply {
            state: state(s),
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::OccupancyReply {
            state: state(s),
            result: results.next(),
        })
    })
}

/// `query/box`: occupied cells intersecting the box, sorted by level then key.
pub fn answer_box(
    s: &Published,
    limits: &QueryLimits,
    q: &BoxQuery,
) -> Result<Encoded, RequestError> {
    check_level(s, q.level)?;
    let max = limits.max_box_results;
    let all = s.view.obstacles_in_box(&q.aabb.min, &q.aabb.max, max + 1);
    let truncated = all.len() > max;
    let cells: Vec<_> = all
        .into_iter()
        .filter(|o| q.level.is_none_or(|l| o.level == l))
        .take(max)
        .collect();
    let reply = proto::BoxReply {
        state: state(s),
        any_occupied: !cells.is_empty(),
        levels: cells.iter().map(|o| o.level as u32).collect(),
        occupied: cells
            .iter()
            .map(|o| proto::OccupiedCell {
                index: Some(proto::CellIndex {
                    x: o.key[0].into(),
                    y: o.key[1].into(),
                    z: o.key[2].into(),
                }),
                center: vec3(&o.centre),
                log_odds: o.log_odds,
            })
            .collect(),
        truncated,
    };
    Ok(Encoded::of(&reply))
}

fn ray_result(hit: Option<RayHit>) -> proto::RayResult {
    match hit {
        Some(h) => proto::RayResult {
            hit: true,
            distance_m: h.distance,
            point: vec3(&h.point),
            level: h.level as u32,
            state: match h.state {
                OccupancyState::Occupied => proto::CellState::Occupied,
                OccupancyState::Free => proto::CellState::Free,
                OccupancyState::Unknown | OccupancyState::Outside => proto::CellState::Unknown,
            } as i32,
        },
        None => proto::RayResult::default(),
    }
}

/// `query/ray`.
pub fn answer_ray(s: &Published, q: &Parsed<RayQuery>) -> Result<Encoded, RequestError> {
    let hits = (s.view).raycast_batch_with(&q.query.rays, q.query.max_range_m, q.query.unknown);
    let mut results = hits.into_iter().map(ray_result);
    let unknown = policy(q.query.unknown);
    Ok(if q.batch {
        Encoded::of(&proto::RayBatchReply {
            state: state(s),
            unknown,
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::RayReply {
            state: state(s),
            unknown,
            result: results.next(),
        })
    })
}

/// `query/path`: the first point of the path within the radius of an obstacle, and that
/// obstacle (the nearest one to the point).
pub fn answer_path(s: &Published, q: &PathQuery) -> Result<Encoded, RequestError> {
    let mut reply = proto::PathReply {
        state: state(s),
        unknown: policy(q.unknown),
        free: true,
        ..Default::default()
    };
    if let PathCheck::Collision {
        segment,
        point,
        distance,
    } = s.view.check_path_with(&q.waypoints, q.radius_m, q.unknown)
    {
        reply.free = false;
        reply.segment = segment as u32;
        reply.distance_along_m = distance;
        reply.path_point = vec3(&point);
        // The contact is at the radius (bisection tolerance aside): search a little beyond.
        let obstacle = s.view.nearest_obstacle(&point, q.radius_m * 1.01 + 1e-6);
        reply.obstacle = obstacle.map(|o| proto::Vec3::from(&o.point));
    }
    Ok(Encoded::of(&reply))
}
