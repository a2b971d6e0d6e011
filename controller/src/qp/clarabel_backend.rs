//! [`QpSolver`] backed by Clarabel (interior point, sparse LDL).
//!
//! Each finite side of a row or bound becomes one row of a nonnegative cone: `a_i x <= ub_i` as
//! `a_i x + s = ub_i`, `a_i x >= lb_i` as `-a_i x + s = -lb_i`. The set of sides only grows (a side
//! that turns infinite is kept as the trivial `0 <= 1`), so after the first iterations every solve
//! is an in-place data update of a fixed pattern (structural zeros kept, `presolve` and
//! `input_sparse_dropzeros` off, as Clarabel's updates require).

use super::{data_is_valid, QpProblem, QpSizes, QpSolution, QpSolver, QpStatus};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Bounds at or beyond this magnitude are treated as infinite.
pub const INFINITE_BOUND: f64 = 1e6;

/// One cone row: which constraint (`row < m` a general row, else the bound of `x[row - m]`) and side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Side {
    pub(super) row: usize,
    pub(super) upper: bool,
}

impl Side {
    /// Its right-hand side in `a' x <= b` form: `ub`, or `-lb` for a lower side (1, a placeholder,
    /// if that side is infinite in this QP).
    pub(super) fn rhs(&self, qp: &QpProblem) -> f64 {
        let m = qp.m();
        let (lo, hi) = if self.row < m {
            (qp.lb[self.row], qp.ub[self.row])
        } else {
            (qp.xlb[self.row - m], qp.xub[self.row - m])
        };
        match (self.upper, finite(hi), finite(lo)) {
            (true, true, _) => hi,
            (false, _, true) => -lo,
            _ => 1.0,
        }
    }
}

/// Runs `inner` when `qp` is valid, `out` has its sizes and `ok` holds, and records the status in
/// `out`; a panic inside Clarabel becomes `NumericalFailure` with `true` (rebuild the solver).
pub(super) fn guarded_solve(
    qp: &QpProblem,
    out: &mut QpSolution,
    ok: bool,
    inner: impl FnOnce(&mut QpSolution) -> QpStatus,
) -> (QpStatus, bool) {
    let sizes = out.x.len() == qp.n() && out.y.len() == qp.m() && out.z.len() == qp.n();
    let (status, panicked) = if !ok || !sizes || !data_is_valid(qp) {
        (QpStatus::NumericalFailure, false)
    } else {
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| inner(&mut *out))) {
            Ok(s) => (s, false),
            Err(_) => (QpStatus::NumericalFailure, true),
        }
    };
    out.status = status;
    (status, panicked)
}

/// Marks in `present` the finite sides of `qp`'s rows (then of its variable bounds) and, if one
/// is new, rebuilds `sides` from it; true if so. The pattern only grows.
pub(super) fn grow_sides(qp: &QpProblem, present: &mut [(bool, bool)], sides: &mut Vec<Side>) -> bool {
    let m = qp.m();
    let mut changed = false;
    for (r, p) in present.iter_mut().enumerate() {
        let (lo, hi) = if r < m { (qp.lb[r], qp.ub[r]) } else { (qp.xlb[r - m], qp.xub[r - m]) };
        changed |= finite(hi) && !p.0;
        changed |= finite(lo) && !p.1;
        p.0 |= finite(hi);
        p.1 |= finite(lo);
    }
    if changed {
        sides.clear();
        for (row, p) in present.iter().enumerate() {
            if p.0 {
                sides.push(Side { row, upper: true });
            }
            if p.1 {
                sides.push(Side { row, upper: false });
            }
        }
    }
    changed
}

pub struct ClarabelSolver {
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    dims: (usize, usize),
    /// `(upper, lower)` present in the pattern, per general row then per variable.
    present: Vec<(bool, bool)>,
    sides: Vec<Side>,
    p_vals: Vec<f64>,
    a_vals: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

impl Default for ClarabelSolver {
    fn default() -> Self {
        Self::new()
    }
}

fn finite(v: f64) -> bool {
    v.is_finite() && v.abs() < INFINITE_BOUND
}

/// The settings both Clarabel backends use: no output, no presolve, the sparsity pattern kept
/// (zeros included, so that it never changes), at most 400 iterations, gap and feasibility
/// tolerances `tol`.
pub(super) fn settings(tol: f64) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(400)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(tol.min(1e-6))
        .build()
        .expect("valid Clarabel settings")
}

impl ClarabelSolver {
    /// Clarabel's default tolerances (duality gap 1e-8).
    pub fn new() -> Self {
        Self::with_tolerance(1e-8)
    }

    /// Gap and feasibility tolerances `tol` (e.g. 1e-12 for a reference solution in tests).
    pub fn with_tolerance(tol: f64) -> Self {
        let settings = settings(tol);
        Self {
            settings,
            solver: None,
            dims: (0, 0),
            present: vec![],
            sides: vec![],
            p_vals: vec![],
            a_vals: vec![],
            q: vec![],
            b: vec![],
        }
    }

    /// Sizes of the current pattern (`None` before the first solve).
    pub fn sizes(&self) -> Option<QpSizes> {
        self.solver.as_ref()?;
        let n = self.dims.0;
        let (p_nnz, a_nnz) = (self.p_vals.len(), self.a_vals.len());
        let rows = self.sides.len();
        Some(QpSizes {
            variables: n,
            equality_rows: 0,
            inequality_rows: rows,
            p_nnz,
            a_nnz,
            kkt_nnz: p_nnz + a_nnz + rows,
        })
    }

    /// Adds the sides `qp` needs to the pattern; true if the pattern changed.
    fn grow_pattern(&mut self, qp: &QpProblem) -> bool {
        let (n, m) = (qp.n(), qp.m());
        if self.dims != (n, m) {
            self.dims = (n, m);
            self.present = vec![(false, false); m + n];
            self.sides.clear();
            self.solver = None;
        }
        grow_sides(qp, &mut self.present, &mut self.sides)
    }

    /// Column-major values of the fixed patterns: `P` upper triangle dense; `A` dense over the
    /// sides of general rows and one entry per bound side.
    fn fill(&mut self, qp: &QpProblem) {
        let (n, m) = (qp.n(), qp.m());
        self.p_vals.clear();
        for j in 0..n {
            for i in 0..=j {
                self.p_vals.push(0.5 * (qp.h[(i, j)] + qp.h[(j, i)]));
            }
        }
        self.a_vals.clear();
        for j in 0..n {
            for s in &self.sides {
                let (lo, hi) =
                    if s.row < m { (qp.lb[s.row], qp.ub[s.row]) } else { (qp.xlb[s.row - m], qp.xub[s.row - m]) };
                let active = if s.upper { finite(hi) } else { finite(lo) };
                let sign = if s.upper { 1.0 } else { -1.0 };
                if s.row < m {
                    self.a_vals.push(if active { sign * qp.a[(s.row, j)] } else { 0.0 });
                } else if s.row - m == j {
                    self.a_vals.push(if active { sign } else { 0.0 });
                }
            }
        }
        self.q.clear();
        self.q.extend(qp.g.iter());
        self.b.clear();
        self.b.extend(self.sides.iter().map(|s| s.rhs(qp)));
    }

    fn build(&mut self, n: usize, m: usize) -> Option<DefaultSolver<f64>> {
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            rowval.extend(0..=j);
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, self.p_vals.clone());
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for (k, s) in self.sides.iter().enumerate() {
                if s.row < m || s.row - m == j {
                    rowval.push(k);
                }
            }
            colptr.push(rowval.len());
        }
        let rows = self.sides.len();
        let a = CscMatrix::new(rows, n, colptr, rowval, self.a_vals.clone());
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, self.settings.clone()).ok()
    }

    fn solve_inner(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let (n, m) = (qp.n(), qp.m());
        if self.grow_pattern(qp) {
            self.solver = None;
        }
        self.fill(qp);
        if self.solver.is_some() {
            let s = self.solver.as_mut().expect("built");
            let ok = s.update_P(&self.p_vals).is_ok()
                && s.update_A(&self.a_vals).is_ok()
                && s.update_q(&self.q).is_ok()
                && s.update_b(&self.b).is_ok();
            if !ok {
                self.solver = None;
            }
        }
        if self.solver.is_none() {
            self.solver = self.build(n, m);
        }
        let Some(s) = self.solver.as_mut() else {
            return QpStatus::NumericalFailure;
        };
        s.solve();
        let sol = &s.solution;
        out.iterations = sol.iterations as usize;
        unpack(qp, &self.sides, sol.status, &sol.x, &sol.z, out)
    }
}

/// Clarabel's answer in `out`: the status, `x` (its first `qp.n()` entries) and the multipliers
/// of `sides` from `z` (the cone's last `sides.len()` entries), a `Solved` one checked against `qp`.
pub(super) fn unpack(
    qp: &QpProblem,
    sides: &[Side],
    status: SolverStatus,
    x: &[f64],
    z: &[f64],
    out: &mut QpSolution,
) -> QpStatus {
    let (n, m) = (qp.n(), qp.m());
    let status = match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpStatus::Infeasible,
        SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::IterationLimit,
        _ => QpStatus::NumericalFailure,
    };
    if x.len() < n || x[..n].iter().any(|v| !v.is_finite()) || z.len() < sides.len() {
        return if status == QpStatus::Solved { QpStatus::NumericalFailure } else { status };
    }
    out.x.copy_from_slice(&x[..n]);
    out.y.fill(0.0);
    out.z.fill(0.0);
    let z = &z[z.len() - sides.len()..];
    for (side, &zk) in sides.iter().zip(z) {
        let v = if side.upper { zk } else { -zk };
        if side.row < m {
            out.y[side.row] += v;
        } else {
            out.z[side.row - m] += v;
        }
    }
    out.objective = qp.objective(&out.x);
    if status == QpStatus::Solved && qp.max_violation(&out.x) > 1e-6 {
        return QpStatus::NumericalFailure;
    }
    status
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let (status, panicked) = guarded_solve(qp, out, true, |out| self.solve_inner(qp, out));
        if panicked {
            self.solver = None;
        }
        status
    }

    fn reset(&mut self) {
        self.solver = None;
        self.dims = (0, 0);
    }
}
