//! Random QPs of the NMPC's size, shared by `tests/qp_active_set.rs` (through `common`) and
//! `benches/qp.rs` (which includes this file and `rng.rs` with `#[path]`, as siblings: the
//! generator is `super::rng::Rng` in both).

use super::rng::Rng;
use footfall::qp::QpProblem;
use nalgebra::{DMatrix, DVector};

/// A dense QP: `H = M'M + 1e-5 I` with column scales `10^U(-2.5, 1.5)` (entries of `H` spanning
/// about `1e-5..1e3`), rows of mixed scale (some sparse), a mix of two-sided, one-sided, free and
/// equality rows and boxed, one-sided and free variables, all satisfied at a random `x0`; the cost
/// pulls towards a point far from `x0`, so that many constraints are active.
pub fn generic_qp(rng: &mut Rng, n: usize, m: usize) -> (QpProblem, DVector<f64>) {
    let mut qp = QpProblem::new(n, m);
    let k = n + 5;
    let scales: Vec<f64> = (0..n).map(|_| 10f64.powf(rng.uniform(-2.5, 1.5))).collect();
    let mm = DMatrix::from_fn(k, n, |_, j| rng.normal() * scales[j] / (k as f64).sqrt());
    qp.h = mm.transpose() * &mm + DMatrix::identity(n, n) * 1e-5;
    let x0 = DVector::from_fn(n, |_, _| rng.normal());
    for i in 0..m {
        let scale = 10f64.powf(rng.uniform(-1.0, 1.0));
        if rng.unit() < 0.2 {
            for _ in 0..3 + rng.below(3) {
                let j = rng.below(n);
                qp.a[(i, j)] = rng.normal() * scale;
            }
        } else {
            for j in 0..n {
                qp.a[(i, j)] = rng.normal() * scale;
            }
        }
    }
    let ax0 = &qp.a * &x0;
    let mut equalities = 0;
    for i in 0..m {
        let norm = qp.a.row(i).norm();
        let mut slack = || if rng.unit() < 0.2 { 0.0 } else { rng.normal().abs() * 0.5 * norm };
        let (s1, s2) = (slack(), slack());
        let kind = rng.unit();
        let (lo, hi) = if kind < 0.03 && equalities < n / 4 {
            equalities += 1;
            (ax0[i], ax0[i])
        } else if kind < 0.5 {
            (ax0[i] - s1, ax0[i] + s2)
        } else if kind < 0.72 {
            (f64::NEG_INFINITY, ax0[i] + s2)
        } else if kind < 0.94 {
            (ax0[i] - s1, f64::INFINITY)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        qp.lb[i] = lo;
        qp.ub[i] = hi;
    }
    for j in 0..n {
        let kind = rng.unit();
        if kind < 0.5 {
            qp.xlb[j] = x0[j] - rng.uniform(0.1, 2.0);
            qp.xub[j] = x0[j] + rng.uniform(0.1, 2.0);
        } else if kind < 0.6 {
            qp.xub[j] = x0[j] + rng.uniform(0.0, 1.0);
        } else if kind < 0.7 {
            qp.xlb[j] = x0[j] - rng.uniform(0.0, 1.0);
        }
    }
    let target = &x0 + DVector::from_fn(n, |_, _| 3.0 * rng.normal());
    qp.g = -(&qp.h * target) + DVector::from_fn(n, |_, _| 1e-3 * rng.normal());
    (qp, x0)
}

/// A QP with the structure of the NMPC's (`docs/formulation.md`): `U = [X, Fx, Y, Fy, Theta]`,
/// 38 variables, the LIPM cost with `alpha, beta, gamma = 2.5, 1e3, 1e-5` for a random support
/// schedule, and the linearised CoP (4 rows per sample), reachability (5 per step), orientation and
/// obstacle rows at a random plan `u0`; right-hand sides keep `u0` feasible with random margins
/// (some zero), step 0 is pinned when at most two samples remain, and the cost pulls away from `u0`.
pub fn nmpc_qp(rng: &mut Rng) -> (QpProblem, DVector<f64>) {
    const N: usize = 16;
    let (t, h, grav) = (0.1, 0.814, 9.81);
    let (alpha, beta, gamma) = (2.5, 1e3, 1e-5);
    let (ix, ifx, iy, ify, ith) = (0, N, N + 2, 2 * N + 2, 2 * N + 4);
    let n = 2 * N + 6;
    let n_rem = 1 + rng.below(8);
    let step_of = |i: usize| {
        if i < n_rem {
            None
        } else if i < n_rem + 8 {
            Some(0)
        } else {
            Some(1)
        }
    };
    let pvu = DMatrix::from_fn(N, N, |i, j| if j <= i { (2.0 * (i - j) as f64 + 1.0) * t * t / 2.0 } else { 0.0 });
    let pzu = DMatrix::from_fn(N, N, |i, j| {
        let d = (i - j.min(i)) as f64;
        if j <= i {
            (3.0 * d * d + 3.0 * d + 1.0) * t.powi(3) / 6.0 - t * h / grav
        } else {
            0.0
        }
    });
    let v = DMatrix::from_fn(N, 2, |i, j| if step_of(i) == Some(j) { 1.0 } else { 0.0 });
    let qxx = pvu.transpose() * &pvu * alpha + pzu.transpose() * &pzu * beta + DMatrix::identity(N, N) * gamma;
    let qxf = -(pzu.transpose() * &v) * beta;
    let mut qff = v.transpose() * &v * beta;
    let counts: Vec<f64> = (0..2).map(|j| v.column(j).sum()).collect();
    for j in 0..2 {
        if counts[j] == 0.0 {
            qff[(j, j)] = 1.0;
        }
    }
    let mut qp = QpProblem::new(n, 0);
    for o in [ix, iy] {
        qp.h.view_mut((o, o), (N, N)).copy_from(&qxx);
        qp.h.view_mut((o, o + N), (N, 2)).copy_from(&qxf);
        qp.h.view_mut((o + N, o), (2, N)).copy_from(&qxf.transpose());
        qp.h.view_mut((o + N, o + N), (2, 2)).copy_from(&qff);
    }
    for (j, count) in counts.iter().enumerate() {
        qp.h[(ith + j, ith + j)] = alpha * count.max(1.0);
    }
    // A plan u0 and the current support foot (position f_k, yaw th_k).
    let th_k = rng.uniform(-3.0, 3.0);
    let side = if rng.unit() < 0.5 { 1.0 } else { -1.0 };
    let (c, s) = (th_k.cos(), th_k.sin());
    let mut u0 = DVector::zeros(n);
    for i in 0..N {
        u0[ix + i] = rng.normal();
        u0[iy + i] = rng.normal();
    }
    let mut prev = (rng.normal(), rng.normal(), th_k);
    for j in 0..2 {
        let (lx, ly) = (rng.uniform(-0.2, 0.2), -side * (if j == 0 { 1.0 } else { -1.0 }) * rng.uniform(0.2, 0.3));
        let (cp, sp) = (prev.2.cos(), prev.2.sin());
        u0[ifx + j] = prev.0 + cp * lx - sp * ly;
        u0[ify + j] = prev.1 + sp * lx + cp * ly;
        u0[ith + j] = prev.2 + rng.uniform(-0.17, 0.17);
        prev = (u0[ifx + j], u0[ify + j], u0[ith + j]);
    }
    let fk = (u0[ifx] - (c * 0.0 - s * -side * 0.2), u0[ify] - (s * 0.0 + c * -side * 0.2));
    let mut rows: Vec<(DVector<f64>, f64, f64)> = Vec::new();
    let zx = &pzu * u0.rows(ix, N);
    let zy = &pzu * u0.rows(iy, N);
    for i in 0..N {
        let (fx, fy, th, foot) = match step_of(i) {
            None => (fk.0, fk.1, th_k, None),
            Some(j) => (u0[ifx + j], u0[ify + j], u0[ith + j], Some(j)),
        };
        let (c, s) = (th.cos(), th.sin());
        let (ex, ey) = (zx[i] - fx, zy[i] - fy);
        // Foot-frame CoP: (c ex + s ey, -s ex + c ey), its derivatives along x, y and theta.
        for (gx, gy, gth) in [(c, s, -s * ex + c * ey), (-s, c, -c * ex - s * ey)] {
            for sign in [1.0, -1.0] {
                let mut a = DVector::zeros(n);
                for k in 0..N {
                    a[ix + k] = sign * gx * pzu[(i, k)];
                    a[iy + k] = sign * gy * pzu[(i, k)];
                }
                if let Some(j) = foot {
                    a[ifx + j] = -sign * gx;
                    a[ify + j] = -sign * gy;
                    a[ith + j] = sign * gth;
                }
                rows.push((a, f64::NEG_INFINITY, 0.0));
            }
        }
    }
    let polygon = [(-0.28, -0.2), (-0.2, -0.3), (0.0, -0.4), (0.2, -0.3), (0.28, -0.2)];
    for j in 0..2 {
        for e in 0..4 {
            let (p, q) = (polygon[e], polygon[e + 1]);
            let (nx, ny) = (q.1 - p.1, -(q.0 - p.0));
            let mut a = DVector::zeros(n);
            let pth = if j == 0 { th_k } else { u0[ith] };
            let (c, s) = (pth.cos(), pth.sin());
            // n' R(pth)^T (f_j - f_prev) <= b, with its derivatives.
            let (gx, gy) = (nx * c + ny * -s, nx * s + ny * c);
            a[ifx + j] = gx;
            a[ify + j] = gy;
            if j == 1 {
                a[ifx] = -gx;
                a[ify] = -gy;
                a[ith] = rng.normal() * 0.1;
            }
            rows.push((a, f64::NEG_INFINITY, 0.0));
        }
    }
    for j in 0..2 {
        let mut a = DVector::zeros(n);
        a[ith + j] = 1.0;
        if j == 1 {
            a[ith] = -1.0;
        }
        rows.push((a, -0.17, 0.17));
    }
    for _ in 0..rng.below(4) {
        let (j, phi) = (rng.below(2), rng.uniform(0.0, std::f64::consts::TAU));
        let mut a = DVector::zeros(n);
        a[ifx + j] = 2.0 * 0.63 * phi.cos();
        a[ify + j] = 2.0 * 0.63 * phi.sin();
        rows.push((a, 0.0, f64::INFINITY));
    }
    // Right-hand sides: u0 feasible, margins random, some zero (active at u0).
    let m = rows.len();
    let mut full = QpProblem::new(n, m);
    full.h = qp.h;
    for (i, (a, lo, hi)) in rows.into_iter().enumerate() {
        full.a.set_row(i, &a.transpose());
        let val = a.dot(&u0);
        let norm = a.norm();
        let mut margin = || if rng.unit() < 0.25 { 0.0 } else { rng.uniform(0.0, 0.05) * norm };
        full.lb[i] = if lo.is_finite() { val + lo - margin() } else { lo };
        full.ub[i] = if hi.is_finite() { val + hi + margin() } else { hi };
        if lo.is_finite() && hi.is_finite() {
            full.lb[i] = val - margin().max(0.01);
            full.ub[i] = val + margin().max(0.01);
        }
    }
    if n_rem <= 2 {
        for k in [ifx, ify] {
            full.xlb[k] = u0[k];
            full.xub[k] = u0[k];
        }
    }
    if rng.unit() < 0.5 {
        for k in (ix..ix + N).chain(iy..iy + N) {
            full.xlb[k] = u0[k] - 3.0;
            full.xub[k] = u0[k] + 3.0;
        }
    }
    let mut pull = DVector::zeros(n);
    for k in 0..n {
        pull[k] = if k < ifx || (iy..ify).contains(&k) { 2.0 } else { 0.15 } * rng.normal();
    }
    full.g = -(&full.h * (&u0 + pull));
    (full, u0)
}

/// A sequence of QPs drifting slowly from `base` (feasible at `x0`), as between NMPC iterations:
/// `A` and the target of the cost move a little each step, the bounds follow so that `x0` stays feasible.
pub fn drifting(rng: &mut Rng, (base, x0): &(QpProblem, DVector<f64>), steps: usize) -> Vec<QpProblem> {
    let mut qp = base.clone();
    let mut out = Vec::new();
    for _ in 0..steps {
        let target_shift = DVector::from_fn(qp.n(), |_, _| 0.01 * rng.normal());
        qp.g -= &qp.h * target_shift;
        let before = &qp.a * x0;
        for i in 0..qp.m() {
            for j in 0..qp.n() {
                qp.a[(i, j)] *= 1.0 + 1e-3 * rng.normal();
            }
        }
        let moved = &qp.a * x0 - before;
        qp.lb += &moved;
        qp.ub += &moved;
        out.push(qp.clone());
    }
    out
}
