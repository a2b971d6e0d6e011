//! The multi-body side on the walks of the shipped scenarios: whole-body IK reaches every
//! reference (or says it cannot). The dynamic filter on them: `tests/online_filter.rs`.

use crate::common;

use common::*;
use footfall::multibody::{hrp2, IkSettings, IkStatus, IkTarget, LegConfig, WholeBodyIk};

#[test]
fn ik_reaches_every_scenario_reference_or_reports_it_cannot() {
    let model = hrp2::model();
    let legs = LegConfig::hrp2();
    for name in scenario_names() {
        let rec = shipped_run(&name);
        let mut ik = WholeBodyIk::new(&model, &legs, IkSettings::default()).unwrap();
        let mut q = hrp2::nominal_posture(&model).unwrap();
        let (mut converged, mut refused, mut worst) = (0usize, 0usize, 0.0f64);
        for o in &rec.samples {
            let target = IkTarget::new(o.com, o.left, o.right);
            match ik.solve(&model, &target, &mut q) {
                IkStatus::Converged { .. } => {
                    converged += 1;
                    within_limits(&model, &q)
                        .unwrap_or_else(|e| panic!("{name} t = {:.3}: converged outside limits: {e}", o.t));
                    let a = achieved(&model, &legs, &target, &q);
                    let err = a.com.max(a.feet_pos).max(a.feet_rot);
                    assert!(err < 1e-6, "{name} t = {:.3}: converged with error {err:.2e}", o.t);
                    worst = worst.max(err);
                }
                IkStatus::JointLimit { .. } | IkStatus::NotConverged { .. } => refused += 1,
            }
        }
        println!("{name}: {converged} samples reached (worst error {worst:.1e}), {refused} refused");
        // Wide side steps (0.35-0.4 m between the ankles) take the model's hip and ankle roll to
        // their limits: the IK says so. Straight walking is reached but for mid-swing of the
        // backward steps, where the swing leg meets a joint limit (backward: 77 of 2400 samples
        // re-planning once per sample, 183 at 5 ms).
        if name == "forward" || name == "backward" {
            assert!(refused * 10 < rec.samples.len(), "{name}: IK refused {refused} of {} samples", rec.samples.len());
        }
        assert!(converged > rec.samples.len() / 2, "{name}: IK reached only {converged} samples");
    }
}
