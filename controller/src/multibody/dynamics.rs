//! Floating-base recursive Newton-Euler algorithm and the multi-body ZMP on flat ground.

use nalgebra::{DVector, Vector3};

use super::kinematics::{forward_kinematics, Data};
use super::model::Model;
use super::spatial::{Force, Motion};

/// Inverse dynamics `tau = RNEA(q, v, a)` with gravity (Featherstone, Table 5.1), into
/// `data.tau`. Returns the base wrench `tau[0..6]`: the force and moment (about the base origin,
/// base axes) that the base must receive for the motion; on a robot with no other external
/// forces this is the total contact wrench.
pub fn rnea(model: &Model, data: &mut Data, q: &DVector<f64>, v: &DVector<f64>, a: &DVector<f64>) -> Force {
    forward_kinematics(model, data, q);
    let rt = data.world_m_body[0].r.transpose();
    data.v[0] = Motion { v: Vector3::new(v[0], v[1], v[2]), w: Vector3::new(v[3], v[4], v[5]) };
    // Gravity as a fictitious upward acceleration of the base: a_0 - g.
    data.a[0] = Motion {
        v: Vector3::new(a[0], a[1], a[2]) + rt * Vector3::new(0.0, 0.0, model.gravity),
        w: Vector3::new(a[3], a[4], a[5]),
    };
    for (i, b) in model.bodies.iter().enumerate() {
        if i > 0 {
            let axis = b.joint.as_ref().expect("non-base body has a joint").axis;
            let s_qd = Motion { v: Vector3::zeros(), w: axis * v[5 + i] };
            let s_qdd = Motion { v: Vector3::zeros(), w: axis * a[5 + i] };
            let l = &data.parent_m_body[i];
            let vi = l.act_inv_motion(&data.v[b.parent]) + s_qd;
            data.a[i] = l.act_inv_motion(&data.a[b.parent]) + s_qdd + vi.cross_motion(&s_qd);
            data.v[i] = vi;
        }
        let iv = b.inertia.mul_motion(&data.v[i]);
        let mut f = b.inertia.mul_motion(&data.a[i]);
        f += data.v[i].cross_force(&iv);
        data.f[i] = f;
    }
    for i in (1..model.bodies.len()).rev() {
        let b = &model.bodies[i];
        let axis = b.joint.as_ref().expect("non-base body has a joint").axis;
        data.tau[5 + i] = axis.dot(&data.f[i].n);
        let fp = data.parent_m_body[i].act_force(&data.f[i]);
        data.f[b.parent] += fp;
    }
    let f0 = data.f[0];
    for r in 0..3 {
        data.tau[r] = f0.f[r];
        data.tau[3 + r] = f0.n[r];
    }
    f0
}

/// Multi-body ZMP on the ground plane `z = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultibodyZmp {
    /// `(p_x, p_y)`; meaningful only when `fz > 0`.
    pub zmp: [f64; 2],
    /// Vertical contact force, N.
    pub fz: f64,
}

/// ZMP from the contact wrench `(f, n_O)` in the world (moment about the world origin): the point
/// `p` on `z = 0` where `n_O - p x f` has no horizontal part, `p_x = -n_y / f_z`, `p_y = n_x / f_z`.
/// With `f = m (c'' + g)` and `n_O = c x f + L'` this is the usual
/// `p_x = c_x - (c_z m c''_x + L'_y) / f_z` (and likewise for `y`).
pub fn zmp_flat_ground(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    a: &DVector<f64>,
) -> MultibodyZmp {
    let w = rnea(model, data, q, v, a);
    let base = data.world_m_body[0];
    let world = base.act_force(&w);
    let fz = world.f.z;
    MultibodyZmp { zmp: [-world.n.y / fz, world.n.x / fz], fz }
}
