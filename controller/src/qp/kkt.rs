//! KKT residuals of a primal-dual pair, the yardstick for cross-checking QP solvers.
//!
//! With the sign convention of [`QpSolution`] (`H x + g + A'y + z = 0`, positive multipliers on
//! upper sides), each residual is reported absolute and scaled (dimensionless, infinity norms):
//!
//! - stationarity `|Hx + g + A'y + z| / (1 + max(|Hx|, |g|, |A'y|, |z|))`;
//! - primal: the worst violation of a side with bound `b` of row `a`, over `1 + max(|b|, |a|'|x|)`;
//! - complementarity: the worst `min(w / (1 + |(y, z)|), s / (1 + max(|b|, |a|'|x|)))` over sides
//!   with multiplier `w > 0` and slack `s >= 0` (absolute: the worst `w s`);
//! - dual sign: the worst multiplier on a side whose bound is infinite, over `1 + |(y, z)|`.
//!
//! [`agreement`] compares a solution with a reference one (e.g. from another solver).

use super::{QpProblem, QpSolution};
use nalgebra::DVector;

/// Residuals of the KKT conditions at a solution; see the [module documentation](self).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KktResiduals {
    pub stationarity: f64,
    pub primal: f64,
    pub complementarity: f64,
    pub dual_sign: f64,
    pub stationarity_abs: f64,
    pub primal_abs: f64,
    pub complementarity_abs: f64,
    pub dual_sign_abs: f64,
}

impl KktResiduals {
    /// The largest scaled residual.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.complementarity).max(self.dual_sign)
    }
}

/// One side of a constraint: bound `b`, value `v = a'x`, rounding scale `|a|'|x|`, multiplier `w`
/// (already signed so that `w > 0` pushes the right way), `upper` for `v <= b`.
struct Side {
    b: f64,
    v: f64,
    scale: f64,
    w: f64,
    upper: bool,
}

/// KKT residuals of `sol` for `qp` (allocates; not for the control loop).
pub fn kkt_residuals(qp: &QpProblem, sol: &QpSolution) -> KktResiduals {
    let (n, m) = (qp.n(), qp.m());
    let hx = &qp.h * &sol.x;
    let aty = qp.a.transpose() * &sol.y;
    let ax = &qp.a * &sol.x;
    let abs_ax = qp.a.abs() * sol.x.abs();
    let mut out = KktResiduals::default();
    let mut scale: f64 = 0.0;
    for j in 0..n {
        let r = hx[j] + qp.g[j] + aty[j] + sol.z[j];
        out.stationarity_abs = out.stationarity_abs.max(r.abs());
        scale = scale.max(hx[j].abs()).max(qp.g[j].abs()).max(aty[j].abs()).max(sol.z[j].abs());
    }
    out.stationarity = out.stationarity_abs / (1.0 + scale);
    let wmax = sol.y.amax().max(sol.z.amax());
    let rows = (0..m).map(|i| (qp.lb[i], qp.ub[i], ax[i], abs_ax[i], sol.y[i]));
    let vars = (0..n).map(|j| (qp.xlb[j], qp.xub[j], sol.x[j], sol.x[j].abs(), sol.z[j]));
    for (lo, hi, v, s, mult) in rows.chain(vars) {
        let lower = Side { b: lo, v, scale: s, w: -mult, upper: false };
        let upper = Side { b: hi, v, scale: s, w: mult, upper: true };
        for side in [lower, upper] {
            let w = side.w.max(0.0);
            if !side.b.is_finite() {
                out.dual_sign_abs = out.dual_sign_abs.max(w);
                continue;
            }
            let slack = if side.upper { side.b - side.v } else { side.v - side.b };
            let rel = 1.0 + side.b.abs().max(side.scale);
            out.primal_abs = out.primal_abs.max(-slack);
            out.primal = out.primal.max(-slack / rel);
            if w > 0.0 && slack > 0.0 {
                out.complementarity_abs = out.complementarity_abs.max(w * slack);
                out.complementarity = out.complementarity.max((w / (1.0 + wmax)).min(slack / rel));
            }
        }
    }
    out.dual_sign = out.dual_sign_abs / (1.0 + wmax);
    out
}

/// How a solution agrees with a reference solution `xr` of the same QP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// `|x - xr|_inf / (1 + max(|x|_inf, |xr|_inf))`.
    pub x: f64,
    /// `|f(x) - f(xr)| / (1 + |f(x)|)`.
    pub objective: f64,
    /// The difference in `x` is explained by the reference being suboptimal: with `sol` optimal,
    /// every `xr` satisfies `f(xr) - f(x) >= 1/2 |xr - x|_H^2 - sum_i |w_i| viol_i(xr)` (`w` the
    /// multipliers of `sol`), and this holds here (to a relative `1e-3` and `1e-12 (1 + |f|)`).
    /// False when `sol` is not the optimum while `xr` is.
    pub explained_by_reference_gap: bool,
}

/// Compares `sol` (assumed optimal, with its multipliers) with a reference point `xr`.
pub fn agreement(qp: &QpProblem, sol: &QpSolution, xr: &DVector<f64>) -> Agreement {
    let x = &sol.x;
    let (f, fr) = (qp.objective(x), qp.objective(xr));
    let e = xr - x;
    let curvature = 0.5 * e.dot(&(&qp.h * &e));
    let w1 = sol.y.lp_norm(1) + sol.z.lp_norm(1);
    let slack = 1e-12 * (1.0 + f.abs()) + w1 * qp.max_violation(xr);
    Agreement {
        x: e.amax() / (1.0 + x.amax().max(xr.amax())),
        objective: (f - fr).abs() / (1.0 + f.abs()),
        explained_by_reference_gap: curvature <= (fr - f) * (1.0 + 1e-3) + slack,
    }
}
