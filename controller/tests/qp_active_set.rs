//! The dense active-set solver: classic cases with known solutions, failure statuses, warm start,
//! allocation-free solves, and cross-checks against Clarabel on thousands of seeded random QPs of
//! the NMPC's size (run with `--release --nocapture` to see the figures). The production
//! `ClarabelSolver` stops at gaps of `1e-8`, which on these Hessians (eigenvalues down to `1e-5`)
//! leaves `x` accurate to about `1e-2..1e-4` only; `x` is therefore compared with a
//! tight-tolerance Clarabel reference (module `reference`).

mod common;

use common::qp_gen::{drifting, generic_qp, nmpc_qp};
use common::Rng;
use footfall::qp::active_set::{ActiveSetSettings, ActiveSetSolver};
use footfall::qp::kkt::{agreement, kkt_residuals, KktResiduals};
use footfall::qp::{ClarabelSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

// ---------------------------------------------------------------------------------------------
// Allocation counter (per thread, only while armed).

struct CountingAlloc;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.try_with(|a| a.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        System.alloc(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.try_with(|a| a.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Allocations made by `f` on this thread.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

// ---------------------------------------------------------------------------------------------
// Random QPs (seeded generator and the generators shared with `benches/qp.rs` from common).

/// Either generator, the NMPC-like one with probability `p_nmpc`.
fn random_qp(rng: &mut Rng, p_nmpc: f64) -> (QpProblem, DVector<f64>) {
    if rng.unit() < p_nmpc {
        nmpc_qp(rng)
    } else {
        let m = 80 + rng.below(141);
        generic_qp(rng, 38, m)
    }
}

/// Makes `qp` infeasible: row 0 becomes a positive combination of rows with an upper bound,
/// bounded below by the same combination of those bounds plus a margin.
fn make_infeasible(rng: &mut Rng, qp: &mut QpProblem) {
    let n = qp.n();
    let uppers: Vec<usize> = (1..qp.m()).filter(|&i| qp.ub[i].is_finite()).collect();
    let mut row = DVector::zeros(n);
    let mut bound = 0.0;
    for _ in 0..2 + rng.below(3) {
        let i = uppers[rng.below(uppers.len())];
        let lambda = rng.uniform(0.2, 2.0);
        row += qp.a.row(i).transpose() * lambda;
        bound += lambda * qp.ub[i];
    }
    qp.a.set_row(0, &row.transpose());
    qp.lb[0] = bound + 0.05 * (1.0 + bound.abs());
    qp.ub[0] = f64::INFINITY;
}

// ---------------------------------------------------------------------------------------------
// Checks.

fn solve(solver: &mut dyn QpSolver, qp: &QpProblem) -> QpSolution {
    let mut sol = QpSolution::new(qp.n(), qp.m());
    solver.solve(qp, &mut sol);
    sol
}

fn assert_close(a: &DVector<f64>, b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol, "{a} differs from {b:?}");
    }
}

/// A solved QP with KKT residuals below `1e-8`.
fn assert_kkt(qp: &QpProblem, sol: &QpSolution) -> KktResiduals {
    assert_eq!(sol.status, QpStatus::Solved);
    let kkt = kkt_residuals(qp, sol);
    assert!(kkt.max() < 1e-8, "KKT residuals too large: {kkt:?}");
    kkt
}

fn rel_diff(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / (1.0 + a.amax().max(b.amax()))
}

/// Worst figures of a cross-check run.
#[derive(Default, Debug)]
struct Worst {
    solved: usize,
    infeasible: usize,
    /// Disagreements with `ClarabelSolver` (status, or objective beyond `1e-6`), each settled in our
    /// favour by the tight reference.
    clarabel_status_disagreements: usize,
    clarabel_objective_disagreements: usize,
    /// Relative objective difference to `ClarabelSolver` where it agrees, and `x` difference.
    objective_clarabel: f64,
    x_clarabel: f64,
    /// Relative objective and `x` differences to the tight reference (`x` where within `1e-6`).
    objective_reference: f64,
    x_reference: f64,
    /// Cases with `x` beyond `1e-6` of the reference explained by its suboptimality.
    x_explained: usize,
    /// The reference did not converge (only counted).
    no_reference: usize,
    kkt: KktResiduals,
    changes: usize,
    active: usize,
}

impl Worst {
    fn add_kkt(&mut self, k: &KktResiduals) {
        let w = &mut self.kkt;
        w.stationarity = w.stationarity.max(k.stationarity);
        w.primal = w.primal.max(k.primal);
        w.complementarity = w.complementarity.max(k.complementarity);
        w.dual_sign = w.dual_sign.max(k.dual_sign);
        w.stationarity_abs = w.stationarity_abs.max(k.stationarity_abs);
        w.primal_abs = w.primal_abs.max(k.primal_abs);
        w.complementarity_abs = w.complementarity_abs.max(k.complementarity_abs);
        w.dual_sign_abs = w.dual_sign_abs.max(k.dual_sign_abs);
    }
}

fn rel_objective(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + a.abs())
}

/// Solves `qp` with our solver, the production `ClarabelSolver` and the tight reference:
/// - the status agrees with the reference's (Solved or Infeasible);
/// - a solution has KKT residuals below `1e-8`, its objective agrees with the reference's to
///   `1e-6`, and `x` to `1e-6` (relative), or the difference is the reference's suboptimality: at
///   the optimum `x*` of a strictly convex QP every feasible `x` has
///   `f(x) - f(x*) >= 1/2 |x - x*|_H^2 - sum_i |w_i| viol_i(x)` (`w` the multipliers at `x*`),
///   which fails for our `x` if it is not the optimum and the reference's is;
/// - the status and objective (`1e-6`) agree with `ClarabelSolver`'s, or it is wrong: then the
///   reference agrees with us (and the disagreement is counted).
fn cross_check(
    ours: &mut ActiveSetSolver,
    clarabel: &mut ClarabelSolver,
    qp: &QpProblem,
    worst: &mut Worst,
    tag: &str,
) {
    let a = solve(ours, qp);
    let b = solve(clarabel, qp);
    let r = reference::solve(qp);
    match (&a.status, &r) {
        (_, reference::Outcome::Failed) => worst.no_reference += 1,
        (QpStatus::Solved, reference::Outcome::Solved(_)) | (QpStatus::Infeasible, reference::Outcome::Infeasible) => {}
        (s, r) => panic!("{tag}: active set {s:?}, reference {r:?}"),
    }
    let settled = !matches!(r, reference::Outcome::Failed);
    if a.status != b.status {
        assert!(settled, "{tag}: active set {:?}, Clarabel {:?}, no reference", a.status, b.status);
        worst.clarabel_status_disagreements += 1;
    }
    match a.status {
        QpStatus::Solved => {
            let kkt = assert_kkt(qp, &a);
            worst.add_kkt(&kkt);
            if b.status == QpStatus::Solved {
                let df = rel_objective(a.objective, b.objective);
                if df <= 1e-6 {
                    worst.objective_clarabel = worst.objective_clarabel.max(df);
                } else {
                    assert!(settled, "{tag}: objective differs from Clarabel's by {df:e}, no reference");
                    worst.clarabel_objective_disagreements += 1;
                }
                worst.x_clarabel = worst.x_clarabel.max(rel_diff(&a.x, &b.x));
            }
            if let reference::Outcome::Solved(xr) = &r {
                let agree = agreement(qp, &a, xr);
                assert!(
                    agree.objective <= 1e-6,
                    "{tag}: objective differs from the reference's by {:e}",
                    agree.objective
                );
                worst.objective_reference = worst.objective_reference.max(agree.objective);
                if agree.x <= 1e-6 {
                    worst.x_reference = worst.x_reference.max(agree.x);
                } else {
                    assert!(
                        agree.explained_by_reference_gap,
                        "{tag}: x differs from the reference by {:e}, not explained",
                        agree.x
                    );
                    worst.x_explained += 1;
                }
            }
            worst.solved += 1;
            worst.changes = worst.changes.max(ours.last_active_set_changes());
            worst.active = worst.active.max(ours.last_active_set_size());
        }
        QpStatus::Infeasible => worst.infeasible += 1,
        s => panic!("{tag}: unexpected status {s:?}"),
    }
}

/// The checks every cross-check run must pass on top of [`cross_check`]'s per-problem ones: the
/// reference converged almost always, `ClarabelSolver` was rarely wrong and `x` rarely needed the
/// suboptimality explanation.
fn assert_run(worst: &Worst, total: usize) {
    assert!(worst.no_reference * 100 <= total, "{worst:?}");
    assert!((worst.clarabel_status_disagreements + worst.clarabel_objective_disagreements) * 20 <= total, "{worst:?}");
    assert!(worst.x_explained * 20 <= total, "{worst:?}");
}

fn count(release: usize) -> usize {
    if cfg!(debug_assertions) {
        release / 20
    } else {
        release
    }
}

fn cold_solver() -> ActiveSetSolver {
    ActiveSetSolver::with_settings(ActiveSetSettings { warm_start: false, ..Default::default() }).unwrap()
}

// ---------------------------------------------------------------------------------------------
// Classic cases.

fn small(h: &[f64], g: &[f64], a: &[&[f64]], lb: &[f64], ub: &[f64]) -> QpProblem {
    let n = g.len();
    let mut qp = QpProblem::new(n, a.len());
    qp.h = DMatrix::from_row_slice(n, n, h);
    qp.g = DVector::from_column_slice(g);
    for (i, row) in a.iter().enumerate() {
        qp.a.set_row(i, &DMatrix::from_row_slice(1, n, row).row(0));
    }
    qp.lb = DVector::from_column_slice(lb);
    qp.ub = DVector::from_column_slice(ub);
    qp
}

const INF: f64 = f64::INFINITY;

#[test]
fn unconstrained_minimiser() {
    let qp = small(&[4.0, 1.0, 1.0, 2.0], &[1.0, 1.0], &[], &[], &[]);
    let mut s = ActiveSetSolver::new();
    let sol = solve(&mut s, &qp);
    assert_kkt(&qp, &sol);
    // H x = -g: x = -(1/7) [1 -1; -1 4] [1; 1] = [0, -3/7]
    assert_close(&sol.x, &[-1.0 / 7.0, -3.0 / 7.0], 1e-14);
    assert_eq!(s.last_active_set_changes(), 0);
    assert!((sol.objective - 0.5 * sol.x.dot(&qp.g)).abs() < 1e-14);
}

#[test]
fn equality_constrained() {
    // min 1/2 |x|^2  s.t.  x1 + x2 = 1, and a free row.
    let qp = small(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0], &[&[1.0, 1.0], &[1.0, -1.0]], &[1.0, -INF], &[1.0, INF]);
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    assert_close(&sol.x, &[0.5, 0.5], 1e-14);
    assert_close(&sol.y, &[-0.5, 0.0], 1e-14);
    assert!((sol.objective - 0.25).abs() < 1e-14);
}

#[test]
fn equality_bounds_and_one_sided_rows() {
    // min (x1 - 2)^2 + (x2 - 2)^2 + x3^2, x3 pinned at 1 by its bounds, x1 + x2 <= 2, x1 - x2 >= 1.
    let mut qp = small(
        &[2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0],
        &[-4.0, -4.0, 0.0],
        &[&[1.0, 1.0, 0.0], &[1.0, -1.0, 0.0]],
        &[-INF, 1.0],
        &[2.0, INF],
    );
    qp.xlb[2] = 1.0;
    qp.xub[2] = 1.0;
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    // Both rows active: x = (1.5, 0.5); H x + g = (-1, -3) = -(y1 + y2, y1 - y2): y = (2, -1).
    assert_close(&sol.x, &[1.5, 0.5, 1.0], 1e-13);
    assert_close(&sol.y, &[2.0, -1.0], 1e-13);
    assert_close(&sol.z, &[0.0, 0.0, -2.0], 1e-13);
}

#[test]
fn degenerate_vertex() {
    // Three constraints through the solution (0.5, 0.5) in two dimensions.
    let qp = small(
        &[2.0, 0.0, 0.0, 2.0],
        &[-2.0, -2.0],
        &[&[1.0, 1.0], &[1.0, 0.0], &[0.0, 1.0], &[1.0, 2.0]],
        &[-INF, -INF, -INF, -INF],
        &[1.0, 0.5, 0.5, 1.5],
    );
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    assert_close(&sol.x, &[0.5, 0.5], 1e-14);
    assert!(sol.y.iter().all(|&y| y >= 0.0));
}

#[test]
fn redundant_active_rows() {
    // The same active row three times (scaled), and a redundant pair of equalities.
    let qp = small(
        &[2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0],
        &[-2.0, -2.0, 0.0],
        &[&[1.0, 1.0, 0.0], &[1.0, 1.0, 0.0], &[2.0, 2.0, 0.0], &[0.0, 0.0, 1.0], &[0.0, 0.0, 3.0]],
        &[-INF, -INF, -INF, 0.25, 0.75],
        &[1.0, 1.0, 2.0, 0.25, 0.75],
    );
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    assert_close(&sol.x, &[0.5, 0.5, 0.25], 1e-14);
    // The three rows share the multiplier 1: y0 + y1 + 2 y2 = 1.
    assert!((sol.y[0] + sol.y[1] + 2.0 * sol.y[2] - 1.0).abs() < 1e-14);
}

#[test]
fn inconsistent_redundant_equalities_are_infeasible() {
    let qp = small(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0], &[&[1.0, 1.0], &[2.0, 2.0]], &[1.0, 3.0], &[1.0, 3.0]);
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_eq!(sol.status, QpStatus::Infeasible);
}

#[test]
fn nearly_unbounded_direction_made_bounded_by_bounds() {
    // Curvature 1e-8 along x2 and a pull of 1: the unconstrained minimiser is at x2 = 1e8; the bound
    // x2 <= 1 and the row x1 - x2 >= -3 hold it.
    let mut qp = small(&[1.0, 0.0, 0.0, 1e-8], &[1.0, -1.0], &[&[1.0, -1.0]], &[-3.0], &[INF]);
    qp.xub[1] = 1.0;
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    assert_close(&sol.x, &[-1.0, 1.0], 1e-14);
    assert!((sol.z[1] - (1.0 - 1e-8)).abs() < 1e-14);
    // Without the bound the row binds instead: x1 = x2 - 3 with x1 = -1 + y, x2 pulled up.
    qp.xub[1] = INF;
    let sol = solve(&mut ActiveSetSolver::new(), &qp);
    assert_kkt(&qp, &sol);
    assert!((sol.x[0] - sol.x[1] + 3.0).abs() < 1e-12);
}

#[test]
fn infeasible_problems() {
    // x >= 1 by bounds, x1 + x2 <= 1 by a row.
    let mut qp = small(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0], &[&[1.0, 1.0]], &[-INF], &[1.0]);
    qp.xlb.fill(1.0);
    assert_eq!(solve(&mut ActiveSetSolver::new(), &qp).status, QpStatus::Infeasible);
    assert_eq!(solve(&mut ClarabelSolver::new(), &qp).status, QpStatus::Infeasible);
    // Crossed bounds.
    let mut qp = small(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0], &[&[1.0, 1.0]], &[2.0], &[1.0]);
    assert_eq!(solve(&mut ActiveSetSolver::new(), &qp).status, QpStatus::Infeasible);
    qp.lb[0] = INF;
    qp.ub[0] = INF;
    assert_eq!(solve(&mut ActiveSetSolver::new(), &qp).status, QpStatus::Infeasible);
    // A zero row that cannot hold.
    let qp = small(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0], &[&[0.0, 0.0]], &[1.0], &[INF]);
    assert_eq!(solve(&mut ActiveSetSolver::new(), &qp).status, QpStatus::Infeasible);
}

#[test]
fn iteration_limit() {
    let mut rng = Rng(7);
    let (qp, _) = generic_qp(&mut rng, 38, 200);
    let mut s = ActiveSetSolver::new();
    let full = solve(&mut s, &qp);
    assert_eq!(full.status, QpStatus::Solved);
    assert!(s.last_active_set_changes() > 4);
    let settings = ActiveSetSettings { max_iterations: 3, warm_start: false, ..Default::default() };
    let mut s = ActiveSetSolver::with_settings(settings).unwrap();
    let sol = solve(&mut s, &qp);
    assert_eq!(sol.status, QpStatus::IterationLimit);
    assert_eq!(sol.iterations, 3);
}

#[test]
fn invalid_input_is_a_numerical_failure() {
    let good = small(&[2.0, 0.0, 0.0, 2.0], &[1.0, 1.0], &[&[1.0, 1.0]], &[-1.0], &[1.0]);
    let mut s = ActiveSetSolver::new();
    assert_eq!(solve(&mut s, &good).status, QpStatus::Solved);
    let mut bad = good.clone();
    bad.g[0] = f64::NAN;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    let mut bad = good.clone();
    bad.a[(0, 1)] = f64::INFINITY;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    let mut bad = good.clone();
    bad.lb[0] = f64::NAN;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    let mut bad = good.clone();
    bad.xub[1] = f64::NAN;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    let mut bad = good.clone();
    bad.h[(1, 0)] = f64::NEG_INFINITY;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    // Infinite bounds are data, not failures.
    let mut inf = good.clone();
    inf.ub[0] = f64::INFINITY;
    inf.xlb[0] = f64::NEG_INFINITY;
    assert_eq!(solve(&mut s, &inf).status, QpStatus::Solved);
    // Singular and indefinite Hessians (with a new version, as the caller must).
    let mut bad = good.clone();
    bad.h = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
    bad.hessian_version = 1;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    bad.h = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    bad.hessian_version = 2;
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    // Dimension mismatches, of the problem and of the output.
    let mut bad = good.clone();
    bad.xub = DVector::zeros(3);
    assert_eq!(solve(&mut s, &bad).status, QpStatus::NumericalFailure);
    let mut out = QpSolution::new(2, 2);
    assert_eq!(s.solve(&good, &mut out), QpStatus::NumericalFailure);
    assert_eq!(out.status, QpStatus::NumericalFailure);
    // And the solver still works afterwards.
    let sol = solve(&mut s, &good);
    assert_kkt(&good, &sol);
    assert_close(&sol.x, &[-0.5, -0.5], 1e-14);
}

#[test]
fn settings_are_validated() {
    assert!(ActiveSetSettings::default().validate().is_ok());
    let bad = [
        ActiveSetSettings { max_iterations: 0, ..Default::default() },
        ActiveSetSettings { feasibility_tol: 0.0, ..Default::default() },
        ActiveSetSettings { feasibility_tol: f64::NAN, ..Default::default() },
        ActiveSetSettings { stationarity_tol: 2.0, ..Default::default() },
    ];
    for s in bad {
        let err = s.validate().unwrap_err();
        assert!(ActiveSetSolver::with_settings(s).is_err());
        assert!(err.to_string().contains(err.field));
    }
}

#[test]
fn hessian_factor_follows_the_version() {
    let mut qp = small(&[2.0, 0.0, 0.0, 2.0], &[-2.0, -2.0], &[&[1.0, 1.0]], &[-INF], &[1.0]);
    let mut s = ActiveSetSolver::new();
    assert_close(&solve(&mut s, &qp).x, &[0.5, 0.5], 1e-14);
    // A new Hessian with a new version.
    qp.h = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 6.0]);
    qp.hessian_version += 1;
    let sol = solve(&mut s, &qp);
    assert_kkt(&qp, &sol);
    // min (x1^2 - 2 x1) + (3 x2^2 - 2 x2) on x1 + x2 = 1: x1 = 0.75, x2 = 0.25.
    assert_close(&sol.x, &[0.75, 0.25], 1e-14);
    // The same version with a different diagonal is caught by the cache's guard.
    qp.h = DMatrix::from_row_slice(2, 2, &[6.0, 0.0, 0.0, 2.0]);
    assert_close(&solve(&mut s, &qp).x, &[0.25, 0.75], 1e-14);
    // A different size with the same version is refactorised too.
    let mut qp3 = small(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], &[1.0, 2.0, 3.0], &[], &[], &[]);
    qp3.hessian_version = qp.hessian_version;
    assert_close(&solve(&mut s, &qp3).x, &[-1.0, -2.0, -3.0], 1e-14);
}

#[test]
fn hessian_cache_finds_earlier_hessians() {
    // Hessians cycling as the support schedule does, each solve with a new version; more distinct
    // Hessians than cache slots on the second pass. Every result equals a fresh solver's.
    let mut rng = Rng(41);
    let qps: Vec<QpProblem> = (0..20).map(|_| nmpc_qp(&mut rng).0).collect();
    let mut cached = cold_solver();
    let mut version = 0;
    for round in 0..3 {
        let count = if round == 1 { 20 } else { 6 };
        for qp in qps.iter().take(count) {
            let mut qp = qp.clone();
            version += 1;
            qp.hessian_version = version;
            let a = solve(&mut cached, &qp);
            let b = solve(&mut cold_solver(), &qp);
            assert_eq!(a.status, QpStatus::Solved);
            assert_eq!(a.x, b.x);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Warm start and allocations.

#[test]
fn warm_start_agrees_with_cold_and_changes_less() {
    let mut rng = Rng(11);
    // Active-set changes summed over the solves after the first of each sequence, warm and cold.
    let (mut warm_changes, mut cold_changes, mut hot, mut total) = (0, 0, 0, 0);
    for k in 0..count(200) {
        let base = if k % 2 == 0 { generic_qp(&mut rng, 38, 150) } else { nmpc_qp(&mut rng) };
        let mut warm = ActiveSetSolver::new();
        let mut cold = cold_solver();
        for (step, qp) in drifting(&mut rng, &base, 10).iter().enumerate() {
            let a = solve(&mut warm, qp);
            let b = solve(&mut cold, qp);
            assert_eq!(a.status, b.status);
            assert_eq!(a.status, QpStatus::Solved);
            assert_kkt(qp, &a);
            assert!(rel_diff(&a.x, &b.x) < 1e-6, "warm and cold differ by {:e}", rel_diff(&a.x, &b.x));
            if step > 0 {
                warm_changes += warm.last_active_set_changes();
                cold_changes += cold.last_active_set_changes();
                hot += warm.last_solve_was_hot() as usize;
                total += 1;
            }
        }
    }
    eprintln!(
        "warm start: {total} solves after the first of a sequence, {hot} solved hot; active-set changes per solve: warm {:.2}, cold {:.2}",
        warm_changes as f64 / total as f64,
        cold_changes as f64 / total as f64
    );
    assert!(hot * 10 >= total * 9);
    assert!(warm_changes * 10 < cold_changes);
}

#[test]
fn reset_and_set_warm_start_forget_the_warm_start() {
    let mut rng = Rng(5);
    let (qp, _) = nmpc_qp(&mut rng);
    let mut s = ActiveSetSolver::new();
    solve(&mut s, &qp);
    let cold = s.last_active_set_changes();
    assert!(cold > 0);
    solve(&mut s, &qp);
    assert!(s.last_solve_was_hot());
    assert_eq!(s.last_active_set_changes(), 0);
    s.reset();
    solve(&mut s, &qp);
    assert!(!s.last_solve_was_hot());
    assert_eq!(s.last_active_set_changes(), cold);
    s.set_warm_start(false);
    solve(&mut s, &qp);
    assert!(!s.last_solve_was_hot());
}

#[test]
fn solve_does_not_allocate_after_the_first_call() {
    let mut rng = Rng(3);
    let base = generic_qp(&mut rng, 38, 200);
    let seq = drifting(&mut rng, &base, 20);
    let mut s = ActiveSetSolver::new();
    let mut sol = QpSolution::new(38, 200);
    s.solve(&seq[0], &mut sol);
    let mut statuses = Vec::with_capacity(seq.len());
    let n = allocations_in(|| {
        for (k, qp) in seq.iter().enumerate() {
            let mut qp_ref = qp;
            let changed;
            if k == 10 {
                // A Hessian change mid-way: refactorised in place.
                let mut q = qp.clone();
                q.hessian_version += 1;
                changed = q;
                qp_ref = &changed;
            }
            statuses.push(s.solve(qp_ref, &mut sol));
        }
    });
    assert!(statuses.iter().all(|&s| s == QpStatus::Solved), "{statuses:?}");
    // The one clone above allocates (its matrices); the solver must not.
    assert!(n <= 8, "{n} allocations in {} solves", seq.len());
    let mut qp = seq[5].clone();
    qp.hessian_version = 99;
    assert_eq!(
        allocations_in(|| {
            s.solve(&qp, &mut sol);
        }),
        0
    );
    assert_eq!(
        allocations_in(|| {
            s.solve(&seq[6], &mut sol);
        }),
        0
    );
    s.reset();
    assert_eq!(
        allocations_in(|| {
            s.solve(&seq[7], &mut sol);
        }),
        0
    );
    assert_eq!(sol.status, QpStatus::Solved);
}

#[test]
fn kkt_residuals_detect_wrong_solutions() {
    let qp = small(&[2.0, 0.0, 0.0, 2.0], &[-2.0, -2.0], &[&[1.0, 1.0], &[1.0, -1.0]], &[-INF, -INF], &[1.0, INF]);
    let good = solve(&mut ActiveSetSolver::new(), &qp);
    assert!(kkt_residuals(&qp, &good).max() < 1e-14);
    let mut bad = good.clone();
    bad.x[0] += 1e-3;
    let k = kkt_residuals(&qp, &bad);
    assert!(k.primal > 1e-4 && k.stationarity > 1e-4, "{k:?}");
    let mut bad = good.clone();
    bad.x -= DVector::from_element(2, 0.1);
    bad.y[0] = 0.8;
    let k = kkt_residuals(&qp, &bad);
    assert!(k.complementarity > 1e-2 && k.primal == 0.0, "{k:?}");
    let mut bad = good.clone();
    bad.y[0] = -1.0;
    bad.z[0] = 2.0;
    let k = kkt_residuals(&qp, &bad);
    assert!(k.dual_sign > 0.1 && k.dual_sign_abs == 2.0, "{k:?}");
}

// ---------------------------------------------------------------------------------------------
// Cross-checks against Clarabel.

#[test]
fn random_dense_qps_agree_with_clarabel() {
    let mut rng = Rng(2024);
    let mut ours = cold_solver();
    let mut clarabel = ClarabelSolver::new();
    let mut worst = Worst::default();
    for k in 0..count(2000) {
        let m = 80 + rng.below(141);
        let (qp, _) = generic_qp(&mut rng, 38, m);
        cross_check(&mut ours, &mut clarabel, &qp, &mut worst, &format!("generic {k}"));
    }
    eprintln!("generic: {worst:#?}");
    assert_eq!(worst.solved, count(2000));
    assert_run(&worst, count(2000));
}

#[test]
fn nmpc_like_qps_agree_with_clarabel() {
    let mut rng = Rng(77);
    let mut ours = cold_solver();
    let mut clarabel = ClarabelSolver::new();
    let mut worst = Worst::default();
    for k in 0..count(2000) {
        let (qp, _) = nmpc_qp(&mut rng);
        cross_check(&mut ours, &mut clarabel, &qp, &mut worst, &format!("nmpc {k}"));
    }
    eprintln!("nmpc-like: {worst:#?}");
    assert_eq!(worst.solved, count(2000));
    assert_run(&worst, count(2000));
}

#[test]
fn warm_started_sequences_agree_with_clarabel() {
    let mut rng = Rng(31);
    let mut ours = ActiveSetSolver::new();
    let mut clarabel = ClarabelSolver::new();
    let mut worst = Worst::default();
    for k in 0..count(100) {
        let base = random_qp(&mut rng, 0.5);
        for (step, qp) in drifting(&mut rng, &base, 10).iter().enumerate() {
            cross_check(&mut ours, &mut clarabel, qp, &mut worst, &format!("sequence {k} step {step}"));
        }
    }
    eprintln!("warm-started sequences: {worst:#?}");
    assert_eq!(worst.solved, count(100) * 10);
    assert_run(&worst, count(100) * 10);
}

#[test]
fn infeasible_random_qps_are_infeasible_for_both() {
    let mut rng = Rng(99);
    let mut ours = ActiveSetSolver::new();
    let mut clarabel = ClarabelSolver::new();
    let mut worst = Worst::default();
    for k in 0..count(500) {
        let (mut qp, _) = random_qp(&mut rng, 0.0);
        make_infeasible(&mut rng, &mut qp);
        cross_check(&mut ours, &mut clarabel, &qp, &mut worst, &format!("infeasible {k}"));
    }
    eprintln!("infeasible: {worst:#?}");
    assert_eq!(worst.infeasible, count(500));
    assert_run(&worst, count(500));
}

// ---------------------------------------------------------------------------------------------
// The tight-tolerance Clarabel reference.

mod reference {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    use footfall::qp::QpProblem;
    use nalgebra::DVector;

    #[derive(Debug)]
    pub enum Outcome {
        Solved(DVector<f64>),
        Infeasible,
        Failed,
    }

    /// Clarabel on `qp` with gaps and residuals of `1e-12` (equalities as a zero cone, infinite
    /// sides left out).
    pub fn solve(qp: &QpProblem) -> Outcome {
        build(qp).unwrap_or(Outcome::Failed)
    }

    fn build(qp: &QpProblem) -> Option<Outcome> {
        let (n, m) = (qp.n(), qp.m());
        let mut p_col = vec![0];
        let (mut p_row, mut p_val) = (vec![], vec![]);
        for j in 0..n {
            for i in 0..=j {
                p_row.push(i);
                p_val.push(0.5 * (qp.h[(i, j)] + qp.h[(j, i)]));
            }
            p_col.push(p_row.len());
        }
        let p = CscMatrix::new(n, n, p_col, p_row, p_val);
        // Constraint rows as (coefficients, rhs) of `a'x <= b`; equalities first.
        let mut eq: Vec<(Vec<f64>, f64)> = vec![];
        let mut ineq: Vec<(Vec<f64>, f64)> = vec![];
        let row = |c: usize, sign: f64| -> Vec<f64> {
            if c < m {
                (0..n).map(|j| sign * qp.a[(c, j)]).collect()
            } else {
                (0..n).map(|j| if j == c - m { sign } else { 0.0 }).collect()
            }
        };
        for c in 0..m + n {
            let (lo, hi) = if c < m { (qp.lb[c], qp.ub[c]) } else { (qp.xlb[c - m], qp.xub[c - m]) };
            if lo == hi {
                eq.push((row(c, 1.0), hi));
                continue;
            }
            if hi.is_finite() {
                ineq.push((row(c, 1.0), hi));
            }
            if lo.is_finite() {
                ineq.push((row(c, -1.0), -lo));
            }
        }
        let (ne, ni) = (eq.len(), ineq.len());
        let rows: Vec<_> = eq.into_iter().chain(ineq).collect();
        let mut a_col = vec![0];
        let (mut a_row, mut a_val) = (vec![], vec![]);
        for j in 0..n {
            for (i, (r, _)) in rows.iter().enumerate() {
                if r[j] != 0.0 {
                    a_row.push(i);
                    a_val.push(r[j]);
                }
            }
            a_col.push(a_row.len());
        }
        let a = CscMatrix::new(rows.len(), n, a_col, a_row, a_val);
        let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let mut cones = vec![];
        if ne > 0 {
            cones.push(SupportedConeT::ZeroConeT(ne));
        }
        if ni > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(ni));
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(400)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .tol_ktratio(1e-10)
            .build()
            .ok()?;
        let q: Vec<f64> = qp.g.iter().copied().collect();
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
        solver.solve();
        Some(match solver.solution.status {
            SolverStatus::Solved => Outcome::Solved(DVector::from_column_slice(&solver.solution.x)),
            SolverStatus::PrimalInfeasible => Outcome::Infeasible,
            _ => Outcome::Failed,
        })
    }
}

/// `min |x - (1, 1)|^2` with `x0 + x1 <= 1` (row 0) and `x0 >= 0.8` (a bound): both active at the
/// optimum (0.8, 0.2).
fn two_active() -> QpProblem {
    let mut qp = QpProblem::new(2, 1);
    qp.h = DMatrix::identity(2, 2) * 2.0;
    qp.g = DVector::from_vec(vec![-2.0, -2.0]);
    qp.a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    qp.ub[0] = 1.0;
    qp.xlb[0] = 0.8;
    qp
}

#[test]
fn a_seeded_active_set_carries_rows_and_bounds_over_to_an_extended_problem() {
    let small = two_active();
    let mut first = ActiveSetSolver::default();
    let mut out = QpSolution::new(2, 1);
    assert_eq!(first.solve(&small, &mut out), QpStatus::Solved);
    let (ids, from) = first.active_set().expect("an active set");
    assert_eq!((ids.len(), from), (2, (2, 1)));
    // The same problem with a slack on row 0 (cost s^2 + 10 s, s >= 0) and a second, inactive row:
    // its optimum is the same with s = 0, and the first problem's active set is most of its own.
    let mut big = QpProblem::new(3, 2);
    big.h.view_mut((0, 0), (2, 2)).copy_from(&small.h);
    big.h[(2, 2)] = 2.0;
    big.g = DVector::from_vec(vec![-2.0, -2.0, 10.0]);
    big.a = DMatrix::from_row_slice(2, 3, &[1.0, 1.0, -1.0, 1.0, -1.0, 0.0]);
    big.ub[0] = 1.0;
    big.ub[1] = 5.0;
    big.xlb[0] = 0.8;
    big.xlb[2] = 0.0;
    let (mut seeded, mut cold) = (ActiveSetSolver::default(), ActiveSetSolver::default());
    seeded.seed_active_set(ids, from, (3, 2));
    let (mut a, mut c) = (QpSolution::new(3, 2), QpSolution::new(3, 2));
    assert_eq!(seeded.solve(&big, &mut a), QpStatus::Solved);
    assert_eq!(cold.solve(&big, &mut c), QpStatus::Solved);
    assert!((a.x[0] - 0.8).abs() < 1e-12 && (a.x[1] - 0.2).abs() < 1e-12 && a.x[2].abs() < 1e-12, "{}", a.x);
    assert!((&a.x - &c.x).amax() < 1e-12);
    // Seeded: only the slack's bound is added; cold: every active constraint is.
    println!("changes: seeded {}, cold {}", a.iterations, c.iterations);
    assert!(a.iterations <= 1 && c.iterations >= 3, "seeded {}, cold {}", a.iterations, c.iterations);
}
