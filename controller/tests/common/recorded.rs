//! QPs the shipped scenarios produce, recorded during simulation, and random perturbations of them.

use super::{scenario, scenario_names, settings, Rng};
use footfall::experiments::run;
use footfall::qp::QpProblem;
use footfall::settings::WpgSettings;

/// One primary QP per NMPC sample of every shipped scenario with `settings`, in order. Re-planning
/// several times per sample, the kept iteration's phase within the sample cycles from one sample
/// to the next, so that every within-sample preview is exercised.
pub fn recorded_qps_with(settings: &WpgSettings) -> Vec<QpProblem> {
    let per_sample = settings.timing.replans_per_sample();
    let mut qps = Vec::new();
    for name in scenario_names() {
        let mut k = 0usize;
        run(settings, &scenario(&name), |w, _| {
            if k % per_sample == (k / per_sample) % per_sample {
                qps.push(w.last_qp().clone());
            }
            k += 1;
        })
        .unwrap();
    }
    qps
}

/// [`recorded_qps_with`] the shipped settings.
pub fn recorded_qps() -> Vec<QpProblem> {
    recorded_qps_with(&settings())
}

/// A perturbed copy: noise on the gradient and on the finite bounds; every fourth one also
/// tightens a random block of rows, which makes some of them infeasible.
pub fn perturb(qp: &QpProblem, rng: &mut Rng, k: usize) -> QpProblem {
    let mut p = qp.clone();
    let gmax = p.g.amax().max(1e-9);
    for v in p.g.iter_mut() {
        *v += rng.uniform(-0.01, 0.01) * gmax;
    }
    for i in 0..p.m() {
        let d = rng.uniform(-2e-3, 2e-3);
        if p.lb[i].is_finite() {
            p.lb[i] += d;
        }
        if p.ub[i].is_finite() {
            p.ub[i] += d;
        }
    }
    if k % 4 == 3 {
        let start = (rng.uniform(0.0, p.m() as f64) as usize).min(p.m() - 1);
        for i in start..(start + 24).min(p.m()) {
            if p.ub[i].is_finite() {
                p.ub[i] -= rng.uniform(0.0, 0.2);
            }
        }
    }
    p
}
