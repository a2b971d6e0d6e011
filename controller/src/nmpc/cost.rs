//! The cost of eq. 5-8, `1/2 U'QU + p'U`, one method per term.
//!
//! Per axis, with `a = alpha`, `b = beta`, `c = gamma` (`docs/formulation.md`, "Cost"):
//!
//! ```text
//! J1 velocity    a/2 |M X''' + M_s c^ - Vref|^2       M: tracked velocity (mean over the window)
//! J3 CoP         b/2 |Pzu X''' + Pzs c^ - v f_k - V F|^2
//! J4 jerk        c/2 |X'''|^2
//! J2 yaw         a/2 sum_j n_j (theta_j - theta_ref_j)^2  (n_j samples of step j in the window)
//! pull           w/2 |F_j - nominal_j|^2                  (steps not yet in the window, or all steps)
//! damping        d/2 |dtheta|^2                          (proximal, on the Gauss-Newton step only)
//! ```
//!
//! The Hessian is rebuilt only when the schedule (and so the key) changes.

use super::lipm::LinearMap;
use super::problem::{IterationData, Problem};
use super::schedule::Support;
use crate::geometry::Pose2;
use crate::qp::QpProblem;
use crate::settings::VelocityTracking;
use nalgebra::{DMatrix, DVector};

/// The cost's workspace: `Q` for the current schedule (before pinning), `p`, scratch.
pub struct CostTerms {
    jerk_block: DMatrix<f64>,
    hessian: DMatrix<f64>,
    hessian_key: u64,
    gradient: DVector<f64>,
    residual: DVector<f64>,
}

impl CostTerms {
    pub fn new(problem: &Problem) -> Self {
        let (n, nv) = (problem.layout.n, problem.layout.variables());
        Self {
            jerk_block: DMatrix::zeros(n, n),
            hessian: DMatrix::zeros(nv, nv),
            hessian_key: 0,
            gradient: DVector::zeros(nv),
            residual: DVector::zeros(n),
        }
    }

    /// Writes `Q` into `qp.h` (when its key changed) and `Q U0 + p` into `qp.g`.
    pub fn build(&mut self, pb: &Problem, data: &IterationData, u0: &DVector<f64>, qp: &mut QpProblem) {
        let instantaneous = data.tracks_instantaneous_velocity();
        let key = ((data.schedule.hessian_key() * 2 + data.pin_first_step as u64) * 2 + instantaneous as u64) * 64
            + data.phase as u64;
        if key != self.hessian_key || qp.hessian_version == 0 {
            self.hessian.fill(0.0);
            self.velocity_hessian(pb, data, instantaneous);
            self.cop_hessian(pb, data);
            self.jerk_hessian(pb);
            self.place_jerk_blocks(pb);
            self.cop_step_hessian(pb, data);
            self.pull_hessian(pb, data);
            self.yaw_hessian(pb, data);
            self.hessian_key = key;
            qp.h.copy_from(&self.hessian);
            Self::yaw_damping(pb, qp);
            qp.hessian_version = qp.hessian_version.wrapping_add(1).max(1);
        }
        self.gradient.fill(0.0);
        self.velocity_gradient(pb, data, instantaneous);
        self.cop_gradient(pb, data);
        self.pull_and_yaw_gradient(pb, data, u0);
        // Gradient of the QP in dU: Q U0 + p.
        qp.g.gemv(1.0, &self.hessian, u0, 0.0);
        qp.g += &self.gradient;
    }

    fn velocity_map<'a>(pb: &'a Problem, data: &IterationData, instantaneous: bool) -> &'a LinearMap {
        if instantaneous {
            &pb.preview_at(data.phase).velocity
        } else {
            pb.tracked_velocity_at(data.phase)
        }
    }

    /// J1 on the jerks: `alpha M'M` (the jerk block starts here).
    fn velocity_hessian(&mut self, pb: &Problem, data: &IterationData, instantaneous: bool) {
        let vm = &Self::velocity_map(pb, data, instantaneous).jerk;
        self.jerk_block.gemm_tr(pb.settings.gains.alpha, vm, vm, 0.0);
    }

    /// J3 on the jerks: `beta Pzu'Pzu`.
    fn cop_hessian(&mut self, pb: &Problem, data: &IterationData) {
        let pzu = &pb.preview_at(data.phase).cop.jerk;
        self.jerk_block.gemm_tr(pb.settings.gains.beta, pzu, pzu, 1.0);
    }

    /// J4: `gamma I`.
    fn jerk_hessian(&mut self, pb: &Problem) {
        for i in 0..pb.layout.n {
            self.jerk_block[(i, i)] += pb.settings.gains.gamma;
        }
    }

    /// The jerk block, the same on both axes.
    fn place_jerk_blocks(&mut self, pb: &Problem) {
        let n = pb.layout.n;
        for axis in 0..2 {
            let (jo, _) = pb.layout.axis(axis);
            self.hessian.view_mut((jo, jo), (n, n)).copy_from(&self.jerk_block);
        }
    }

    /// J3 on the steps: the cross terms `-beta Pzu'V` and `beta V'V`.
    fn cop_step_hessian(&mut self, pb: &Problem, data: &IterationData) {
        let (n, beta, pzu) = (pb.layout.n, pb.settings.gains.beta, &pb.preview_at(data.phase).cop.jerk);
        let h = &mut self.hessian;
        for axis in 0..2 {
            let (jo, fo) = pb.layout.axis(axis);
            for i in 0..n {
                if let Support::Step(j) = data.schedule.sample(i) {
                    for a in 0..n {
                        h[(jo + a, fo + j)] -= beta * pzu[(i, a)];
                        h[(fo + j, jo + a)] -= beta * pzu[(i, a)];
                    }
                    h[(fo + j, fo + j)] += beta;
                }
            }
        }
    }

    /// Weight of the pull of step `j` towards its nominal place: `gains.unseen_step_weight` for a
    /// step not yet in the window (it needs a defined value), else `gains.step_nominal_weight`.
    fn pull_weight(pb: &Problem, data: &IterationData, j: usize) -> f64 {
        let g = &pb.settings.gains;
        if data.schedule.samples_in_step(j) == 0 {
            g.unseen_step_weight
        } else {
            g.step_nominal_weight
        }
    }

    fn pull_hessian(&mut self, pb: &Problem, data: &IterationData) {
        for axis in 0..2 {
            let (_, fo) = pb.layout.axis(axis);
            for j in 0..pb.layout.nf {
                self.hessian[(fo + j, fo + j)] += Self::pull_weight(pb, data, j);
            }
        }
    }

    /// J2 per sample: `alpha n_j` on the yaw of step `j`.
    fn yaw_hessian(&mut self, pb: &Problem, data: &IterationData) {
        for j in 0..pb.layout.nf {
            let nj = data.schedule.samples_in_step(j).max(1) as f64;
            let k = pb.layout.step_yaw(j);
            self.hessian[(k, k)] = pb.settings.gains.alpha * nj;
        }
    }

    /// The proximal damping of the yaws' Gauss-Newton step (`solver.yaw_damping`): in `qp.h` only,
    /// so it vanishes at a fixed point.
    fn yaw_damping(pb: &Problem, qp: &mut QpProblem) {
        for j in 0..pb.layout.nf {
            let k = pb.layout.step_yaw(j);
            qp.h[(k, k)] += pb.settings.solver.yaw_damping;
        }
    }

    /// J1: `p_X += alpha M'(M_s c^ - past / (W T) - Vref)`.
    fn velocity_gradient(&mut self, pb: &Problem, data: &IterationData, instantaneous: bool) {
        let (n, s) = (pb.layout.n, &pb.settings);
        let mean = s.gains.velocity_tracking == VelocityTracking::MeanOverStep && !instantaneous;
        let map = Self::velocity_map(pb, data, instantaneous);
        let window = s.velocity_window();
        let tw = window as f64 * s.timing.sample_period;
        for axis in 0..2 {
            let (c, (jo, _)) = (if axis == 0 { &data.com_x } else { &data.com_y }, pb.layout.axis(axis));
            for i in 0..n {
                let mut r = map.constant(i, c);
                if mean && i < window {
                    r -= data.past_com[i][axis] / tw;
                }
                self.residual[i] = r - data.velocity_ref[i][axis];
            }
            for a in 0..n {
                let mut sum = 0.0;
                for i in 0..n {
                    sum += map.jerk[(i, a)] * self.residual[i];
                }
                self.gradient[jo + a] += s.gains.alpha * sum;
            }
        }
    }

    /// J3: `p_X += beta Pzu' Zs`, `p_F -= beta V' Zs`, `Zs = Pzs c^ - v f_k` (the mid-point of
    /// the feet in double support).
    fn cop_gradient(&mut self, pb: &Problem, data: &IterationData) {
        let (n, beta, cop) = (pb.layout.n, pb.settings.gains.beta, &pb.preview_at(data.phase).cop);
        for axis in 0..2 {
            let (c, (jo, fo)) = (if axis == 0 { &data.com_x } else { &data.com_y }, pb.layout.axis(axis));
            for i in 0..n {
                let fixed = data.fixed_reference(data.schedule.sample(i)).map_or(0.0, |f| f[axis]);
                self.residual[i] = cop.constant(i, c) - fixed;
            }
            for a in 0..n {
                let mut sum = 0.0;
                for i in 0..n {
                    sum += cop.jerk[(i, a)] * self.residual[i];
                }
                self.gradient[jo + a] += beta * sum;
            }
            for i in 0..n {
                if let Support::Step(j) = data.schedule.sample(i) {
                    self.gradient[fo + j] -= beta * self.residual[i];
                }
            }
        }
    }

    /// The pull towards the nominal steps and J2's `-alpha n_j theta_ref_j`, with the reference
    /// yaw `theta_ref_j = theta_support + (j + 1) T_step wz` (the sign that makes it track).
    fn pull_and_yaw_gradient(&mut self, pb: &Problem, data: &IterationData, u0: &DVector<f64>) {
        let (l, sched) = (pb.layout, &data.schedule);
        let mut nominal = [Pose2::default(); 8];
        for (j, nom) in nominal.iter_mut().enumerate().take(l.nf) {
            *nom = pb.nominal_step(data, u0, j);
        }
        let ts_w = data.command[2] * pb.settings.timing.step_period();
        for (j, nom) in nominal.iter().enumerate().take(l.nf) {
            let nj = sched.samples_in_step(j).max(1) as f64;
            let w = Self::pull_weight(pb, data, j);
            self.gradient[l.step_x(j)] -= w * nom.x;
            self.gradient[l.step_y(j)] -= w * nom.y;
            let wz_step = if sched.all_double() { 0.0 } else { ts_w };
            let theta_ref = data.support.yaw + (j + 1) as f64 * wz_step;
            self.gradient[l.step_yaw(j)] -= pb.settings.gains.alpha * nj * theta_ref;
        }
    }

    /// The cost `J(U)` itself (with its constant terms, without the yaw damping, which is zero at
    /// a solution): comparable between iterations with different schedules.
    pub fn value(&mut self, pb: &Problem, data: &IterationData, u: &DVector<f64>) -> f64 {
        let (l, s) = (pb.layout, &pb.settings);
        let (n, g) = (l.n, &s.gains);
        let instantaneous = data.tracks_instantaneous_velocity();
        let mean = g.velocity_tracking == VelocityTracking::MeanOverStep && !instantaneous;
        let map = Self::velocity_map(pb, data, instantaneous);
        let window = s.velocity_window();
        let tw = window as f64 * s.timing.sample_period;
        let mut j = 0.0;
        for axis in 0..2 {
            let (c, (jo, fo)) = (if axis == 0 { &data.com_x } else { &data.com_y }, l.axis(axis));
            let jerk = u.rows(jo, n);
            for i in 0..n {
                let mut v = map.eval(i, c, jerk.as_slice());
                if mean && i < window {
                    v -= data.past_com[i][axis] / tw;
                }
                let dv = v - data.velocity_ref[i][axis];
                let support = match data.schedule.sample(i) {
                    Support::Step(k) => u[fo + k],
                    other => data.fixed_reference(other).map_or(0.0, |f| f[axis]),
                };
                let dz = pb.preview_at(data.phase).cop.eval(i, c, jerk.as_slice()) - support;
                j += 0.5 * (g.alpha * dv * dv + g.beta * dz * dz + g.gamma * jerk[i] * jerk[i]);
            }
        }
        let ts_w = data.command[2] * s.timing.step_period();
        for k in 0..l.nf {
            let nom = pb.nominal_step(data, u, k);
            let w = Self::pull_weight(pb, data, k);
            let (dx, dy) = (u[l.step_x(k)] - nom.x, u[l.step_y(k)] - nom.y);
            let nk = data.schedule.samples_in_step(k).max(1) as f64;
            let wz_step = if data.schedule.all_double() { 0.0 } else { ts_w };
            let dth = u[l.step_yaw(k)] - (data.support.yaw + (k + 1) as f64 * wz_step);
            j += 0.5 * (w * (dx * dx + dy * dy) + g.alpha * nk * dth * dth);
        }
        j
    }
}
