//! The states-as-variables Clarabel form against condensed Clarabel on QPs recorded from the
//! shipped scenarios, perturbations of them (some infeasible) and their recovery QPs.

use crate::common;

use common::recorded::{perturb, recorded_qps_with};
use common::*;
use footfall::experiments::{run, run_with};
use footfall::nmpc::{Problem, Recovery};
use footfall::qp::kkt::kkt_residuals;
use footfall::qp::{ClarabelSolver, ClarabelSparseSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use footfall::wpg::{InitialState, Wpg};

/// Clarabel's gap and feasibility tolerances for both forms.
const TOL: f64 = 1e-10;
/// A solution whose scaled KKT residual is below this is an optimum to compare.
const KKT_ACCURATE: f64 = 1e-9;

fn sparse_solver(f: &Problem, tol: f64) -> ClarabelSparseSolver {
    let l = f.layout;
    ClarabelSparseSolver::with_tolerance(l.n, f.settings.timing.sample_period, [l.jerk_x(0), l.jerk_y(0)], tol)
}

#[test]
fn sparse_form_matches_condensed_clarabel() {
    let f = Problem::new(&once_per_sample());
    let recorded = recorded_qps_with(&f.settings);
    let stride = (recorded.len() / 300).max(1);
    let picked: Vec<&QpProblem> = recorded.iter().step_by(stride).collect();
    let mut rng = Rng(0x5BA5);
    // (QP, recorded): the picked QPs in order, then a perturbed copy and a recovery QP of each.
    let mut all: Vec<(QpProblem, bool)> = picked.iter().map(|q| ((*q).clone(), true)).collect();
    for (k, q) in picked.iter().enumerate() {
        all.push((perturb(q, &mut rng, k), false));
        if k % 3 == 0 {
            let mut soft = f.new_recovery_qp();
            let level = if k % 2 == 0 { Recovery::KeepKinematics } else { Recovery::RelaxAll };
            f.soften(q, &mut soft, [1e6, 1e7], level);
            all.push((soft, false));
        }
    }
    let (mut condensed, mut sparse) = (ClarabelSolver::with_tolerance(TOL), sparse_solver(&f, TOL));
    // [solved, infeasible, compared, sparse inaccurate, condensed inaccurate]
    let (mut count, mut worst) = ([0usize; 5], 0.0f64);
    for (k, (qp, is_recorded)) in all.iter().enumerate() {
        let (mut c, mut s) = (QpSolution::new(qp.n(), qp.m()), QpSolution::new(qp.n(), qp.m()));
        let sc = condensed.solve(qp, &mut c);
        let ss = sparse.solve(qp, &mut s);
        assert_eq!(ss, sc, "QP {k}: sparse {ss:?}, condensed {sc:?}");
        if *is_recorded {
            assert_eq!(ss, QpStatus::Solved, "recorded QP {k} did not solve");
        }
        match ss {
            QpStatus::Solved => {
                count[0] += 1;
                let (ks, kc) = (kkt_residuals(qp, &s).max(), kkt_residuals(qp, &c).max());
                count[3] += usize::from(ks > KKT_ACCURATE);
                count[4] += usize::from(kc > KKT_ACCURATE);
                if ks <= KKT_ACCURATE && kc <= KKT_ACCURATE {
                    count[2] += 1;
                    // Recovery QPs price their slacks at 1e6-1e7, which turns Clarabel's relative gap
                    // tolerance into 1e-6-1e-5 on weakly weighted (unseen) steps: compare objectives.
                    let (d, bound) = if qp.n() > f.layout.variables() {
                        ((s.objective - c.objective).abs() / (1.0 + c.objective.abs()), 1e-9)
                    } else {
                        let d = (&s.x - &c.x).amax();
                        worst = worst.max(d);
                        // Two points that are KKT to r are within about 2 r / lambda_min(H) of the
                        // optimum: where the Hessian is weak (unseen steps) 1e-6 is too tight.
                        let lambda_min = qp.h.clone().symmetric_eigenvalues().min();
                        (d, 1e-6f64.max(10.0 * (ks + kc) / lambda_min))
                    };
                    assert!(d < bound, "QP {k}: differs by {d:.2e} (KKT residuals {ks:.1e}, {kc:.1e})");
                }
            }
            QpStatus::Infeasible => count[1] += 1,
            other => panic!("QP {k}: {other:?} from both forms"),
        }
    }
    println!(
        "{} QPs: {} solved by both forms, {} infeasible for both; dU of the primary QPs (objective of the recovery ones) within {worst:.1e} on the {} where both are KKT points to {KKT_ACCURATE:e}; inaccurate (Clarabel's AlmostSolved): sparse {}, condensed {}",
        all.len(),
        count[0],
        count[1],
        count[2],
        count[3],
        count[4]
    );
    assert!(all.len() >= 500, "only {} QPs", all.len());
    assert!(count[1] >= 20, "too few infeasible QPs exercised ({})", count[1]);
    assert!(4 * count[3] <= 5 * count[4] + 20, "sparse form inaccurate on {} QPs, condensed on {}", count[3], count[4]);
    assert!(3 * count[2] >= 2 * count[0], "only {} of {} QPs compared", count[2], count[0]);
}

#[test]
fn sparse_pattern_is_fixed_over_a_run_and_sparser_than_condensed() {
    let f = Problem::new(&once_per_sample());
    let recorded = recorded_qps_with(&f.settings);
    let (mut condensed, mut sparse) = (ClarabelSolver::new(), sparse_solver(&f, 1e-8));
    let qp = &recorded[recorded.len() / 2];
    let mut out = QpSolution::new(qp.n(), qp.m());
    condensed.solve(qp, &mut out);
    for qp in &recorded {
        sparse.solve(qp, &mut out);
    }
    let (sc, ss) = (condensed.sizes().unwrap(), sparse.sizes().unwrap());
    println!("{} QPs, {} set-ups; condensed {sc:?}; sparse {ss:?}", recorded.len(), sparse.builds());
    assert!(sparse.builds() <= 40, "{} set-ups over {} QPs", sparse.builds(), recorded.len());
    assert!(ss.a_nnz * 2 < sc.a_nnz, "rows not rewritten sparsely: {} entries against {}", ss.a_nnz, sc.a_nnz);
}

#[test]
fn experiments_walk_the_same_with_the_sparse_form() {
    // The sparse form models a preview of equal intervals: re-planning once per sample.
    let s = once_per_sample();
    let f = Problem::new(&s);
    for name in ["experiment_a", "experiment_b"] {
        let sc = scenario(name);
        let init = InitialState::standing(sc.initial.x, sc.initial.y, sc.initial.yaw, s.robot.feet_distance);
        let wpg = Wpg::with_solver(s.clone(), init, || Box::new(sparse_solver(&f, 1e-11))).unwrap();
        let sparse = run_with(wpg, &sc, |_, _| {}).unwrap();
        assert!(sparse.iterations.iter().all(|i| i.report.backend == "clarabel_sparse"));
        let active = &run(&s, &sc, |_, _| {}).unwrap();
        let worst = largest_difference(active, &sparse);
        println!("{name}: largest difference between the active-set and sparse Clarabel runs {worst:.2e} m");
        assert_eq!(active.samples.len(), sparse.samples.len());
        assert!(worst < 1e-6, "{name}: runs differ by {worst:.2e} m");
    }
}
