//! Answers of map queries on the wire: nearest obstacles, ray hits, occupancy states, occupied
//! cells, the unknown-space policy.

use super::proto;
use crate::map::{Nearest, Obstacle, OccupancyState, OccupiedCell, RayHit, Unknown};

/// The wire policy of `unknown`.
pub fn unknown_to_proto(unknown: Unknown) -> i32 {
    match unknown {
        Unknown::Free => proto::UnknownPolicy::Free as i32,
        Unknown::Occupied => proto::UnknownPolicy::Occupied as i32,
    }
}

/// The policy of a wire value (unspecified counts as free); `None` for an unknown value.
pub fn unknown_from_proto(value: i32) -> Option<Unknown> {
    match proto::UnknownPolicy::try_from(value) {
        Ok(proto::UnknownPolicy::Unspecified | proto::UnknownPolicy::Free) => Some(Unknown::Free),
        Ok(proto::UnknownPolicy::Occupied) => Some(Unknown::Occupied),
        Err(_) => None,
    }
}

/// The wire state of a cell (outside the map reads as unknown).
pub fn cell_state(state: OccupancyState) -> proto::CellState {
    match state {
        OccupancyState::Occupied => proto::CellState::Occupied,
        OccupancyState::Free => proto::CellState::Free,
        OccupancyState::Unknown | OccupancyState::Outside => proto::CellState::Unknown,
    }
}

impl From<Option<Nearest>> for proto::NearestResult {
    fn from(n: Option<Nearest>) -> Self {
        match n {
            Some(n) => Self {
                found: true,
                point: Some((&n.point).into()),
                distance_m: n.distance,
                level: n.level as u32,
            },
            None => Self::default(),
        }
    }
}

impl From<Option<RayHit>> for proto::RayResult {
    fn from(hit: Option<RayHit>) -> Self {
        match hit {
            Some(h) => Self {
                hit: true,
                distance_m: h.distance,
                point: Some((&h.point).into()),
                level: h.level as u32,
                state: cell_state(h.state) as i32,
            },
            None => Self::default(),
        }
    }
}

impl From<&Obstacle> for proto::OccupiedCell {
    fn from(o: &Obstacle) -> Self {
        Self {
            index: Some(o.key.into()),
            center: Some((&o.centre).into()),
            log_odds: o.log_odds,
        }
    }
}

impl From<&OccupiedCell> for proto::OccupiedCell {
    fn from(c: &OccupiedCell) -> Self {
        Self {
            index: Some(c.key.into()),
            center: Some((&c.centre).into()),
            log_odds: c.log_odds.unwrap_or(0.0),
        }
    }
}
