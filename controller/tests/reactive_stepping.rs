//! Reactive stepping: the fall test, step timing as a decision and the late landing adjustment,
//! on walks pushed in the model (the paper's push: a force on the CoM for 0.1 s).

use crate::common;

use footfall::experiments::{run, RunRecord, Scenario, Summary};
use footfall::qp::QpStatus;
use footfall::settings::{TimingDecision, WpgSettings};
use footfall::wpg::{FallReason, FallbackReason, Mode};

fn pushed_walk(velocity: [f64; 3], pushes: &[(f64, [f64; 2])], duration: f64) -> Scenario {
    let mut text = format!("name = \"pushed\"\nduration = {duration}\n[[command]]\nt = 0.0\nvelocity = {velocity:?}\n");
    for (t, f) in pushes {
        text += &format!("[[push]]\nt = {t}\nduration = 0.1\nforce = {f:?}\n");
    }
    Scenario::from_toml_str(&text).unwrap()
}

fn fixed_timing() -> WpgSettings {
    common::paper_schedule()
}

/// Distance from the CoM of a sample to the nearer foot.
fn com_to_feet(o: &footfall::wpg::OutputSample) -> f64 {
    [o.left, o.right].iter().map(|f| (o.com[0] - f[0]).hypot(o.com[1] - f[1])).fold(f64::INFINITY, f64::min)
}

fn check_fallen(s: &WpgSettings, rec: &RunRecord, onset: f64, within: f64) {
    let fall = rec.fall.unwrap_or_else(|| {
        panic!(
            "no fall detected; the walk ended with the CoM {:.2} m from the feet",
            com_to_feet(rec.samples.last().unwrap())
        )
    });
    assert!(fall.t > onset && fall.t <= onset + within, "fell at {:.2} s, the push at {onset} s", fall.t);
    assert!(rec.samples.iter().all(|o| o.is_finite()), "a non-finite output");
    let worst = rec.samples.iter().map(com_to_feet).fold(0.0, f64::max);
    assert!(worst <= s.fall.com_bound + 0.1, "the output went {worst:.2} m from the feet");
    // After the fall: no planning, the last output held.
    let after: Vec<_> = rec.iterations.iter().filter(|i| i.report.t >= fall.t - 1e-9).collect();
    assert!(
        !after.is_empty()
            && after.iter().all(|i| i.report.mode == Mode::Fallen && i.report.qp_status == QpStatus::Skipped)
    );
    let held: Vec<_> = rec.samples.iter().filter(|o| o.t > fall.t + 0.1).collect();
    assert!(held.windows(2).all(|w| w[0].com == w[1].com && w[0].left == w[1].left && w[0].right == w[1].right));
    let summary = Summary::of(s, &pushed_walk([0.0; 3], &[], 1.0), rec);
    assert_eq!(summary.fell_at, Some(fall.t));
    assert!(summary.fall_reason.is_some());
}

#[test]
fn a_push_beyond_the_limit_ends_in_fallen_with_finite_outputs() {
    for (name, s) in [("adapted timing", common::settings()), ("fixed timing", fixed_timing())] {
        for force in [[0.0, 600.0], [0.0, -600.0], [900.0, 0.0]] {
            let sc = pushed_walk([0.2, 0.0, 0.0], &[(3.05, force)], 8.0);
            let rec = run(&s, &sc, |_, _| {}).unwrap();
            check_fallen(&s, &rec, 3.05, 1.5);
            println!(
                "{name}, {force:?} N: fell at {:.2} s ({})",
                rec.fall.unwrap().t,
                rec.fall.unwrap().reason.describe()
            );
        }
    }
}

#[test]
fn the_capture_test_fires_before_the_com_leaves_its_bound() {
    // A lateral push too large for any step: the capture test sees it long before the CoM is
    // 0.4 m away.
    let rec = run(&common::settings(), &pushed_walk([0.2, 0.0, 0.0], &[(3.05, [0.0, 600.0])], 8.0), |_, _| {}).unwrap();
    let fall = rec.fall.expect("a fall");
    assert!(matches!(fall.reason, FallReason::NotCapturable { .. }), "{fall:?}");
    assert!(fall.t < 3.05 + 0.5, "fell only at {:.2} s", fall.t);
}

#[test]
fn no_fall_in_the_shipped_scenarios() {
    for s in [common::settings(), fixed_timing()] {
        for name in common::scenario_names() {
            let rec = run(&s, &common::scenario(&name), |_, _| {}).unwrap();
            assert!(rec.fall.is_none(), "{name} (adapt {}): {:?}", s.step_timing.adapt, rec.fall);
        }
    }
}

/// Landing times of the steps after the first, and the durations between them.
fn step_durations(rec: &RunRecord) -> Vec<f64> {
    rec.steps.windows(2).map(|w| w[1].t - w[0].t).collect()
}

#[test]
fn adapted_timing_stays_within_its_bounds_and_is_used_under_pushes() {
    let s = common::settings();
    let pushes: Vec<(f64, [f64; 2])> = (0..8)
        .map(|k| (3.0 + 1.3 * k as f64, [if k % 3 == 0 { 60.0 } else { 0.0 }, if k % 2 == 0 { 30.0 } else { -30.0 }]))
        .collect();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &pushes, 16.0), |_, _| {}).unwrap();
    assert!(rec.fall.is_none(), "{:?}", rec.fall);
    let tm = &s.timing;
    let (lo, hi) = (
        s.step_timing.min_step_samples as f64 * tm.sample_period,
        s.step_timing.max_step_samples as f64 * tm.sample_period,
    );
    let durations = step_durations(&rec);
    assert!(durations.iter().all(|d| *d >= lo - 1e-9 && *d <= hi + 1e-9), "{durations:?} outside [{lo}, {hi}]");
    assert!(rec.counters.timing_changes > 0, "no timing change under pushes");
    let off = durations.iter().filter(|d| (*d - tm.step_period()).abs() > 1e-9).count();
    println!(
        "step durations off the nominal: {off} of {}; timing changes: {}",
        durations.len(),
        rec.counters.timing_changes
    );
    assert!(off > 0);
}

/// The outputs of two runs, sample by sample (bitwise): CoM, CoP and feet.
/// The same samples up to `tol` (m) in CoM, CoP and feet.
fn same_walk(a: &RunRecord, b: &RunRecord, tol: f64) -> bool {
    let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(u, v)| (u - v).abs() <= tol);
    let worst = a
        .samples
        .iter()
        .zip(&b.samples)
        .flat_map(|(x, y)| {
            [
                (&x.com[..], &y.com[..]),
                (&x.cop[..], &y.cop[..]),
                (&x.left[..], &y.left[..]),
                (&x.right[..], &y.right[..]),
            ]
            .map(|(u, v)| u.iter().zip(v).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max))
        })
        .fold(0.0, f64::max);
    println!("largest difference {worst:.3e} m");
    a.samples.len() == b.samples.len()
        && a.samples.iter().zip(&b.samples).all(|(x, y)| {
            close(&x.com, &y.com) && close(&x.cop, &y.cop) && close(&x.left, &y.left) && close(&x.right, &y.right)
        })
}

#[test]
fn the_timing_is_decided_after_a_disturbance_and_the_walks_stay_those_of_deciding_always() {
    let by_default = common::settings();
    assert_eq!(by_default.step_timing.decide, TimingDecision::WhenDisturbed);
    let mut always = by_default.clone();
    always.step_timing.decide = TimingDecision::Always;
    // Undisturbed: deciding at every boundary changes no timing, so by default nothing is decided.
    for name in ["forward", "experiment_b"] {
        let sc = common::scenario(name);
        let (a, d) = (run(&always, &sc, |_, _| {}).unwrap(), run(&by_default, &sc, |_, _| {}).unwrap());
        assert!(a.counters.timing_decisions > 50, "{name}: {} decisions", a.counters.timing_decisions);
        assert_eq!(a.counters.timing_changes, 0, "{name}");
        assert_eq!(d.counters.timing_decisions, 0, "{name}");
        assert!(same_walk(&a, &d, 1e-9), "{name}");
    }
    // Pushed: decided from the push on, for about one velocity window; the same walk.
    let pushes = [(3.05, [60.0, 30.0]), (7.45, [0.0, -45.0])];
    let sc = pushed_walk([0.2, 0.0, 0.0], &pushes, 12.0);
    let (a, d) = (run(&always, &sc, |_, _| {}).unwrap(), run(&by_default, &sc, |_, _| {}).unwrap());
    assert!(a.fall.is_none() && d.fall.is_none());
    let window = by_default.velocity_window() as f64 * by_default.timing.sample_period;
    // Two iterations per decision (the touchdown, then the next step's duration).
    let most = 2 * (pushes.len() as f64 * (0.1 + window) / by_default.timing.sample_period).ceil() as u64 + 8;
    println!(
        "decisions: {} always, {} by default (at most {most} expected); timing changes {} / {}",
        a.counters.timing_decisions, d.counters.timing_decisions, a.counters.timing_changes, d.counters.timing_changes
    );
    assert!(d.counters.timing_changes > 0, "no timing change under the pushes");
    // A decision's stages are spread over iterations: never more than one stage's candidates in one.
    let most_per_iteration = by_default.step_timing.max_advance + 2;
    for rec in [&a, &d] {
        let worst = rec.iterations.iter().map(|i| i.report.timing_candidates).max().unwrap();
        assert!(worst > 0 && worst <= most_per_iteration, "{worst} candidates in one iteration");
    }
    assert!(d.counters.timing_decisions > 0 && d.counters.timing_decisions <= most);
    assert!(same_walk(&a, &d, 1e-9));
}

#[test]
fn fixed_timing_keeps_every_step_nominal() {
    let s = fixed_timing();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &[(3.05, [0.0, 40.0])], 8.0), |_, _| {}).unwrap();
    assert!(step_durations(&rec).iter().all(|d| (d - s.timing.step_period()).abs() < 1e-9));
    assert_eq!(rec.counters.timing_changes, 0);
}

#[test]
fn a_late_landing_respects_the_swing_limits() {
    let s = common::settings();
    let pushes: Vec<(f64, [f64; 2])> = (0..6)
        .map(|k| (3.0 + 1.1 * k as f64, [if k % 3 == 0 { 60.0 } else { 0.0 }, if k % 2 == 0 { 30.0 } else { -30.0 }]))
        .collect();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &pushes, 12.0), |_, _| {}).unwrap();
    assert!(rec.fall.is_none(), "{:?}", rec.fall);
    assert_eq!(rec.counters.landing_limit_exceeded, 0);
    let dt = s.timing.control_period;
    let (mut vmax, mut amax) = (0.0f64, 0.0f64);
    for foot in 0..2 {
        let p: Vec<[f64; 2]> = rec
            .samples
            .iter()
            .map(|o| if foot == 0 { [o.left[0], o.left[1]] } else { [o.right[0], o.right[1]] })
            .collect();
        for w in p.windows(3) {
            let [a, b, c] = [w[0], w[1], w[2]];
            for axis in 0..2 {
                vmax = vmax.max(((c[axis] - a[axis]) / (2.0 * dt)).abs());
                amax = amax.max(((c[axis] - 2.0 * b[axis] + a[axis]) / (dt * dt)).abs());
            }
        }
    }
    println!(
        "swing peaks: {vmax:.2} m/s, {amax:.1} m/s^2 (limits {}, {})",
        s.swing.max_speed, s.swing.max_acceleration
    );
    assert!(vmax <= s.swing.max_speed * 1.02, "{vmax} m/s");
    assert!(amax <= s.swing.max_acceleration * 1.05, "{amax} m/s^2");
}

fn replanning_every(period: f64) -> WpgSettings {
    let mut s = common::settings();
    s.timing.replan_period = period;
    s
}

#[test]
fn replanning_every_5_ms_keeps_the_invariants() {
    let s = replanning_every(0.005);
    for name in ["forward", "sideways", "start_walk_stop", "turn_on_spot"] {
        let sc = common::scenario(name);
        let rec = run(&s, &sc, |_, _| {}).unwrap();
        let sum = Summary::of(&s, &sc, &rec);
        assert!(rec.fall.is_none(), "{name}: {:?}", rec.fall);
        assert_eq!(rec.samples.len(), (sc.duration / s.timing.control_period).round() as usize);
        assert!(sum.max_cop_violation <= 1e-6, "{name}: CoP {:.2e} m outside", sum.max_cop_violation);
        assert!(sum.max_reach_violation <= 1e-6 && sum.max_yaw_violation <= 1e-9, "{name}");
        assert_eq!(sum.fallbacks, 0, "{name}");
        assert!(rec.samples.windows(2).all(|w| (w[1].t - w[0].t - s.timing.control_period).abs() < 1e-9));
    }
}

#[test]
fn replanning_every_5_ms_catches_a_lateral_push_that_100_ms_cannot() {
    // Walking forward, +y 45 N just before a touchdown (the worst lateral onset at 0.1 s).
    let sc = pushed_walk([0.2, 0.0, 0.0], &[(5.1, [0.0, 45.0])], 10.0);
    let slow = run(&replanning_every(0.1), &sc, |_, _| {}).unwrap();
    let fast = run(&replanning_every(0.005), &sc, |_, _| {}).unwrap();
    let fallbacks = |r: &RunRecord| r.iterations.iter().filter(|i| i.report.fallback.is_some()).count();
    println!(
        "0.1 s: fall {:?}, {} fallbacks; 5 ms: fall {:?}, {} fallbacks",
        slow.fall,
        fallbacks(&slow),
        fast.fall,
        fallbacks(&fast)
    );
    assert!(slow.fall.is_some(), "re-planning every 0.1 s survived: the push is too weak for this test");
    assert!(fast.fall.is_none(), "re-planning every 5 ms fell: {:?}", fast.fall);
    assert!(fast.samples.iter().all(|o| o.is_finite()));
}

#[test]
fn a_push_just_before_touchdown_keeps_the_cop_in_its_box() {
    // Walking forward, +x 60 N from 4.3 s, the last sample before a touchdown, where the plan's CoP
    // rides its box's edge: the push moves the CoM, and the CoP with it, F dt^2 / (2 m) = 13 um
    // off the plan in each 5 ms period, out of the box unless the executed period keeps a margin.
    let sc = pushed_walk([0.2, 0.0, 0.0], &[(4.3, [60.0, 0.0])], 8.0);
    let mut no_margin = common::settings();
    no_margin.support_polygon.executed_margin = 0.0;
    let s = common::settings();
    let (a, b) = (run(&no_margin, &sc, |_, _| {}).unwrap(), run(&s, &sc, |_, _| {}).unwrap());
    let (without, with) = (Summary::of(&no_margin, &sc, &a), Summary::of(&s, &sc, &b));
    println!(
        "CoP outside its box: {:.2e} m without the margin, {:.2e} m with it",
        without.max_cop_violation, with.max_cop_violation
    );
    assert!(without.max_cop_violation > 5e-6, "no excursion without the margin: the push is too weak for this test");
    assert!(with.max_cop_violation <= 1e-9, "CoP {:.2e} m outside", with.max_cop_violation);
    assert!(b.fall.is_none() && with.fallbacks == 0, "{:?}, {} fallbacks", b.fall, with.fallbacks);
}

#[test]
fn a_push_is_not_integrated_into_the_velocity_bias() {
    // Walking forward, -x 110 N at the first sample of a step: counted into the offset-free
    // velocity bias, the push's slow gait cycle made the walk catch up at 0.220 m/s 6 s later, 10 %
    // over the command (the sweep's first failing force there); the bias now holds for a velocity
    // window after a push.
    use footfall::experiments::push::{trial, Situation, SweepConfig};
    use footfall::wpg::{InitialState, Wpg};
    let (s, cfg) = (common::settings(), SweepConfig::default());
    let t = trial(&s, Situation::Forward, [-110.0, 0.0], 4.4, &cfg);
    assert!(t.survived(), "{:?}", t.failure);
    // The bias does not move while the window holds the push.
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    w.set_command([0.2, 0.0, 0.0]).unwrap();
    let period = s.timing.replan_period;
    let window = s.velocity_window() as f64 * s.timing.sample_period;
    let mut at_push = None;
    for k in 0..((4.4 + window + 1.0) / period).round() as usize {
        let t = k as f64 * period;
        let f = if (4.4 - 1e-9..4.5 - 1e-9).contains(&t) { [-110.0, 0.0] } else { [0.0; 2] };
        w.step(&[f]);
        if (t - 4.4).abs() < 1e-9 {
            at_push = Some(w.velocity_bias());
        }
        if let Some(b) = at_push.filter(|_| t > 4.4 && t < 4.5 + window - 0.1) {
            assert_eq!(w.velocity_bias(), b, "the bias moved at t = {t:.3} s");
        }
    }
}

#[test]
fn an_infeasible_qp_goes_to_the_recovery_without_the_secondary_backend() {
    // +y 65 N at 5.1 s walking at 0.2 m/s: the planned timing is infeasible at some iterations and
    // the walk recovers (soft recoveries, then solved again; 55 N needs none, 80 N falls).
    let s = common::settings();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &[(5.1, [0.0, 65.0])], 9.0), |_, _| {}).unwrap();
    assert!(rec.fall.is_none(), "fell: {:?}", rec.fall);
    let recovered: Vec<_> = rec.iterations.iter().filter(|i| i.report.fallback.is_some()).collect();
    assert!(!recovered.is_empty(), "the push no longer needs a recovery: make it stronger");
    let c = &rec.counters;
    assert_eq!(c.secondary_solves, 0, "{c:?}");
    assert!(c.qp_failures > 0 && c.known_infeasible <= c.qp_failures, "{c:?}");
    for i in &rec.iterations {
        assert_eq!(i.report.backend, "active_set", "t = {:.2}: {:?}", i.report.t, i.report.qp_status);
    }
    let last = rec.iterations.last().unwrap();
    assert!(last.report.fallback.is_none() && last.report.qp_status == QpStatus::Solved);
}

#[test]
fn planned_touchdowns_are_the_landings_at_every_re_plan() {
    // Fixed timing, 5 ms re-planning: every plan's first step lands when the plan said, whatever
    // the phase of the re-plan within its sample.
    let mut s = common::settings();
    s.step_timing.adapt = false;
    assert!(s.timing.replans_per_sample() > 1);
    let rec = run(&s, &common::scenario("forward"), |_, _| {}).unwrap();
    assert!(rec.steps.len() > 5);
    let mut checked = 0;
    for it in &rec.iterations {
        let Some(&(side, _, t_land)) = it.plan.first() else { continue };
        let Some(next) = rec.steps.iter().find(|st| st.t > it.report.t + 1e-9) else { continue };
        if next.side == side {
            assert!(
                (next.t - t_land).abs() < 1e-9,
                "planned at {:.3} s to land at {t_land:.3}, landed at {:.3}",
                it.report.t,
                next.t
            );
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked} plans checked");
}

/// The DCM at the sample of time `t`, in the frame of `foot`.
fn dcm_in_foot(rec: &RunRecord, omega: f64, t: f64, foot: footfall::geometry::Pose2) -> [f64; 2] {
    let o = rec.samples.iter().find(|o| (o.t - t).abs() < 1e-9).expect("a sample at the touchdown");
    foot.to_local([o.com[0] + o.com_vel[0] / omega, o.com[1] + o.com_vel[1] / omega])
}

#[test]
fn a_recovery_steps_to_capture_the_push_rather_than_relaxing_the_cop() {
    // +x 150 N at 4.0 s: the hard QPs of two iterations are infeasible and the recovery QP takes
    // over. It moves the next step under the pushed DCM (the capture point into the next support)
    // and relaxes the future CoP rows by little.
    let s = common::settings();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &[(4.0, [150.0, 0.0])], 10.0), |_, _| {}).unwrap();
    assert!(rec.fall.is_none(), "{:?}", rec.fall);
    let recoveries: Vec<(f64, u32)> = rec
        .iterations
        .iter()
        .filter_map(|i| match i.report.fallback {
            Some(FallbackReason::SoftRecovery { slack_um, .. }) => Some((i.report.t, slack_um)),
            _ => None,
        })
        .collect();
    assert!(!recoveries.is_empty(), "no recovery: the push no longer tests it");
    let omega = s.robot.omega();
    let hl = s.support_polygon.half_length;
    let first = recoveries[0].0;
    let k = rec.steps.iter().position(|st| st.t > first).expect("a step after the recovery");
    let captured = rec.steps[k];
    let after = dcm_in_foot(&rec, omega, captured.t, captured.pose);
    // Where the same step lands unpushed: it would leave the pushed DCM ahead of its box.
    let free = run(&s, &pushed_walk([0.2, 0.0, 0.0], &[], 10.0), |_, _| {}).unwrap();
    let unpushed = free.steps[k];
    let missed = dcm_in_foot(&rec, omega, captured.t, unpushed.pose);
    let worst_slack = recoveries.iter().map(|r| r.1).max().unwrap();
    let moved = captured.pose.x - unpushed.pose.x;
    println!(
        "recoveries (t, slack um) {recoveries:?}; the step lands at {:.2} s ({:.2} s unpushed), {moved:.4} m further; \
         the DCM at its touchdown {:.4} m ahead of it, {:.4} m ahead of the unpushed step",
        captured.t, unpushed.t, after[0], missed[0]
    );
    assert!(missed[0] > hl, "the unpushed step would capture the DCM too ({:.4} m): a weak push", missed[0]);
    assert!(after[0].abs() <= hl, "the step after the recovery leaves the DCM {:.4} m ahead of the foot", after[0]);
    assert!(moved > 0.05, "the step moved by {moved:.4} m only");
    assert!(worst_slack <= 10_000, "the recovery relaxed the future CoP by {worst_slack} um");
}

#[test]
fn the_winning_timing_candidate_hands_its_active_set_to_the_iterations_qp() {
    // Walking at 0.2 m/s, +x 150 N at 4.0 s (as the capture test): the timing is decided at many
    // iterations after the push. The iteration's QP is the winning candidate's, and its solve
    // starts from that candidate's active set: no active-set change where a candidate won.
    let s = common::settings();
    let rec = run(&s, &pushed_walk([0.2, 0.0, 0.0], &[(4.0, [150.0, 0.0])], 8.0), |_, _| {}).unwrap();
    assert!(rec.fall.is_none(), "fell: {:?}", rec.fall);
    let decided: Vec<_> = rec
        .iterations
        .iter()
        .filter(|i| i.report.timing_candidates > 0 && i.report.fallback.is_none())
        .map(|i| (i.report.t, i.report.qp_iterations))
        .collect();
    assert!(decided.len() >= 10, "too few iterations decided the timing: {decided:?}");
    let changed: Vec<_> = decided.iter().filter(|(_, k)| *k > 0).collect();
    assert!(changed.is_empty(), "active-set changes after a winning candidate: {changed:?} of {}", decided.len());
}
