//! Orientation (eq. 16-17): `|theta_j - theta_{j-1}| <= theta_max` (`reachability.theta_max`),
//! linear; no bound while standing or stopping.

use super::rows::ConstraintRows;
use crate::nmpc::problem::{IterationData, Problem};
use nalgebra::{DMatrix, DVector};

pub fn row(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    j: usize,
    jac: Option<&mut DMatrix<f64>>,
) {
    let l = pb.layout;
    let active = !data.schedule.all_double();
    let prev = if j == 0 { data.support } else { l.step(u, j - 1) };
    let f = l.step(u, j);
    let r = pb.rows.yaw + j;
    let th = pb.settings.reachability.theta_max;
    let (lo, hi) = if active { (-th, th) } else { (f64::NEG_INFINITY, f64::INFINITY) };
    c.between(r, f.yaw - prev.yaw, lo, hi);
    if let Some(jm) = jac {
        jm[(r, l.step_yaw(j))] = 1.0;
        if j > 0 {
            jm[(r, l.step_yaw(j - 1))] = -1.0;
        }
    }
}
