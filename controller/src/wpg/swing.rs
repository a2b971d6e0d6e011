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

    #[test]
    fn height_profile() {
        assert_eq!(swing_height(0.05, 0.0), 0.0);
        assert!((swing_height(0.05, 0.5) - 0.05).abs() < 1e-15);
        assert_eq!(swing_height(0.05, 1.0), 0.0);
    }
}
