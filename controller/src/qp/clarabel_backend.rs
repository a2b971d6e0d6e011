//! [`QpSolver`] backed by Clarabel (interior point, sparse LDL).
//!
//! The two-sided rows become two blocks of a nonnegative cone, `[A; -A; I; -I] x <= [ub; -lb; xub; -xlb]`.
//! The sparsity pattern is dense and stored once (structural zeros kept), so that every later solve
//! is an in-place data update (`presolve` and `input_sparse_dropzeros` are off, as updates require).

use super::{data_is_valid, QpProblem, QpSolution, QpSolver, QpStatus};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Bounds at or beyond this magnitude are treated as infinite.
pub const INFINITE_BOUND: f64 = 1e6;

pub struct ClarabelSolver {
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    dims: (usize, usize),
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

impl ClarabelSolver {
    pub fn new() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(200)
            .build()
            .expect("valid Clarabel settings");
        Self { settings, solver: None, dims: (0, 0), p_vals: vec![], a_vals: vec![], q: vec![], b: vec![] }
    }

    /// Copies the problem into the column-major value arrays of the fixed patterns. A side of a
    /// row (or bound) that is infinite becomes the trivial `0 <= 1`, which keeps the pattern and
    /// the scaling of the interior-point iterates.
    fn fill(&mut self, qp: &QpProblem) {
        let (n, m) = (qp.n(), qp.m());
        self.p_vals.clear();
        for j in 0..n {
            for i in 0..=j {
                self.p_vals.push(0.5 * (qp.h[(i, j)] + qp.h[(j, i)]));
            }
        }
        let finite = |v: f64| v.is_finite() && v.abs() < INFINITE_BOUND;
        self.a_vals.clear();
        for j in 0..n {
            for i in 0..m {
                self.a_vals.push(if finite(qp.ub[i]) { qp.a[(i, j)] } else { 0.0 });
            }
            for i in 0..m {
                self.a_vals.push(if finite(qp.lb[i]) { -qp.a[(i, j)] } else { 0.0 });
            }
            self.a_vals.push(if finite(qp.xub[j]) { 1.0 } else { 0.0 });
            self.a_vals.push(if finite(qp.xlb[j]) { -1.0 } else { 0.0 });
        }
        self.q.clear();
        self.q.extend(qp.g.iter());
        let side = |v: f64, sign: f64| if finite(v) { sign * v } else { 1.0 };
        self.b.clear();
        self.b.extend(qp.ub.iter().map(|&v| side(v, 1.0)));
        self.b.extend(qp.lb.iter().map(|&v| side(v, -1.0)));
        self.b.extend(qp.xub.iter().map(|&v| side(v, 1.0)));
        self.b.extend(qp.xlb.iter().map(|&v| side(v, -1.0)));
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
        let rows = 2 * m + 2 * n;
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            rowval.extend(0..2 * m);
            rowval.push(2 * m + j);
            rowval.push(2 * m + n + j);
            colptr.push(rowval.len());
        }
        // Column j holds rows 0..2m, then 2m+j and 2m+n+j: already sorted.
        let a = CscMatrix::new(rows, n, colptr, rowval, self.a_vals.clone());
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, self.settings.clone()).ok()
    }

    fn solve_inner(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let (n, m) = (qp.n(), qp.m());
        self.fill(qp);
        let reuse = self.dims == (n, m) && self.solver.is_some();
        if reuse {
            let s = self.solver.as_mut().expect("checked above");
            let ok = s.update_P(&self.p_vals).is_ok()
                && s.update_A(&self.a_vals).is_ok()
                && s.update_q(&self.q).is_ok()
                && s.update_b(&self.b).is_ok();
            if !ok {
                self.solver = None;
            }
        }
        if self.solver.is_none() || self.dims != (n, m) {
            self.solver = self.build(n, m);
            self.dims = (n, m);
        }
        let Some(s) = self.solver.as_mut() else {
            return QpStatus::NumericalFailure;
        };
        s.solve();
        let sol = &s.solution;
        out.iterations = sol.iterations as usize;
        let status = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpStatus::Infeasible,
            SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::IterationLimit,
            _ => QpStatus::NumericalFailure,
        };
        if sol.x.len() != n || sol.x.iter().any(|v| !v.is_finite()) {
            return if status == QpStatus::Solved { QpStatus::NumericalFailure } else { status };
        }
        for j in 0..n {
            out.x[j] = sol.x[j];
            out.z[j] = sol.z[2 * m + j] - sol.z[2 * m + n + j];
        }
        for i in 0..m {
            out.y[i] = sol.z[i] - sol.z[m + i];
        }
        out.objective = qp.objective(&out.x);
        if status == QpStatus::Solved && qp.max_violation(&out.x) > 1e-6 {
            return QpStatus::NumericalFailure;
        }
        status
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let status = if !data_is_valid(qp) || out.x.len() != qp.n() || out.y.len() != qp.m() {
            QpStatus::NumericalFailure
        } else {
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.solve_inner(qp, out))) {
                Ok(s) => s,
                Err(_) => {
                    self.solver = None;
                    QpStatus::NumericalFailure
                }
            }
        };
        out.status = status;
        status
    }

    fn reset(&mut self) {
        self.solver = None;
    }
}
