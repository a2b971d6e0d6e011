//! Obstacles (eq. 18-19): `|f_j - c| >= R + m` for every obstacle circle `(c, R)`, security
//! margin `m` (`obstacles.security_margin`) and previewed step inside the window and not pinned.
//! Written on the distance, not its square: the linearisation is then the tangent half-plane at
//! the radial projection of `f_j(U0)` on the keep-out circle, which never cuts off feasible steps
//! when `f_j(U0)` lies inside it (`docs/formulation.md`, "Obstacles").

use super::rows::{step_columns, ConstraintRows};
use crate::nmpc::problem::{IterationData, Problem};
use nalgebra::{DMatrix, DVector};

pub fn rows(
    c: &mut ConstraintRows,
    pb: &Problem,
    data: &IterationData,
    u: &DVector<f64>,
    mut jac: Option<&mut DMatrix<f64>>,
) {
    let (l, rows) = (pb.layout, pb.rows);
    let margin = pb.settings.obstacles.security_margin;
    for k in 0..pb.settings.obstacles.max_obstacles {
        for j in 0..l.nf {
            let r = rows.obstacle + k * l.nf + j;
            c.free(r);
            let Some(ob) = data.obstacles.get(k) else { continue };
            let seen = data.schedule.samples_in_step(j) > 0;
            let pinned = j == 0 && data.pin_first_step;
            if !seen || pinned {
                continue;
            }
            let f = l.step(u, j);
            let (dx, dy) = (f.x - ob.x, f.y - ob.y);
            let dist = (dx * dx + dy * dy).sqrt();
            let nrm = if dist > 1e-9 {
                [dx / dist, dy / dist]
            } else {
                let (sx, sy) = (data.support.x - ob.x, data.support.y - ob.y);
                let s = (sx * sx + sy * sy).sqrt().max(1e-12);
                [sx / s, sy / s]
            };
            c.between(r, dist, ob.radius + margin, f64::INFINITY);
            if let Some(jm) = jac.as_deref_mut() {
                step_columns(jm, &l, r, j, nrm, None);
            }
        }
    }
}
