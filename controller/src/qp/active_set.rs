//! Dense warm-started active-set QP solver (issue 3): the dual method of Goldfarb and Idnani
//! (Math. Programming 27, 1983) in its `J = L^-T Q` form: adding a constraint updates `J` and `R`
//! by one Householder reflection, dropping one by Givens rotations (`O(n^2)` each).
//!
//! Factors of `H` are cached across solves: keyed on `hessian_version` (with the diagonal of `H` as
//! a cheap guard), and, since the NMPC's Hessian cycles with the support schedule, up to
//! 16 earlier Hessians are found again by content instead of being refactorised. Each solve starts from the equality-constrained minimiser;
//! with warm start on, the active inequalities of the previous solve are entered too (a hot
//! start: that active set is re-solved and inequalities with negative multipliers are dropped), and
//! a hot start that does not end in `Solved` is repeated cold. Every `Solved` is checked afterwards:
//! primal feasibility within `feasibility_tol` (scaled) and stationarity within `stationarity_tol`,
//! else `NumericalFailure`. After the first solve of a given size, `solve` does not allocate.

mod cholesky;
mod dual;
mod factor;
mod settings;

pub use settings::{ActiveSetSettings, ActiveSetSettingsError};

use super::{QpProblem, QpSolution, QpSolver, QpStatus};
use cholesky::HessianCache;
use dual::{bounds, Engine, Workspace};
use factor::ActiveFactor;

/// The dual active-set solver. See the [module documentation](self).
#[derive(Debug)]
pub struct ActiveSetSolver {
    settings: ActiveSetSettings,
    hessian: HessianCache,
    factor: ActiveFactor,
    ws: Workspace,
    /// Active constraint ids of the last `Solved` problem, and its size.
    warm: Vec<usize>,
    warm_dims: (usize, usize),
    last_changes: usize,
    last_hot: bool,
}

impl Default for ActiveSetSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl ActiveSetSolver {
    /// A solver with [`ActiveSetSettings::default`].
    pub fn new() -> Self {
        Self {
            settings: ActiveSetSettings::default(),
            hessian: HessianCache::default(),
            factor: ActiveFactor::default(),
            ws: Workspace::new(),
            warm: Vec::new(),
            warm_dims: (0, 0),
            last_changes: 0,
            last_hot: false,
        }
    }

    /// A solver with the given settings, if they are valid.
    pub fn with_settings(settings: ActiveSetSettings) -> Result<Self, ActiveSetSettingsError> {
        settings.validate()?;
        Ok(Self { settings, ..Self::new() })
    }

    pub fn settings(&self) -> &ActiveSetSettings {
        &self.settings
    }

    /// Turns the hot start from the previous active set on or off.
    pub fn set_warm_start(&mut self, on: bool) {
        self.settings.warm_start = on;
    }

    /// Active-set changes in the last solve, both attempts included: constraints added or dropped
    /// by the iteration, and hot-start constraints dropped for a negative multiplier. (Entering the
    /// previous active set at a hot start is not counted: a hot start that was right costs 0.)
    pub fn last_active_set_changes(&self) -> usize {
        self.last_changes
    }

    /// True when the last solve was `Solved` from the hot start (no cold attempt needed).
    pub fn last_solve_was_hot(&self) -> bool {
        self.last_hot
    }

    /// Number of active constraints (rows and bounds) at the last `Solved` solution.
    pub fn last_active_set_size(&self) -> usize {
        self.warm.len()
    }

    fn dims_ok(qp: &QpProblem, out: &QpSolution) -> bool {
        let (n, m) = (qp.n(), qp.m());
        qp.h.shape() == (n, n)
            && qp.a.shape() == (m, n)
            && qp.ub.len() == m
            && qp.xlb.len() == n
            && qp.xub.len() == n
            && out.x.len() == n
            && out.y.len() == m
            && out.z.len() == n
    }

    /// [`data_is_valid`](super::data_is_valid) on contiguous slices (the same test, several times faster): `H`, `g`, `A`
    /// finite, no bound NaN.
    fn data_valid(qp: &QpProblem) -> bool {
        /// `x * 0` is NaN exactly when `x` is not finite; four sums keep the loop vectorisable.
        fn finite(s: &[f64]) -> bool {
            let mut acc = [0.0f64; 4];
            let chunks = s.chunks_exact(4);
            let tail = chunks.remainder().iter().fold(0.0, |a, v| a + v * 0.0);
            for c in chunks {
                for k in 0..4 {
                    acc[k] += c[k] * 0.0;
                }
            }
            (acc[0] + acc[1] + acc[2] + acc[3] + tail) == 0.0
        }
        finite(qp.h.as_slice())
            && finite(qp.g.as_slice())
            && finite(qp.a.as_slice())
            && [&qp.lb, &qp.ub, &qp.xlb, &qp.xub].iter().all(|v| !v.iter().any(|b| b.is_nan()))
    }

    /// A row or bound that no `x` satisfies on its own (`lo > hi`, `lo = +inf` or `hi = -inf`).
    fn trivially_infeasible(qp: &QpProblem) -> bool {
        (0..qp.m() + qp.n()).any(|c| {
            let (lo, hi) = bounds(qp, c);
            lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY
        })
    }

    /// One attempt from the equalities (and the warm set when `hot`); `Solved` only if verified.
    fn attempt(&mut self, qp: &QpProblem, out: &mut QpSolution, hot: bool) -> QpStatus {
        let mut engine = Engine::new(qp, &self.settings, &mut self.factor, &mut self.ws);
        let warm = if hot { Some(self.warm.as_slice()) } else { None };
        let mut status = if engine.start(self.hessian.j0(), warm) { engine.run() } else { QpStatus::IterationLimit };
        let stationarity = engine.write(out);
        if status == QpStatus::Solved
            && !(engine.finite()
                && engine.worst_violation_ratio() <= 1.0
                && stationarity <= self.settings.stationarity_tol)
        {
            status = QpStatus::NumericalFailure;
        }
        self.last_changes += engine.changes;
        out.iterations += engine.changes;
        status
    }

    fn solve_checked(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        self.last_changes = 0;
        self.last_hot = false;
        out.iterations = 0;
        if !Self::dims_ok(qp, out) || !Self::data_valid(qp) {
            return QpStatus::NumericalFailure;
        }
        let (n, m) = (qp.n(), qp.m());
        if Self::trivially_infeasible(qp) {
            return QpStatus::Infeasible;
        }
        if !self.hessian.update(&qp.h, qp.hessian_version) {
            return QpStatus::NumericalFailure;
        }
        self.ws.resize(n, m);
        self.factor.resize(n);
        if self.warm_dims != (n, m) {
            self.warm = Vec::with_capacity(n);
            self.warm_dims = (n, m);
        }
        self.ws.prepare();
        let hot = self.settings.warm_start && !self.warm.is_empty();
        let mut status = QpStatus::NumericalFailure;
        if hot {
            status = self.attempt(qp, out, true);
            self.last_hot = status == QpStatus::Solved;
        }
        let retry = status != QpStatus::Infeasible || self.settings.cold_retry_infeasible;
        if status != QpStatus::Solved && retry {
            status = self.attempt(qp, out, false);
        }
        if status == QpStatus::Solved {
            self.warm.clear();
            self.warm.extend_from_slice(&self.factor.ids);
        }
        status
    }
}

impl QpSolver for ActiveSetSolver {
    fn name(&self) -> &'static str {
        "active_set"
    }

    fn solve(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.solve_checked(qp, out)));
        let status = result.unwrap_or_else(|_| {
            *self = Self { settings: self.settings.clone(), ..Self::new() };
            QpStatus::NumericalFailure
        });
        out.status = status;
        status
    }

    /// Forgets the warm start and the cached Hessian factor (a reset caller may restart its
    /// `hessian_version` count).
    fn reset(&mut self) {
        self.warm.clear();
        self.hessian.invalidate();
    }

    fn active_set(&self) -> Option<(&[usize], (usize, usize))> {
        (!self.warm.is_empty()).then_some((&self.warm[..], self.warm_dims))
    }

    fn seed_active_set(&mut self, ids: &[usize], (n0, m0): (usize, usize), (n, m): (usize, usize)) {
        self.warm.clear();
        for &id in ids {
            let (c, side) = (id / 2, id % 2);
            let mapped = if c < m0 { (c < m).then_some(c) } else { (c - m0 < n.min(n0)).then_some(m + c - m0) };
            if let Some(c) = mapped {
                self.warm.push(2 * c + side);
            }
        }
        self.warm_dims = (n, m);
    }
}
