//! [`QpSolver`] backed by Clarabel on the states-as-variables form of the condensed QP.
//!
//! The condensed QP (`nmpc/formulation.rs`) eliminates the CoM states, so every CoP row is dense in the
//! jerks and Clarabel's sparse LDL factors a dense matrix. Here the state changes are variables
//! again, `z = [dU, ds_x(0..N), ds_y(0..N)]` with `ds_i = (dc, dc', dc'')` after `i + 1` periods, and
//! the LIPM dynamics (eq. 1-2) are equality rows `ds_i = A ds_{i-1} + B dX_i`, `ds_{-1} = 0` (the
//! current state is data).
//!
//! A condensed row whose jerk part on one axis is `a . dX`, `a_k` its last nonzero entry, becomes
//! `g . ds_{k-1} + a_k dX_k` when that is exact (checked on every entry, else the jerk entries are
//! kept): this holds for each CoP Bézier point and the capture point, which are linear in the state
//! at the start of their period and its jerk (`nmpc/lipm.rs`). The cost is left on `dU`.
//!
//! Patterns only grow (sides as in [`super::ClarabelSolver`], nonzeros of the rewritten rows and of
//! `H`), so after the first iterations each solve is an in-place update of a fixed pattern.

use super::clarabel_backend::{grow_sides, guarded_solve, settings, unpack, Side, INFINITE_BOUND};
use super::{QpProblem, QpSizes, QpSolution, QpSolver, QpStatus};
use crate::nmpc::lipm::{integrate, AxisState};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// A rewritten row must reproduce every jerk coefficient to this fraction of its largest.
const FIT_TOLERANCE: f64 = 1e-10;

pub struct ClarabelSparseSolver {
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    horizon: usize,
    /// First jerk column of each axis in `dU`.
    jerk_start: [usize; 2],
    /// `A` of the dynamics (column `c` is the state after one period from unit component `c`) and `B`.
    a_dyn: [AxisState; 3],
    b_dyn: AxisState,
    /// `unit[d] = A^d B`: the state change `d` periods after the period of a unit jerk.
    unit: Vec<AxisState>,
    /// Inverse of the matrix with rows `unit[0..3]`, to fit `g` on the last three jerks.
    fit: Matrix3<f64>,
    dims: (usize, usize),
    present: Vec<(bool, bool)>,
    sides: Vec<Side>,
    /// Condensed rows rewritten on `z` (`m x nz`), and which of their entries are in the pattern.
    rows: DMatrix<f64>,
    a_mask: DMatrix<bool>,
    /// Upper triangle of `H` in the pattern.
    p_mask: DMatrix<bool>,
    p_vals: Vec<f64>,
    a_vals: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    builds: usize,
}

fn finite(v: f64) -> bool {
    v.is_finite() && v.abs() < INFINITE_BOUND
}

impl ClarabelSparseSolver {
    /// For `horizon` jerks per axis of period `period`, starting at columns `jerk_start` of `dU`;
    /// Clarabel's default tolerances.
    pub fn new(horizon: usize, period: f64, jerk_start: [usize; 2]) -> Self {
        Self::with_tolerance(horizon, period, jerk_start, 1e-8)
    }

    /// As [`ClarabelSparseSolver::new`], with gap and feasibility tolerances `tol`.
    pub fn with_tolerance(horizon: usize, period: f64, jerk_start: [usize; 2], tol: f64) -> Self {
        let settings = settings(tol);
        let a_dyn = [0, 1, 2].map(|c| {
            let mut e = [0.0; 3];
            e[c] = 1.0;
            integrate(e, 0.0, period)
        });
        let b_dyn = integrate([0.0; 3], 1.0, period);
        let mut unit = vec![b_dyn];
        for d in 1..horizon.max(3) {
            let s = unit[d - 1];
            unit.push([0, 1, 2].map(|r| (0..3).map(|c| a_dyn[c][r] * s[c]).sum()));
        }
        let fit = Matrix3::from_fn(|r, c| unit[r][c]).try_inverse().expect("the state is reachable in three periods");
        Self {
            settings,
            solver: None,
            horizon,
            jerk_start,
            a_dyn,
            b_dyn,
            unit,
            fit,
            dims: (0, 0),
            present: vec![],
            sides: vec![],
            rows: DMatrix::zeros(0, 0),
            a_mask: DMatrix::from_element(0, 0, false),
            p_mask: DMatrix::from_element(0, 0, false),
            p_vals: vec![],
            a_vals: vec![],
            q: vec![],
            b: vec![],
            builds: 0,
        }
    }

    /// How many times the Clarabel problem was set up (the other solves updated it in place).
    pub fn builds(&self) -> usize {
        self.builds
    }

    /// Equality rows of the dynamics (first in the cone order).
    fn dynamics_rows(&self) -> usize {
        6 * self.horizon
    }

    /// Column of component `c` of `ds_i` on `axis`, for `nu` variables in `dU`.
    fn state_col(&self, nu: usize, axis: usize, i: usize, c: usize) -> usize {
        nu + 3 * (axis * self.horizon + i) + c
    }

    /// Sizes of the current pattern (`None` before the first solve).
    pub fn sizes(&self) -> Option<QpSizes> {
        self.solver.as_ref()?;
        let nz = self.rows.ncols();
        let nu = self.dims.0;
        let p_nnz = self.p_vals.len();
        let p_diag = (0..nu).filter(|&j| self.p_mask[(j, j)]).count();
        let cone = self.dynamics_rows() + self.sides.len();
        Some(QpSizes {
            variables: nz,
            equality_rows: self.dynamics_rows(),
            inequality_rows: self.sides.len(),
            p_nnz,
            a_nnz: self.a_vals.len(),
            kkt_nnz: p_nnz + (nz - p_diag) + self.a_vals.len() + cone,
        })
    }

    /// Rewrites the rows of `qp` on `z` into `self.rows`.
    fn rewrite(&mut self, qp: &QpProblem) {
        let (nu, m, n) = (qp.n(), qp.m(), self.horizon);
        self.rows.fill(0.0);
        for r in 0..m {
            for j in 0..nu {
                self.rows[(r, j)] = qp.a[(r, j)];
            }
            for axis in 0..2 {
                let j0 = self.jerk_start[axis];
                let Some(k) = (0..n).rev().find(|&k| qp.a[(r, j0 + k)] != 0.0) else { continue };
                if k < 3 {
                    continue;
                }
                let a = |j: usize| qp.a[(r, j0 + j)];
                let g: Vector3<f64> = self.fit * Vector3::new(a(k - 1), a(k - 2), a(k - 3));
                let scale = (0..=k).map(|j| a(j).abs()).fold(0.0, f64::max);
                let exact = (0..k - 3).all(|j| {
                    let u = self.unit[k - 1 - j];
                    (a(j) - (g[0] * u[0] + g[1] * u[1] + g[2] * u[2])).abs() <= FIT_TOLERANCE * scale
                });
                if !exact {
                    continue;
                }
                for j in 0..k {
                    self.rows[(r, j0 + j)] = 0.0;
                }
                for c in 0..3 {
                    let col = self.state_col(nu, axis, k - 1, c);
                    self.rows[(r, col)] = g[c];
                }
            }
        }
    }

    /// Adds the sides and nonzeros `qp` needs to the patterns; true if they changed.
    fn grow_pattern(&mut self, qp: &QpProblem) -> bool {
        let (nu, m) = (qp.n(), qp.m());
        let nz = nu + 6 * self.horizon;
        if self.dims != (nu, m) {
            self.dims = (nu, m);
            self.present = vec![(false, false); m + nu];
            self.sides.clear();
            self.rows = DMatrix::zeros(m, nz);
            self.a_mask = DMatrix::from_element(m, nz, false);
            self.p_mask = DMatrix::from_element(nu, nu, false);
            self.solver = None;
        }
        self.rewrite(qp);
        let mut changed = self.solver.is_none();
        for (mask, v) in self.a_mask.iter_mut().zip(self.rows.iter()) {
            if *v != 0.0 && !*mask {
                *mask = true;
                changed = true;
            }
        }
        for j in 0..nu {
            for i in 0..=j {
                if (qp.h[(i, j)] != 0.0 || qp.h[(j, i)] != 0.0 || i == j) && !self.p_mask[(i, j)] {
                    self.p_mask[(i, j)] = true;
                    changed = true;
                }
            }
        }
        let sides_changed = grow_sides(qp, &mut self.present, &mut self.sides);
        changed || sides_changed
    }

    /// The dynamics entries of column `col` of `z`, as `(row, value)`.
    fn dynamics_column(&self, nu: usize, col: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let n = self.horizon;
        if col >= nu {
            let s = col - nu;
            let (axis, i, c) = (s / (3 * n), (s / 3) % n, s % 3);
            let row = |i: usize, r: usize| 3 * (axis * n + i) + r;
            out.push((row(i, c), 1.0));
            if i + 1 < n {
                for r in 0..3 {
                    if self.a_dyn[c][r] != 0.0 {
                        out.push((row(i + 1, r), -self.a_dyn[c][r]));
                    }
                }
            }
            return;
        }
        for axis in 0..2 {
            let j0 = self.jerk_start[axis];
            if (j0..j0 + n).contains(&col) {
                let i = col - j0;
                for r in 0..3 {
                    out.push((3 * (axis * n + i) + r, -self.b_dyn[r]));
                }
            }
        }
    }

    /// Values of the fixed patterns, column by column (and with `build`, the patterns themselves).
    fn fill(&mut self, qp: &QpProblem, mut pattern: Option<(&mut Vec<usize>, &mut Vec<usize>)>) {
        let (nu, m) = (qp.n(), qp.m());
        let nz = self.rows.ncols();
        let ne = self.dynamics_rows();
        self.p_vals.clear();
        self.a_vals.clear();
        let mut dynamics = Vec::with_capacity(6);
        for j in 0..nz {
            self.dynamics_column(nu, j, &mut dynamics);
            for &(r, v) in &dynamics {
                self.a_vals.push(v);
                if let Some((_, rowval)) = pattern.as_mut() {
                    rowval.push(r);
                }
            }
            for (k, s) in self.sides.iter().enumerate() {
                let in_pattern = if s.row < m { self.a_mask[(s.row, j)] } else { s.row - m == j };
                if !in_pattern {
                    continue;
                }
                let (lo, hi) =
                    if s.row < m { (qp.lb[s.row], qp.ub[s.row]) } else { (qp.xlb[s.row - m], qp.xub[s.row - m]) };
                let active = if s.upper { finite(hi) } else { finite(lo) };
                let sign = if s.upper { 1.0 } else { -1.0 };
                let v = if s.row < m { self.rows[(s.row, j)] } else { 1.0 };
                self.a_vals.push(if active { sign * v } else { 0.0 });
                if let Some((_, rowval)) = pattern.as_mut() {
                    rowval.push(ne + k);
                }
            }
            if let Some((colptr, _)) = pattern.as_mut() {
                colptr.push(self.a_vals.len());
            }
        }
        self.q.clear();
        self.q.extend(qp.g.iter());
        self.q.resize(nz, 0.0);
        self.b.clear();
        self.b.resize(ne, 0.0);
        self.b.extend(self.sides.iter().map(|s| s.rhs(qp)));
        for j in 0..nu {
            for i in 0..=j {
                if self.p_mask[(i, j)] {
                    self.p_vals.push(0.5 * (qp.h[(i, j)] + qp.h[(j, i)]));
                }
            }
        }
    }

    fn build(&mut self, qp: &QpProblem) -> Option<DefaultSolver<f64>> {
        let nu = qp.n();
        let nz = self.rows.ncols();
        let (mut colptr, mut rowval) = (vec![0], Vec::new());
        self.fill(qp, Some((&mut colptr, &mut rowval)));
        let rows = self.dynamics_rows() + self.sides.len();
        let a = CscMatrix::new(rows, nz, colptr, rowval, self.a_vals.clone());
        let (mut colptr, mut rowval) = (vec![0], Vec::new());
        for j in 0..nz {
            if j < nu {
                rowval.extend((0..=j).filter(|&i| self.p_mask[(i, j)]));
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(nz, nz, colptr, rowval, self.p_vals.clone());
        self.builds += 1;
        let cones =
            [SupportedConeT::ZeroConeT(self.dynamics_rows()), SupportedConeT::NonnegativeConeT(self.sides.len())];
        DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, self.settings.clone()).ok()
    }

    fn solve_inner(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        if self.grow_pattern(qp) {
            self.solver = self.build(qp);
        } else {
            self.fill(qp, None);
            let s = self.solver.as_mut().expect("built");
            let ok = s.update_P(&self.p_vals).is_ok()
                && s.update_A(&self.a_vals).is_ok()
                && s.update_q(&self.q).is_ok()
                && s.update_b(&self.b).is_ok();
            if !ok {
                self.solver = self.build(qp);
            }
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

impl QpSolver for ClarabelSparseSolver {
    fn name(&self) -> &'static str {
        "clarabel_sparse"
    }

    fn solve(&mut self, qp: &QpProblem, out: &mut QpSolution) -> QpStatus {
        let jerks_fit = self.jerk_start.iter().all(|&j0| j0 + self.horizon <= qp.n());
        let (status, panicked) = guarded_solve(qp, out, jerks_fit, |out| self.solve_inner(qp, out));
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
