//! Foot reachability (eq. 14-15): `A_foot(side) R(theta_{j-1}) (f_j - f_{j-1}) <= b_foot(side)`,
//! step `j` in the reachable polygon of the foot it is placed from (the current support for
//! `j = 0`), in that foot's frame; nonlinear in `theta_{j-1}` for `j >= 1`. No bound while
//! standing or stopping.

use super::rows::{step_columns, ConstraintRows};
use crate::geometry::{rotate_to_local_derivative, rotate_to_world};
use crate::nmpc::problem::{IterationData, Problem};
use nalgebra::{DMatrix, DVector};

pub fn rows(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    j: usize,
    mut jac: Option<&mut DMatrix<f64>>,
) {
    let (l, rows) = (pb.layout, pb.rows);
    let active = !data.schedule.all_double();
    let prev = if j == 0 { data.support } else { l.step(u, j - 1) };
    let prev_side = if j == 0 { data.support_side } else { data.step_side(j - 1) };
    let f = l.step(u, j);
    let poly = pb.reach_polygon(prev_side);
    let d = [f.x - prev.x, f.y - prev.y];
    for e in 0..rows.reach_edges {
        let r = rows.reach + j * rows.reach_edges + e;
        let nrm = poly.normals[e];
        let nw = rotate_to_world(prev.yaw, nrm);
        c.at_most(r, nw[0] * d[0] + nw[1] * d[1], if active { poly.offsets[e] } else { f64::INFINITY });
        if let Some(jm) = jac.as_deref_mut() {
            step_columns(jm, &l, r, j, nw, None);
            if j > 0 {
                let dr = rotate_to_local_derivative(prev.yaw, d);
                step_columns(jm, &l, r, j - 1, [-nw[0], -nw[1]], Some(nrm[0] * dr[0] + nrm[1] * dr[1]));
            }
        }
    }
}
