//! One NMPC iteration (linearise, assemble, solve, update, 5 ms output) at the states of
//! experiments A and B and of a forward walk pushed every 1.3 s, for each QP backend, for the
//! default active set re-planning every 5 ms (the step timing decided near disturbances, and at
//! every sample boundary), and with the paper's fixed step timing as the baseline, in the same run.
//!
//! Four more walks, each pushed once near the push sweep's best force, give the worst case with
//! soft recoveries included (timed per iteration only).
//!
//! `cargo bench -p controller --bench nmpc`. Criterion gives the median of batch means; the
//! per-iteration median and p99 over whole runs are printed too, and the size of the problem each
//! interior-point form factors (the condensed QP, and the sparse form with the states as variables).

use criterion::{criterion_group, criterion_main, Criterion};
use footfall::experiments::{percentile, Scenario};
use footfall::qp::{ClarabelSolver, ClarabelSparseSolver, QpSolution, QpSolver};
use footfall::settings::{Backend, TimingDecision, WpgSettings};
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

    /// One NMPC iteration (with the scenario's pushes); returns its duration in microseconds and
    /// whether it fell back (a recovery).
    fn step(&mut self) -> (f64, bool) {
        let period = self.settings.timing.replan_period;
        if self.k as f64 * period >= self.scenario.duration {
            self.wpg = Self::fresh(&self.settings, &self.scenario);
            self.k = 0;
        }
        let t0 = self.k as f64 * period;
        let _ = self.wpg.set_command(self.scenario.command_at(t0));
        let sub = self.settings.timing.replan_substeps();
        let mut forces = [[0.0; 2]; 64];
        for (s, f) in forces.iter_mut().enumerate().take(sub) {
            *f = self.scenario.force_at(t0 + (s + 1) as f64 * period / sub as f64);
        }
        self.k += 1;
        let t = Instant::now();
        let report = std::hint::black_box(self.wpg.step(&forces[..sub]));
        (t.elapsed().as_secs_f64() * 1e6, report.fallback.is_some())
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
    let mut pushed =
        String::from("name = \"forward_pushed\"\nduration = 16.0\n[[command]]\nt = 0.0\nvelocity = [0.2, 0.0, 0.0]\n");
    for k in 0..9 {
        let f = [[50.0, 0.0], [0.0, 30.0], [-80.0, 0.0], [0.0, -30.0]][k % 4];
        pushed += &format!("[[push]]\nt = {}\nduration = 0.1\nforce = {f:?}\n", 3.0 + 1.3 * k as f64);
    }
    let mut scenarios = vec![
        Scenario::from_toml_str(&load("config/scenarios/experiment_a.toml")).unwrap(),
        Scenario::from_toml_str(&load("config/scenarios/experiment_b.toml")).unwrap(),
        Scenario::from_toml_str(&pushed).unwrap(),
    ];
    // Walks that recover: one push each, about 90 % of the push sweep's best force at its onset,
    // caught with soft recoveries (the worst case with recoveries included).
    for (name, t, f) in [
        ("x", 4.0, [150.0, 0.0]),
        ("minus_x", 5.0, [-300.0, 0.0]),
        ("y", 4.3, [0.0, 280.0]),
        ("minus_y", 5.1, [0.0, -240.0]),
    ] {
        scenarios.push(
            Scenario::from_toml_str(&format!(
                "name = \"recovering_{name}\"\nduration = 10.0\n[[command]]\nt = 0.0\nvelocity = [0.2, 0.0, 0.0]\n[[push]]\nt = {t}\nduration = 0.1\nforce = {f:?}\n"
            ))
            .unwrap(),
        );
    }
    let f = footfall::nmpc::Problem::new(&base);
    println!(
        "QP: {} variables, {} rows (condensed: jerks, step positions and yaws)",
        f.layout.variables(),
        f.rows.total
    );
    print_sizes(&base, &scenarios[0], &f);
    // (backend, step timing adaptation, re-planning period, when the timing is decided): the
    // fixed-timing baseline first.
    use TimingDecision::{Always, WhenDisturbed};
    let variants = [
        (Backend::ActiveSet, false, 0.1, WhenDisturbed),
        (Backend::ActiveSet, true, 0.1, WhenDisturbed),
        (Backend::ActiveSet, true, 0.005, WhenDisturbed),
        (Backend::ActiveSet, true, 0.005, Always),
        (Backend::Clarabel, true, 0.1, WhenDisturbed),
        (Backend::ClarabelSparse, true, 0.1, WhenDisturbed),
    ];
    for (backend, adapt, replan, decide) in variants {
        let mut settings = base.clone();
        settings.solver.backend = backend;
        settings.step_timing.adapt = adapt;
        settings.step_timing.decide = decide;
        settings.timing.replan_period = replan;
        let suffix = match (adapt, replan < settings.timing.sample_period, decide) {
            (false, _, _) => "_fixed_timing",
            (true, true, WhenDisturbed) => "_replan_5ms",
            (true, true, Always) => "_replan_5ms_decide_always",
            (true, false, _) => "",
        };
        let name = format!("{backend:?}{suffix}").to_lowercase();
        // Per-iteration figures over whole runs of both experiments.
        // Per scenario: every iteration's time, and those of the iterations that fell back.
        let mut per_scenario = Vec::new();
        for sc in &scenarios {
            let mut w = Walker::new(&settings, sc);
            let n = (sc.duration / settings.timing.replan_period) as usize;
            let laps = if backend == Backend::ActiveSet && replan >= settings.timing.sample_period { 5 } else { 1 };
            let (mut per, mut fell_back) = (Vec::new(), Vec::new());
            for _ in 0..n * laps {
                let (us, fallback) = w.step();
                per.push(us);
                if fallback {
                    fell_back.push(us);
                }
            }
            per_scenario.push((per, fell_back));
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let (main, recovering) = (&per_scenario[..3], &per_scenario[3..]);
        let over_main: Vec<f64> = main.iter().flat_map(|(p, _)| p.iter().copied()).collect();
        println!(
            "nmpc_iteration/{name}: {} iterations over experiments A, B and the pushed walk: median {:.1} us, p99 {:.1} us, max {:.1} us",
            over_main.len(),
            percentile(&over_main, 0.5),
            percentile(&over_main, 0.99),
            max(&over_main)
        );
        let over_all: Vec<f64> = per_scenario.iter().flat_map(|(p, _)| p.iter().copied()).collect();
        let fell_back: Vec<f64> = recovering.iter().flat_map(|(_, r)| r.iter().copied()).collect();
        println!(
            "nmpc_iteration/{name}: with the four recovering walks, {} iterations: p99 {:.1} us, max {:.1} us; the {} recovering iterations: median {:.1} us, max {:.1} us",
            over_all.len(),
            percentile(&over_all, 0.99),
            max(&over_all),
            fell_back.len(),
            percentile(&fell_back, 0.5),
            max(&fell_back)
        );
        for (sc, (per, rec)) in scenarios.iter().zip(per_scenario.iter()) {
            println!(
                "  {}: median {:.1} us, p99 {:.1} us, max {:.1} us ({} recovering)",
                sc.name,
                percentile(per, 0.5),
                percentile(per, 0.99),
                max(per),
                rec.len()
            );
        }
        let mut group = c.benchmark_group(format!("nmpc_iteration/{name}"));
        if backend != Backend::ActiveSet {
            group.sample_size(10);
        }
        for sc in &scenarios[..3] {
            let mut w = Walker::new(&settings, sc);
            group.bench_function(sc.name.as_str(), |b| b.iter(|| w.step().0));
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
