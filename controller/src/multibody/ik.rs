//! Whole-body inverse kinematics for walking: CoM (3-D), both flat feet (6-D) and the waist
//! orientation (roll = pitch = 0, yaw given), with the upper body held at its current posture.
//!
//! Unknowns: the base twist (6) and the two 6-DoF legs (12), so the task Jacobian is 18 x 18.
//! Newton steps `J dx = e` (LU), falling back to damped least squares
//! `(J^T J + lambda I) dx = J^T e` when `J` is singular, warm-started from the caller's `q`;
//! joints are clamped to their limits after every step. Only the legs move, so each iteration
//! updates the base and the 12 leg bodies; the rest of the body enters the CoM through its first
//! moment in the base frame, computed once per upper-body posture.

use nalgebra::{DVector, Matrix3, SMatrix, SVector, Vector3};
use thiserror::Error;

use super::kinematics::{base_placement, frame_placement, joint_axis_world, Data};
use super::model::Model;
use super::spatial::{log3, matrix_to_quat, rot_axis, rot_z, skew, Se3};

const NX: usize = 18;
type Jac = SMatrix<f64, NX, NX>;
type Vec18 = SVector<f64, NX>;

/// Names of the two foot (sole) frames; each leg is the chain of revolute joints from the base to
/// its foot, detected from the URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct LegConfig {
    pub left_foot: String,
    pub right_foot: String,
}

impl LegConfig {
    /// The shipped HRP-2-like model (`config/robots/hrp2.urdf`).
    pub fn hrp2() -> Self {
        LegConfig { left_foot: "l_sole".into(), right_foot: "r_sole".into() }
    }

    /// Talos (`talos_reduced.urdf` of example-robot-data).
    pub fn talos() -> Self {
        LegConfig { left_foot: "left_sole_link".into(), right_foot: "right_sole_link".into() }
    }
}

impl Default for LegConfig {
    fn default() -> Self {
        Self::hrp2()
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    pub max_iterations: usize,
    /// Convergence threshold on the infinity norm of the task error (m and rad).
    pub tolerance: f64,
    /// Levenberg damping `lambda`.
    pub damping: f64,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings { max_iterations: 30, tolerance: 1e-10, damping: 1e-10 }
    }
}

/// Walking IK target: CoM, flat feet as `[x, y, z, yaw]` of the sole frames, waist yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    pub com: [f64; 3],
    pub left_foot: [f64; 4],
    pub right_foot: [f64; 4],
    pub waist_yaw: f64,
}

impl IkTarget {
    /// Target with the waist yaw at the mean of the feet's yaws.
    pub fn new(com: [f64; 3], left_foot: [f64; 4], right_foot: [f64; 4]) -> Self {
        let (a, b) = (left_foot[3], right_foot[3]);
        let waist_yaw = (a.sin() + b.sin()).atan2(a.cos() + b.cos());
        IkTarget { com, left_foot, right_foot, waist_yaw }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum NominalPostureError {
    #[error("the model is not the expected robot's (joint or frame `{0}` missing)")]
    NotShippedModel(String),
    #[error("the IK did not reach the nominal posture: {0:?}")]
    Ik(IkStatus),
}

/// The IK solution from `start` for the CoM at `(0, 0, com_height)` and the soles flat at
/// `(0, +-feet_distance / 2, 0)`.
pub fn standing_posture(
    model: &Model,
    legs: &LegConfig,
    mut start: DVector<f64>,
    com_height: f64,
    feet_distance: f64,
) -> Result<DVector<f64>, NominalPostureError> {
    let mut ik = WholeBodyIk::new(model, legs, IkSettings::default())
        .map_err(|_| NominalPostureError::NotShippedModel(legs.left_foot.clone()))?;
    let y = feet_distance / 2.0;
    let target = IkTarget::new([0.0, 0.0, com_height], [0.0, y, 0.0, 0.0], [0.0, -y, 0.0, 0.0]);
    match ik.solve(model, &target, &mut start) {
        IkStatus::Converged { .. } => Ok(start),
        failed => Err(NominalPostureError::Ik(failed)),
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum IkStatus {
    Converged {
        iterations: usize,
        residual: f64,
    },
    /// Iteration limit reached with no joint at a limit (target out of reach or singular).
    NotConverged {
        iterations: usize,
        residual: f64,
    },
    /// Iteration limit reached while the joint of `model.bodies[body]` was held at one of its
    /// limits (an index, so that a failure does not allocate in the real-time loop).
    JointLimit {
        body: usize,
        residual: f64,
    },
}

impl IkStatus {
    pub fn is_converged(&self) -> bool {
        matches!(self, IkStatus::Converged { .. })
    }

    /// Name of the joint held at a limit, if any.
    pub fn joint_name<'a>(&self, model: &'a Model) -> Option<&'a str> {
        match self {
            IkStatus::JointLimit { body, .. } => model.bodies.get(*body)?.joint.as_ref().map(|j| j.name.as_str()),
            _ => None,
        }
    }

    pub fn residual(&self) -> f64 {
        match self {
            IkStatus::Converged { residual, .. }
            | IkStatus::NotConverged { residual, .. }
            | IkStatus::JointLimit { residual, .. } => *residual,
        }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum IkError {
    #[error("foot frame `{0}` is not in the model")]
    UnknownFrame(String),
    #[error("the chain from the base to `{foot}` has {joints} revolute joints; the IK needs 6")]
    LegChain { foot: String, joints: usize },
    #[error("leg body `{0}` carries a jointed branch other than the leg")]
    LegBranch(String),
}

/// Whole-body walking IK for one model; holds its own workspace.
#[derive(Debug, Clone)]
pub struct WholeBodyIk {
    settings: IkSettings,
    feet: [usize; 2],
    /// Bodies of each leg, from the hip to the ankle.
    legs: [[usize; 6]; 2],
    is_leg: Vec<bool>,
    data: Data,
    /// Upper-body (every non-leg body) posture of the cached first moment, and that moment in
    /// the base frame.
    upper_q: Option<DVector<f64>>,
    upper_moment: Vector3<f64>,
    upper_mass: f64,
    scratch: Vec<Se3>,
    /// Kinematics of the last evaluation.
    com: Vector3<f64>,
    feet_world: [Se3; 2],
}

impl WholeBodyIk {
    pub fn new(model: &Model, legs: &LegConfig, settings: IkSettings) -> Result<Self, IkError> {
        let mut feet = [0; 2];
        let mut chains = [[0; 6]; 2];
        for (s, name) in [&legs.left_foot, &legs.right_foot].into_iter().enumerate() {
            let f = model.frame_index(name).ok_or_else(|| IkError::UnknownFrame(name.clone()))?;
            let mut chain = Vec::new();
            let mut i = model.frames[f].body;
            while i != 0 {
                chain.push(i);
                i = model.bodies[i].parent;
            }
            if chain.len() != 6 {
                return Err(IkError::LegChain { foot: name.clone(), joints: chain.len() });
            }
            chain.reverse();
            chains[s].copy_from_slice(&chain);
            feet[s] = f;
        }
        let mut is_leg = vec![false; model.bodies.len()];
        for &b in chains.iter().flatten() {
            is_leg[b] = true;
        }
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            if is_leg[b.parent] && !is_leg[i] {
                return Err(IkError::LegBranch(model.bodies[b.parent].link.clone()));
            }
        }
        let upper_mass = model.bodies.iter().zip(&is_leg).filter(|(_, &l)| !l).map(|(b, _)| b.inertia.m).sum();
        Ok(WholeBodyIk {
            settings,
            feet,
            legs: chains,
            is_leg,
            data: Data::new(model),
            upper_q: None,
            upper_moment: Vector3::zeros(),
            upper_mass,
            scratch: vec![Se3::identity(); model.bodies.len()],
            com: Vector3::zeros(),
            feet_world: [Se3::identity(); 2],
        })
    }

    /// Joint indices (`q[7 + k]`) of the left and right legs, hip first.
    pub fn leg_joints(&self) -> [[usize; 6]; 2] {
        self.legs.map(|l| l.map(|b| b - 1))
    }

    pub fn settings(&self) -> &IkSettings {
        &self.settings
    }

    /// Solves in place: `q` is the warm start on entry (leg joints clamped into their limits) and
    /// the solution (or the last iterate) on exit. Only the base and the leg joints move.
    pub fn solve(&mut self, model: &Model, target: &IkTarget, q: &mut DVector<f64>) -> IkStatus {
        self.update_upper_body(model, q);
        for &b in self.legs.iter().flatten() {
            let j = model.bodies[b].joint.as_ref().expect("leg body has a joint");
            q[6 + b] = q[6 + b].clamp(j.lower, j.upper);
        }
        let mut clamped: Option<usize> = None;
        let mut residual = f64::INFINITY;
        for it in 0..=self.settings.max_iterations {
            let e = self.evaluate(model, target, q);
            residual = e.amax();
            if !residual.is_finite() {
                break;
            }
            if residual <= self.settings.tolerance {
                return IkStatus::Converged { iterations: it, residual };
            }
            if it == self.settings.max_iterations {
                break;
            }
            let jac = self.jacobian(model);
            let dx = match jac.lu().solve(&e) {
                Some(dx) if dx.iter().all(|x| x.is_finite()) => dx,
                _ => {
                    let jt = jac.transpose();
                    let mut h = jt * jac;
                    for k in 0..NX {
                        h[(k, k)] += self.settings.damping.max(1e-9);
                    }
                    let Some(chol) = h.cholesky() else { break };
                    chol.solve(&(jt * e))
                }
            };
            clamped = self.apply_step(model, q, &dx);
        }
        match clamped {
            Some(body) => IkStatus::JointLimit { body, residual },
            None => IkStatus::NotConverged { iterations: self.settings.max_iterations, residual },
        }
    }

    /// First moment of the non-leg bodies in the base frame, recomputed when their joints change.
    fn update_upper_body(&mut self, model: &Model, q: &DVector<f64>) {
        let same = self
            .upper_q
            .as_ref()
            .is_some_and(|u| (1..model.bodies.len()).all(|i| self.is_leg[i] || u[6 + i] == q[6 + i]));
        if same {
            return;
        }
        let mut moment = model.bodies[0].inertia.m * model.bodies[0].inertia.c;
        self.scratch[0] = Se3::identity();
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            if self.is_leg[i] {
                continue;
            }
            let j = b.joint.as_ref().expect("non-base body has a joint");
            let l = Se3::new(b.placement.r * rot_axis(&j.axis, q[6 + i]), b.placement.p);
            self.scratch[i] = self.scratch[b.parent].compose(&l);
            moment += b.inertia.m * self.scratch[i].act_point(&b.inertia.c);
        }
        self.upper_moment = moment;
        match &mut self.upper_q {
            Some(u) => u.copy_from(q),
            None => self.upper_q = Some(q.clone()),
        }
    }

    /// Base and leg kinematics at `q` and the task error: CoM, left foot (lin, ang), right foot
    /// (lin, ang), waist orientation.
    fn evaluate(&mut self, model: &Model, t: &IkTarget, q: &DVector<f64>) -> Vec18 {
        let d = &mut self.data;
        let base = base_placement(q);
        d.world_m_body[0] = base;
        let mut moment = base.r * self.upper_moment + self.upper_mass * base.p;
        for leg in &self.legs {
            for &b in leg {
                let body = &model.bodies[b];
                let j = body.joint.as_ref().expect("leg body has a joint");
                let l = Se3::new(body.placement.r * rot_axis(&j.axis, q[6 + b]), body.placement.p);
                d.world_m_body[b] = d.world_m_body[body.parent].compose(&l);
            }
            let mut below = Vector3::zeros();
            for &b in leg.iter().rev() {
                let inertia = &model.bodies[b].inertia;
                below += inertia.m * d.world_m_body[b].act_point(&inertia.c);
                d.subtree_moment[b] = below;
            }
            moment += below;
        }
        self.com = moment / model.total_mass;
        let mut e = Vec18::zeros();
        set3(&mut e, 0, &(Vector3::from(t.com) - self.com));
        for (s, foot) in [t.left_foot, t.right_foot].iter().enumerate() {
            let row = 3 + 6 * s;
            let x = frame_placement(model, d, self.feet[s]);
            set3(&mut e, row, &(Vector3::new(foot[0], foot[1], foot[2]) - x.p));
            set3(&mut e, row + 3, &log3(&(rot_z(foot[3]) * x.r.transpose())));
            self.feet_world[s] = x;
        }
        set3(&mut e, 15, &log3(&(rot_z(t.waist_yaw) * base.r.transpose())));
        e
    }

    /// Task Jacobian at the last [`Self::evaluate`]; columns: base twist (local), left leg, right
    /// leg.
    fn jacobian(&self, model: &Model) -> Jac {
        let d = &self.data;
        let base = d.world_m_body[0];
        let c = self.com;
        let mut jac = Jac::zeros();
        put(&mut jac, 0, 0, &base.r);
        put(&mut jac, 0, 3, &(-skew(&(c - base.p)) * base.r));
        for s in 0..2 {
            let row = 3 + 6 * s;
            let x = self.feet_world[s];
            put(&mut jac, row, 0, &base.r);
            put(&mut jac, row, 3, &(-skew(&(x.p - base.p)) * base.r));
            put(&mut jac, row + 3, 3, &base.r);
            for (k, &b) in self.legs[s].iter().enumerate() {
                let col = 6 + 6 * s + k;
                let (a, o) = joint_axis_world(model, d, b);
                let lin = a.cross(&(x.p - o));
                let com = a.cross(&(d.subtree_moment[b] - d.subtree_mass[b] * o)) / model.total_mass;
                for r in 0..3 {
                    jac[(r, col)] = com[r];
                    jac[(row + r, col)] = lin[r];
                    jac[(row + 3 + r, col)] = a[r];
                }
            }
        }
        put(&mut jac, 15, 3, &base.r);
        jac
    }

    /// `p += R dv`, `R <- R exp(dw)`, legs `+= dq` clamped; returns a body held at a limit.
    fn apply_step(&self, model: &Model, q: &mut DVector<f64>, dx: &Vec18) -> Option<usize> {
        let base = base_placement(q);
        let dp = base.r * Vector3::new(dx[0], dx[1], dx[2]);
        let dw = Vector3::new(dx[3], dx[4], dx[5]);
        let angle = dw.norm();
        let r = if angle > 0.0 { base.r * rot_axis(&(dw / angle), angle) } else { base.r };
        let quat = matrix_to_quat(&r);
        for k in 0..3 {
            q[k] += dp[k];
        }
        for k in 0..4 {
            q[3 + k] = quat[k];
        }
        let mut clamped = None;
        for s in 0..2 {
            for (k, &b) in self.legs[s].iter().enumerate() {
                let j = model.bodies[b].joint.as_ref().expect("leg body has a joint");
                let v = q[6 + b] + dx[6 + 6 * s + k];
                let c = v.clamp(j.lower, j.upper);
                if c != v {
                    clamped = Some(b);
                }
                q[6 + b] = c;
            }
        }
        clamped
    }
}

fn set3(e: &mut Vec18, row: usize, v: &Vector3<f64>) {
    for r in 0..3 {
        e[row + r] = v[r];
    }
}

fn put(jac: &mut Jac, row: usize, col: usize, m: &Matrix3<f64>) {
    jac.fixed_view_mut::<3, 3>(row, col).copy_from(m);
}
