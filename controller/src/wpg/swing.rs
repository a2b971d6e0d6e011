//! Swing foot interpolation: 5th-order polynomials in x, y and yaw (zero velocity and acceleration
//! at touchdown, replanned from the current state every NMPC sample), and a height profile that
//! rises and falls within single support.

/// One coordinate of the swing foot: a quintic from `(p0, v0, a0)` at 0 to `(p1, 0, 0)` at `d`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Quintic {
    c: [f64; 6],
    duration: f64,
}

impl Quintic {
    pub fn new(p0: f64, v0: f64, a0: f64, p1: f64, duration: f64) -> Self {
        let d = duration.max(1e-9);
        let (d2, d3, d4, d5) = (d * d, d * d * d, d * d * d * d, d * d * d * d * d);
        let h = p1 - p0;
        let c3 = (20.0 * h - (12.0 * v0) * d - (3.0 * a0) * d2) / (2.0 * d3);
        let c4 = (-30.0 * h + (16.0 * v0) * d + (3.0 * a0) * d2) / (2.0 * d4);
        let c5 = (12.0 * h - 6.0 * v0 * d - a0 * d2) / (2.0 * d5);
        Self { c: [p0, v0, a0 / 2.0, c3, c4, c5], duration: d }
    }

    /// A constant.
    pub fn hold(p: f64) -> Self {
        Self { c: [p, 0.0, 0.0, 0.0, 0.0, 0.0], duration: 1.0 }
    }

    /// Position, velocity, acceleration at `s` seconds (clamped to the duration).
    pub fn eval(&self, s: f64) -> [f64; 3] {
        let s = s.clamp(0.0, self.duration);
        let c = &self.c;
        let p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
        let v = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])));
        let a = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]));
        [p, v, a]
    }
}

/// The landing positions `p1` that a quintic from `(p0, v0, a0)` over `duration` can reach with
/// its speed within `max_speed` and its acceleration within `max_acceleration` (checked at 32
/// instants): an interval, or `None` when even the current motion breaks the limits. The
/// trajectory is linear in `p1`, `x(t) = x_0(t) + (p1 - p0) x_1(t)`, so each instant bounds `p1`
/// by a half-line or an interval.
pub fn landing_interval(
    p0: f64,
    v0: f64,
    a0: f64,
    duration: f64,
    max_speed: f64,
    max_acceleration: f64,
) -> Option<(f64, f64)> {
    let free = Quintic::new(p0, v0, a0, p0, duration);
    let unit = Quintic::new(0.0, 0.0, 0.0, 1.0, duration);
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 1..=32 {
        let s = duration * k as f64 / 32.0;
        let (f, u) = (free.eval(s), unit.eval(s));
        for (base, slope, limit) in [(f[1], u[1], max_speed), (f[2], u[2], max_acceleration)] {
            if slope.abs() < 1e-12 {
                if base.abs() > limit {
                    return None;
                }
                continue;
            }
            let (a, b) = ((-limit - base) / slope, (limit - base) / slope);
            lo = lo.max(a.min(b));
            hi = hi.min(a.max(b));
        }
    }
    (lo <= hi).then_some((p0 + lo, p0 + hi))
}

/// Swing height at phase `s` in [0, 1] of single support: `64 h s^3 (1 - s)^3`, peak `h` at mid-swing,
/// zero velocity and acceleration at lift-off and touchdown.
pub fn swing_height(height: f64, s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    let q = s * (1.0 - s);
    64.0 * height * q * q * q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_meets_its_boundary_conditions() {
        let q = Quintic::new(0.1, 0.3, -0.5, 0.4, 0.6);
        let a = q.eval(0.0);
        assert!((a[0] - 0.1).abs() < 1e-12 && (a[1] - 0.3).abs() < 1e-12 && (a[2] + 0.5).abs() < 1e-12);
        let b = q.eval(0.6);
        assert!((b[0] - 0.4).abs() < 1e-12 && b[1].abs() < 1e-10 && b[2].abs() < 1e-9);
    }

    /// Peak speed and acceleration of the quintic to `p1`, on a fine grid.
    fn peaks(p0: f64, v0: f64, a0: f64, p1: f64, d: f64) -> (f64, f64) {
        let q = Quintic::new(p0, v0, a0, p1, d);
        (0..=1000)
            .map(|k| q.eval(d * k as f64 / 1000.0))
            .fold((0.0, 0.0), |(v, a), s| (v.max(s[1].abs()), a.max(s[2].abs())))
    }

    #[test]
    fn landing_interval_respects_the_swing_limits() {
        // A foot moving at 0.8 m/s, 0.3 s before touchdown: far targets need more than 2 m/s.
        let (p0, v0, a0, d) = (0.1, 0.8, -1.0, 0.3);
        let (lo, hi) = landing_interval(p0, v0, a0, d, 2.0, 20.0).unwrap();
        assert!(lo < p0 + v0 * d / 2.0 && hi > p0 + v0 * d / 2.0, "the coasting landing is reachable: [{lo}, {hi}]");
        for p1 in [lo, (lo + hi) / 2.0, hi] {
            let (v, a) = peaks(p0, v0, a0, p1, d);
            assert!(v <= 2.0 * 1.01 && a <= 20.0 * 1.01, "p1 = {p1}: {v} m/s, {a} m/s^2");
        }
        for p1 in [lo - 0.05, hi + 0.05] {
            let (v, a) = peaks(p0, v0, a0, p1, d);
            assert!(v > 2.0 || a > 20.0, "p1 = {p1} outside the interval is within the limits");
        }
        // The nominal swing of HRP-2 (0.4 m in 0.7 s from rest) is well inside the defaults.
        let (v, a) = peaks(0.0, 0.0, 0.0, 0.4, 0.7);
        assert!(v < 0.6 * 2.0 && a < 0.3 * 20.0, "{v} m/s, {a} m/s^2");
        assert!(landing_interval(0.0, 5.0, 0.0, 0.1, 2.0, 20.0).is_none());
    }

    #[test]
    fn height_profile() {
        assert_eq!(swing_height(0.05, 0.0), 0.0);
        assert!((swing_height(0.05, 0.5) - 0.05).abs() < 1e-15);
        assert_eq!(swing_height(0.05, 1.0), 0.0);
    }
}
