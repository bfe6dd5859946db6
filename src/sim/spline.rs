//! A closed (periodic) uniform cubic B-spline: C² smooth, and each segment lies in the convex
//! hull of its four control points, so a path through free space stays in free space.

use nalgebra::Vector4;

/// Value, first and second time derivative of a spline at one time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SplineSample {
    pub value: Vector4<f64>,
    pub velocity: Vector4<f64>,
    pub acceleration: Vector4<f64>,
}

/// Control points `c_i` repeating every lap with `c_{i+n} = c_i + lap_offset` (a yaw channel
/// winds by 2π·k per lap), one segment per `segment_secs`.
#[derive(Clone, Debug)]
pub(crate) struct PeriodicSpline {
    controls: Vec<Vector4<f64>>,
    lap_offset: Vector4<f64>,
    segment_secs: f64,
}

impl PeriodicSpline {
    /// A spline over at least 4 control points; `segment_secs > 0`.
    pub(crate) fn new(
        controls: Vec<Vector4<f64>>,
        lap_offset: Vector4<f64>,
        segment_secs: f64,
    ) -> Self {
        assert!(
            controls.len() >= 4 && segment_secs > 0.0,
            "degenerate spline"
        );
        Self {
            controls,
            lap_offset,
            segment_secs,
        }
    }

    /// Seconds of one lap.
    pub(crate) fn period_secs(&self) -> f64 {
        self.controls.len() as f64 * self.segment_secs
    }

    /// Control point `i` of the unrolled sequence (any integer).
    fn control(&self, i: i64) -> Vector4<f64> {
        let n = self.controls.len() as i64;
        let lap = i.div_euclid(n) as f64;
        self.controls[i.rem_euclid(n) as usize] + self.lap_offset * lap
    }

    /// The spline and its derivatives at time `t` (any real).
    pub(crate) fn sample(&self, t: f64) -> SplineSample {
        let u = t / self.segment_secs;
        let i = u.floor();
        let s = u - i;
        let i = i as i64;
        let (s2, s3) = (s * s, s * s * s);
        let r = 1.0 - s;
        let b = [
            r * r * r / 6.0,
            (3.0 * s3 - 6.0 * s2 + 4.0) / 6.0,
            (-3.0 * s3 + 3.0 * s2 + 3.0 * s + 1.0) / 6.0,
            s3 / 6.0,
        ];
        let db = [
            -r * r / 2.0,
            (3.0 * s2 - 4.0 * s) / 2.0,
            (-3.0 * s2 + 2.0 * s + 1.0) / 2.0,
            s2 / 2.0,
        ];
        let ddb = [r, 3.0 * s - 2.0, -3.0 * s + 1.0, s];
        let (mut value, mut velocity, mut acceleration) =
            (Vector4::zeros(), Vector4::zeros(), Vector4::zeros());
        for k in 0..4 {
            let c = self.control(i + k as i64);
            value += c * b[k];
            velocity += c * db[k];
            acceleration += c * ddb[k];
        }
        let h = self.segment_secs;
        SplineSample {
            value,
            velocity: velocity / h,
            acceleration: acceleration / (h * h),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> PeriodicSpline {
        let c = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (-1.0, 1.0)];
        let controls = c
            .iter()
            .map(|&(x, y)| Vector4::new(x, y, 1.0, x * 0.3))
            .collect();
        PeriodicSpline::new(controls, Vector4::new(0.0, 0.0, 0.0, 6.0), 0.7)
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let spline = square();
        let h = 1e-5;
        for k in 0..40 {
            let t = -3.0 + 0.173 * k as f64;
            let (a, m, b) = (spline.sample(t - h), spline.sample(t), spline.sample(t + h));
            let velocity = (b.value - a.value) / (2.0 * h);
            let acceleration = (b.velocity - a.velocity) / (2.0 * h);
            assert!((velocity - m.velocity).norm() < 1e-6, "t = {t}");
            assert!((acceleration - m.acceleration).norm() < 1e-4, "t = {t}");
        }
    }

    #[test]
    fn one_lap_later_adds_the_lap_offset() {
        let spline = square();
        let period = spline.period_secs();
        for t in [0.0, 0.3, 1.9, 3.2] {
            let diff = spline.sample(t + period).value - spline.sample(t).value;
            assert!((diff - Vector4::new(0.0, 0.0, 0.0, 6.0)).norm() < 1e-9);
        }
    }

    #[test]
    fn curve_is_continuous_across_segments() {
        let spline = square();
        for k in -5..10 {
            let t = k as f64 * 0.7;
            let (a, b) = (spline.sample(t - 1e-9), spline.sample(t + 1e-9));
            assert!((a.value - b.value).norm() < 1e-7);
            assert!((a.acceleration - b.acceleration).norm() < 1e-5);
        }
    }
}
