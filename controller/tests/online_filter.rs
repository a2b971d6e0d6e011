//! The dynamic filter online (Sec. IV, Fig. 3): the plan's own reference over one step starts
//! with the pattern generator's output, filtering it every NMPC iteration at least halves the
//! multi-body ZMP error of experiment A, and with `filter.reinitialise_nmpc` the walks still keep
//! their invariants while the error is still cut.

use crate::common;

use common::*;
use footfall::experiments::{run_filtered, FilteredRun, RunRecord, Scenario};
use footfall::filter::online::OnlineFilter;
use footfall::filter::plan_reference::{sample_plan, PlanReferenceError};
use footfall::filter::FilterSettings;
use footfall::geometry::{ConvexPolygon, Side};
use footfall::multibody::hrp2;
use footfall::settings::{ConfigError, WpgSettings};
use footfall::wpg::{InitialState, InputError, OutputSample, Wpg};

fn filtered(settings: &WpgSettings, name: &str) -> (RunRecord, FilteredRun) {
    let mut online = OnlineFilter::new(hrp2::model(), settings, FilterSettings::default()).unwrap();
    run_filtered(settings, &scenario(name), &mut online, |_, _| {}).unwrap()
}

/// Every field of two samples, to `tol`.
fn same(a: &OutputSample, b: &OutputSample, tol: f64) -> bool {
    let va = [a.t].into_iter().chain(a.com).chain(a.com_vel).chain(a.com_acc).chain(a.cop).chain(a.left).chain(a.right);
    let vb = [b.t].into_iter().chain(b.com).chain(b.com_vel).chain(b.com_acc).chain(b.cop).chain(b.left).chain(b.right);
    a.support == b.support && va.zip(vb).all(|(x, y)| (x - y).abs() <= tol)
}

/// The shipped settings, re-planning once per sample (the online filter runs once per sample).
fn settings() -> WpgSettings {
    let mut s = common::settings();
    s.timing.replan_period = s.timing.sample_period;
    s
}

/// The first NMPC period of the plan reference is the pattern generator's own 5 ms output, in
/// every phase (standing, starting, walking with touchdowns, stopping, near an obstacle).
#[test]
fn plan_reference_starts_with_the_pattern_generators_output() {
    let s = settings();
    let sub = s.timing.substeps();
    let mut plan = vec![OutputSample::default(); sub * s.timing.samples_per_step];
    for name in ["start_walk_stop", "experiment_a"] {
        let sc: Scenario = scenario(name);
        let mut w = Wpg::new(
            s.clone(),
            InitialState::standing(sc.initial.x, sc.initial.y, sc.initial.yaw, s.robot.feet_distance),
        )
        .unwrap();
        w.set_obstacles(&sc.obstacles_at(0.0)).unwrap();
        let (mut checked, mut touchdowns, mut swinging) = (0, 0, 0);
        for k in 0..(sc.duration.min(20.0) / s.timing.sample_period) as usize {
            w.set_command(sc.command_at(k as f64 * s.timing.sample_period)).unwrap();
            let report = w.step(&[]);
            sample_plan(&w, &mut plan).unwrap();
            for (i, (p, o)) in plan.iter().zip(w.output()).enumerate() {
                assert!(same(p, o, 1e-9), "{name} t = {:.1}, sample {i}: plan {p:?}, output {o:?}", report.t);
            }
            checked += 1;
            touchdowns += report.landed.is_some() as usize;
            swinging += plan.iter().any(|p| p.left[2] > 1e-3 || p.right[2] > 1e-3) as usize;
            // Consecutive samples of the prediction join up: no jump of the CoM or the feet.
            for w2 in plan.windows(2) {
                let d = (w2[1].com[0] - w2[0].com[0]).hypot(w2[1].com[1] - w2[0].com[1]);
                let f = (0..3)
                    .map(|c| (w2[1].left[c] - w2[0].left[c]).abs().max((w2[1].right[c] - w2[0].right[c]).abs()))
                    .fold(0.0, f64::max);
                assert!(
                    d < 0.01 && f < 0.01,
                    "{name} t = {:.1}: jump at t = {:.3} (CoM {d}, feet {f})",
                    report.t,
                    w2[1].t
                );
            }
        }
        println!("{name}: {checked} plan references checked, {touchdowns} touchdowns, {swinging} with a swing");
        assert!(touchdowns > 5 && swinging > 20, "{name}: the walk did not exercise the swing");
    }
}

#[test]
fn plan_reference_of_a_wrong_length_is_an_error() {
    let s = settings();
    let w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    for n in [0, 150, 17 * 20] {
        let mut plan = vec![OutputSample::default(); n];
        assert!(matches!(sample_plan(&w, &mut plan), Err(PlanReferenceError::Length { .. })), "{n} samples");
    }
}

/// Fig. 6 online: every NMPC iteration filters the plan over the next step and keeps 100 ms.
#[test]
fn online_filter_halves_the_zmp_error_of_experiment_a() {
    let (rec, f) = filtered(&settings(), "experiment_a");
    assert_eq!(f.t.len(), rec.samples.len());
    assert!(f.t.iter().zip(&rec.samples).all(|(t, o)| (t - o.t).abs() < 1e-9));
    assert!(f.zmp_ref.iter().zip(&rec.samples).all(|(z, o)| *z == o.cop), "the reference ZMP is the NMPC's CoP");
    println!(
        "experiment A, online: ZMP error RMS {:.2} -> {:.2} mm, max {:.2} -> {:.2} mm; {} IK refusals",
        f.error_before.rms * 1e3,
        f.error_after.rms * 1e3,
        f.error_before.max * 1e3,
        f.error_after.max * 1e3,
        f.ik_failures
    );
    assert!(f.error_before.rms > 1e-3, "the template model should differ from the multi-body one");
    assert!(f.error_after.rms < 0.5 * f.error_before.rms, "the filter did not halve the RMS error");
    assert!(f.error_after.max < f.error_before.max);
}

/// With the NMPC re-initialised from the corrected CoM: the CoP of the NMPC in its support
/// region at every 5 ms sample, landed steps reachable, within `theta_max` and outside the
/// obstacles, no NaN, and the multi-body ZMP error still cut.
#[test]
fn reinitialised_walks_keep_their_invariants_and_the_error_is_cut() {
    let mut s = settings();
    s.filter.reinitialise_nmpc = true;
    let reach = ConvexPolygon::from_vertices(&s.reachability.vertices).unwrap();
    for name in ["experiment_a", "forward"] {
        let (rec, f) = filtered(&s, name);
        let sc = scenario(name);
        let cop = rec.samples.iter().map(|o| cop_violation(&s, o)).fold(f64::NEG_INFINITY, f64::max);
        assert!(cop <= 1e-6, "{name}: CoP {cop:.2e} m outside its support region");
        for o in &rec.samples {
            assert!(o.is_finite(), "{name}: non-finite output at t = {}", o.t);
        }
        for st in &rec.steps {
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            let v = poly.signed_violation(st.from.to_local([st.pose.x, st.pose.y]));
            assert!(v <= 1e-6, "{name}: step at t = {:.2} lands {v:.2e} m outside the reachable polygon", st.t);
            assert!(
                (st.pose.yaw - st.from.yaw).abs() <= s.reachability.theta_max + 1e-9,
                "{name}: step at t = {:.2} turns too much",
                st.t
            );
            for o in &sc.obstacle {
                let d = (st.pose.x - o.x).hypot(st.pose.y - o.y);
                assert!(
                    d >= o.radius + s.obstacles.security_margin - 1e-3,
                    "{name}: step at t = {:.2} is {d:.3} m from the obstacle",
                    st.t
                );
            }
        }
        let fallbacks = rec.iterations.iter().filter(|i| i.report.fallback.is_some()).count();
        let unfiltered = shipped_run(name);
        let moved = rec
            .samples
            .iter()
            .zip(&unfiltered.samples)
            .map(|(a, b)| (a.com[0] - b.com[0]).hypot(a.com[1] - b.com[1]))
            .fold(0.0, f64::max);
        println!(
            "{name}, NMPC re-initialised: ZMP error RMS {:.2} -> {:.2} mm, max {:.2} -> {:.2} mm; {} steps, {fallbacks} fallbacks, \
             {} IK refusals; the NMPC's CoM departs up to {:.1} mm from the walk without the filter",
            f.error_before.rms * 1e3,
            f.error_after.rms * 1e3,
            f.error_before.max * 1e3,
            f.error_after.max * 1e3,
            rec.steps.len(),
            f.ik_failures,
            moved * 1e3
        );
        assert!(moved > 1e-3, "{name}: the re-initialisation changed nothing");
        assert!(
            rec.steps.len() > 10 && rec.rejected.is_empty(),
            "{name}: {} steps, rejected {:?}",
            rec.steps.len(),
            rec.rejected
        );
        assert!(fallbacks <= 2, "{name}: {fallbacks} fallbacks");
        assert!(f.error_after.rms < 0.6 * f.error_before.rms, "{name}: the RMS error was not cut enough");
    }
}

#[test]
fn a_non_finite_com_state_is_refused() {
    let s = settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    w.set_command([0.2, 0.0, 0.0]).unwrap();
    w.step(&[]);
    let before = w.com_state();
    for (x, y, name) in [
        ([f64::NAN, 0.0, 0.0], [0.0; 3], "x"),
        ([0.0; 3], [0.0, f64::INFINITY, 0.0], "vy"),
        ([0.0; 3], [0.0, 0.0, f64::NEG_INFINITY], "ay"),
    ] {
        let e = w.set_com_state(x, y).unwrap_err();
        assert!(matches!(e, InputError::NonFiniteComState { component, .. } if component == name), "{e}");
        assert!(e.to_string().contains(name));
    }
    assert_eq!(w.com_state(), before, "a refused state must leave the state alone");
    let (x, y) = before;
    w.set_com_state([x[0] + 1e-3, x[1], x[2]], y).unwrap();
    assert_eq!(w.com_state().0[0], x[0] + 1e-3);
    let r = w.step(&[]);
    assert!(r.fallback.is_none() && w.output().iter().all(|o| o.is_finite()));
}

#[test]
fn the_filter_switch_is_validated() {
    let on = WpgSettings::from_toml_str("[filter]\nreinitialise_nmpc = true\n").unwrap();
    assert!(on.filter.reinitialise_nmpc);
    assert!(!settings().filter.reinitialise_nmpc, "off in the shipped configuration");
    for (text, key) in [
        ("[filter]\nreinitialise_nmpc = 1\n", "reinitialise_nmpc"),
        ("[filter]\nreinitialise = true\n", "reinitialise"),
    ] {
        match WpgSettings::from_toml_str(text) {
            Err(ConfigError::Parse(m)) => assert!(m.contains(key), "{m}"),
            other => panic!("{text:?} gave {other:?}"),
        }
    }
}
