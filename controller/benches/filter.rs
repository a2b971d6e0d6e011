//! One dynamic-filter pass on the shipped model: a one-step window (160 samples of 5 ms), i.e.
//! 2 x 160 whole-body IK solves, finite differences and 2 x 160 RNEA, plus the preview controller.
//! Windows advance by 100 ms along the test walk, as the NMPC would feed them. The online pass:
//! the plan reference of one NMPC iteration (walking forward) sampled and filtered, as
//! `simulate --filter` does every 100 ms.
//!
//! `cargo bench -p controller --no-default-features --bench filter -- --warm-up-time 1 --measurement-time 5`

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use footfall::experiments::percentile;
use footfall::filter::online::OnlineFilter;
use footfall::filter::walk::{straight_walk, WalkParams};
use footfall::filter::{DynamicFilter, FilterOutput, FilterSettings};
use footfall::multibody::hrp2;
use footfall::settings::WpgSettings;
use footfall::wpg::{InitialState, Wpg};

fn bench(c: &mut Criterion) {
    let walk = straight_walk(&WalkParams::default()).expect("walk");
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).expect("filter");
    let horizon = filter.settings().horizon;
    let starts: Vec<usize> = (0..=walk.len() - horizon).step_by(20).collect();
    let mut out = FilterOutput::default();
    let mut next = 0;
    let mut times = Vec::new();
    c.bench_function("dynamic filter pass (160 samples)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let s = starts[next % starts.len()];
                if next % starts.len() == 0 {
                    filter.reset();
                }
                next += 1;
                let t0 = Instant::now();
                filter.filter_into(&walk[s..s + horizon], &mut out).expect("filter");
                let dt = t0.elapsed();
                times.push(dt);
                total += dt;
            }
            total
        })
    });
    report("dynamic filter pass", &times);
    bench_online(c);
}

fn report(label: &str, times: &[Duration]) {
    let ms: Vec<f64> = times.iter().map(|t| t.as_secs_f64() * 1e3).collect();
    println!(
        "{label}: {} timed passes, median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        ms.len(),
        percentile(&ms, 0.5),
        percentile(&ms, 0.99),
        percentile(&ms, 1.0)
    );
}

/// One online pass: after each NMPC iteration of a forward walk (not timed), the plan reference
/// sampled and filtered (timed). Every iteration steps the walk on, so the passes see the whole gait.
fn bench_online(c: &mut Criterion) {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/hrp2.toml")).expect("config");
    let mut settings = WpgSettings::from_toml_str(&text).expect("settings");
    // The online filter runs once per NMPC sample.
    settings.timing.replan_period = settings.timing.sample_period;
    let initial = InitialState::standing(0.0, 0.0, 0.0, settings.robot.feet_distance);
    let mut wpg = Wpg::new(settings.clone(), initial).expect("wpg");
    wpg.set_command([0.2, 0.0, 0.0]).expect("command");
    let mut online = OnlineFilter::new(hrp2::model(), &settings, FilterSettings::default()).expect("filter");
    let forces = vec![[0.0; 2]; settings.timing.substeps()];
    for _ in 0..20 {
        wpg.step(&forces);
        online.update(&mut wpg).expect("online filter");
    }
    let mut times = Vec::new();
    c.bench_function("online filter pass (plan reference + filter, 160 samples)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                wpg.step(&forces);
                let t0 = Instant::now();
                online.update(&mut wpg).expect("online filter");
                let dt = t0.elapsed();
                times.push(dt);
                total += dt;
            }
            total
        })
    });
    report("online filter pass", &times);
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
