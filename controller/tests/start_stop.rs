//! Starting and stopping: after a zero command the robot comes to rest in double support with the
//! CoP between its feet, and starts again when a command comes.

mod common;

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
