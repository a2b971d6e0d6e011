//! QP solve times on realistic random QPs of the NMPC's size: the active-set solver cold and warm
//! (hot start from the previous QP of a slowly drifting sequence, as between NMPC iterations)
//! against Clarabel. Besides criterion's figures it prints, per solver, the median, p90 and max of
//! single solves and the active-set changes per solve.
//!
//! The generators mirror those of `tests/qp_active_set.rs` (the bench cannot import a test).

use criterion::{criterion_group, criterion_main, Criterion};
use footfall::qp::active_set::{ActiveSetSettings, ActiveSetSolver};
use footfall::qp::{ClarabelSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::time::{Duration, Instant};

struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    fn below(&mut self, k: usize) -> usize {
        (self.unit() * k as f64) as usize
    }

    /// Standard normal (Box-Muller).
    fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// A dense QP: `H = M'M + 1e-5 I` with column scales `10^U(-2.5, 1.5)` (entries of `H` spanning
/// about `1e-5..1e3`), rows of mixed scale (some sparse), a mix of two-sided, one-sided, free and
/// equality rows and boxed, one-sided and free variables, all satisfied at a random `x0`; the cost
/// pulls towards a point far from `x0`, so that many constraints are active.
fn generic_qp(rng: &mut Rng, n: usize, m: usize) -> (QpProblem, DVector<f64>) {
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

/// A QP with the structure of the NMPC's (DESIGN.md sections 1-3): `U = [X, Fx, Y, Fy, Theta]`,
/// 38 variables, the LIPM cost with `alpha, beta, gamma = 2.5, 1e3, 1e-5` for a random support
/// schedule, and the linearised CoP (4 rows per sample), reachability (5 per step), orientation and
/// obstacle rows at a random plan `u0`; right-hand sides keep `u0` feasible with random margins
/// (some zero), step 0 is pinned when at most two samples remain, and the cost pulls away from `u0`.
fn nmpc_qp(rng: &mut Rng) -> (QpProblem, DVector<f64>) {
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
fn drifting(rng: &mut Rng, (base, x0): &(QpProblem, DVector<f64>), steps: usize) -> Vec<QpProblem> {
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

/// `sequences` drifting sequences of `steps` QPs each, from bases made by `make`.
fn sequences(
    seed: u64,
    sequences: usize,
    steps: usize,
    make: impl Fn(&mut Rng) -> (QpProblem, DVector<f64>),
) -> Vec<Vec<QpProblem>> {
    let mut rng = Rng(seed);
    (0..sequences)
        .map(|_| {
            let base = make(&mut rng);
            drifting(&mut rng, &base, steps)
        })
        .collect()
}

/// Runs `solver` over the sequences in order (calling `reset` at the start of each), returning
/// the time of each solve after the first of its sequence, and the total active-set changes
/// reported by `changes` over those solves. The first solve of each sequence is untimed: it only
/// gives the warm start something to start from.
fn timed_pass<S: QpSolver>(
    solver: &mut S,
    seqs: &[Vec<QpProblem>],
    changes: impl Fn(&S) -> usize,
) -> (Vec<Duration>, usize, usize) {
    let mut times = Vec::new();
    let (mut total_changes, mut failures) = (0, 0);
    for seq in seqs {
        solver.reset();
        let mut sol = QpSolution::new(seq[0].n(), seq[0].m());
        solver.solve(&seq[0], &mut sol);
        for qp in &seq[1..] {
            let t = Instant::now();
            let status = solver.solve(black_box(qp), &mut sol);
            times.push(t.elapsed());
            total_changes += changes(solver);
            failures += (status != QpStatus::Solved) as usize;
        }
    }
    (times, total_changes, failures)
}

fn report<S: QpSolver>(label: &str, solver: &mut S, seqs: &[Vec<QpProblem>], changes: impl Fn(&S) -> usize + Copy) {
    timed_pass(solver, seqs, changes);
    let (mut times, total_changes, failures) = timed_pass(solver, seqs, changes);
    times.sort();
    let q = |p: f64| times[((times.len() - 1) as f64 * p) as usize].as_secs_f64() * 1e3;
    println!(
        "{label:<20} median {:.4} ms  p90 {:.4} ms  max {:.4} ms  active-set changes/solve {:>6.2}  not solved {failures}/{}",
        q(0.5),
        q(0.9),
        q(1.0),
        total_changes as f64 / times.len() as f64,
        times.len()
    );
}

fn cold() -> ActiveSetSolver {
    ActiveSetSolver::with_settings(ActiveSetSettings { warm_start: false, ..Default::default() })
        .expect("valid settings")
}

/// One criterion benchmark: each iteration solves the next QP of the sequences, in order, timing
/// only solves after the first of a sequence (as [`timed_pass`]).
fn bench_solver<S: QpSolver>(c: &mut Criterion, name: &str, mut solver: S, seqs: &[Vec<QpProblem>]) {
    let mut sol = QpSolution::new(seqs[0][0].n(), seqs[0][0].m());
    let (mut s, mut k) = (0, 0);
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                if k == 0 {
                    sol = QpSolution::new(seqs[s][0].n(), seqs[s][0].m());
                    solver.reset();
                    solver.solve(&seqs[s][0], &mut sol);
                    k = 1;
                }
                let t = Instant::now();
                let status = solver.solve(black_box(&seqs[s][k]), &mut sol);
                total += t.elapsed();
                assert_eq!(status, QpStatus::Solved, "{name}: sequence {s}, QP {k}");
                k += 1;
                if k == seqs[s].len() {
                    (s, k) = ((s + 1) % seqs.len(), 0);
                }
            }
            total
        })
    });
}

fn bench(c: &mut Criterion) {
    let families: [(&str, Vec<Vec<QpProblem>>); 2] = [
        ("generic n=38 m=200", sequences(1, 20, 10, |rng| generic_qp(rng, 38, 200))),
        ("nmpc-like n=38 m~80", sequences(2, 20, 10, nmpc_qp)),
    ];
    for (family, seqs) in &families {
        println!("{family}: {} sequences of {} QPs, timing QPs 2..{}", seqs.len(), seqs[0].len(), seqs[0].len());
        report("  active_set cold", &mut cold(), seqs, |s| s.last_active_set_changes());
        report("  active_set warm", &mut ActiveSetSolver::new(), seqs, |s| s.last_active_set_changes());
        report("  clarabel", &mut ClarabelSolver::new(), seqs, |_| 0);
        let tag = if family.starts_with("generic") { "generic" } else { "nmpc" };
        bench_solver(c, &format!("qp/{tag}/active_set_cold"), cold(), seqs);
        bench_solver(c, &format!("qp/{tag}/active_set_warm"), ActiveSetSolver::new(), seqs);
        bench_solver(c, &format!("qp/{tag}/clarabel"), ClarabelSolver::new(), seqs);
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
