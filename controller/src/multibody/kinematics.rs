//! Forward kinematics, centre of mass and frame Jacobians.
//!
//! Jacobians are taken with respect to Pinocchio's `v` (base twist in the base frame, then joint
//! rates) and expressed at the frame origin in world axes (Pinocchio's `LOCAL_WORLD_ALIGNED`).

use nalgebra::{DMatrix, DVector, Vector3};

use super::model::Model;
use super::spatial::{quat_to_matrix, rot_axis, skew, Force, Motion, Se3};

/// Per-configuration workspace, allocated once per model.
#[derive(Debug, Clone)]
pub struct Data {
    /// `parentMbody` at the current configuration.
    pub parent_m_body: Vec<Se3>,
    /// `worldMbody`.
    pub world_m_body: Vec<Se3>,
    /// Subtree mass of each body.
    pub subtree_mass: Vec<f64>,
    /// Subtree first moment `sum m_k c_k` (world), after [`center_of_mass`].
    pub subtree_moment: Vec<Vector3<f64>>,
    /// Body twists, accelerations and forces of the last RNEA (body frames).
    pub v: Vec<Motion>,
    pub a: Vec<Motion>,
    pub f: Vec<Force>,
    /// Generalised forces of the last RNEA (`nv`).
    pub tau: DVector<f64>,
}

impl Data {
    pub fn new(model: &Model) -> Data {
        let nb = model.bodies.len();
        let mut subtree_mass: Vec<f64> = model.bodies.iter().map(|b| b.inertia.m).collect();
        for i in (1..nb).rev() {
            let p = model.bodies[i].parent;
            subtree_mass[p] += subtree_mass[i];
        }
        Data {
            parent_m_body: vec![Se3::identity(); nb],
            world_m_body: vec![Se3::identity(); nb],
            subtree_mass,
            subtree_moment: vec![Vector3::zeros(); nb],
            v: vec![Motion::zero(); nb],
            a: vec![Motion::zero(); nb],
            f: vec![Force::zero(); nb],
            tau: DVector::zeros(model.nv()),
        }
    }
}

/// Base placement `worldMbase` from `q[0..7]` (the quaternion is normalised).
pub fn base_placement(q: &DVector<f64>) -> Se3 {
    let n = (q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6]).sqrt();
    let r = quat_to_matrix(q[3] / n, q[4] / n, q[5] / n, q[6] / n);
    Se3::new(r, Vector3::new(q[0], q[1], q[2]))
}

/// `worldMbody` for every body: `oMi = oMparent * placement * (Rot(axis, q_i), 0)`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    data.world_m_body[0] = base_placement(q);
    data.parent_m_body[0] = data.world_m_body[0];
    for (i, b) in model.bodies.iter().enumerate().skip(1) {
        let j = b.joint.as_ref().expect("non-base body has a joint");
        let l = Se3::new(b.placement.r * rot_axis(&j.axis, q[6 + i]), b.placement.p);
        data.parent_m_body[i] = l;
        data.world_m_body[i] = data.world_m_body[b.parent].compose(&l);
    }
}

/// Centre of mass in the world after [`forward_kinematics`]; also fills the subtree moments that
/// [`com_jacobian`] uses.
pub fn center_of_mass(model: &Model, data: &mut Data) -> Vector3<f64> {
    for (i, b) in model.bodies.iter().enumerate() {
        data.subtree_moment[i] = b.inertia.m * data.world_m_body[i].act_point(&b.inertia.c);
    }
    for i in (1..model.bodies.len()).rev() {
        let p = model.bodies[i].parent;
        let m = data.subtree_moment[i];
        data.subtree_moment[p] += m;
    }
    data.subtree_moment[0] / model.total_mass
}

/// `worldMframe` after [`forward_kinematics`].
pub fn frame_placement(model: &Model, data: &Data, frame: usize) -> Se3 {
    let f = &model.frames[frame];
    data.world_m_body[f.body].compose(&f.placement)
}

/// World axis and origin of the joint of body `i` (after [`forward_kinematics`]).
pub fn joint_axis_world(model: &Model, data: &Data, i: usize) -> (Vector3<f64>, Vector3<f64>) {
    let j = model.bodies[i].joint.as_ref().expect("non-base body has a joint");
    let o = &data.world_m_body[i];
    (o.r * j.axis, o.p)
}

/// 6 x nv Jacobian of a frame (linear rows first) at its origin, world axes.
pub fn frame_jacobian(model: &Model, data: &Data, frame: usize, jac: &mut DMatrix<f64>) {
    jac.fill(0.0);
    let x = frame_placement(model, data, frame).p;
    let base = &data.world_m_body[0];
    fill_base_columns(jac, base, &x);
    let mut i = model.frames[frame].body;
    while i != 0 {
        let (a, o) = joint_axis_world(model, data, i);
        let lin = a.cross(&(x - o));
        let col = 5 + i;
        for r in 0..3 {
            jac[(r, col)] = lin[r];
            jac[(3 + r, col)] = a[r];
        }
        i = model.bodies[i].parent;
    }
}

/// 3 x nv Jacobian of the centre of mass, after [`center_of_mass`]: joint column
/// `a x (M_sub c_sub - M_sub o) / M`, base columns as for a point at the CoM.
pub fn com_jacobian(model: &Model, data: &Data, jac: &mut DMatrix<f64>) {
    jac.fill(0.0);
    let m = model.total_mass;
    let c = data.subtree_moment[0] / m;
    let base = &data.world_m_body[0];
    let rc = -skew(&(c - base.p)) * base.r;
    for r in 0..3 {
        for k in 0..3 {
            jac[(r, k)] = base.r[(r, k)];
            jac[(r, 3 + k)] = rc[(r, k)];
        }
    }
    for i in 1..model.bodies.len() {
        let (a, o) = joint_axis_world(model, data, i);
        let col = a.cross(&(data.subtree_moment[i] - data.subtree_mass[i] * o)) / m;
        for r in 0..3 {
            jac[(r, 5 + i)] = col[r];
        }
    }
}

/// Base columns of a point Jacobian at world point `x`: linear `[R, -[x - p]x R]`, angular `[0, R]`.
fn fill_base_columns(jac: &mut DMatrix<f64>, base: &Se3, x: &Vector3<f64>) {
    let rw = -skew(&(x - base.p)) * base.r;
    for r in 0..3 {
        for k in 0..3 {
            jac[(r, k)] = base.r[(r, k)];
            jac[(r, 3 + k)] = rw[(r, k)];
            jac[(3 + r, 3 + k)] = base.r[(r, k)];
        }
    }
}
