//! The terminal capture point (not in the paper): the DCM `xi = c + c'/omega` at the last sample
//! (point `3N` of the CoP points) in the polygon of its support, `n_w . (xi - f) <= b`, so that
//! every plan ends capturable and the next, one sample longer, stays feasible. Without it
//! experiment A could corner itself and diverge (`docs/departures.md`). None with
//! [`TerminalCapture::Off`] (the paper).

use super::rows::{jerk_columns, step_columns, ConstraintRows};
use crate::geometry::{rotate_to_local_derivative, rotate_to_world, ConvexPolygon, Pose2};
use crate::nmpc::layout::TERMINAL_EDGES;
use crate::nmpc::problem::{IterationData, Problem};
use crate::nmpc::schedule::Support;
use crate::settings::TerminalCapture;
use nalgebra::{DMatrix, DVector};

pub fn rows(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    double: &ConvexPolygon,
    mut jac: Option<&mut DMatrix<f64>>,
) {
    let (l, n, rows) = (pb.layout, pb.layout.n, pb.rows);
    for r in rows.terminal..rows.transfer {
        c.free(r);
    }
    let (polygon, foot, step) = match (pb.settings.solver.terminal_capture, data.schedule.sample(n - 1)) {
        (TerminalCapture::Off, _) => return,
        (_, Support::Double) => (*double, Pose2::new(0.0, 0.0, 0.0), None),
        (TerminalCapture::Support, Support::Current) => (pb.cop_box, data.support, None),
        (TerminalCapture::Support, Support::Previous) => (pb.cop_box, data.other, None),
        (TerminalCapture::Support, Support::Step(j)) => (pb.cop_box, l.step(u, j), Some(j)),
    };
    let (point, points) = (3 * n, &pb.preview_at(data.phase).cop_points);
    let xi = [
        points.eval(point, &data.com_x, u.rows(l.jerk_x(0), n).as_slice()),
        points.eval(point, &data.com_y, u.rows(l.jerk_y(0), n).as_slice()),
    ];
    let d = [xi[0] - foot.x, xi[1] - foot.y];
    for e in 0..polygon.edges().min(TERMINAL_EDGES) {
        let r = rows.terminal + e;
        let normal = polygon.normals[e];
        let nw = rotate_to_world(foot.yaw, normal);
        c.at_most(r, nw[0] * d[0] + nw[1] * d[1], polygon.offsets[e]);
        if let Some(jm) = jac.as_deref_mut() {
            jerk_columns(jm, &l, points, r, point, nw);
            if let Some(j) = step {
                let dr = rotate_to_local_derivative(foot.yaw, d);
                step_columns(jm, &l, r, j, [-nw[0], -nw[1]], Some(normal[0] * dr[0] + normal[1] * dr[1]));
            }
        }
    }
}
