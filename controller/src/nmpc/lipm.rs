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

    /// The preview of a re-plan `period - first` after a sample boundary (`docs/formulation.md`, section 6.1,
    /// "Re-planning within a sample"). The samples stay on the schedule's boundaries, sample `i`
    /// at `first + i T`. The executed jerk 0 acts over `[0, e]`, `e = first + extension (T -
    /// first)`, past the boundary, so that it keeps a say in the plan however near the boundary
    /// (a first interval that shrinks to it leaves the executed jerk none and the plan lags);
    /// jerk 1 fills the rest of period 1, `[e, first + T]`, and jerk `j >= 2` its period
    /// `[first + (j - 1) T, first + j T]`.
    /// `first = period` gives the matrices of [`Preview::new`] up to rounding.
    pub fn within_sample(n: usize, period: f64, first: f64, extension: f64, com_height: f64, gravity: f64) -> Self {
        let t = period;
        let ends: Vec<f64> =
            (0..n).map(|j| if j == 0 { first + extension * (t - first) } else { first + j as f64 * t }).collect();
        Self::on_grid(n, period, first, &ends, com_height, gravity)
    }

    /// The preview for samples at `first + i T` and jerk `j` over `[ends[j - 1], ends[j]]`
    /// (`ends[-1] = 0`, increasing, `ends[n - 1] >= ` the last sample). A period with one jerk
    /// gets its CoP cubic's Bézier points; a period with a jerk switch inside, the CoP at 1/3
    /// and 2/3 of it (the curve is then two cubics: bounded at those points only).
    pub fn on_grid(n: usize, period: f64, first: f64, ends: &[f64], com_height: f64, gravity: f64) -> Self {
        let t = period;
        let hg = com_height / gravity;
        let sample = |i: usize| first + i as f64 * t;
        let start = |j: usize| if j == 0 { 0.0 } else { ends[j - 1] };
        // The jerk acting at time `s` (the later one at a switch).
        let active = |s: f64| (0..n).find(|&j| s < ends[j] - 1e-12).unwrap_or(n - 1);
        // Rows `x, v, a` at time `s >= 0`: state coefficients, jerk coefficients.
        let at = |s: f64| {
            let state = [[1.0, s, s * s / 2.0], [0.0, 1.0, s], [0.0, 0.0, 1.0]];
            let mut jerk = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            for j in 0..n {
                let a = start(j);
                if s <= a {
                    break;
                }
                let b = ends[j].min(s);
                let (p, q) = (s - a, s - b);
                jerk[0][j] = (p * p * p - q * q * q) / 6.0;
                jerk[1][j] = (p * p - q * q) / 2.0;
                jerk[2][j] = b - a;
            }
            (state, jerk)
        };
        // Row `r` of `map` := `x - hg a + w (v - hg j_active)` at time `s`.
        let set = |map: &mut LinearMap, r: usize, s: f64, w: f64, j_active: Option<usize>| {
            let ([x, v, a], [xj, vj, aj]) = at(s);
            for c in 0..3 {
                map.state[(r, c)] = x[c] - hg * a[c] + w * v[c];
            }
            for (j, ((x, v), a)) in xj.iter().zip(&vj).zip(&aj).enumerate() {
                map.jerk[(r, j)] = x - hg * a + w * v;
            }
            if let Some(ja) = j_active {
                map.jerk[(r, ja)] -= w * hg;
            }
        };
        let mut position = LinearMap::zeros(n, n);
        let mut velocity = LinearMap::zeros(n, n);
        let mut cop = LinearMap::zeros(n, n);
        let mut cop_points = LinearMap::zeros(3 * n + 1, n);
        for i in 0..n {
            let (state, jerk) = at(sample(i));
            for (map, k) in [(&mut position, 0), (&mut velocity, 1)] {
                map.state.row_mut(i).copy_from_slice(&state[k]);
                map.jerk.row_mut(i).copy_from_slice(&jerk[k]);
            }
            set(&mut cop, i, sample(i), 0.0, None);
            let (s0, s1) = (if i == 0 { 0.0 } else { sample(i - 1) }, sample(i));
            let (j0, j1) = (active(s0), active(s1 - 1e-9));
            if j0 == j1 {
                // Bézier points of the cubic: P1 = z(s0) + z'(s0) d/3, P2 = z(s1) - z'(s1) d/3.
                let d = s1 - s0;
                set(&mut cop_points, 3 * i, s0, d / 3.0, Some(j0));
                set(&mut cop_points, 3 * i + 1, s1, -d / 3.0, Some(j0));
            } else {
                set(&mut cop_points, 3 * i, s0 + (s1 - s0) / 3.0, 0.0, None);
                set(&mut cop_points, 3 * i + 1, s0 + 2.0 * (s1 - s0) / 3.0, 0.0, None);
            }
            set(&mut cop_points, 3 * i + 2, s1, 0.0, None);
        }
        // Terminal DCM `xi = c + c' / omega` at the last sample.
        let w = hg.sqrt();
        for c in 0..3 {
            cop_points.state[(3 * n, c)] = position.state[(n - 1, c)] + w * velocity.state[(n - 1, c)];
        }
        for j in 0..n {
            cop_points.jerk[(3 * n, j)] = position.jerk[(n - 1, j)] + w * velocity.jerk[(n - 1, j)];
        }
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
    fn a_re_plan_within_a_sample_matches_integration() {
        let (n, t, first) = (16, 0.1, 0.035);
        let p = Preview::within_sample(n, t, first, 1.0, 0.814, 9.81);
        let full = Preview::within_sample(n, t, t, 0.1, 0.814, 9.81);
        let reference = Preview::new(n, t, 0.814, 9.81);
        assert!((&full.cop_points.jerk - &reference.cop_points.jerk).abs().max() < 1e-12);
        assert!((&full.position.state - &reference.position.state).abs().max() < 1e-12);
        assert!((&full.cop.jerk - &reference.cop.jerk).abs().max() < 1e-12);
        let c0 = [0.1, 0.2, -0.3];
        let jerks: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        // The state at time s from now, integrating the grid's jerks period by period.
        let state_at = |s: f64| {
            let mut c = c0;
            let end = |j: usize| if j == 0 { t } else { first + j as f64 * t };
            for (j, &jerk) in jerks.iter().enumerate() {
                let a = if j == 0 { 0.0 } else { end(j - 1) };
                if s > a {
                    c = integrate(c, jerk, (s.min(end(j)) - a).max(0.0));
                }
            }
            c
        };
        for i in 0..n {
            let s = first + i as f64 * t;
            let c = state_at(s);
            assert!((p.position.eval(i, &c0, &jerks) - c[0]).abs() < 1e-9, "sample {i}");
            assert!((p.velocity.eval(i, &c0, &jerks) - c[1]).abs() < 1e-9);
            assert!((p.cop.eval(i, &c0, &jerks) - cop(c, p.h_over_g)).abs() < 1e-9);
            // Period 1 holds the switch from jerk 0 to jerk 1: the CoP at 1/3 and 2/3; the
            // others one cubic: its Bézier points give the curve (de Casteljau at 1/2).
            let s0 = if i == 0 { 0.0 } else { s - t };
            let z = |x: f64| cop(state_at(x), p.h_over_g);
            let point = |k: usize| p.cop_points.eval(3 * i + k, &c0, &jerks);
            if i == 1 {
                for k in 0..2 {
                    let x = s0 + (k + 1) as f64 * (s - s0) / 3.0;
                    assert!((point(k) - z(x)).abs() < 1e-9, "period 1 point {k}");
                }
            } else {
                let mid = (z(s0) + 3.0 * point(0) + 3.0 * point(1) + z(s)) / 8.0;
                assert!((mid - z(0.5 * (s0 + s))).abs() < 1e-9, "period {i}: {mid} against {}", z(0.5 * (s0 + s)));
            }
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
