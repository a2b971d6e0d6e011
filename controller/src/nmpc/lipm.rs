//! The LIPM template model driven by CoM jerk (eq. 1-3) and its preview matrices.
//!
//! Per axis the state is `c^ = (c, c', c'')`; with a piecewise constant jerk over periods `T`,
//! sample `i = 0..N-1` is the state after `i + 1` periods:
//!
//! ```text
//! C = Pps c^ + Ppu X'''     C' = Pvs c^ + Pvu X'''     Z = Pzs c^ + Pzu X'''
//! ```
//!
//! with the CoP `z = c - (h/g) c''` (eq. 3). Within a period the CoP is a cubic in time, so the
//! constraint is also imposed on the two inner Bézier control points of that cubic: a convex
//! polygon that holds all four control points holds the whole continuous CoP curve.

use nalgebra::{DMatrix, DVector};

/// CoM state on one axis: position, velocity, acceleration.
pub type AxisState = [f64; 3];

/// Exact integration of one axis over `tau` seconds of constant `jerk` (eq. 1-2).
pub fn integrate(c: AxisState, jerk: f64, tau: f64) -> AxisState {
    let (t2, t3) = (tau * tau, tau * tau * tau);
    [c[0] + c[1] * tau + c[2] * t2 / 2.0 + jerk * t3 / 6.0, c[1] + c[2] * tau + jerk * t2 / 2.0, c[2] + jerk * tau]
}

/// CoP of a state, `z = c - (h/g) c''`.
pub fn cop(c: AxisState, h_over_g: f64) -> f64 {
    c[0] - h_over_g * c[2]
}

/// A quantity linear in the current state and the jerks: `value = s . c^ + a . X'''`.
#[derive(Debug, Clone)]
pub struct LinearMap {
    /// `rows x 3` state coefficients.
    pub state: DMatrix<f64>,
    /// `rows x N` jerk coefficients.
    pub jerk: DMatrix<f64>,
}

impl LinearMap {
    pub(crate) fn zeros(rows: usize, n: usize) -> Self {
        Self { state: DMatrix::zeros(rows, 3), jerk: DMatrix::zeros(rows, n) }
    }

    /// Row `r` evaluated at state `c` (jerk part excluded).
    pub fn constant(&self, r: usize, c: &AxisState) -> f64 {
        self.state[(r, 0)] * c[0] + self.state[(r, 1)] * c[1] + self.state[(r, 2)] * c[2]
    }

    /// Row `r` evaluated at state `c` and jerks `u` (a slice of length N).
    pub fn eval(&self, r: usize, c: &AxisState, u: &[f64]) -> f64 {
        let mut v = self.constant(r, c);
        for (j, uj) in u.iter().enumerate() {
            v += self.jerk[(r, j)] * uj;
        }
        v
    }

    /// All rows at once into `out`.
    pub fn eval_all(&self, c: &AxisState, u: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.jerk, u, 0.0);
        for r in 0..out.len() {
            out[r] += self.constant(r, c);
        }
    }
}

/// Preview matrices for `N` samples of period `T` and CoM height `h`.
#[derive(Debug, Clone)]
pub struct Preview {
    pub n: usize,
    pub period: f64,
    pub h_over_g: f64,
    /// CoM position at the samples (Pps, Ppu).
    pub position: LinearMap,
    /// CoM velocity at the samples (Pvs, Pvu).
    pub velocity: LinearMap,
    /// CoP at the samples (Pzs, Pzu).
    pub cop: LinearMap,
    /// CoP Bézier points of period `i`: rows `3i` (first inner), `3i+1` (second inner), `3i+2` (end =
    /// sample `i`); row `3N` is the DCM at the last sample.
    pub cop_points: LinearMap,
}

impl Preview {
    pub fn new(n: usize, period: f64, com_height: f64, gravity: f64) -> Self {
        let t = period;
        let hg = com_height / gravity;
        let mut position = LinearMap::zeros(n, n);
        let mut velocity = LinearMap::zeros(n, n);
        let mut acceleration = LinearMap::zeros(n, n);
        let mut cop = LinearMap::zeros(n, n);
        for i in 0..n {
            let k = (i + 1) as f64 * t;
            position.state.row_mut(i).copy_from_slice(&[1.0, k, k * k / 2.0]);
            velocity.state.row_mut(i).copy_from_slice(&[0.0, 1.0, k]);
            acceleration.state.row_mut(i).copy_from_slice(&[0.0, 0.0, 1.0]);
            cop.state.row_mut(i).copy_from_slice(&[1.0, k, k * k / 2.0 - hg]);
            for j in 0..=i {
                let d = (i - j) as f64;
                let ppu = (3.0 * d * d + 3.0 * d + 1.0) * t * t * t / 6.0;
                position.jerk[(i, j)] = ppu;
                velocity.jerk[(i, j)] = (2.0 * d + 1.0) * t * t / 2.0;
                acceleration.jerk[(i, j)] = t;
                cop.jerk[(i, j)] = ppu - t * hg;
            }
        }
        let cop_points = bezier_points(hg, [&position, &velocity, &acceleration, &cop], |_| t);
        Self { n, period, h_over_g: hg, position, velocity, cop, cop_points }
    }

    /// The preview whose first interval lasts `first` (in `(0, period]`) instead of `period`: the
    /// NMPC re-planned `period - first` after a sample boundary. Sample `i` is then at
    /// `first + i T`; the first jerk acts over the first interval, jerk `j > 0` over
    /// `[first + (j - 1) T, first + j T]`. The inner Bézier points of the first period follow its
    /// length. (`first = period` gives the same matrices as [`Preview::new`] up to rounding.)
    pub fn with_first_interval(n: usize, period: f64, first: f64, com_height: f64, gravity: f64) -> Self {
        let t = period;
        let hg = com_height / gravity;
        let start = |j: usize| if j == 0 { 0.0 } else { first + (j - 1) as f64 * t };
        let end = |j: usize| first + j as f64 * t;
        let mut position = LinearMap::zeros(n, n);
        let mut velocity = LinearMap::zeros(n, n);
        let mut acceleration = LinearMap::zeros(n, n);
        let mut cop = LinearMap::zeros(n, n);
        // A unit jerk over [a, b], zero after: at time s >= b it has added these to the state.
        let unit = |a: f64, b: f64, s: f64| {
            let (p, q) = (s - a, s - b);
            [(p * p * p - q * q * q) / 6.0, (p * p - q * q) / 2.0, b - a]
        };
        for i in 0..n {
            let k = end(i);
            position.state.row_mut(i).copy_from_slice(&[1.0, k, k * k / 2.0]);
            velocity.state.row_mut(i).copy_from_slice(&[0.0, 1.0, k]);
            acceleration.state.row_mut(i).copy_from_slice(&[0.0, 0.0, 1.0]);
            cop.state.row_mut(i).copy_from_slice(&[1.0, k, k * k / 2.0 - hg]);
            for j in 0..=i {
                let [x, v, a] = unit(start(j), end(j), k);
                position.jerk[(i, j)] = x;
                velocity.jerk[(i, j)] = v;
                acceleration.jerk[(i, j)] = a;
                cop.jerk[(i, j)] = x - hg * a;
            }
        }
        let cop_points = bezier_points(hg, [&position, &velocity, &acceleration, &cop], |i| end(i) - start(i));
        Self { n, period, h_over_g: hg, position, velocity, cop, cop_points }
    }

    /// The mean CoM velocity over the `window` samples before each sample, `(c_i - c_(i-W)) /
    /// (W T)`: the state and jerk parts; for `i < W` the past position `c_(i-W)` is not a function
    /// of the plan (it enters the cost's gradient).
    pub fn mean_velocity(&self, window: usize) -> LinearMap {
        let n = self.n;
        let tw = window as f64 * self.period;
        let mut map = LinearMap::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                let earlier = if i >= window { self.position.jerk[(i - window, j)] } else { 0.0 };
                map.jerk[(i, j)] = (self.position.jerk[(i, j)] - earlier) / tw;
            }
            for c in 0..3 {
                let earlier = if i >= window { self.position.state[(i - window, c)] } else { 0.0 };
                map.state[(i, c)] = (self.position.state[(i, c)] - earlier) / tw;
            }
        }
        map
    }
}

/// The CoP's Bézier control points of each period (rows `3i`, `3i + 1`: the inner ones; `3i + 2`:
/// the end sample) and the terminal DCM (row `3N`), from the position, velocity, acceleration and
/// CoP maps at the samples; `duration(i)` is the length of period `i`.
fn bezier_points(
    hg: f64,
    [position, velocity, acceleration, cop]: [&LinearMap; 4],
    duration: impl Fn(usize) -> f64,
) -> LinearMap {
    let n = position.jerk.ncols();
    let mut cop_points = LinearMap::zeros(3 * n + 1, n);
    for i in 0..n {
        // State at the start of period i: the current state for i = 0, else sample i - 1.
        let (mut xs, mut vs, mut as_) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        let (mut xj, mut vj, mut aj) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if i > 0 {
            for c in 0..3 {
                xs[c] = position.state[(i - 1, c)];
                vs[c] = velocity.state[(i - 1, c)];
                as_[c] = acceleration.state[(i - 1, c)];
            }
            for j in 0..n {
                xj[j] = position.jerk[(i - 1, j)];
                vj[j] = velocity.jerk[(i - 1, j)];
                aj[j] = acceleration.jerk[(i - 1, j)];
            }
        }
        // z(s) on the period: c0 + c1 s + ..., c0 = x - hg a, c1 = v - hg j, c2 = a / 2;
        // Bézier points P1 = c0 + c1 d/3, P2 = c0 + 2 c1 d/3 + c2 d^2/3, d the period's length.
        let d = duration(i);
        for (row, (w1, w2)) in [(3 * i, (d / 3.0, 0.0)), (3 * i + 1, (2.0 * d / 3.0, d * d / 6.0))] {
            for c in 0..3 {
                cop_points.state[(row, c)] = xs[c] - hg * as_[c] + w1 * vs[c] + w2 * as_[c];
            }
            for j in 0..n {
                cop_points.jerk[(row, j)] = xj[j] - hg * aj[j] + w1 * vj[j] + w2 * aj[j];
            }
            cop_points.jerk[(row, i)] -= w1 * hg;
        }
        for c in 0..3 {
            cop_points.state[(3 * i + 2, c)] = cop.state[(i, c)];
        }
        for j in 0..n {
            cop_points.jerk[(3 * i + 2, j)] = cop.jerk[(i, j)];
        }
    }
    // Terminal DCM (capture point) `xi = c + c' / omega`, omega = sqrt(g / h), at the last sample.
    let omega_inv = hg.sqrt();
    for c in 0..3 {
        cop_points.state[(3 * n, c)] = position.state[(n - 1, c)] + omega_inv * velocity.state[(n - 1, c)];
    }
    for j in 0..n {
        cop_points.jerk[(3 * n, j)] = position.jerk[(n - 1, j)] + omega_inv * velocity.jerk[(n - 1, j)];
    }
    cop_points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shorter_first_interval_matches_integration() {
        let (n, t, first) = (16, 0.1, 0.035);
        let p = Preview::with_first_interval(n, t, first, 0.814, 9.81);
        let full = Preview::with_first_interval(n, t, t, 0.814, 9.81);
        let reference = Preview::new(n, t, 0.814, 9.81);
        assert!((&full.cop_points.jerk - &reference.cop_points.jerk).abs().max() < 1e-12);
        assert!((&full.position.state - &reference.position.state).abs().max() < 1e-12);
        let c0 = [0.1, 0.2, -0.3];
        let jerks: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut c = c0;
        for (i, &jerk) in jerks.iter().enumerate() {
            let d = if i == 0 { first } else { t };
            let z = |s: f64| cop(integrate(c, jerk, s * d), p.h_over_g);
            let bez = |k: usize| p.cop_points.eval(3 * i + k, &c0, &jerks);
            // The cubic's Bézier points: P1 = z0 + z0' d/3, P2 = P1 + ... checked at the ends and by
            // the curve at 1/2 (de Casteljau of the four control points).
            let (b0, b3) = (z(0.0), z(1.0));
            let mid = (b0 + 3.0 * bez(0) + 3.0 * bez(1) + b3) / 8.0;
            assert!((mid - z(0.5)).abs() < 1e-12, "period {i}: {mid} against {}", z(0.5));
            assert!((bez(2) - b3).abs() < 1e-12);
            c = integrate(c, jerk, d);
            assert!((p.position.eval(i, &c0, &jerks) - c[0]).abs() < 1e-12);
            assert!((p.velocity.eval(i, &c0, &jerks) - c[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn preview_matches_integration() {
        let p = Preview::new(16, 0.1, 0.814, 9.81);
        let c0 = [0.1, 0.2, -0.3];
        let jerks: Vec<f64> = (0..16).map(|i| (i as f64 * 0.7).sin()).collect();
        let u = DVector::from_vec(jerks.clone());
        let mut c = c0;
        for (i, &jerk) in jerks.iter().enumerate() {
            // Inner Bézier points against the cubic evaluated at 1/3 and 2/3 of the period.
            let z = |s: f64| cop(integrate(c, jerk, s * 0.1), p.h_over_g);
            let (b0, b3) = (z(0.0), z(1.0));
            let (b1, b2) =
                (p.cop_points.eval(3 * i, &c0, u.as_slice()), p.cop_points.eval(3 * i + 1, &c0, u.as_slice()));
            for s in [0.25f64, 0.5, 0.8] {
                let bez = (1.0 - s).powi(3) * b0
                    + 3.0 * s * (1.0 - s).powi(2) * b1
                    + 3.0 * s * s * (1.0 - s) * b2
                    + s.powi(3) * b3;
                assert!((bez - z(s)).abs() < 1e-12, "period {i} s {s}");
            }
            c = integrate(c, jerk, 0.1);
            assert!((p.position.eval(i, &c0, u.as_slice()) - c[0]).abs() < 1e-12);
            assert!((p.velocity.eval(i, &c0, u.as_slice()) - c[1]).abs() < 1e-12);
            assert!((p.cop.eval(i, &c0, u.as_slice()) - cop(c, p.h_over_g)).abs() < 1e-12);
            assert!((p.cop_points.eval(3 * i + 2, &c0, u.as_slice()) - cop(c, p.h_over_g)).abs() < 1e-12);
        }
    }
}
