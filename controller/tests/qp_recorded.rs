//! The active-set backend against Clarabel on the QPs the shipped scenarios produce, recorded
//! during simulation, plus random perturbations of them; and whole runs with either backend.

use crate::common;

use common::recorded::{perturb, recorded_qps};
use common::*;
use footfall::experiments::{run, run_with};
use footfall::qp::active_set::ActiveSetSolver;
use footfall::qp::kkt::{agreement, kkt_residuals};
use footfall::qp::{ClarabelSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use footfall::wpg::{InitialState, Wpg};

#[test]
fn active_set_agrees_with_clarabel_on_recorded_and_perturbed_qps() {
    let recorded = recorded_qps();
    let mut rng = Rng(0xF00F);
    let mut all: Vec<(QpProblem, bool)> = recorded.iter().map(|q| (q.clone(), true)).collect();
    // Two perturbations of each (every fourth of them with a tightened block: `perturb`).
    for (k, q) in recorded.iter().enumerate() {
        for j in 0..2 {
            all.push((perturb(q, &mut rng, 2 * k + j), false));
        }
    }
    assert!(all.len() >= 6_000, "only {} QPs", all.len());
    let halves: Vec<&[(QpProblem, bool)]> = all.chunks(all.len().div_ceil(2)).collect();
    let results: Vec<[usize; 7]> = std::thread::scope(|s| {
        let handles: Vec<_> = halves
            .iter()
            .map(|chunk| {
                s.spawn(move || {
                    // [solved, infeasible, explained_by_reference, worst x 1e-9 units, worst kkt 1e-12 units,
                    // recorded, reference retried at its default tolerance]
                    let mut stats = [0usize; 7];
                    let (mut warm, mut cold, mut reference) =
                        (ActiveSetSolver::default(), ActiveSetSolver::default(), ClarabelSolver::with_tolerance(1e-11));
                    let mut loose = ClarabelSolver::new();
                    for (qp, is_recorded) in chunk.iter() {
                        let (mut a, mut r) = (QpSolution::new(qp.n(), qp.m()), QpSolution::new(qp.n(), qp.m()));
                        let solver = if *is_recorded { &mut warm } else { &mut cold };
                        let sa = solver.solve(qp, &mut a);
                        let mut sr = reference.solve(qp, &mut r);
                        // At 1e-11 Clarabel can stall on a well-posed QP: asked again at its default.
                        if sr == QpStatus::NumericalFailure {
                            sr = loose.solve(qp, &mut r);
                            stats[6] += 1;
                        }
                        stats[5] += usize::from(*is_recorded);
                        if *is_recorded {
                            assert_eq!(sa, QpStatus::Solved, "a recorded QP did not solve");
                        }
                        match (sa, sr) {
                            (QpStatus::Solved, QpStatus::Solved) => {
                                stats[0] += 1;
                                let kkt = kkt_residuals(qp, &a).max();
                                assert!(kkt < 1e-8, "KKT residual {kkt:.2e}");
                                let ag = agreement(qp, &a, &r.x);
                                assert!(ag.objective < 1e-6, "objective differs by {:.2e}", ag.objective);
                                if ag.x > 1e-6 {
                                    assert!(
                                        ag.explained_by_reference_gap,
                                        "x differs by {:.2e} and the reference is not suboptimal",
                                        ag.x
                                    );
                                    stats[2] += 1;
                                }
                                stats[3] = stats[3].max((ag.x * 1e9) as usize);
                                stats[4] = stats[4].max((kkt * 1e12) as usize);
                            }
                            (QpStatus::Infeasible, QpStatus::Infeasible) => stats[1] += 1,
                            other => panic!("statuses differ: active set {:?}, clarabel {:?}", other.0, other.1),
                        }
                    }
                    stats
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let total: [usize; 7] = results.iter().fold([0; 7], |a, b| {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3].max(b[3]), a[4].max(b[4]), a[5] + b[5], a[6] + b[6]]
    });
    println!(
        "{} QPs ({} recorded): {} solved by both, {} infeasible for both; x within 1e-6 except {} where the reference is suboptimal; worst x {:.1e}, worst scaled KKT {:.1e}; the reference asked again at its default tolerance {} times",
        all.len(),
        total[5],
        total[0],
        total[1],
        total[2],
        total[3] as f64 * 1e-9,
        total[4] as f64 * 1e-12,
        total[6]
    );
    assert!(total[6] * 100 <= all.len(), "the reference stalled on {} QPs", total[6]);
    assert!(total[1] >= 50, "too few infeasible QPs exercised ({})", total[1]);
    assert!(total[2] * 50 <= total[0], "x disagreements beyond 1e-6 in {} of {} QPs", total[2], total[0]);
}

#[test]
fn whole_runs_match_between_backends() {
    // Re-planning once per sample: 20 times fewer Clarabel solves than the 5 ms default (whose
    // QPs the test above compares one by one), and no closed-loop drift beyond the solvers' own.
    let s = once_per_sample();
    for name in ["forward", "experiment_a", "experiment_b", "turn_on_spot"] {
        let sc = scenario(name);
        let active = run(&s, &sc, |_, _| {}).unwrap();
        let init = InitialState::standing(sc.initial.x, sc.initial.y, sc.initial.yaw, s.robot.feet_distance);
        let wpg = Wpg::with_solver(s.clone(), init, || Box::new(ClarabelSolver::with_tolerance(1e-11))).unwrap();
        let clarabel = run_with(wpg, &sc, |_, _| {}).unwrap();
        assert!(clarabel.iterations.iter().all(|i| i.report.backend == "clarabel"));
        let worst = largest_difference(&active, &clarabel);
        println!("{name}: largest difference between the active-set and Clarabel runs {worst:.2e} m");
        assert!(worst < 1e-6, "{name}: runs differ by {worst:.2e} m");
    }
}
