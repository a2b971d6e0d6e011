//! The CoP in its support polygon (eq. 9-13): `A_cop R(theta_s) (z - f_s) <= b_cop`, with
//! `R(theta)` the world-to-foot rotation, for each period at its two inner Bézier points and at
//! its end sample (`docs/formulation.md`, "CoP").
//!
//! In a period whose CoP moves from one support to another the inner points are free while the
//! new support is a decision variable, and in the hull of both feet once both are on the ground
//! (the transfer rows); the executed period always has both supports fixed, so its whole CoP
//! curve is guaranteed.

use super::rows::{jerk_columns, step_columns, ConstraintRows};
use crate::geometry::{rotate_to_local_derivative, rotate_to_world, ConvexPolygon};
use crate::nmpc::layout::TRANSFER_EDGES;
use crate::nmpc::problem::{IterationData, Problem};
use crate::nmpc::schedule::Support;
use nalgebra::{DMatrix, DVector};

pub fn rows(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    double: &ConvexPolygon,
    mut jac: Option<&mut DMatrix<f64>>,
) {
    let (l, rows) = (pb.layout, pb.rows);
    let (n, sched, points) = (l.n, &data.schedule, &pb.preview_at(data.phase).cop_points);
    let (lf, rf) = data.left_right();
    let mut corners = [[0.0; 2]; 8];
    for (k, v) in pb.cop_box.vertices().iter().enumerate() {
        corners[k] = lf.to_world(*v);
        corners[4 + k] = rf.to_world(*v);
    }
    let both_feet = ConvexPolygon::hull_of(&corners);
    let ux = u.rows(l.jerk_x(0), n);
    let uy = u.rows(l.jerk_y(0), n);
    for r in rows.transfer..rows.reach {
        c.free(r);
    }
    let mut transfer_used = false;
    let executed_margin = pb.settings.support_polygon.executed_margin;
    for i in 0..n {
        // The executed period's rows hold a margin against disturbances within it.
        let margin = if i == 0 { executed_margin } else { 0.0 };
        let (s0, s1) = (sched.period_start(i), sched.sample(i));
        let transfer = s0 != s1;
        let fixed = |s: Support| !matches!(s, Support::Step(_));
        let use_transfer = transfer && fixed(s0) && fixed(s1) && !transfer_used && both_feet.is_some();
        transfer_used |= use_transfer;
        for k in 0..3 {
            let point = 3 * i + k;
            let zx = points.eval(point, &data.com_x, ux.as_slice());
            let zy = points.eval(point, &data.com_y, uy.as_slice());
            let inner = k < 2;
            if inner && use_transfer {
                let hull = both_feet.as_ref().expect("checked above");
                for e in 0..hull.edges().min(TRANSFER_EDGES) {
                    let r = rows.transfer + k * TRANSFER_EDGES + e;
                    let nrm = hull.normals[e];
                    c.at_most(r, nrm[0] * zx + nrm[1] * zy, hull.offsets[e] - margin);
                    if let Some(jm) = jac.as_deref_mut() {
                        jerk_columns(jm, &l, points, r, point, nrm);
                    }
                }
            }
            let support = if inner && transfer { None } else { Some(s1) };
            for e in 0..4 {
                let r = rows.cop + 4 * point + e;
                let Some(support) = support else {
                    c.free(r);
                    continue;
                };
                // Polygon in the world frame: normal, offset, and the foot (if a decision variable).
                let (normal, offset, step) = match support {
                    Support::Double => (double.normals[e], double.offsets[e], None),
                    Support::Current | Support::Previous => {
                        let f = if support == Support::Current { data.support } else { data.other };
                        let nw = rotate_to_world(f.yaw, pb.cop_box.normals[e]);
                        (nw, pb.cop_box.offsets[e] + nw[0] * f.x + nw[1] * f.y, None)
                    }
                    Support::Step(j) => (pb.cop_box.normals[e], pb.cop_box.offsets[e], Some(j)),
                };
                match step {
                    None => {
                        c.at_most(r, normal[0] * zx + normal[1] * zy, offset - margin);
                        if let Some(jm) = jac.as_deref_mut() {
                            jerk_columns(jm, &l, points, r, point, normal);
                        }
                    }
                    Some(j) => {
                        let f = l.step(u, j);
                        let d = [zx - f.x, zy - f.y];
                        let nw = rotate_to_world(f.yaw, normal);
                        c.at_most(r, nw[0] * d[0] + nw[1] * d[1], offset - margin);
                        if let Some(jm) = jac.as_deref_mut() {
                            jerk_columns(jm, &l, points, r, point, nw);
                            // The full derivative in the yaw, with the state's part of z.
                            let dr = rotate_to_local_derivative(f.yaw, d);
                            step_columns(jm, &l, r, j, [-nw[0], -nw[1]], Some(normal[0] * dr[0] + normal[1] * dr[1]));
                        }
                    }
                }
            }
        }
    }
}
