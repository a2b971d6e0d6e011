//! Starting and stopping: after a zero command the robot comes to rest in double support with the
//! CoP between its feet, and starts again when a command comes.

use crate::common;

use common::*;
use footfall::wpg::{Mode, SupportLabel};

#[test]
fn stops_in_double_support_and_starts_again() {
    let s = settings();
    let sc = scenario("start_walk_stop");
    let rec = shipped_run("start_walk_stop");
    let at = |t: f64| rec.samples.iter().find(|o| (o.t - t).abs() < 1e-6).unwrap();
    for (t_stop, t_next) in [(6.0, 11.0), (15.0, sc.duration)] {
        // At rest before the next command.
        let o = at(t_next - 0.005);
        assert_eq!(o.support, Some(SupportLabel::Double), "not in double support at t = {}", o.t);
        assert!(o.com_vel[0].hypot(o.com_vel[1]) < 1e-3, "still moving at t = {}: {:?}", o.t, o.com_vel);
        let mid = [(o.left[0] + o.right[0]) / 2.0, (o.left[1] + o.right[1]) / 2.0];
        assert!((o.cop[0] - mid[0]).hypot(o.cop[1] - mid[1]) < 0.01, "CoP {:?} not between the feet {mid:?}", o.cop);
        let gap = (o.left[0] - o.right[0]).hypot(o.left[1] - o.right[1]);
        assert!((gap - s.robot.feet_distance).abs() < 0.05, "feet {gap:.3} m apart at rest");
        // No step lands while standing.
        let late = rec.steps.iter().filter(|st| st.t > t_stop + 6.0 && st.t < t_next).count();
        assert_eq!(late, 0, "steps after the stop settled");
        let standing = rec
            .iterations
            .iter()
            .any(|it| it.report.mode == Mode::Standing && it.report.t > t_stop && it.report.t < t_next);
        assert!(standing, "never reported standing between {t_stop} and {t_next}");
    }
    // The reported mode says `stopping` from the zero command on, while the last steps are walked.
    for t_stop in [6.0, 15.0] {
        let after: Vec<_> = rec.iterations.iter().filter(|it| it.report.t >= t_stop - 1e-9).collect();
        assert_eq!(after[0].report.mode, Mode::Stopping, "t = {:.2}", after[0].report.t);
        let walking =
            after.iter().take_while(|it| it.report.t < t_stop + 4.0).find(|it| it.report.mode == Mode::Walking);
        assert!(walking.is_none(), "reported walking at t = {:.2} after the stop", walking.unwrap().report.t);
        assert!(rec.steps.iter().any(|st| st.t > t_stop), "steps are still walked after the stop command");
    }
    // It starts again: steps after the second command.
    assert!(rec.steps.iter().any(|st| st.t > 11.0 && st.t < 15.0), "did not start again");
    let m = mean_velocity(rec, 12.0, 15.0);
    assert!(m[0] > 0.08, "slow restart: {m:?}");
}

/// `Wpg::restand`: a new stance (a robot that stopped on its own elsewhere) is taken only while
/// standing; the walk then starts from it, the time going on.
#[test]
fn a_new_stance_is_taken_only_while_standing_and_the_walk_starts_from_it() {
    use footfall::geometry::Pose2;
    use footfall::wpg::{InitialState, InputError, Wpg};
    let s = settings();
    let mut wpg = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    let period = s.timing.replan_period;
    let steps = |wpg: &mut Wpg, secs: f64| {
        for _ in 0..(secs / period).round() as usize {
            wpg.step(&[]);
        }
    };
    wpg.set_command([0.2, 0.0, 0.0]).unwrap();
    steps(&mut wpg, 2.0);
    let stance =
        InitialState { left: Pose2::new(1.0, 2.1, 0.3), right: Pose2::new(1.06, 1.91, 0.3), com: Some([1.03, 2.0]) };
    assert!(matches!(wpg.restand(&stance), Err(InputError::NotStanding { .. })), "refused while walking");
    wpg.set_command([0.0; 3]).unwrap();
    steps(&mut wpg, 8.0);
    assert_eq!(wpg.mode(), Mode::Standing);
    let before = (wpg.feet(), wpg.time());
    let mut bad = stance;
    bad.left.x = f64::NAN;
    assert_eq!(wpg.restand(&bad), Err(InputError::NonFiniteStance));
    assert_eq!((wpg.feet(), wpg.time()), before, "a refused stance changes nothing");
    wpg.restand(&stance).unwrap();
    assert_eq!(wpg.feet(), (stance.left, stance.right));
    assert_eq!(wpg.time(), before.1, "the time goes on");
    let ((cx, cy), t0) = (wpg.com_state(), wpg.time());
    assert_eq!([cx[0], cy[0], cx[1], cy[1]], [1.03, 2.0, 0.0, 0.0], "the CoM where the stance says, at rest");
    steps(&mut wpg, 0.5);
    for o in wpg.output() {
        assert!(o.com[0].is_finite() && (o.com[0] - 1.03).hypot(o.com[1] - 2.0) < 0.05, "standing there: {:?}", o.com);
    }
    wpg.set_command([0.2, 0.0, 0.0]).unwrap();
    steps(&mut wpg, 3.0);
    let (l, r) = wpg.feet();
    let ahead = |p: Pose2| (p.x - 1.03) * 0.3f64.cos() + (p.y - 2.0) * 0.3f64.sin();
    assert!(ahead(l).min(ahead(r)) > 0.1, "walked on from the new stance along its heading: {l:?} {r:?}");
    assert!(wpg.time() > t0 + 3.0 - 1e-9);
}
