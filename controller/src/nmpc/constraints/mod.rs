//! The constraint rows `lb <= g(U) <= ub` and their Jacobian `J(U)`, one file per family, in the
//! order of [`RowLayout`](super::layout::RowLayout):
//!
//! - [`cop`]: the CoP in its support polygon (eq. 9-13), with the transfer rows;
//! - [`terminal`]: the capture point at the end of the preview in its support (not in the paper);
//! - [`reach`]: each step in the reachable polygon of the previous one (eq. 14-15);
//! - [`yaw`]: the turn between consecutive steps (eq. 16-17);
//! - [`obstacle`]: each step outside every obstacle's keep-out circle (eq. 18-19).
//!
//! Every family writes its rows through [`rows`]: value, bounds and the Jacobian's
//! jerk and step columns.

pub mod cop;
pub mod obstacle;
pub mod reach;
pub mod rows;
pub mod terminal;
pub mod yaw;

pub use rows::ConstraintRows;

use crate::nmpc::problem::{IterationData, Problem};
use nalgebra::{DMatrix, DVector};

/// Every row's value and bounds at `u`, and (if asked) `J(u)`.
pub fn evaluate(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    mut jac: Option<&mut DMatrix<f64>>,
) {
    if let Some(j) = jac.as_deref_mut() {
        j.fill(0.0);
    }
    let double = pb.double_support_region(data);
    cop::rows(c, pb, data, u, &double, jac.as_deref_mut());
    terminal::rows(c, pb, data, u, &double, jac.as_deref_mut());
    for j in 0..pb.layout.nf {
        reach::rows(c, pb, data, u, j, jac.as_deref_mut());
        yaw::row(c, pb, data, u, j, jac.as_deref_mut());
    }
    obstacle::rows(c, pb, data, u, jac);
}
