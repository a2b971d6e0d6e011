//! The shared row writer: each constraint row's value and bounds, and its Jacobian's jerk and
//! step columns.

use crate::nmpc::layout::Layout;
use crate::nmpc::lipm::LinearMap;
use nalgebra::{DMatrix, DVector};

/// `g(U)`, `lb` and `ub` of every row, filled in place.
pub struct ConstraintRows {
    pub values: DVector<f64>,
    pub lower: DVector<f64>,
    pub upper: DVector<f64>,
}

impl ConstraintRows {
    pub fn new(rows: usize) -> Self {
        Self { values: DVector::zeros(rows), lower: DVector::zeros(rows), upper: DVector::zeros(rows) }
    }

    /// Largest violation over the rows last evaluated (0 when feasible).
    pub fn max_violation(&self) -> f64 {
        (0..self.values.len())
            .map(|r| (self.lower[r] - self.values[r]).max(self.values[r] - self.upper[r]))
            .fold(0.0, f64::max)
    }

    /// An unused row: no bound.
    pub fn free(&mut self, r: usize) {
        self.values[r] = 0.0;
        self.lower[r] = f64::NEG_INFINITY;
        self.upper[r] = f64::INFINITY;
    }

    /// Row `r` is `value <= upper`.
    pub fn at_most(&mut self, r: usize, value: f64, upper: f64) {
        self.values[r] = value;
        self.lower[r] = f64::NEG_INFINITY;
        self.upper[r] = upper;
    }

    /// Row `r` is `lower <= value <= upper`.
    pub fn between(&mut self, r: usize, value: f64, lower: f64, upper: f64) {
        self.values[r] = value;
        self.lower[r] = lower;
        self.upper[r] = upper;
    }
}

/// Writes `normal . z(point)` into the jerk columns of row `r`: `z` is row `point` of `map`
/// (a CoP point or the capture point), on x and y.
pub fn jerk_columns(jac: &mut DMatrix<f64>, l: &Layout, map: &LinearMap, r: usize, point: usize, normal: [f64; 2]) {
    for a in 0..l.n {
        let w = map.jerk[(point, a)];
        jac[(r, l.jerk_x(a))] = normal[0] * w;
        jac[(r, l.jerk_y(a))] = normal[1] * w;
    }
}

/// Writes the derivative of row `r` with respect to step `j`: `dxy` on its position and `dyaw`
/// on its yaw.
pub fn step_columns(jac: &mut DMatrix<f64>, l: &Layout, r: usize, j: usize, dxy: [f64; 2], dyaw: Option<f64>) {
    jac[(r, l.step_x(j))] = dxy[0];
    jac[(r, l.step_y(j))] = dxy[1];
    if let Some(d) = dyaw {
        jac[(r, l.step_yaw(j))] = d;
    }
}
