//! QP solve times on realistic random QPs of the NMPC's size: the active-set solver cold and warm
//! (hot start from the previous QP of a slowly drifting sequence, as between NMPC iterations)
//! against Clarabel. Besides criterion's figures it prints, per solver, the median, p90 and max of
//! single solves and the active-set changes per solve.
//!
//! The generators are those of `tests/qp_active_set.rs`: `tests/common/qp_gen.rs` and its seeded
//! generator `tests/common/rng.rs`, included here by path.

#[path = "../tests/common/qp_gen.rs"]
mod qp_gen;
#[path = "../tests/common/rng.rs"]
mod rng;

use criterion::{criterion_group, criterion_main, Criterion};
use footfall::experiments::percentile;
use footfall::qp::active_set::{ActiveSetSettings, ActiveSetSolver};
use footfall::qp::{ClarabelSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use nalgebra::DVector;
use qp_gen::{drifting, generic_qp, nmpc_qp};
use rng::Rng;
use std::hint::black_box;
use std::time::{Duration, Instant};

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
    let (times, total_changes, failures) = timed_pass(solver, seqs, changes);
    let ms: Vec<f64> = times.iter().map(|t| t.as_secs_f64() * 1e3).collect();
    let q = |p: f64| percentile(&ms, p);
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
