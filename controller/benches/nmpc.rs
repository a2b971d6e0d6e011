//! One NMPC iteration (linearise, assemble, solve, update, 5 ms output) at the states of
//! experiments A and B, for each QP backend in the same run.
//!
//! `cargo bench -p controller --bench nmpc`. Criterion gives the median of batch means; the
//! per-iteration median and p99 over whole runs are printed too, and the size of the problem each
//! interior-point form factors (the condensed QP, and the sparse form with the states as variables).

use criterion::{criterion_group, criterion_main, Criterion};
use footfall::experiments::{percentile, Scenario};
use footfall::qp::{ClarabelSolver, ClarabelSparseSolver, QpSolution, QpSolver};
use footfall::settings::{Backend, WpgSettings};
use footfall::wpg::{InitialState, Wpg};
use std::time::Instant;

fn load(path: &str) -> String {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    std::fs::read_to_string(format!("{root}/{path}")).unwrap()
}

/// A controller that steps through a scenario forever (restarting it at its end).
struct Walker {
    settings: WpgSettings,
    scenario: Scenario,
    wpg: Wpg,
    k: usize,
}

impl Walker {
    fn new(settings: &WpgSettings, scenario: &Scenario) -> Self {
        let wpg = Self::fresh(settings, scenario);
        Self { settings: settings.clone(), scenario: scenario.clone(), wpg, k: 0 }
    }

    fn fresh(settings: &WpgSettings, sc: &Scenario) -> Wpg {
        let init = InitialState::standing(sc.initial.x, sc.initial.y, sc.initial.yaw, settings.robot.feet_distance);
        let mut w = Wpg::new(settings.clone(), init).unwrap();
        w.set_obstacles(&sc.obstacles_at(0.0)).unwrap();
        w
    }

    /// One NMPC iteration; returns its duration in microseconds.
    fn step(&mut self) -> f64 {
        let period = self.settings.timing.sample_period;
        if self.k as f64 * period >= self.scenario.duration {
            self.wpg = Self::fresh(&self.settings, &self.scenario);
            self.k = 0;
        }
        let _ = self.wpg.set_command(self.scenario.command_at(self.k as f64 * period));
        self.k += 1;
        let t = Instant::now();
        std::hint::black_box(self.wpg.step(&[]));
        t.elapsed().as_secs_f64() * 1e6
    }
}

/// Sizes of both interior-point forms after the QPs of a whole run (their patterns only grow).
fn print_sizes(settings: &WpgSettings, sc: &Scenario, f: &footfall::nmpc::Problem) {
    let mut qps = Vec::new();
    footfall::experiments::run(settings, sc, |w, _| qps.push(w.last_qp().clone())).unwrap();
    let l = f.layout;
    let mut condensed = ClarabelSolver::new();
    let mut sparse = ClarabelSparseSolver::new(l.n, settings.timing.sample_period, [l.jerk_x(0), l.jerk_y(0)]);
    for qp in &qps {
        let mut out = QpSolution::new(qp.n(), qp.m());
        condensed.solve(qp, &mut out);
        sparse.solve(qp, &mut out);
    }
    for (name, s) in [("clarabel", condensed.sizes()), ("clarabel_sparse", sparse.sizes())] {
        let s = s.unwrap();
        println!(
            "{name} ({}): {} variables, {} equality rows, {} inequality sides, nnz P {} A {}, KKT upper triangle {}",
            sc.name, s.variables, s.equality_rows, s.inequality_rows, s.p_nnz, s.a_nnz, s.kkt_nnz
        );
    }
}

fn bench(c: &mut Criterion) {
    let base = WpgSettings::from_toml_str(&load("config/hrp2.toml")).unwrap();
    let scenarios = ["experiment_a", "experiment_b"]
        .map(|n| Scenario::from_toml_str(&load(&format!("config/scenarios/{n}.toml"))).unwrap());
    let f = footfall::nmpc::Problem::new(&base);
    println!(
        "QP: {} variables, {} rows (condensed: jerks, step positions and yaws)",
        f.layout.variables(),
        f.rows.total
    );
    print_sizes(&base, &scenarios[0], &f);
    for backend in [Backend::ActiveSet, Backend::Clarabel, Backend::ClarabelSparse] {
        let mut settings = base.clone();
        settings.solver.backend = backend;
        let name = format!("{backend:?}").to_lowercase();
        // Per-iteration figures over whole runs of both experiments.
        let mut times = Vec::new();
        for sc in &scenarios {
            let mut w = Walker::new(&settings, sc);
            let n = (sc.duration / settings.timing.sample_period) as usize;
            for _ in 0..n * if backend == Backend::ActiveSet { 5 } else { 1 } {
                times.push(w.step());
            }
        }
        println!(
            "nmpc_iteration/{name}: {} iterations over experiments A and B: median {:.1} us, p99 {:.1} us, max {:.1} us",
            times.len(),
            percentile(&times, 0.5),
            percentile(&times, 0.99),
            times.iter().copied().fold(0.0, f64::max)
        );
        let mut group = c.benchmark_group(format!("nmpc_iteration/{name}"));
        if backend != Backend::ActiveSet {
            group.sample_size(10);
        }
        for sc in &scenarios {
            let mut w = Walker::new(&settings, sc);
            group.bench_function(sc.name.as_str(), |b| b.iter(|| w.step()));
        }
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
