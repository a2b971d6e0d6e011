//! Invariants of every shipped scenario: the CoP in its support region at every 5 ms sample,
//! every landed step reachable and within `theta_max`, outside every obstacle, no NaN, and the
//! commanded velocity tracked over the steady part of each command.

use crate::common;

use common::*;
use footfall::experiments::RunRecord;
use footfall::geometry::{ConvexPolygon, Side};

#[test]
fn cop_stays_in_the_support_region_at_every_sample() {
    let s = settings();
    for name in scenario_names() {
        let rec = shipped_run(&name);
        assert!(!rec.samples.is_empty());
        let (worst, t) = rec
            .samples
            .iter()
            .map(|o| (cop_violation(&s, o), o.t))
            .fold((f64::NEG_INFINITY, 0.0), |a, b| if b.0 > a.0 { b } else { a });
        assert!(worst <= 1e-6, "{name}: CoP {worst:.3e} m outside its support region at t = {t:.3}");
    }
}

#[test]
fn landed_steps_are_reachable_and_turn_at_most_theta_max() {
    let s = settings();
    // The reachable polygon as given for a left support (right foot landing); mirrored for the right.
    let left_support = ConvexPolygon::from_vertices(&s.reachability.vertices).unwrap();
    for name in scenario_names() {
        let rec = shipped_run(&name);
        for st in &rec.steps {
            let (sn, c) = st.from.yaw.sin_cos();
            let (dx, dy) = (st.pose.x - st.from.x, st.pose.y - st.from.y);
            let local = [c * dx + sn * dy, -sn * dx + c * dy];
            let poly = if st.side == Side::Right { left_support } else { left_support.mirrored() };
            let v = poly.signed_violation(local);
            assert!(
                v <= 1e-6,
                "{name}: step at t = {:.2} lands {v:.2e} m outside the reachable polygon ({local:?})",
                st.t
            );
            let dyaw = (st.pose.yaw - st.from.yaw).abs();
            assert!(dyaw <= s.reachability.theta_max + 1e-9, "{name}: step at t = {:.2} turns {dyaw} rad", st.t);
        }
    }
}

#[test]
fn alternating_feet_and_no_nan() {
    for name in scenario_names() {
        let rec = shipped_run(&name);
        // Within a walking bout (steps one step period apart) the feet alternate; after a stop
        // either foot may start.
        for w in rec.steps.windows(2).filter(|w| w[1].t - w[0].t < 0.81) {
            assert_ne!(w[0].side, w[1].side, "{name}: two {:?} steps in a row at t = {:.2}", w[1].side, w[1].t);
        }
        for o in &rec.samples {
            assert!(o.is_finite(), "{name}: non-finite output at t = {}", o.t);
        }
        assert!(rec.rejected.is_empty(), "{name}: inputs rejected: {:?}", rec.rejected);
    }
}

#[test]
fn landed_steps_stay_outside_every_obstacle() {
    let s = settings();
    let mut checked = 0;
    for name in scenario_names() {
        let sc = scenario(&name);
        let rec = shipped_run(&name);
        for st in &rec.steps {
            for o in sc.obstacle.iter().filter(|o| o.t <= st.t) {
                let d = ((st.pose.x - o.x).powi(2) + (st.pose.y - o.y).powi(2)).sqrt();
                assert!(
                    d >= o.radius + s.obstacles.security_margin - 1e-3,
                    "{name}: step at t = {:.2} is {d:.3} m from an obstacle centre",
                    st.t
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 50, "too few step-obstacle pairs checked ({checked})");
}

/// Largest lateral velocity the reachable polygon allows: per pair of steps the feet open by at
/// most (widest - narrowest) lateral reach.
fn lateral_capacity() -> f64 {
    let s = settings();
    let ys: Vec<f64> = s.reachability.vertices.iter().map(|v| v[1].abs()).collect();
    let (lo, hi) = (ys.iter().copied().fold(f64::INFINITY, f64::min), ys.iter().copied().fold(0.0, f64::max));
    (hi - lo) / (2.0 * s.timing.step_period())
}

/// Speed of the mid-point of the feet between `t0` and `t1` (net displacement over the time).
fn feet_midpoint_drift(rec: &RunRecord, t0: f64, t1: f64) -> f64 {
    let at = |t: f64| rec.samples.iter().min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs())).expect("samples");
    let mid = |t: f64| {
        let o = at(t);
        [(o.left[0] + o.right[0]) / 2.0, (o.left[1] + o.right[1]) / 2.0]
    };
    let (a, b) = (mid(t0), mid(t1));
    (b[0] - a[0]).hypot(b[1] - a[1]) / (t1 - t0)
}

#[test]
fn velocity_is_tracked_over_the_steady_part_of_each_command() {
    let mut segments = 0;
    for name in scenario_names() {
        let sc = scenario(&name);
        if !sc.obstacle.is_empty() || !sc.push.is_empty() {
            continue; // blocked or pushed on purpose: see experiments.rs
        }
        let rec = shipped_run(&name);
        for (k, c) in sc.command.iter().enumerate() {
            let end = sc.command.get(k + 1).map(|n| n.t).unwrap_or(sc.duration);
            let [vx, vy, wz] = c.velocity;
            if vx == 0.0 && vy == 0.0 && wz == 0.0 {
                continue;
            }
            if vy.abs() > lateral_capacity() {
                continue; // beyond what the reachable polygon allows (0.125 m/s for HRP-2)
            }
            // Skip the transient, then whole pairs of steps (the sway averages out).
            let t0 = c.t + 3.2;
            let pairs = ((end - t0) / 1.6).floor();
            if pairs < 1.0 {
                continue; // too short to reach a steady gait
            }
            let t1 = t0 + 1.6 * pairs;
            let m = mean_velocity(rec, t0, t1);
            let cmd_speed = (vx * vx + vy * vy).sqrt();
            // Turning on the spot, the CoM circles the spot a few cm off centre (its robot-frame
            // velocity is not zero): what must not move is the spot, the mid-point of the feet.
            let speed = if cmd_speed == 0.0 { feet_midpoint_drift(rec, t0, t1) } else { m[0].hypot(m[1]) };
            println!(
                "{name}: command {:?}: speed {speed:.4} ({:+.1} %), yaw rate {:.4}",
                c.velocity,
                if cmd_speed > 0.0 { 100.0 * (speed / cmd_speed - 1.0) } else { 0.0 },
                m[2]
            );
            assert!(
                (speed - cmd_speed).abs() <= 0.05 * cmd_speed + 5e-3,
                "{name}: command {k} {:?}: mean speed {speed:.4} vs {cmd_speed}",
                c.velocity
            );
            assert!(
                (m[2] - wz).abs() <= 0.05 * wz.abs() + 5e-3,
                "{name}: command {k} {:?}: mean yaw rate {:.4} vs {wz}",
                c.velocity,
                m[2]
            );
            segments += 1;
        }
    }
    assert!(segments >= 8, "only {segments} command segments measured");
}
