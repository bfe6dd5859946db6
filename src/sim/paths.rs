//! The flight and drive loops through the built-in worlds (see `worlds.rs` for the layout).
//! Every loop keeps at least ~0.5 m from walls and door frames and ~2 m from trees and poles;
//! `tests/sim.rs` checks that no trajectory touches an obstacle.

use std::f64::consts::PI;

use nalgebra::Vector3;

use super::flight::{FlightPlan, Waypoint};

fn wp(x: f64, y: f64, z: f64) -> Waypoint {
    Waypoint {
        position: Vector3::new(x, y, z),
        hover_secs: 0.0,
        spin_rad: 0.0,
    }
}

fn hover(x: f64, y: f64, z: f64, hover_secs: f64, spin_rad: f64) -> Waypoint {
    Waypoint {
        hover_secs,
        spin_rad,
        ..wp(x, y, z)
    }
}

/// Through all four rooms of the storey: corridor, door A, room A (hover and half turn),
/// door A|B, the pillar hall, door B, corridor, door D, room D (hover and half turn),
/// door C|D, room C past the stairs, door C, back to the corridor.
pub(crate) fn indoor_flight() -> (Vec<Waypoint>, FlightPlan) {
    let waypoints = vec![
        wp(4.0, 6.0, 1.3),
        wp(4.0, 5.0, 1.3),
        wp(4.0, 3.0, 1.4),
        hover(6.5, 2.5, 1.5, 1.5, PI),
        wp(8.0, 2.5, 1.3),
        wp(11.0, 2.5, 1.6),
        wp(14.0, 3.0, 1.4),
        wp(14.0, 5.0, 1.3),
        wp(14.0, 6.0, 1.3),
        wp(16.0, 6.0, 1.3),
        wp(16.0, 7.0, 1.3),
        hover(16.0, 9.5, 1.6, 1.5, PI),
        wp(12.0, 10.0, 1.5),
        wp(10.0, 10.0, 1.3),
        wp(7.0, 10.0, 1.6),
        wp(5.0, 9.0, 1.4),
        wp(5.0, 7.0, 1.3),
        wp(5.0, 6.0, 1.3),
    ];
    let plan = FlightPlan {
        spacing_m: 0.5,
        speed_mps: 1.0,
        wobble_m: [0.06, 0.08],
    };
    (waypoints, plan)
}

/// Around the outdoor road loop at 3-6 m, over the hill, with a hover and full turn on the
/// east side and a full turn back on the west side.
pub(crate) fn outdoor_flight() -> (Vec<Waypoint>, FlightPlan) {
    let waypoints = vec![
        wp(-6.0, -14.0, 3.0),
        wp(8.0, -14.0, 3.0),
        wp(22.0, -14.0, 4.5),
        wp(36.0, -14.0, 3.5),
        wp(42.0, -8.0, 3.5),
        hover(42.0, 8.0, 5.0, 2.0, 2.0 * PI),
        wp(42.0, 24.0, 4.0),
        wp(36.0, 30.0, 3.5),
        wp(20.0, 30.0, 6.0),
        wp(4.0, 30.0, 3.0),
        wp(-6.0, 24.0, 3.0),
        hover(-6.0, 0.0, 4.0, 1.0, -2.0 * PI),
    ];
    let plan = FlightPlan {
        spacing_m: 2.0,
        speed_mps: 2.5,
        wobble_m: [0.4, 0.4],
    };
    (waypoints, plan)
}

/// In through the west door, through rooms A and B, out of the east door, up over the yard
/// and round the north of the building back to the west door.
pub(crate) fn mixed_flight() -> (Vec<Waypoint>, FlightPlan) {
    let waypoints = vec![
        wp(-8.0, 6.0, 1.3),
        wp(0.1, 6.0, 1.3),
        wp(4.0, 6.0, 1.3),
        wp(4.0, 5.0, 1.3),
        wp(4.0, 3.0, 1.4),
        hover(6.5, 2.5, 1.5, 1.0, PI),
        wp(8.0, 2.5, 1.3),
        wp(11.0, 2.5, 1.6),
        wp(14.0, 3.0, 1.4),
        wp(14.0, 5.0, 1.3),
        wp(14.0, 6.0, 1.3),
        wp(19.9, 6.0, 1.3),
        wp(26.0, 6.0, 1.5),
        wp(28.0, 10.0, 4.5),
        hover(28.0, 18.0, 5.0, 1.0, PI),
        wp(-8.0, 18.0, 5.0),
        wp(-10.0, 10.0, 3.0),
    ];
    let plan = FlightPlan {
        spacing_m: 0.6,
        speed_mps: 1.2,
        wobble_m: [0.06, 0.08],
    };
    (waypoints, plan)
}

/// The outdoor road loop (x −6..42, y −14..30), driven counter-clockwise; the south road
/// crosses the hill.
pub(crate) fn road_loop() -> (Vec<Waypoint>, FlightPlan) {
    let waypoints = vec![
        wp(-6.0, -14.0, 0.0),
        wp(42.0, -14.0, 0.0),
        wp(42.0, 30.0, 0.0),
        wp(-6.0, 30.0, 0.0),
    ];
    let plan = FlightPlan {
        spacing_m: 4.0,
        speed_mps: 5.0,
        wobble_m: [0.3, 0.0],
    };
    (waypoints, plan)
}

/// Down the corridor of the identical rooms and back: east along its south side (y 4.7), a
/// turn on the spot in two quarter turns with hovers at the east end, west along its north
/// side (y 5.3), the same at the west end. Every room's door passes on both legs.
pub(crate) fn identical_rooms_flight() -> (Vec<Waypoint>, FlightPlan) {
    let waypoints = vec![
        hover(2.0, 4.8, 1.3, 1.0, 0.0),
        wp(8.0, 4.7, 1.5),
        wp(16.0, 4.7, 1.3),
        hover(22.0, 4.8, 1.4, 1.0, 0.0),
        hover(22.0, 5.2, 1.4, 1.0, 0.0),
        wp(16.0, 5.3, 1.6),
        wp(8.0, 5.3, 1.3),
        hover(2.0, 5.2, 1.4, 1.0, 0.0),
    ];
    let plan = FlightPlan {
        spacing_m: 0.5,
        speed_mps: 1.0,
        wobble_m: [0.06, 0.08],
    };
    (waypoints, plan)
}
