//! The states-as-variables Clarabel form against condensed Clarabel on QPs recorded from the
//! shipped scenarios, perturbations of them (some infeasible) and their recovery QPs.

mod common;

use common::recorded::{perturb, recorded_qps};
use common::*;
use footfall::formulation::{Formulation, Recovery};
use footfall::qp::{ClarabelSolver, ClarabelSparseSolver, QpProblem, QpSolution, QpSolver, QpStatus};

fn sparse_solver(f: &Formulation, tol: f64) -> ClarabelSparseSolver {
    let l = f.layout;
    ClarabelSparseSolver::with_tolerance(l.n, f.settings.timing.sample_period, [l.jerk_x(0), l.jerk_y(0)], tol)
}

#[test]
fn sparse_form_matches_condensed_clarabel() {
    let f = Formulation::new(&settings());
    let recorded = recorded_qps();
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
    let (mut condensed, mut sparse) = (ClarabelSolver::with_tolerance(1e-11), sparse_solver(&f, 1e-11));
    let (mut solved, mut infeasible, mut worst) = (0, 0, 0.0f64);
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
                solved += 1;
                let d = (&s.x - &c.x).amax();
                worst = worst.max(d);
                assert!(d < 1e-6, "QP {k}: dU differs by {d:.2e}");
            }
            QpStatus::Infeasible => infeasible += 1,
            other => panic!("QP {k}: {other:?} from both forms"),
        }
    }
    println!("{} QPs: {solved} solved by both forms, {infeasible} infeasible for both; worst |dU| difference {worst:.2e}", all.len());
    assert!(all.len() >= 500, "only {} QPs", all.len());
    assert!(infeasible >= 20, "too few infeasible QPs exercised ({infeasible})");
}

#[test]
fn sparse_pattern_is_fixed_over_a_run_and_sparser_than_condensed() {
    let f = Formulation::new(&settings());
    let recorded = recorded_qps();
    let (mut condensed, mut sparse) = (ClarabelSolver::new(), sparse_solver(&f, 1e-8));
    let qp = &recorded[recorded.len() / 2];
    let mut out = QpSolution::new(qp.n(), qp.m());
    condensed.solve(qp, &mut out);
    for qp in &recorded {
        sparse.solve(qp, &mut out);
    }
    let (sc, ss) = (condensed.sizes().unwrap(), sparse.sizes().unwrap());
    println!("{} QPs, {} set-ups; condensed {sc:?}; sparse {ss:?}", recorded.len(), sparse.builds());
    assert!(sparse.builds() <= 20, "{} set-ups over {} QPs", sparse.builds(), recorded.len());
    assert!(ss.a_nnz * 2 < sc.a_nnz, "rows not rewritten sparsely: {} entries against {}", ss.a_nnz, sc.a_nnz);
}
