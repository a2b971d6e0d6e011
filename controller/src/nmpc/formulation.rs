//! The NMPC problem of eq. 5-19 assembled into one Gauss-Newton QP (eq. 20-22).
//!
//! The cost is quadratic, so the real-time iteration solves, around the shifted guess `U0`,
//!
//! ```text
//! min 1/2 dU' Q dU + (Q U0 + p)' dU   s.t.   lb - g(U0) <= J(U0) dU <= ub - g(U0)
//! ```
//!
//! `Q` and `p` come from [`super::cost`], `g`, its bounds and `J` from [`super::constraints`]. The
//! split follows pinocchio's Model / Data: [`Problem`] is the immutable description, and
//! [`Formulation`] adds the workspaces it fills in place. See `docs/formulation.md`.

use super::constraints::{self, ConstraintRows};
use super::cost::CostTerms;
use super::problem::{IterationData, Problem};
use crate::qp::QpProblem;
use crate::settings::WpgSettings;
use nalgebra::{DMatrix, DVector};

/// The problem builder: the [`Problem`] and the workspaces it fills, allocated once.
pub struct Formulation {
    problem: Problem,
    cost: CostTerms,
    constraints: ConstraintRows,
}

impl Formulation {
    pub fn new(settings: &WpgSettings) -> Self {
        let problem = Problem::new(settings);
        let cost = CostTerms::new(&problem);
        let constraints = ConstraintRows::new(problem.rows.total);
        Self { problem, cost, constraints }
    }

    /// The immutable description.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// Fills `qp` (Hessian only when the schedule changed) for the iteration around `u0`.
    pub fn build_qp(&mut self, data: &IterationData, u0: &DVector<f64>, qp: &mut QpProblem) {
        self.cost.build(&self.problem, data, u0, qp);
        constraints::evaluate(&mut self.constraints, &self.problem, data, u0, Some(&mut qp.a));
        let c = &self.constraints;
        for r in 0..self.problem.rows.total {
            qp.lb[r] = c.lower[r] - c.values[r];
            qp.ub[r] = c.upper[r] - c.values[r];
        }
        qp.xlb.fill(f64::NEG_INFINITY);
        qp.xub.fill(f64::INFINITY);
        if data.pin_first_step {
            let l = self.problem.layout;
            // dF0 = 0 exactly: decouple its variables (unit Hessian, no gradient, no constraint column).
            for k in [l.step_x(0), l.step_y(0), l.step_yaw(0)] {
                qp.h.row_mut(k).fill(0.0);
                qp.h.column_mut(k).fill(0.0);
                qp.h[(k, k)] = 1.0;
                qp.g[k] = 0.0;
                qp.a.column_mut(k).fill(0.0);
            }
        }
    }

    /// `g(u)`, `lb`, `ub` and `J(u)` of the nonlinear problem (for tests and diagnostics).
    pub fn constraints(
        &mut self,
        data: &IterationData,
        u: &DVector<f64>,
    ) -> (DVector<f64>, DVector<f64>, DVector<f64>, DMatrix<f64>) {
        let mut jac = DMatrix::zeros(self.problem.rows.total, self.problem.layout.variables());
        constraints::evaluate(&mut self.constraints, &self.problem, data, u, Some(&mut jac));
        let c = &self.constraints;
        (c.values.clone(), c.lower.clone(), c.upper.clone(), jac)
    }

    /// The cost `J(u)` with its constant terms (comparable between schedules).
    pub fn cost_value(&mut self, data: &IterationData, u: &DVector<f64>) -> f64 {
        self.cost.value(&self.problem, data, u)
    }

    /// Largest violation of the nonlinear constraints at `u` (0 when feasible).
    pub fn max_violation(&mut self, data: &IterationData, u: &DVector<f64>) -> f64 {
        constraints::evaluate(&mut self.constraints, &self.problem, data, u, None);
        self.constraints.max_violation()
    }

    /// A fresh QP of this problem's size.
    pub fn new_qp(&self) -> QpProblem {
        self.problem.new_qp()
    }
}
