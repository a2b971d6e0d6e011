//! The QP interface between the NMPC formulation and its solvers.
//!
//! Every real-time iteration (eq. 22) hands one dense problem
//!
//! ```text
//! min 1/2 x'Hx + g'x   s.t.   lb <= A x <= ub,   xlb <= x <= xub
//! ```
//!
//! to a [`QpSolver`]. Bounds may be infinite. The problem keeps its dimensions between iterations
//! and is updated in place; `hessian_version` changes whenever `h` does, so that a backend may keep
//! a factorisation of `H` across iterations.

pub mod active_set;
mod clarabel_backend;
mod clarabel_sparse;
pub mod kkt;

pub use clarabel_backend::ClarabelSolver;
pub use clarabel_sparse::ClarabelSparseSolver;

use nalgebra::{DMatrix, DVector};

/// A dense QP of fixed size, updated in place between iterations.
#[derive(Debug, Clone)]
pub struct QpProblem {
    /// Symmetric positive (semi)definite Hessian, `n x n`.
    pub h: DMatrix<f64>,
    /// Linear cost term, `n`.
    pub g: DVector<f64>,
    /// Constraint matrix, `m x n`.
    pub a: DMatrix<f64>,
    /// Lower and upper bounds of `A x`, `m` each (`-inf`/`+inf` allowed; `lb == ub` is an equality).
    pub lb: DVector<f64>,
    pub ub: DVector<f64>,
    /// Bounds on `x`, `n` each (`-inf`/`+inf` allowed).
    pub xlb: DVector<f64>,
    pub xub: DVector<f64>,
    /// Incremented by the caller whenever `h` changes.
    pub hessian_version: u64,
}

impl QpProblem {
    /// A problem with `n` variables and `m` general rows, all unconstrained.
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            h: DMatrix::identity(n, n),
            g: DVector::zeros(n),
            a: DMatrix::zeros(m, n),
            lb: DVector::from_element(m, f64::NEG_INFINITY),
            ub: DVector::from_element(m, f64::INFINITY),
            xlb: DVector::from_element(n, f64::NEG_INFINITY),
            xub: DVector::from_element(n, f64::INFINITY),
            hessian_version: 0,
        }
    }

    pub fn n(&self) -> usize {
        self.g.len()
    }

    pub fn m(&self) -> usize {
        self.lb.len()
    }

    /// `1/2 x'Hx + g'x`.
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        0.5 * x.dot(&(&self.h * x)) + self.g.dot(x)
    }

    /// Largest violation of any row or bound at `x` (0 when feasible).
    pub fn max_violation(&self, x: &DVector<f64>) -> f64 {
        let ax = &self.a * x;
        let mut worst: f64 = 0.0;
        for i in 0..self.m() {
            worst = worst.max(self.lb[i] - ax[i]).max(ax[i] - self.ub[i]);
        }
        for j in 0..self.n() {
            worst = worst.max(self.xlb[j] - x[j]).max(x[j] - self.xub[j]);
        }
        worst
    }
}

/// Size of the problem an interior-point backend factors, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QpSizes {
    pub variables: usize,
    /// Equality rows (the dynamics of the sparse form).
    pub equality_rows: usize,
    /// Finite sides of rows and bounds (one nonnegative cone row each).
    pub inequality_rows: usize,
    /// Stored entries of the upper triangle of `P` and of `A`.
    pub p_nnz: usize,
    pub a_nnz: usize,
    /// Stored entries of the upper triangle of the KKT matrix `[P, A'; A, -W]`, diagonals included.
    pub kkt_nnz: usize,
}

/// The outcome of a solve. Only `Solved` may be applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QpStatus {
    Solved,
    Infeasible,
    IterationLimit,
    NumericalFailure,
    /// No QP was solved: the walk is lost (`wpg::fall`) and the generator no longer plans.
    Skipped,
}

impl QpStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            QpStatus::Solved => "solved",
            QpStatus::Infeasible => "infeasible",
            QpStatus::IterationLimit => "iteration_limit",
            QpStatus::NumericalFailure => "numerical_failure",
            QpStatus::Skipped => "skipped",
        }
    }
}

/// Primal-dual solution, preallocated by the caller and written in place.
///
/// Sign convention of the multipliers: `H x + g + A' y + z = 0`, with `y_i > 0` where the upper
/// bound of row `i` is active and `y_i < 0` where its lower bound is; likewise `z` for the bounds of `x`.
#[derive(Debug, Clone)]
pub struct QpSolution {
    pub x: DVector<f64>,
    pub y: DVector<f64>,
    pub z: DVector<f64>,
    pub status: QpStatus,
    /// Solver iterations (interior-point iterations, or active-set changes).
    pub iterations: usize,
    pub objective: f64,
}

impl QpSolution {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            x: DVector::zeros(n),
            y: DVector::zeros(m),
            z: DVector::zeros(n),
            status: QpStatus::NumericalFailure,
            iterations: 0,
            objective: f64::NAN,
        }
    }
}

/// A QP backend. Implementations keep whatever they need between calls (workspace, warm start).
pub trait QpSolver: Send {
    /// Short name used in logs and reports ("clarabel", "active_set").
    fn name(&self) -> &'static str;

    /// Solves `qp`, writing the result into `out` and returning its status.
    /// Must never panic on finite input; a non-finite input is a `NumericalFailure`.
    fn solve(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus;

    /// Forgets any warm start (after a reset of the controller).
    fn reset(&mut self) {}

    /// The active constraints of the last solved problem and its size `(n, m)`, for a backend
    /// that has them (ids as [`QpSolver::seed_active_set`] takes them).
    fn active_set(&self) -> Option<(&[usize], (usize, usize))> {
        None
    }

    /// Starts the next solve of a problem of size `to` from another problem's active set `ids`
    /// (of size `from`, ids `2 c + side`, `c` a row below `m`, else the bound of variable
    /// `c - m`): rows keep their index, bounds follow their variable. For a problem that extends
    /// the other one (its first rows and variables the same), such as the recovery QP.
    fn seed_active_set(&mut self, _ids: &[usize], _from: (usize, usize), _to: (usize, usize)) {}
}

/// True when every entry of the problem data is finite (bounds may be infinite, not NaN).
pub fn data_is_valid(qp: &QpProblem) -> bool {
    qp.h.iter().all(|v| v.is_finite())
        && qp.g.iter().all(|v| v.is_finite())
        && qp.a.iter().all(|v| v.is_finite())
        && qp.lb.iter().chain(qp.ub.iter()).chain(qp.xlb.iter()).chain(qp.xub.iter()).all(|v| !v.is_nan())
}
