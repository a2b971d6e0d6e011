//! The paper's experiments A and B (Sec. V-A).

use crate::common;

use common::*;

/// Mean translation speed (world frame) over windows of one gait cycle.
fn window_speeds(rec: &footfall::experiments::RunRecord, from: f64, to: f64) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    let mut t = from;
    while t + 1.6 <= to {
        let m = mean_velocity(rec, t, t + 1.6);
        out.push((t, (m[0] * m[0] + m[1] * m[1]).sqrt(), m[2]));
        t += 1.6;
    }
    out
}

#[test]
fn experiment_a_walks_around_the_obstacle_and_goes_on() {
    let s = settings();
    let sc = scenario("experiment_a");
    let rec = shipped_run("experiment_a");
    let o = &sc.obstacle[0];
    let keep_out = o.radius + s.obstacles.security_margin;
    let last = rec.samples.last().unwrap();
    assert!(last.com[0] > o.x + keep_out + 1.0, "did not get past the obstacle: CoM at {:?}", last.com);
    // It went around: when level with the obstacle the CoM is beside it, outside the keep-out circle.
    let beside = rec
        .samples
        .iter()
        .filter(|p| (p.com[0] - o.x).abs() < 0.05)
        .map(|p| (p.com[1] - o.y).abs())
        .fold(f64::INFINITY, f64::min);
    assert!(beside > keep_out - 0.15, "passed the obstacle only {beside:.3} m from its centre");
    // And goes on at the commanded speed over the last 8 s.
    let w = window_speeds(rec, sc.duration - 8.0, sc.duration);
    for (t, v, _) in &w {
        assert!((v - 0.2).abs() < 0.01, "after the obstacle, speed {v:.3} at t = {t:.1}");
    }
    let fallbacks = rec.iterations.iter().filter(|i| i.report.fallback.is_some()).count();
    assert_eq!(fallbacks, 0, "fallbacks in experiment A");
}

#[test]
fn experiment_b_blocks_in_translation_keeps_turning_and_moves_on() {
    let sc = scenario("experiment_b");
    let rec = shipped_run("experiment_b");
    let w = window_speeds(rec, 3.2, sc.duration);
    let blocked: Vec<_> = w.iter().filter(|(_, v, _)| *v < 0.06).collect();
    assert!(blocked.len() >= 2, "never blocked in front of the obstacle: {w:?}");
    for (t, _, wz) in &blocked {
        assert!(*wz > 0.15, "stopped turning while blocked at t = {t:.1} (yaw rate {wz:.3})");
    }
    let first_blocked = blocked[0].0;
    let moving_after = w.iter().filter(|(t, v, _)| *t > first_blocked && *v > 0.15).count();
    assert!(moving_after >= 3, "did not move on after being blocked: {w:?}");
    // Yaw rate while not blocked, within 10 % of the command.
    let free: Vec<f64> = w.iter().filter(|(_, v, _)| *v >= 0.06).map(|x| x.2).collect();
    let mean = free.iter().sum::<f64>() / free.len() as f64;
    assert!((mean - 0.2).abs() <= 0.02, "mean yaw rate while free {mean:.4}");
    // Circles when free: mean speed near the command.
    let speed: f64 = w.iter().filter(|(_, v, _)| *v >= 0.06).map(|x| x.1).sum::<f64>() / free.len() as f64;
    assert!((speed - 0.2).abs() <= 0.02, "mean speed while free {speed:.4}");
}
