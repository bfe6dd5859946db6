//! Multicopter flights: a closed B-spline through waypoints (hovering and yaw spins included),
//! with the attitude a multicopter must have to produce its acceleration.
//!
//! Position and yaw are one C² spline; roll and pitch follow from differential flatness: the
//! thrust axis (body z) is parallel to `a + g·e_z`, and the body x axis is the yaw heading
//! projected perpendicular to it (Mellinger & Kumar 2011).

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::spline::PeriodicSpline;
use crate::math::Pose;

/// Gravity (m/s²).
const GRAVITY: f64 = 9.81;
/// Yaw rate limit (rad/s): 90°/s, with a small margin kept below it.
pub(crate) const MAX_YAW_RATE: f64 = FRAC_PI_2 * 0.98;

/// A point the flight passes through, optionally hovering there and turning on the spot.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Waypoint {
    pub position: Vector3<f64>,
    pub hover_secs: f64,
    pub spin_rad: f64,
}

/// How a waypoint loop is turned into a spline.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FlightPlan {
    /// Distance between control points along the path (m).
    pub spacing_m: f64,
    /// Cruise speed (m/s).
    pub speed_mps: f64,
    /// Largest seeded deviation from the waypoint polyline, horizontal and vertical (m).
    pub wobble_m: [f64; 2],
}

/// A control point before smoothing: position, path length, heading, accumulated spin.
struct Control {
    position: Vector3<f64>,
    arc_m: f64,
    heading: f64,
    spin: f64,
}

/// Resamples the closed polyline at `spacing_m`, inserting repeated points where it hovers.
fn resample(waypoints: &[Waypoint], plan: &FlightPlan) -> Vec<Control> {
    let segment_secs = plan.spacing_m / plan.speed_mps;
    let mut out = Vec::new();
    let (mut arc_m, mut spin, mut heading) = (0.0, 0.0, 0.0);
    for (i, wp) in waypoints.iter().enumerate() {
        let next = waypoints[(i + 1) % waypoints.len()].position;
        let leg = next - wp.position;
        if leg.xy().norm() > 1e-6 {
            heading = leg.y.atan2(leg.x);
        }
        if wp.hover_secs > 0.0 || wp.spin_rad != 0.0 {
            let turn_steps = (wp.spin_rad.abs() / (MAX_YAW_RATE * segment_secs)).ceil();
            let copies = (3.0 + (wp.hover_secs / segment_secs).round()).max(1.0 + turn_steps);
            for k in 0..copies as usize {
                let position = wp.position;
                let spin_k = spin + wp.spin_rad * k as f64 / (copies - 1.0);
                out.push(Control {
                    position,
                    arc_m,
                    heading,
                    spin: spin_k,
                });
            }
            spin += wp.spin_rad;
        }
        let steps = (leg.norm() / plan.spacing_m).ceil().max(1.0) as usize;
        for k in 0..steps {
            let f = k as f64 / steps as f64;
            let position = wp.position + leg * f;
            out.push(Control {
                position,
                arc_m: arc_m + leg.norm() * f,
                heading,
                spin,
            });
        }
        arc_m += leg.norm();
    }
    out
}

/// Unwrapped yaw per control (heading plus spin) and the yaw gained over one lap.
fn unwrapped_yaw(controls: &[Control]) -> (Vec<f64>, f64) {
    let wrap = |a: f64| (a + PI).rem_euclid(TAU) - PI;
    let mut heading = Vec::with_capacity(controls.len());
    let mut previous = controls[0].heading;
    for c in controls {
        previous += wrap(c.heading - previous);
        heading.push(previous);
    }
    let closing = previous + wrap(controls[0].heading - previous);
    let total_spin = controls.last().map_or(0.0, |c| c.spin);
    // Spins must add up to whole turns per lap for the yaw to close; smoothing absorbs the rest.
    let whole_turns = (total_spin / TAU).round() * TAU;
    let lap_gain = closing - heading[0] + whole_turns;
    let yaw = heading
        .iter()
        .zip(controls)
        .map(|(h, c)| h + c.spin)
        .collect();
    (yaw, lap_gain)
}

/// Smooths the closed yaw sequence with a [1 2 1]/4 kernel until no step exceeds `max_step`
/// (the spline's yaw rate is bounded by its largest control step over the segment time).
fn limit_yaw_steps(yaw: &mut [f64], lap_gain: f64, max_step: f64) {
    let n = yaw.len();
    for _ in 0..10_000 {
        let over = (0..n).any(|i| {
            let next = if i + 1 < n {
                yaw[i + 1]
            } else {
                yaw[0] + lap_gain
            };
            (next - yaw[i]).abs() > max_step
        });
        if !over {
            return;
        }
        let old = yaw.to_vec();
        for i in 0..n {
            let prev = if i > 0 {
                old[i - 1]
            } else {
                old[n - 1] - lap_gain
            };
            let next = if i + 1 < n {
                old[i + 1]
            } else {
                old[0] + lap_gain
            };
            yaw[i] = (prev + 2.0 * old[i] + next) / 4.0;
        }
    }
}

/// A smooth seeded deviation along the path, periodic in the lap length, within ±1.
fn wobble(rng: &mut ChaCha8Rng, lap_m: f64) -> impl Fn(f64) -> f64 + use<> {
    let terms: Vec<(f64, f64, f64)> = [(12.0, 0.5), (6.0, 0.3), (3.5, 0.2)]
        .iter()
        .map(|&(wavelength_m, weight)| {
            let cycles = (lap_m / wavelength_m).round().max(1.0);
            (cycles, weight, rng.random_range(0.0..TAU))
        })
        .collect();
    move |arc_m| {
        terms
            .iter()
            .map(|(cycles, weight, phase)| weight * (TAU * cycles * arc_m / lap_m + phase).sin())
            .sum()
    }
}

/// The flight's spline: x, y, z and yaw.
pub(crate) fn flight_spline(
    waypoints: &[Waypoint],
    plan: &FlightPlan,
    seed: u64,
) -> PeriodicSpline {
    let segment_secs = plan.spacing_m / plan.speed_mps;
    let controls = resample(waypoints, plan);
    let (mut yaw, lap_gain) = unwrapped_yaw(&controls);
    limit_yaw_steps(&mut yaw, lap_gain, MAX_YAW_RATE * segment_secs);
    let lap_m: f64 = controls.last().map_or(1.0, |c| c.arc_m + plan.spacing_m);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let wobbles: Vec<_> = (0..3).map(|_| wobble(&mut rng, lap_m)).collect();
    let points = controls
        .iter()
        .zip(&yaw)
        .map(|(c, &yaw)| {
            let [xy, z] = plan.wobble_m;
            let d = Vector3::new(
                xy * wobbles[0](c.arc_m),
                xy * wobbles[1](c.arc_m),
                z * wobbles[2](c.arc_m),
            );
            let p = c.position + d;
            Vector4::new(p.x, p.y, p.z, yaw)
        })
        .collect();
    PeriodicSpline::new(points, Vector4::new(0.0, 0.0, 0.0, lap_gain), segment_secs)
}

/// The multicopter pose at time `t`: position and yaw from the spline, tilt from acceleration.
pub(crate) fn flight_pose(spline: &PeriodicSpline, t: f64) -> Pose {
    let s = spline.sample(t);
    let thrust = s.acceleration.xyz() + Vector3::new(0.0, 0.0, GRAVITY);
    let z_body = thrust.normalize();
    let yaw = s.value.w;
    let heading = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let y_body = z_body.cross(&heading).normalize();
    let x_body = y_body.cross(&z_body);
    let rotation =
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_body, y_body, z_body]));
    Pose::from_parts(
        s.value.xyz().into(),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}
