//! The dual iteration of Goldfarb and Idnani: from an `S`-pair (the minimiser on a set of active
//! constraints, with nonnegative multipliers), add the most violated constraint, dropping blocking
//! ones on the way, until no constraint is violated.
//!
//! Constraint ids: rows `c < m`, then bounds `c = m + j`; id `2c` is the lower side (`a'x >= lo`,
//! normal `a`), `2c + 1` the upper side (`-a'x >= -hi`, normal `-a`). An equality is active on the
//! side it was entered from; its multiplier is free and it is never dropped.

use super::factor::{dot, ActiveFactor};
use super::settings::ActiveSetSettings;
use crate::qp::{QpProblem, QpSolution, QpStatus};
use nalgebra::DVector;

/// `n` is treated as dependent on the active normals when `|d2| <= DEPENDENCE_TOL |d|`, `d = J'n`
/// (the rounding error of `d2` reaches `1e-11 |d|` when `H` has a condition number near `1e10`).
const DEPENDENCE_TOL: f64 = 1e-8;
/// A multiplier below `-DUAL_TOL (1 + max |u|)` is dropped when an active set is re-solved.
const DUAL_TOL: f64 = 1e-10;

/// Buffers of one problem size, reused across solves.
#[derive(Debug)]
pub(crate) struct Workspace {
    n: usize,
    m: usize,
    x: DVector<f64>,
    ax: DVector<f64>,
    hx: DVector<f64>,
    aty: DVector<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    normal: Vec<f64>,
    rhs: Vec<f64>,
    /// Per constraint: 2-norm of its normal (ranks violations as distances), computed when first
    /// needed in a solve (negative until then).
    norm2: Vec<f64>,
    active: Vec<bool>,
    /// Sides found violated only within rounding of `a'x` and dependent on the active set.
    ignored: Vec<bool>,
}

impl Workspace {
    pub(crate) fn new() -> Self {
        Self::sized(0, 0)
    }

    fn sized(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            x: DVector::zeros(n),
            ax: DVector::zeros(m),
            hx: DVector::zeros(n),
            aty: DVector::zeros(n),
            d: vec![0.0; n],
            z: vec![0.0; n],
            r: vec![0.0; n],
            v: vec![0.0; n],
            w: vec![0.0; n],
            normal: vec![0.0; n],
            rhs: vec![0.0; n],
            norm2: vec![1.0; m + n],
            active: vec![false; m + n],
            ignored: vec![false; 2 * (m + n)],
        }
    }

    /// Resizes for `n` variables and `m` rows (allocates only when the size changes).
    pub(crate) fn resize(&mut self, n: usize, m: usize) {
        if (self.n, self.m) != (n, m) {
            *self = Self::sized(n, m);
        }
    }

    /// Forgets the row norms of the previous problem (bounds keep 1).
    pub(crate) fn prepare(&mut self) {
        self.norm2[..self.m].iter_mut().for_each(|v| *v = -1.0);
    }
}

/// Bounds `(lo, hi)` of constraint `c` (a row, or a bound on `x`).
#[inline]
pub(crate) fn bounds(qp: &QpProblem, c: usize) -> (f64, f64) {
    let m = qp.m();
    if c < m {
        (qp.lb[c], qp.ub[c])
    } else {
        (qp.xlb[c - m], qp.xub[c - m])
    }
}

/// True for the lower side (`a'x >= lo`) of a constraint.
#[inline]
fn is_lower(id: usize) -> bool {
    id.is_multiple_of(2)
}

/// The bound of side `id` (`lo` or `hi`).
#[inline]
fn bounds_side(qp: &QpProblem, id: usize) -> f64 {
    let (lo, hi) = bounds(qp, id / 2);
    if is_lower(id) {
        lo
    } else {
        hi
    }
}

#[inline]
fn is_equality(qp: &QpProblem, c: usize) -> bool {
    let (lo, hi) = bounds(qp, c);
    lo == hi
}

/// Right-hand side `b` of the one-sided constraint `n'x >= b` of `id`.
#[inline]
fn rhs(qp: &QpProblem, id: usize) -> f64 {
    let (lo, hi) = bounds(qp, id / 2);
    if is_lower(id) {
        lo
    } else {
        -hi
    }
}

/// One attempt (hot or cold) on one problem.
pub(crate) struct Engine<'a> {
    qp: &'a QpProblem,
    settings: &'a ActiveSetSettings,
    f: &'a mut ActiveFactor,
    ws: &'a mut Workspace,
    /// Active-set changes (adds and drops) so far, the iteration count limited by the settings.
    pub(crate) changes: usize,
}

impl<'a> Engine<'a> {
    pub(crate) fn new(
        qp: &'a QpProblem,
        settings: &'a ActiveSetSettings,
        f: &'a mut ActiveFactor,
        ws: &'a mut Workspace,
    ) -> Self {
        Self { qp, settings, f, ws, changes: 0 }
    }

    fn count(&self) -> usize {
        self.ws.m + self.ws.n
    }

    /// Value of `a_c' x` (or `x_j`) at the current iterate.
    #[inline]
    fn value(&self, c: usize) -> f64 {
        if c < self.ws.m {
            self.ws.ax[c]
        } else {
            self.ws.x[c - self.ws.m]
        }
    }

    /// Loads the normal of `id` (rows only) into `ws.normal`.
    fn load_normal(&mut self, id: usize) {
        let c = id / 2;
        if c < self.ws.m {
            let sign = if is_lower(id) { 1.0 } else { -1.0 };
            for (j, v) in self.ws.normal.iter_mut().enumerate() {
                *v = sign * self.qp.a[(c, j)];
            }
        }
    }

    /// `ws.d = J' n_id`, the normal loaded by [`Self::load_normal`].
    fn project_normal(&mut self, id: usize) {
        let (c, m) = (id / 2, self.ws.m);
        if c < m {
            self.f.jt_times(&self.ws.normal, &mut self.ws.d);
        } else {
            let sign = if is_lower(id) { 1.0 } else { -1.0 };
            self.f.jt_unit(c - m, sign, &mut self.ws.d);
        }
    }

    /// Slack `n_id' x - b_id` at the current `x`, computed afresh (normal loaded).
    fn slack(&self, id: usize) -> f64 {
        let (c, m) = (id / 2, self.ws.m);
        let nx = if c < m {
            dot(&self.ws.normal, self.ws.x.as_slice())
        } else if is_lower(id) {
            self.ws.x[c - m]
        } else {
            -self.ws.x[c - m]
        };
        nx - rhs(self.qp, id)
    }

    /// Squared norms `(|d[q..]|^2, |d|^2)` and whether `d[q..]` is negligible.
    fn dependence(&self) -> (f64, bool) {
        let q = self.f.q();
        let tail: f64 = self.ws.d[q..].iter().map(|v| v * v).sum();
        let all: f64 = tail + self.ws.d[..q].iter().map(|v| v * v).sum::<f64>();
        (tail, tail.is_nan() || tail <= DEPENDENCE_TOL * DEPENDENCE_TOL * all)
    }

    /// Enters `id` into the factorisation without a step; false (and nothing done) if its normal
    /// depends on the active ones.
    fn enter(&mut self, id: usize) -> bool {
        self.load_normal(id);
        self.project_normal(id);
        if self.dependence().1 {
            return false;
        }
        self.f.add(id, 0.0, &mut self.ws.d);
        self.ws.active[id / 2] = true;
        true
    }

    /// Starts from the equalities, then (hot start) the still meaningful constraints of `warm`,
    /// and re-solves that active set. False when the iteration budget ran out while pruning.
    pub(crate) fn start(&mut self, j0: &[f64], warm: Option<&[usize]>) -> bool {
        self.f.reset(j0);
        self.ws.active.iter_mut().for_each(|a| *a = false);
        self.ws.ignored.iter_mut().for_each(|a| *a = false);
        for c in 0..self.count() {
            if is_equality(self.qp, c) {
                self.enter(2 * c);
            }
        }
        for &id in warm.unwrap_or(&[]) {
            let c = id / 2;
            if c >= self.count() || self.ws.active[c] || is_equality(self.qp, c) || !rhs(self.qp, id).is_finite() {
                continue;
            }
            if self.f.q() == self.ws.n {
                break;
            }
            self.enter(id);
        }
        self.resolve()
    }

    /// Recomputes `x` and the multipliers from the active set alone,
    /// `x = J1 R^-T b - J2 J2' g`, `u = R^-1 (R^-T b + J1' g)`, dropping inequalities whose
    /// multiplier is negative (one at a time, most negative first). Refreshes `A x`.
    fn resolve(&mut self) -> bool {
        loop {
            let q = self.f.q();
            self.f.jt_times(self.qp.g.as_slice(), &mut self.ws.w);
            for k in 0..q {
                self.ws.rhs[k] = rhs(self.qp, self.f.ids[k]);
            }
            self.f.solve_rt(&self.ws.rhs, &mut self.ws.v);
            for k in 0..q {
                self.ws.d[k] = self.ws.v[k] + self.ws.w[k];
            }
            self.f.solve_r(&self.ws.d, &mut self.ws.r);
            let scale = 1.0 + self.ws.r[..q].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let mut worst = None;
            let mut worst_u = -DUAL_TOL * scale;
            for k in 0..q {
                if self.ws.r[k] < worst_u && !is_equality(self.qp, self.f.ids[k] / 2) {
                    worst = Some(k);
                    worst_u = self.ws.r[k];
                }
            }
            if let Some(k) = worst {
                if self.changes >= self.settings.max_iterations {
                    return false;
                }
                self.changes += 1;
                self.ws.active[self.f.ids[k] / 2] = false;
                self.f.drop(k);
                continue;
            }
            for k in 0..q {
                let eq = is_equality(self.qp, self.f.ids[k] / 2);
                self.f.u[k] = if eq { self.ws.r[k] } else { self.ws.r[k].max(0.0) };
            }
            let x = self.ws.x.as_mut_slice();
            x.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..self.ws.n {
                let coef = if k < q { self.ws.v[k] } else { -self.ws.w[k] };
                for (xi, ji) in x.iter_mut().zip(self.f.col(k)) {
                    *xi += coef * ji;
                }
            }
            self.refresh_ax();
            return true;
        }
    }

    fn refresh_ax(&mut self) {
        self.ws.ax.gemv(1.0, &self.qp.a, &self.ws.x, 0.0);
    }

    /// `|a_c|' |x|`, the rounding scale of `a_c' x`.
    fn abs_value(&self, c: usize) -> f64 {
        let m = self.ws.m;
        if c < m {
            let a = &self.qp.a;
            (0..self.ws.n).map(|j| (a[(c, j)] * self.ws.x[j]).abs()).sum()
        } else {
            self.ws.x[c - m].abs()
        }
    }

    /// Accepted violation of a side with bound `b` and rounding scale `s`:
    /// `feasibility_tol (1 + max(|b|, s))`. The iteration uses `s = 0`, which is never looser.
    #[inline]
    fn threshold(&self, b: f64, s: f64) -> f64 {
        self.settings.feasibility_tol * (1.0 + b.abs().max(s))
    }

    /// `|a_c|`, cached for the solve.
    fn norm(&mut self, c: usize) -> f64 {
        if self.ws.norm2[c] < 0.0 {
            let a = &self.qp.a;
            self.ws.norm2[c] = (0..self.ws.n).map(|j| a[(c, j)] * a[(c, j)]).sum::<f64>().sqrt();
        }
        self.ws.norm2[c].max(f64::MIN_POSITIVE)
    }

    /// The inactive side violated the most (distance in `x`), with its (negative) slack.
    fn most_violated(&mut self) -> Option<(usize, f64)> {
        let (m, tol) = (self.ws.m, self.settings.feasibility_tol);
        let mut best = None;
        let mut best_score = 0.0;
        let sides = |lo: f64, hi: f64, val: f64| [(0, lo - val, lo), (1, val - hi, hi)];
        for c in 0..m {
            if self.ws.active[c] {
                continue;
            }
            for (side, viol, b) in sides(self.qp.lb[c], self.qp.ub[c], self.ws.ax[c]) {
                // `viol > tol (1 + |b|)` is false for infinite `b` (and `viol = -inf`).
                if viol > tol * (1.0 + b.abs()) && !self.ws.ignored[2 * c + side] {
                    let score = viol / self.norm(c);
                    if score > best_score {
                        best_score = score;
                        best = Some((2 * c + side, -viol));
                    }
                }
            }
        }
        for j in 0..self.ws.n {
            let c = m + j;
            if self.ws.active[c] {
                continue;
            }
            for (side, viol, b) in sides(self.qp.xlb[j], self.qp.xub[j], self.ws.x[j]) {
                if viol > tol * (1.0 + b.abs()) && viol > best_score && !self.ws.ignored[2 * c + side] {
                    best_score = viol;
                    best = Some((2 * c + side, -viol));
                }
            }
        }
        best
    }

    /// Largest violation of any constraint relative to its threshold, active constraints off
    /// their bound (either way) included.
    pub(crate) fn worst_violation_ratio(&self) -> f64 {
        let mut worst: f64 = 0.0;
        for &id in &self.f.ids {
            let c = id / 2;
            let gap = (self.value(c) - bounds_side(self.qp, id)).abs();
            worst = worst.max(gap / self.threshold(bounds_side(self.qp, id), self.abs_value(c)));
        }
        for c in 0..self.count() {
            let (lo, hi) = bounds(self.qp, c);
            let val = self.value(c);
            if lo - val > 0.0 || val - hi > 0.0 {
                let s = self.abs_value(c);
                for (viol, b) in [(lo - val, lo), (val - hi, hi)] {
                    if b.is_finite() {
                        worst = worst.max(viol / self.threshold(b, s));
                    }
                }
            }
        }
        worst
    }

    /// Iterates from the current `S`-pair until no constraint is violated, then re-solves the final
    /// active set (removing the drift of the incremental updates) and checks again.
    pub(crate) fn run(&mut self) -> QpStatus {
        let mut resolved = false;
        loop {
            match self.most_violated() {
                None if resolved => return QpStatus::Solved,
                None => {
                    if !self.resolve() {
                        return QpStatus::IterationLimit;
                    }
                    resolved = true;
                }
                Some((id, slack)) => {
                    if let Err(status) = self.add_violated(id, slack) {
                        return status;
                    }
                    self.refresh_ax();
                    resolved = false;
                }
            }
        }
    }

    /// Steps 2 of Goldfarb-Idnani for the violated side `id`: partial steps drop blocking
    /// constraints, the full step makes `id` active.
    fn add_violated(&mut self, id: usize, mut slack: f64) -> Result<(), QpStatus> {
        self.load_normal(id);
        let mut u_new = 0.0;
        loop {
            if self.changes >= self.settings.max_iterations {
                return Err(QpStatus::IterationLimit);
            }
            self.changes += 1;
            self.project_normal(id);
            let q = self.f.q();
            let (tail, dependent) = self.dependence();
            self.f.solve_r(&self.ws.d, &mut self.ws.r);
            let mut t1 = f64::INFINITY;
            let mut block = None;
            for k in 0..q {
                let rk = self.ws.r[k];
                if rk > 0.0 && !is_equality(self.qp, self.f.ids[k] / 2) {
                    let t = self.f.u[k] / rk;
                    if t < t1 {
                        t1 = t;
                        block = Some(k);
                    }
                }
            }
            if !(slack.is_finite() && tail.is_finite()) {
                return Err(QpStatus::NumericalFailure);
            }
            let t2 = if dependent { f64::INFINITY } else { (-slack / tail).max(0.0) };
            let t = t1.min(t2);
            if t.is_infinite() {
                // Dependent and unblocked: infeasible, unless the violation is rounding of `a'x`.
                let c = id / 2;
                if -slack <= self.threshold(bounds_side(self.qp, id), self.abs_value(c)) {
                    self.ws.ignored[id] = true;
                    return if u_new == 0.0 || self.resolve() { Ok(()) } else { Err(QpStatus::IterationLimit) };
                }
                return Err(QpStatus::Infeasible);
            }
            if !dependent {
                self.f.null_space_step(&self.ws.d, &mut self.ws.z);
                for (xi, zi) in self.ws.x.iter_mut().zip(&self.ws.z) {
                    *xi += t * zi;
                }
            }
            for k in 0..q {
                self.f.u[k] -= t * self.ws.r[k];
            }
            u_new += t;
            match block {
                Some(k) if t1 < t2 => {
                    self.ws.active[self.f.ids[k] / 2] = false;
                    self.f.drop(k);
                    slack = self.slack(id);
                }
                _ => {
                    self.f.add(id, u_new, &mut self.ws.d);
                    self.ws.active[id / 2] = true;
                    return Ok(());
                }
            }
        }
    }

    /// Writes `x`, the multipliers (convention `H x + g + A'y + z = 0`) and the objective into
    /// `out`; returns the scaled stationarity residual.
    pub(crate) fn write(&mut self, out: &mut QpSolution) -> f64 {
        let (n, m) = (self.ws.n, self.ws.m);
        out.x.copy_from(&self.ws.x);
        out.y.fill(0.0);
        out.z.fill(0.0);
        for (&id, &u) in self.f.ids.iter().zip(&self.f.u) {
            let c = id / 2;
            let mult = if is_lower(id) { -u } else { u };
            if c < m {
                out.y[c] = mult;
            } else {
                out.z[c - m] = mult;
            }
        }
        let qp = self.qp;
        self.ws.hx.gemv(1.0, &qp.h, &self.ws.x, 0.0);
        // A'y over the active rows (y is zero elsewhere).
        self.ws.aty.fill(0.0);
        for &id in &self.f.ids {
            let c = id / 2;
            if c < m {
                let yc = out.y[c];
                for (j, v) in self.ws.aty.iter_mut().enumerate() {
                    *v += yc * qp.a[(c, j)];
                }
            }
        }
        out.objective = 0.5 * self.ws.x.dot(&self.ws.hx) + qp.g.dot(&self.ws.x);
        let mut res: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for j in 0..n {
            let (hx, g, aty, z) = (self.ws.hx[j], qp.g[j], self.ws.aty[j], out.z[j]);
            res = res.max((hx + g + aty + z).abs());
            scale = scale.max(hx.abs()).max(g.abs()).max(aty.abs()).max(z.abs());
        }
        res / (1.0 + scale)
    }

    /// True when `x` and the multipliers are finite.
    pub(crate) fn finite(&self) -> bool {
        self.ws.x.iter().all(|v| v.is_finite()) && self.f.u.iter().all(|v| v.is_finite())
    }
}
