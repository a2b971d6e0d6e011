//! The recovery QP, solved when the QP of an iteration is infeasible (`docs/recovery.md`).
//!
//! It is the iteration's QP with two slacks `s >= 0`, each of cost `rho/2 s^2 + rho s`: the first
//! relaxes the obstacles' security margins ([`MARGIN_PENALTY`]), the second everything else the
//! [`Recovery`] tier allows ([`SOFT_PENALTY`], far higher: a step into the margin is better than a
//! plan that cannot be walked). The executed period's CoP, the transfer rows and the yaw rows
//! always stay hard, and extra "contact" rows keep every step off the obstacles themselves
//! (`R` plus the foot's half diagonal).

use super::problem::Problem;
use crate::qp::QpProblem;

/// Penalty of the recovery QP's slack on the dynamics (quadratic and linear), far above any
/// multiplier of the hard problem so that the slack is zero whenever the hard rows are feasible.
pub const SOFT_PENALTY: f64 = 1e7;
/// Penalty of the recovery QP's slack on obstacle security margins, ten thousand times cheaper
/// than relaxing the dynamics, whose slack, once the plan can no longer catch the CoM, grows by
/// `e^(omega T)` every iteration (a fall); the contact rows still keep the sole off the obstacle.
/// One-hour soaks, seeds 1-560: 22 falls at 1e6 (the recovery kept the margin to 1-3 cm and let
/// the CoM go), 4 at 1e4, none at 1e3 (none at 1e2 either, seeds 1-200).
pub const MARGIN_PENALTY: f64 = 1e3;

/// What the recovery QP may relax, besides every constraint on the future (CoP after the
/// executed period, terminal capture point).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Reachability stays hard; obstacle rows keep the step off the obstacle itself and relax only
    /// its security margin.
    KeepKinematics,
    /// Reachability and whole obstacle rows too: the last resort.
    RelaxAll,
}

impl Problem {
    /// Writes into `soft` the recovery QP of `qp` for tier `level`, slack prices `[rho_margin,
    /// rho]`. Its first `n` variables are those of `qp`, then the margin slack and the other one;
    /// its last [`Problem::contact_rows`] rows are the contact rows.
    pub fn soften(&self, qp: &QpProblem, soft: &mut QpProblem, [rho_margin, rho]: [f64; 2], level: Recovery) {
        let (n, m) = (qp.n(), qp.m());
        let (km, k) = (n, n + 1);
        soft.h.fill(0.0);
        soft.h.view_mut((0, 0), (n, n)).copy_from(&qp.h);
        soft.h[(km, km)] = rho_margin;
        soft.h[(k, k)] = rho;
        soft.g.rows_mut(0, n).copy_from(&qp.g);
        soft.g[km] = rho_margin;
        soft.g[k] = rho;
        soft.a.fill(0.0);
        soft.a.view_mut((0, 0), (m, n)).copy_from(&qp.a);
        soft.lb.rows_mut(0, m).copy_from(&qp.lb);
        soft.ub.rows_mut(0, m).copy_from(&qp.ub);
        soft.xlb.rows_mut(0, n).copy_from(&qp.xlb);
        soft.xub.rows_mut(0, n).copy_from(&qp.xub);
        for v in [km, k] {
            soft.xlb[v] = 0.0;
            soft.xub[v] = f64::INFINITY;
        }
        self.yaw_trust_region(qp, soft);
        let rows = self.rows;
        let kinematics = level == Recovery::KeepKinematics;
        for r in 0..m {
            let hard = rows.executed_period().contains(&r)
                || (rows.transfer..rows.reach).contains(&r)
                || (rows.yaw..rows.obstacle).contains(&r)
                || (kinematics && (rows.reach..rows.yaw).contains(&r));
            let column = if kinematics && r >= rows.obstacle { km } else { k };
            soft.a[(r, column)] = if hard {
                0.0
            } else if qp.ub[r].is_finite() {
                -1.0
            } else if qp.lb[r].is_finite() {
                1.0
            } else {
                0.0
            };
        }
        self.contact(qp, soft, kinematics);
        soft.hessian_version = soft.hessian_version.wrapping_add(1).max(1);
    }

    /// Trust region on the yaws, `theta_max` (the most one step may turn), widened by what the
    /// yaw rows need at `U0`: with slacks priced far above the cost, the linearised rotation is
    /// otherwise exploited at full 2 theta_max. In 1-hour soaks (margin priced 1e6), 0.05 rad to
    /// theta_max fell about as often (17 of 400 seeds each); wider far more (0.2 rad: 36 of 160).
    fn yaw_trust_region(&self, qp: &QpProblem, soft: &mut QpProblem) {
        let yaw_violation = |j: usize| {
            let r = self.rows.yaw + j;
            if j < self.layout.nf {
                qp.lb[r].max(-qp.ub[r]).max(0.0)
            } else {
                0.0
            }
        };
        for j in 0..self.layout.nf {
            let radius = self.settings.reachability.theta_max + yaw_violation(j) + yaw_violation(j + 1);
            let v = self.layout.step_yaw(j);
            soft.xlb[v] = soft.xlb[v].max(-radius);
            soft.xub[v] = soft.xub[v].min(radius);
        }
    }

    /// The contact rows: each obstacle row again, with its bound lowered by the security margin
    /// less the foot's half diagonal (in tier [`Recovery::KeepKinematics`] only).
    fn contact(&self, qp: &QpProblem, soft: &mut QpProblem, kinematics: bool) {
        let (n, m) = (qp.n(), qp.m());
        let relaxed_margin = (self.settings.obstacles.security_margin - self.foot_radius).max(0.0);
        for c in 0..self.contact_rows() {
            let (r, sr) = (self.rows.obstacle + c, m + c);
            let active = kinematics && qp.lb[r].is_finite();
            if active {
                soft.a.view_mut((sr, 0), (1, n)).copy_from(&qp.a.view((r, 0), (1, n)));
            }
            soft.lb[sr] = if active { qp.lb[r] - relaxed_margin } else { f64::NEG_INFINITY };
            soft.ub[sr] = f64::INFINITY;
        }
    }

    /// Rows the recovery QP adds to the problem's (one per obstacle and previewed step).
    pub fn contact_rows(&self) -> usize {
        self.rows.total - self.rows.obstacle
    }

    /// A fresh recovery QP for [`Problem::soften`].
    pub fn new_recovery_qp(&self) -> QpProblem {
        QpProblem::new(self.layout.variables() + 2, self.rows.total + self.contact_rows())
    }
}
